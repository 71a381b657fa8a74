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
    vx, vy = _wheel_velocities(sig, robot)
    speed = np.hypot(vx, vy).min(axis=-1)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        d = speed / np.abs(sig[2])
    return np.where(sig[2] == 0.0, np.inf, d)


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
    vx, vy = _wheel_velocities((tw[..., 0], tw[..., 1], tw[..., 2]), robot)
    beta = np.array(eq.wheel_angle(vx, vy), dtype=float)
    wheel_speed = (np.cos(beta) * vx + np.sin(beta) * vy) / robot.wheel_radius_m
    sig, _, _ = sigma_raw(beta[..., 0], beta[..., 1], robot)
    eta = eq.eta_of_twist(sig, tw[..., 0], tw[..., 1], tw[..., 2])
    ok = eq.dot3(sig, sig) > eq.SIGMA_SINGULAR_TOL2
    moving = np.einsum("...i,...i->...", tw, tw) > 0.0
    return SteeringState(beta=beta, eta=eta, wheel_speed=wheel_speed,
                         parametrizable=ok | ~moving)
