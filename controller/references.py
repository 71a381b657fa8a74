"""What the tracking controller follows (:class:`Reference`), and the references of its tests
and of the calibration: the sharp curve of the paper's Figures 2-4 (:class:`CurveReference`),
a curvature that changes from one value to another (:class:`SpiralReference`), a translation
from rest to rest (:class:`ShiftReference`). The planner's timed trajectories are references
too (fieldplan.planner.trajectory).
"""

from __future__ import annotations

import abc
import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from scipy.interpolate import CubicSpline

from ._arrays import ModelInputError


class Reference(abc.ABC):
    """A reference for the tracking controller: the pose xi(t) = (x, y, theta) (field frame,
    m and rad) with its first two time derivatives, from t = 0 to ``duration_s``, and the wheel
    angles to steer to while it stands still (a re-steer at a stop, which its zero motion
    cannot tell). As toppra's AbstractGeometricPath, a subclass names what it must provide
    (:attr:`duration_s`, :meth:`xi_at`) and the rest is derived; :meth:`steer_at` says nothing
    unless overridden.
    """

    @property
    @abc.abstractmethod
    def duration_s(self) -> float:
        """Its length in time, s."""

    @abc.abstractmethod
    def xi_at(self, t):
        """The pose and its derivatives at times t (clamped to [0, duration_s]).

        Parameters
        ----------
        t : array_like, shape (N,)
            Times, s.

        Returns
        -------
        xi, xi_dot, xi_ddot : numpy.ndarray, shape (N, 3)
            m, m, rad and their first and second time derivatives, field frame.
        """

    def steer_at(self, t) -> np.ndarray:
        """The four wheel angles to steer to while at rest, (N, 4) rad; nan where there are
        none (the default: the controller steers the wheels along the reference's motion).

        Parameters
        ----------
        t : array_like, shape (N,)
            Times, s.

        Returns
        -------
        numpy.ndarray, shape (N, 4)
        """
        return np.full((np.size(t), 4), np.nan)

    def __call__(self, t):
        """:meth:`xi_at` at one time: (xi, xi_dot, xi_ddot), each (3,)."""
        xi, xid, xidd = self.xi_at(np.array([float(t)]))
        return xi[0], xid[0], xidd[0]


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
    # imported here: only the test curves need it (scipy.interpolate takes 0.2 s to import)
    from scipy.interpolate import CubicSpline
    return CubicSpline(s, np.stack([x, y], -1))


class CurvaturePath(Reference):
    """A path from the origin heading East, given by its heading theta(s) and curvature
    k(s) = theta'(s), driven at the constant ``speed_m_s`` with the heading along the path:
    xi_dot = v (cos theta, sin theta, k), xi_ddot = v^2 (-k sin theta, k cos theta, k').
    A subclass gives ``speed_m_s``, ``length_m``, :meth:`heading`, :meth:`curvature` and
    :meth:`curvature_rate`, and sets ``_spline`` = positions_along(heading, length,
    POSITION_STEP_M) when it is made."""

    #: Grid step (m) of the positions' spline.
    POSITION_STEP_M = 0.002

    @abc.abstractmethod
    def heading(self, s):
        """The heading theta(s) along the path.

        Parameters
        ----------
        s : numpy.ndarray, shape (N,)
            Positions along the path, m.

        Returns
        -------
        numpy.ndarray, shape (N,)
            rad, counter-clockwise from East.
        """

    @abc.abstractmethod
    def curvature(self, s):
        """The curvature k(s) = theta'(s).

        Parameters
        ----------
        s : numpy.ndarray, shape (N,)
            Positions along the path, m.

        Returns
        -------
        numpy.ndarray, shape (N,)
            1/m (positive: left).
        """

    @abc.abstractmethod
    def curvature_rate(self, s):
        """The curvature's rate k'(s).

        Parameters
        ----------
        s : numpy.ndarray, shape (N,)
            Positions along the path, m.

        Returns
        -------
        numpy.ndarray, shape (N,)
            1/m^2.
        """

    @property
    def duration_s(self) -> float:
        """length_m / speed_m_s, s."""
        return self.length_m / self.speed_m_s

    def positions(self) -> CubicSpline:
        """The positions along this path from its heading (:func:`positions_along`).

        Returns
        -------
        scipy.interpolate.CubicSpline
            s (m) -> (x, y) (m).
        """
        return positions_along(self.heading, self.length_m, self.POSITION_STEP_M)

    def xi_at(self, t):
        """(xi, xi_dot, xi_ddot) at times t (N,) s, each (N, 3), at the constant speed.

        Parameters
        ----------
        t : array_like, shape (N,)
            Times, s (clamped to [0, duration_s]).

        Returns
        -------
        xi, xi_dot, xi_ddot : numpy.ndarray, shape (N, 3)
        """
        v = self.speed_m_s
        s = np.clip(np.asarray(t, dtype=float) * v, 0.0, self.length_m)
        th, k, dk = self.heading(s), self.curvature(s), self.curvature_rate(s)
        xy = self._spline(s)
        c, sn = np.cos(th), np.sin(th)
        xi = np.column_stack([xy, th])
        xid = np.column_stack([v * c, v * sn, v * k])
        xidd = np.column_stack([-v * v * k * sn, v * v * k * c, v * v * dk])
        return xi, xid, xidd


@dataclass(frozen=True)
class CurveReference(CurvaturePath):
    """Constant speed along a straight-curve-straight path, heading along the path: the paper's
    manoeuvre of Figures 2-4.

    The curvature is a smooth plateau k(s) = k_max / 2 (erf((s - a) / w) - erf((s - b) / w)),
    w = ramp_m, b - a = turn / k_max, centred on s0 = straight_m, so the heading turns by
    turn_rad; the heading is its integral k_max/2 [F(s - a) - F(s - b)], F' = erf(. / w).

    Parameters
    ----------
    speed_m_s : float, optional
        Speed, m/s (default 1).
    turn_rad : float, optional
        Total heading change, rad (default pi/2).
    min_radius_m : float, optional
        Radius of the curve's tightest (middle) part, m (default 0.6).
    straight_m : float, optional
        Straight run before the curve centre and after it, m (default 5).
    ramp_m : float, optional
        Length over which the curvature rises and falls, m (default 0.3).

    Raises
    ------
    ModelInputError
        If the speed, radius or straight run is not a positive number.

    Examples
    --------
    >>> ref = CurveReference(speed_m_s=0.8, min_radius_m=2.0, straight_m=4.0)
    >>> ref.duration_s
    10.0
    >>> xi, xi_dot, xi_ddot = ref.xi_at([ref.duration_s])
    >>> round(float(xi[0, 2]), 6)                       # the heading turned by pi/2
    1.570796
    """

    speed_m_s: float = 1.0
    turn_rad: float = np.pi / 2
    min_radius_m: float = 0.6
    straight_m: float = 5.0
    ramp_m: float = 0.3
    _spline: object = dataclasses.field(init=False, repr=False, compare=False)

    def __post_init__(self):
        for name in ("speed_m_s", "min_radius_m", "straight_m"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ModelInputError(f"{name}: expected a positive number, got {v!r}")
        object.__setattr__(self, "_spline", self.positions())

    @property
    def length_m(self) -> float:
        """2 straight_m, m."""
        return 2.0 * self.straight_m

    @property
    def _ends(self):
        half = 0.5 * self.turn_rad * self.min_radius_m
        return self.straight_m - half, self.straight_m + half

    def heading(self, s):
        from scipy.special import erf               # (its import costs a planner 0.05 s it never needs)
        a, b = self._ends
        w = self.ramp_m
        F = lambda u: u * erf(u / w) + w / np.sqrt(np.pi) * np.exp(-(u / w) ** 2)
        return 0.5 / self.min_radius_m * (F(s - a) - F(s - b) + (b - a))

    def curvature(self, s):
        from scipy.special import erf
        a, b = self._ends
        return 0.5 / self.min_radius_m * (erf((s - a) / self.ramp_m) - erf((s - b) / self.ramp_m))

    def curvature_rate(self, s):
        a, b = self._ends
        w = self.ramp_m
        g = lambda u: 2.0 / (np.sqrt(np.pi) * w) * np.exp(-(u / w) ** 2)
        return 0.5 / self.min_radius_m * (g(s - a) - g(s - b))


@dataclass(frozen=True)
class SpiralReference(CurvaturePath):
    """A path whose curvature changes smoothly from k0 to k1 over its length, driven at constant
    speed, heading along the path: k(s) = k0 + (k1 - k0) (3 u^2 - 2 u^3), u = s / length, so
    theta(s) = k0 s + (k1 - k0) L (u^3 - u^4 / 2).

    Parameters
    ----------
    speed_m_s : float
        Speed, m/s.
    k0, k1 : float
        Curvature at the start and the end, 1/m (positive: left).
    length_m : float
        Path length, m.
    """

    speed_m_s: float
    k0: float
    k1: float
    length_m: float
    _spline: object = dataclasses.field(init=False, repr=False, compare=False, default=None)
    POSITION_STEP_M = 0.001

    def __post_init__(self):
        object.__setattr__(self, "_spline", self.positions())

    def heading(self, s):
        u = s / self.length_m
        return self.k0 * s + (self.k1 - self.k0) * self.length_m * (u ** 3 - 0.5 * u ** 4)

    def curvature(self, s):
        u = s / self.length_m
        return self.k0 + (self.k1 - self.k0) * (3 * u ** 2 - 2 * u ** 3)

    def curvature_rate(self, s):
        u = s / self.length_m
        return (self.k1 - self.k0) * (6 * u - 6 * u ** 2) / self.length_m


@dataclass(frozen=True)
class ShiftReference(Reference):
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
    def duration_s(self) -> float:
        """Time from rest to rest, s."""
        return 15.0 * self.distance_m / (8.0 * self.peak_speed_m_s)

    def xi_at(self, t):
        T = self.duration_s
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
