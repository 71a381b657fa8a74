"""Posture kinematics of the 4WD4WS robot: Sigma, N, wheel angles, ICR (paper, Section 2).

All functions take arrays of shape (N,) (or scalars, giving results without the N axis) and a
:class:`RobotParams`. Angles in rad, lengths in m. Vehicle frame: x forward, y left.

Conventions (docs/model.md, sections 1-2): R_theta xi_dot = Sigma(beta_1, beta_2) eta, so eta is the paper's
mobility input; for straight forward driving (beta = 0) Sigma = (-L, 0, 0) and eta = -v / L.
Wheel i rolls along u_i = (cos beta_i, sin beta_i); steering angles are reported in
(-pi/2, pi/2] and a wheel rolling against u_i has a negative spin rate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fieldplan.angles import wrap_mpi2_pi2_upper

from . import equations as eq
from ._arrays import as_rows, broadcast_samples
from .equations import cos_sin
from .params import RobotParams

def wheel_turn(beta_from, beta_to) -> np.ndarray:
    """Smallest signed turn that takes a wheel from ``beta_from`` to ``beta_to``.

    A wheel's direction is an axis, so angles pi apart are the same setting.

    Parameters
    ----------
    beta_from, beta_to : float or array_like
        Steering angles in rad, broadcast together.

    Returns
    -------
    numpy.ndarray
        The turn in rad, in (-pi/2, pi/2], of the broadcast shape.
    """
    return wrap_mpi2_pi2_upper(np.asarray(beta_to, dtype=float) - np.asarray(beta_from, dtype=float))


def sigma_raw(b1: np.ndarray, b2: np.ndarray, robot: RobotParams):
    """Sigma and its Jacobian columns N1, N2 as three 3-tuples of arrays (no checking), the
    formula of :func:`fieldplan.controller.equations.sigma_terms` over arrays."""
    c1, s1 = cos_sin(np.asarray(b1, dtype=float))
    c2, s2 = cos_sin(np.asarray(b2, dtype=float))
    return eq.sigma_terms(c1, s1, c2, s2, 0.5 * robot.wheelbase_m, 0.5 * robot.track_m)


def sigma(beta1, beta2, robot: RobotParams) -> np.ndarray:
    """Sigma(beta) of Section 2, the body-velocity direction with C1(beta) Sigma = 0.

    R_theta xi_dot = Sigma eta (docs/model.md, sections 1 and 3).

    Parameters
    ----------
    beta1, beta2 : float or array_like, shape (N,)
        Steering angles of wheels 1 and 2 in rad.
    robot : RobotParams
        The robot (wheelbase and track).

    Returns
    -------
    numpy.ndarray, shape (N, 3)
        Sigma per unit eta, components in (m, m, 1).

    Raises
    ------
    ModelInputError
        If an angle is not finite or the shapes do not broadcast to (N,).
    """
    b1, b2 = broadcast_samples(beta1=beta1, beta2=beta2)
    sig, _, _ = sigma_raw(b1, b2, robot)
    return np.stack(sig, axis=-1)


def sigma_jacobian(beta1, beta2, robot: RobotParams) -> np.ndarray:
    """N(beta) = [dSigma/dbeta_1, dSigma/dbeta_2] of (12).

    Parameters
    ----------
    beta1, beta2 : float or array_like, shape (N,)
        Steering angles of wheels 1 and 2 in rad.
    robot : RobotParams
        The robot.

    Returns
    -------
    numpy.ndarray, shape (N, 3, 2)
        The columns N1, N2.

    Raises
    ------
    ModelInputError
        If an angle is not finite or the shapes do not broadcast to (N,).
    """
    b1, b2 = broadcast_samples(beta1=beta1, beta2=beta2)
    _, n1, n2 = sigma_raw(b1, b2, robot)
    return np.stack([np.stack(n1, axis=-1), np.stack(n2, axis=-1)], axis=-1)


def _wheel_velocities(sig, robot: RobotParams):
    """Velocity of each wheel centre per unit eta, (..., 4, 2), from the body twist Sigma."""
    xy = robot.wheel_xy
    return eq.wheel_velocity(sig[0][..., None], sig[1][..., None], sig[2][..., None], xy[:, 0], xy[:, 1])


def wheel_angles(beta1, beta2, robot: RobotParams) -> np.ndarray:
    """Steering angles beta_1..beta_4 of all four wheels.

    Equations (1)-(2) give beta_3, beta_4 through an arctan, which fixes them only modulo pi
    and divides by zero when a wheel turns to 90 degrees. Here each wheel is instead aligned
    with its own velocity (the geometric form of (1)-(2): every wheel normal passes through
    the ICR; docs/model.md, section 4.1), then folded to (-pi/2, pi/2]. beta_1 and beta_2 are
    returned folded as given. A wheel whose centre is the ICR (velocity zero, angle undefined)
    gets angle 0.

    Parameters
    ----------
    beta1, beta2 : float or array_like, shape (N,)
        Steering angles of wheels 1 and 2 in rad.
    robot : RobotParams
        The robot (wheel positions).

    Returns
    -------
    numpy.ndarray, shape (N, 4)
        The four angles in rad, in (-pi/2, pi/2].

    Raises
    ------
    ModelInputError
        If an angle is not finite or the shapes do not broadcast to (N,).
    """
    b1, b2 = broadcast_samples(beta1=beta1, beta2=beta2)
    return wheel_angles_from_sigma(sigma_raw(b1, b2, robot)[0], b1, b2, robot)


def wheel_angles_from_sigma(sig, b1, b2, robot):
    """Wheel angles (..., 4) in (-pi/2, pi/2] of the motion Sigma (its three components, as
    :func:`sigma_raw` gives them) with the steering angles b1, b2 of wheels 1 and 2."""
    ang = np.array(eq.wheel_angle(*_wheel_velocities(sig, robot)), dtype=float)
    ang[..., 0] = wrap_mpi2_pi2_upper(b1)
    ang[..., 1] = wrap_mpi2_pi2_upper(b2)
    return ang


def resteer_time(beta_from, beta_to, robot: RobotParams, samples: int = 400) -> float:
    """Least time to turn wheels 1, 2 from ``beta_from`` to ``beta_to`` at rest.

    Along the straight line in (beta_1, beta_2), the smallest turn of each, with wheels 3, 4
    following (1)-(2) and no wheel faster than the steering-rate limit: the length of the line
    measured by the fastest wheel (integral of max_i |d beta_i / d lambda|), over the limit.
    This is how a robot at rest re-steers between two motions (a drive and a spin on the spot).

    Parameters
    ----------
    beta_from, beta_to : array_like, shape (2,)
        Wheel 1, 2 angles in rad before and after.
    robot : RobotParams
        The robot (wheel positions, ``max_steering_rate_rad_s``).
    samples : int, optional
        Points along the line (default 400).

    Returns
    -------
    float
        The time in s.
    """
    a = np.asarray(beta_from, dtype=float)
    turn = wheel_turn(a, beta_to)
    lam = np.linspace(0.0, 1.0, int(samples) + 1)[:, None]
    b = a + lam * turn
    ang = wheel_angles(b[:, 0], b[:, 1], robot)
    length = np.abs(wheel_turn(ang[:-1], ang[1:])).max(axis=1).sum()
    return float(length / robot.max_steering_rate_rad_s)


def icr(beta1, beta2, robot: RobotParams) -> np.ndarray:
    """Instantaneous centre of rotation in the vehicle frame.

    ICR = (-Sigma_2 / Sigma_3, Sigma_1 / Sigma_3); +-inf where Sigma_3 = 0 (pure translation).

    Parameters
    ----------
    beta1, beta2 : float or array_like, shape (N,)
        Steering angles of wheels 1 and 2 in rad.
    robot : RobotParams
        The robot.

    Returns
    -------
    numpy.ndarray, shape (N, 2)
        The ICR in m, vehicle frame.

    Raises
    ------
    ModelInputError
        If an angle is not finite or the shapes do not broadcast to (N,).
    """
    b1, b2 = broadcast_samples(beta1=beta1, beta2=beta2)
    (s1, s2, s3), _, _ = sigma_raw(b1, b2, robot)
    num = np.stack([-s2, s1], axis=-1)
    den = s3[..., None]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        out = num / den
    at_inf = np.broadcast_to(den == 0.0, out.shape)
    out[at_inf] = np.copysign(np.inf, np.where(num == 0.0, 1.0, num))[at_inf]
    return out


def icr_wheel_distance(beta1, beta2, robot: RobotParams) -> np.ndarray:
    """Distance from the ICR to the nearest wheel centre; inf for pure translation.

    Computed as min_i |v_i| / |Sigma_3| (a wheel's speed over the yaw rate), which stays finite
    where the ICR itself is far away.

    Parameters
    ----------
    beta1, beta2 : float or array_like, shape (N,)
        Steering angles of wheels 1 and 2 in rad.
    robot : RobotParams
        The robot.

    Returns
    -------
    numpy.ndarray, shape (N,)
        Distance in m.

    Raises
    ------
    ModelInputError
        If an angle is not finite or the shapes do not broadcast to (N,).
    """
    b1, b2 = broadcast_samples(beta1=beta1, beta2=beta2)
    sig, _, _ = sigma_raw(b1, b2, robot)
    return _icr_wheel_distance_raw(sig, robot)


def _icr_wheel_distance_raw(sig, robot: RobotParams) -> np.ndarray:
    from .dynamics import pack_robot
    return np.asarray(eq.icr_wheel_distance(sig, pack_robot(robot)), dtype=float)


@dataclass(frozen=True)
class SteeringState:
    """Wheel set-points that realise body twists (result of :func:`steering_from_twist`).

    Parameters
    ----------
    beta : numpy.ndarray, shape (N, 4)
        Steering angles in rad, in (-pi/2, pi/2].
    eta : numpy.ndarray, shape (N,)
        The mobility input (R_theta xi_dot = Sigma eta).
    wheel_speed : numpy.ndarray, shape (N, 4)
        Wheel spin rates phi_dot_i in rad/s (positive rolling along u_i).
    parametrizable : numpy.ndarray of bool, shape (N,)
        False where the twist is a pure sideways crab with wheels 1, 2 at 90 degrees (Sigma = 0,
        no eta realises it; eta is set to 0 there).
    """

    beta: np.ndarray
    eta: np.ndarray
    wheel_speed: np.ndarray
    parametrizable: np.ndarray


def steering_from_twist(twist, robot: RobotParams) -> SteeringState:
    """Inverse kinematics: body twists in the vehicle frame to wheel set-points.

    Each wheel is aligned with its centre's velocity (folded to (-pi/2, pi/2]),
    eta = Sigma . twist / |Sigma|^2 with Sigma(beta_1, beta_2), and phi_dot_i = u_i . v_i / r.
    A zero twist gives all angles 0 and eta 0.

    Parameters
    ----------
    twist : array_like, shape (N, 3) or (3,)
        (vx, vy, omega) in (m/s, m/s, rad/s), vehicle frame.
    robot : RobotParams
        The robot.

    Returns
    -------
    SteeringState
        The wheel angles, eta, wheel speeds and where the twist can be parametrized.

    Raises
    ------
    ModelInputError
        If the twist has the wrong shape or is not finite.
    """
    tw = as_rows("twist", twist, 3)
    st = twist_motion(tw.reshape(-1, 3), None, robot)["steering"]
    if tw.ndim == 2:
        return st
    return SteeringState(beta=st.beta[0], eta=st.eta[0], wheel_speed=st.wheel_speed[0],
                         parametrizable=st.parametrizable[0])


def twist_motion(twist: np.ndarray, twist_rate, robot: RobotParams) -> dict:
    """The wheel set-points and the paper's chart at body twists, and with their rates the
    wheels' steering rates and eta's rate, in one compiled pass
    (:func:`fieldplan.controller.motion_kernels.motion_samples`; no checking).

    Parameters
    ----------
    twist : numpy.ndarray, shape (N, 3)
        Body twists (vx, vy, omega), vehicle frame.
    twist_rate : numpy.ndarray, shape (N, 3), or None
        Their rates (per unit of a parameter), or None for no rates.
    robot : RobotParams
        The robot.

    Returns
    -------
    dict
        ``beta``, ``wheel_speed`` (N, 4); ``eta`` (N,); ``sigma``, ``n1``, ``n2`` (N, 3): Sigma
        and its Jacobian columns of (12); ``icr_distance_m`` (N,): the ICR's distance to the
        nearest wheel (:func:`icr_wheel_distance`); ``parametrizable``, ``regular`` (N,) bool (see
        :class:`SteeringState` and :class:`fieldplan.controller.motion.PathMotion`); ``steering``:
        the :class:`SteeringState` of these; with rates
        ``beta_rate`` (N, 4) and ``eta_rate`` (N,), else None.

    Examples
    --------
    Straight ahead at 1 m/s: every wheel at 0, eta = -v / L (docs/model.md, section 2).

    >>> m = twist_motion(np.array([[1.0, 0.0, 0.0]]), None, RobotParams.default())
    >>> m["beta"].tolist(), bool(np.isclose(m["eta"][0], -1.0 / RobotParams.default().wheelbase_m))
    ([[0.0, 0.0, 0.0, 0.0]], True)
    """
    from .dynamics import pack_robot
    from .motion_kernels import motion_samples
    tw = np.ascontiguousarray(twist, dtype=float)
    n = tw.shape[0]
    rate = np.zeros((0, 3)) if twist_rate is None else np.ascontiguousarray(twist_rate, dtype=float)
    m = rate.shape[0] if twist_rate is not None else 0
    out = {"beta": np.empty((n, 4)), "eta": np.empty(n), "wheel_speed": np.empty((n, 4)),
           "sigma": np.empty((n, 3)), "n1": np.empty((n, 3)), "n2": np.empty((n, 3)),
           "icr_distance_m": np.empty(n)}
    flags = np.empty((n, 2), dtype=np.bool_)
    beta_rate, eta_rate = np.empty((m, 4)), np.empty(m)
    motion_samples(tw, rate, pack_robot(robot), out["beta"], out["eta"], out["wheel_speed"], out["sigma"],
                   out["n1"], out["n2"], out["icr_distance_m"], flags, beta_rate, eta_rate)
    out["parametrizable"], out["regular"] = flags[:, 0].copy(), flags[:, 1].copy()
    out["steering"] = SteeringState(beta=out["beta"], eta=out["eta"], wheel_speed=out["wheel_speed"],
                                    parametrizable=out["parametrizable"])
    out["beta_rate"], out["eta_rate"] = (beta_rate, eta_rate) if twist_rate is not None else (None, None)
    return out
