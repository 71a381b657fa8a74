"""Reference trajectories for the tracking controller (objects with ``duration`` and
``__call__(t) -> (xi, xi_dot, xi_ddot)``), among them the sharp-curve manoeuvre of the paper's
Figures 2-4."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.special import erf

from ._arrays import ModelInputError


def positions_along(theta, length_m: float, step_m: float) -> CubicSpline:
    """Positions (x, y) of a path from its heading: the trapezoid of (cos, sin) of theta(s) on
    a grid ``step_m`` apart from s = 0 (at the origin) to ``length_m``, as a C2 spline of s.

    Parameters
    ----------
    theta : callable
        Heading (rad) at path positions s (N,) in m.
    length_m : float
        Path length, m.
    step_m : float
        Grid step, m.

    Returns
    -------
    scipy.interpolate.CubicSpline
        s (m) -> (x, y) (m).
    """
    s = np.linspace(0.0, length_m, int(length_m / step_m) + 1)
    th = theta(s)
    ds = np.diff(s)
    x = np.concatenate([[0.0], np.cumsum(0.5 * (np.cos(th[1:]) + np.cos(th[:-1])) * ds)])
    y = np.concatenate([[0.0], np.cumsum(0.5 * (np.sin(th[1:]) + np.sin(th[:-1])) * ds)])
    return CubicSpline(s, np.stack([x, y], -1))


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
        object.__setattr__(self, "_spline", positions_along(self._theta, self.length_m, 0.002))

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


@dataclass(frozen=True)
class ShiftReference:
    """A translation from rest to rest: the body keeps its heading and moves ``distance_m`` in
    the direction ``direction_rad`` of its own frame (pi/2: a pure sideways crab to the left),
    the distance covered as the quintic d(t) = D (10 u^3 - 15 u^4 + 6 u^5), u = t / duration,
    whose speed peaks at ``peak_speed_m_s`` halfway (duration = 15 D / (8 peak speed)).

    Parameters
    ----------
    distance_m : float
        Distance, m (> 0).
    direction_rad : float, optional
        Direction of travel in the body frame, rad (default pi/2).
    peak_speed_m_s : float, optional
        Largest speed, m/s (default 0.5).
    heading_rad : float, optional
        The body's heading in the field, rad (default 0).

    Raises
    ------
    ModelInputError
        If the distance or the speed is not a positive number.
    """

    distance_m: float
    direction_rad: float = np.pi / 2
    peak_speed_m_s: float = 0.5
    heading_rad: float = 0.0

    def __post_init__(self):
        for name in ("distance_m", "peak_speed_m_s"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ModelInputError(f"{name}: expected a positive number, got {v!r}")

    @property
    def duration(self) -> float:
        """Time from rest to rest, s."""
        return 15.0 * self.distance_m / (8.0 * self.peak_speed_m_s)

    def __call__(self, t):
        xi, xid, xidd = self.xi_at(np.array([float(t)]))
        return xi[0], xid[0], xidd[0]

    def xi_at(self, t):
        """(xi, xi_dot, xi_ddot) at times t (N,) s, each (N, 3)."""
        T = self.duration
        u = np.clip(np.asarray(t, dtype=float), 0.0, T) / T
        d = self.distance_m * (10 * u ** 3 - 15 * u ** 4 + 6 * u ** 5)
        v = self.distance_m * (30 * u ** 2 - 60 * u ** 3 + 30 * u ** 4) / T
        a = self.distance_m * (60 * u - 180 * u ** 2 + 120 * u ** 3) / T ** 2
        ang = self.heading_rad + self.direction_rad
        c, s = np.cos(ang), np.sin(ang)
        th = np.full_like(u, self.heading_rad)
        z = np.zeros_like(u)
        return (np.column_stack([c * d, s * d, th]), np.column_stack([c * v, s * v, z]),
                np.column_stack([c * a, s * a, z]))
