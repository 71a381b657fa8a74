"""Reference trajectories for the tracking controller (objects with ``duration`` and
``__call__(t) -> (xi, xi_dot, xi_ddot)``), among them the sharp-curve manoeuvre of the paper's
Figures 2-4."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.special import erf

from ._arrays import ModelInputError


@dataclass(frozen=True)
class CurveReference:
    """Constant speed along a straight-curve-straight path, heading along the path.

    speed_m_s; turn_rad: total heading change; min_radius_m: radius of the curve's tightest
    (middle) part; straight_m: straight run before the curve centre and after it;
    ramp_m: length scale over which the curvature rises and falls. The curvature is a smooth
    plateau k(s) = k_max / 2 (erf((s - a) / w) - erf((s - b) / w)), w = ramp_m,
    b - a = turn / k_max, centred on s0 = straight_m, so the heading turns by turn_rad.
    """

    speed_m_s: float = 1.0
    turn_rad: float = np.pi / 2
    min_radius_m: float = 0.6
    straight_m: float = 5.0
    ramp_m: float = 0.3
    _spline: CubicSpline = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        for name in ("speed_m_s", "min_radius_m", "straight_m"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ModelInputError(f"{name}: expected a positive number, got {v!r}")
        s = np.linspace(0.0, self.length_m, int(self.length_m / 0.002) + 1)
        th = self._theta(s)
        ds = np.diff(s)
        # trapezoid of cos/sin on a 2 mm grid, then a C2 spline for positions
        x = np.concatenate([[0.0], np.cumsum(0.5 * (np.cos(th[1:]) + np.cos(th[:-1])) * ds)])
        y = np.concatenate([[0.0], np.cumsum(0.5 * (np.sin(th[1:]) + np.sin(th[:-1])) * ds)])
        object.__setattr__(self, "_spline", CubicSpline(s, np.stack([x, y], -1)))

    @property
    def length_m(self) -> float:
        return 2.0 * self.straight_m

    @property
    def duration(self) -> float:
        return self.length_m / self.speed_m_s

    @property
    def _ends(self):
        half = 0.5 * self.turn_rad * self.min_radius_m
        return self.straight_m - half, self.straight_m + half

    def _theta(self, s):
        # integral of the curvature plateau: k_max/2 [F(s - a) - F(s - b)], F' = erf(. / w)
        a, b = self._ends
        w = self.ramp_m
        F = lambda u: u * erf(u / w) + w / np.sqrt(np.pi) * np.exp(-(u / w) ** 2)
        return 0.5 / self.min_radius_m * (F(s - a) - F(s - b) + (b - a))

    def curvature(self, s):
        a, b = self._ends
        return 0.5 / self.min_radius_m * (erf((s - a) / self.ramp_m) - erf((s - b) / self.ramp_m))

    def _dcurvature(self, s):
        a, b = self._ends
        w = self.ramp_m
        g = lambda u: 2.0 / (np.sqrt(np.pi) * w) * np.exp(-(u / w) ** 2)
        return 0.5 / self.min_radius_m * (g(s - a) - g(s - b))

    def __call__(self, t):
        xi, xid, xidd = self.xi_at(np.array([float(t)]))
        return xi[0], xid[0], xidd[0]

    def xi_at(self, t):
        """(xi, xi_dot, xi_ddot) at times t (N,) s, each (N, 3)."""
        v = self.speed_m_s
        s = np.clip(np.asarray(t, dtype=float) * v, 0.0, self.length_m)
        th, k, dk = self._theta(s), self.curvature(s), self._dcurvature(s)
        xy = self._spline(s)
        c, sn = np.cos(th), np.sin(th)
        xi = np.column_stack([xy, th])
        xid = np.column_stack([v * c, v * sn, v * k])
        xidd = np.column_stack([-v * v * k * sn, v * v * k * c, v * v * dk])
        return xi, xid, xidd
