"""The manoeuvre library of the calibration (fieldplan.planner.calibration): short manoeuvres
that span max kappa(delta) from about 2 to 1e8 along each of the ways a path gets
ill-conditioned (:class:`ManoeuvreKind`), each a timed reference the closed loop tracks.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from fieldplan.controller import ControllerSpec, path_motion
from fieldplan.controller.references import CurveReference, Reference, SpiralReference

from .scoring import kappa_and_icr


class ManoeuvreKind(enum.StrEnum):
    """The ways a manoeuvre gets ill-conditioned (equal to, and written as, its value)."""

    LINE12_OUTSIDE = "icr-line12-outside"   # left turns, ICR just outside the left side line
    LINE12_INSIDE = "icr-line12-inside"     # left turns, ICR just inside it
    CRAB = "crab"                           # straight crab towards 90 degrees
    WHEEL4 = "icr-wheel4"                   # right turns with the ICR approaching wheel 4
    DECELERATION = "deceleration"           # a straight run slowing towards the engagement speed


def _plateau_radius(radius, turn, ramp):
    """The min_radius_m of a CurveReference whose tightest curvature is exactly 1 / radius: its
    plateau of length turn r is smoothed by erf over ``ramp``, which lowers the peak to
    erf(turn r / (2 ramp)) / r."""
    from scipy.special import erf
    r = radius
    for _ in range(200):
        r = radius * float(erf(abs(turn) * r / (2.0 * ramp)))
    return r


@dataclass(frozen=True)
class Manoeuvre(Reference):
    """A short reference for the closed loop: a straight-curve-straight path driven with the body
    at a constant crab angle to the path, at a speed that may fall linearly in s.

    Parameters
    ----------
    kind : ManoeuvreKind
        How it gets ill-conditioned.
    value : float
        Its parameter (distance of the ICR to the singular place in m, crab margin to 90 degrees
        in rad, or end speed in m/s).
    curve : CurveReference or SpiralReference
        The path and its speed at the start (``speed_m_s``).
    crab_rad : float, optional
        The body's heading to the path, rad.
    end_speed_m_s : float, optional
        Speed at the end of the path (default: the start's).
    """

    kind: ManoeuvreKind
    value: float
    curve: CurveReference | SpiralReference
    crab_rad: float = 0.0
    end_speed_m_s: float | None = None

    @property
    def _accel(self) -> float:
        v0, v1 = self.curve.speed_m_s, self.end_speed_m_s
        return 0.0 if v1 is None else (v1 * v1 - v0 * v0) / (2.0 * self.curve.length_m)

    @property
    def duration_s(self) -> float:
        """Time to drive the path, s."""
        a, v0 = self._accel, self.curve.speed_m_s
        return self.curve.length_m / v0 if a == 0.0 else (self.end_speed_m_s - v0) / a

    def xi_at(self, t):
        """The reference of fieldplan.controller.simulate for many times at once.

        Parameters
        ----------
        t : array_like, shape (N,)
            Times, s (clamped to [0, duration]).

        Returns
        -------
        xi, xi_dot, xi_ddot : numpy.ndarray, shape (N, 3)
            Pose and its derivatives, field frame.
        """
        v0, a = self.curve.speed_m_s, self._accel
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration_s)
        s = np.minimum(v0 * t + 0.5 * a * t * t, self.curve.length_m)
        sd = v0 + a * t
        base, bd, bdd = self.curve.xi_at(s / v0)          # at constant speed v0: p' v0, p'' v0^2
        xi = base.copy()
        xi[:, 2] += self.crab_rad
        xid = bd / v0 * sd[:, None]
        xidd = bdd / (v0 * v0) * (sd * sd)[:, None] + bd / v0 * a
        return xi, xid, xidd

    def max_kappa(self, robot, controller: ControllerSpec, dt_s: float = 0.01):
        """Nominal max kappa(delta) of ``controller`` and min ICR-to-wheel distance along the
        manoeuvre, where the reference moves at least at the controller's engagement speed (it
        inverts delta there only).

        Parameters
        ----------
        robot : RobotParams
            The robot.
        controller : ControllerSpec
            The controller whose kappa is meant.
        dt_s : float, optional
            Sampling step, s (default 0.01, the control period).

        Returns
        -------
        max_kappa : float
            inf where delta is singular.
        min_icr_distance_m : float
            m; inf for a pure translation.
        """
        t = np.arange(0.0, self.duration_s + 0.5 * dt_s, dt_s)
        xi, xid, _ = self.xi_at(t)
        tw = path_motion(xi, xid, None, robot).twist
        engaged = np.hypot(tw[:, 0], tw[:, 1]) >= controller.engagement_speed_m_s
        k, d = kappa_and_icr(tw[engaged], robot, controller)
        return float(k.max()) if len(k) else 1.0, float(d.min()) if len(d) else math.inf


def manoeuvres(robot, speed_m_s: float = 0.8, per_kind: int = 24) -> list[Manoeuvre]:
    """The manoeuvre library for ``robot`` at the cruise speed: ``per_kind`` of each kind,
    their parameter log-spaced so that max kappa spans about 2 to 1e8.

    Parameters
    ----------
    robot : RobotParams
        The robot (its track places the line through wheels 1 and 2, its wheels wheel 4).
    speed_m_s : float, optional
        The cruise speed, m/s (default 0.8, the planner's).
    per_kind : int, optional
        Manoeuvres of each kind (default 24).

    Returns
    -------
    list of Manoeuvre
    """
    half_w = 0.5 * robot.track_m
    d = np.geomspace(0.3, 3e-5, per_kind)
    out = []
    for v in d:
        # a left 90-degree turn whose tightest radius puts the ICR v outside the line through
        # wheels 1 and 2 (coming from straight, the ICR comes from outside)
        r = _plateau_radius(half_w + v, math.pi / 2, 0.3)
        out.append(Manoeuvre(ManoeuvreKind.LINE12_OUTSIDE, float(v), CurveReference(speed_m_s, math.pi / 2, r, 3.0)))
        # a left turn widening from radius 0.6 W/2 until the ICR is v inside that line
        inner = max(half_w - v, 0.6 * half_w)
        out.append(Manoeuvre(ManoeuvreKind.LINE12_INSIDE, float(v),
                             SpiralReference(speed_m_s, 1.0 / (0.6 * half_w), 1.0 / inner, 2.0)))
    for e in np.geomspace(1.0, 1e-3, per_kind):    # straight, crab 90 degrees minus e
        out.append(Manoeuvre(ManoeuvreKind.CRAB, float(e), CurveReference(speed_m_s, 0.0, 1.0, 3.0),
                             crab_rad=math.pi / 2 - e))
    x4, y4 = robot.wheel_xy[3]
    arm = math.hypot(x4, y4)
    crab4 = math.atan2(-x4, -y4)                     # the ICR of a right turn onto wheel 4
    for v in np.geomspace(0.5, 1e-6, per_kind):
        out.append(Manoeuvre(ManoeuvreKind.WHEEL4, float(v),
                             CurveReference(speed_m_s, -math.pi / 2, arm * (1.0 + v), 3.0), crab_rad=crab4))
    for v1 in np.linspace(speed_m_s, 0.21, max(2, per_kind // 4)):
        out.append(Manoeuvre(ManoeuvreKind.DECELERATION, float(v1), CurveReference(speed_m_s, 0.0, 1.0, 3.0),
                             end_speed_m_s=float(v1)))
    return out
