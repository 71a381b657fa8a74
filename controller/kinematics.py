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

from ._arrays import as_rows, broadcast_samples
from .params import RobotParams

#: |Sigma| below this (m) is the crab singularity beta_1 = beta_2 = +-pi/2, where (beta_1, beta_2)
#: no longer determine a motion.
SIGMA_SINGULAR_TOL = 1e-12


def wheel_turn(beta_from, beta_to) -> np.ndarray:
    """Smallest signed turn (rad, in (-pi/2, pi/2]) that takes a wheel from ``beta_from`` to
    ``beta_to``: a wheel's direction is an axis, so angles pi apart are the same setting."""
    return wrap_mpi2_pi2_upper(np.asarray(beta_to, dtype=float) - np.asarray(beta_from, dtype=float))


def cos_sin(angle: np.ndarray):
    """(cos, sin) from one vectorised tan of the half angle (one transcendental call, not two)."""
    t = np.tan(0.5 * angle)
    t2 = t * t
    inv = 1.0 / (1.0 + t2)
    return (1.0 - t2) * inv, 2.0 * t * inv


def sigma_raw(b1: np.ndarray, b2: np.ndarray, robot: RobotParams):
    """Sigma and its Jacobian columns N1, N2 as tuples of arrays (no checking); internal.

    With the rectangular layout (wheel 1 at (-h, g), wheel 2 at (h, g), h = L/2, g = W/2) the
    printed Sigma, N1, N2 reduce to functions of b1 - b2 and b1 + b2:
    Sigma = (-h (cos D + cos S) + g sin D, -h sin S, sin D),
    N1 = (h (sin S + sin D) + g cos D, -h cos S, cos D),
    N2 = (h (sin S - sin D) - g cos D, -h cos S, -cos D), D = b1 - b2, S = b1 + b2.
    """
    h, g = 0.5 * robot.wheelbase_m, 0.5 * robot.track_m
    cd, sd = cos_sin(b1 - b2)
    cs, ss = cos_sin(b1 + b2)
    hcs = h * cs
    gcd = g * cd
    sig = (g * sd - h * (cd + cs), -h * ss, sd)
    n1 = (h * (ss + sd) + gcd, -hcs, cd)
    n2 = (h * (ss - sd) - gcd, -hcs, -cd)
    return sig, n1, n2


def sigma(beta1, beta2, robot: RobotParams) -> np.ndarray:
    """Sigma(beta) of Section 2, the body-velocity direction with C1(beta) Sigma = 0.

    beta1, beta2: (N,) rad. Returns (N, 3): (m, m, 1) per unit eta.
    """
    b1, b2 = broadcast_samples(beta1=beta1, beta2=beta2)
    sig, _, _ = sigma_raw(b1, b2, robot)
    return np.stack(sig, axis=-1)


def sigma_jacobian(beta1, beta2, robot: RobotParams) -> np.ndarray:
    """N(beta) = [dSigma/dbeta_1, dSigma/dbeta_2] of (12), shape (N, 3, 2)."""
    b1, b2 = broadcast_samples(beta1=beta1, beta2=beta2)
    _, n1, n2 = sigma_raw(b1, b2, robot)
    return np.stack([np.stack(n1, axis=-1), np.stack(n2, axis=-1)], axis=-1)


def _wheel_velocities(sig, robot: RobotParams):
    """Velocity of each wheel centre per unit eta, (..., 4, 2), from the body twist Sigma."""
    xy = robot.wheel_xy
    vx = sig[0][..., None] - sig[2][..., None] * xy[:, 1]
    vy = sig[1][..., None] + sig[2][..., None] * xy[:, 0]
    return vx, vy


def wheel_angles(beta1, beta2, robot: RobotParams) -> np.ndarray:
    """Steering angles beta_1..beta_4 of all wheels, (N, 4) rad in (-pi/2, pi/2].

    Equations (1)-(2) give beta_3, beta_4 through an arctan, which fixes them only modulo pi
    and divides by zero when a wheel turns to 90 degrees. Here each wheel is instead aligned
    with its own velocity (the geometric form of (1)-(2): every wheel normal passes through
    the ICR), then folded to (-pi/2, pi/2]. beta_1 and beta_2 are returned folded as given.
    A wheel whose centre is the ICR (velocity zero, angle undefined) gets angle 0.
    """
    b1, b2 = broadcast_samples(beta1=beta1, beta2=beta2)
    return wheel_angles_from_sigma(sigma_raw(b1, b2, robot)[0], b1, b2, robot)


def wheel_angles_from_sigma(sig, b1, b2, robot):
    """Wheel angles (..., 4) in (-pi/2, pi/2] of the motion Sigma (its three components, as
    :func:`sigma_raw` gives them) with the steering angles b1, b2 of wheels 1 and 2."""
    vx, vy = _wheel_velocities(sig, robot)
    ang = wrap_mpi2_pi2_upper(np.arctan2(vy, vx))
    ang[..., 0] = wrap_mpi2_pi2_upper(b1)
    ang[..., 1] = wrap_mpi2_pi2_upper(b2)
    return ang


def resteer_time(beta_from, beta_to, robot: RobotParams, samples: int = 400) -> float:
    """Least time (s) to turn wheels 1, 2 from ``beta_from`` to ``beta_to`` (each (2,) rad)
    along the straight line in (beta_1, beta_2), the smallest turn of each, with wheels 3, 4
    following (1)-(2) and no wheel faster than the steering-rate limit: the length of the
    line measured by the fastest wheel (integral of max_i |d beta_i / d lambda|), over the limit.
    This is how a robot at rest re-steers between two motions (a drive and a spin on the spot).
    """
    a = np.asarray(beta_from, dtype=float)
    turn = wheel_turn(a, beta_to)
    lam = np.linspace(0.0, 1.0, int(samples) + 1)[:, None]
    b = a + lam * turn
    ang = wheel_angles(b[:, 0], b[:, 1], robot)
    length = np.abs(wheel_turn(ang[:-1], ang[1:])).max(axis=1).sum()
    return float(length / robot.max_steering_rate_rad_s)


def icr(beta1, beta2, robot: RobotParams) -> np.ndarray:
    """Instantaneous centre of rotation in the vehicle frame, (N, 2) m.

    ICR = (-Sigma_2 / Sigma_3, Sigma_1 / Sigma_3); +-inf where Sigma_3 = 0 (pure translation).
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
    """Distance from the ICR to the nearest wheel centre, (N,) m; inf for pure translation.

    Computed as min_i |v_i| / |Sigma_3| (a wheel's speed over the yaw rate), which stays finite
    where the ICR itself is far away.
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

    beta: (N, 4) rad in (-pi/2, pi/2]; eta: (N,) the mobility input (R_theta xi_dot = Sigma eta);
    wheel_speed: (N, 4) wheel spin rates phi_dot_i in rad/s (positive rolling along u_i);
    parametrizable: (N,) bool, False where the twist is a pure sideways crab with wheels 1, 2 at
    90 degrees (Sigma = 0, no eta realises it; eta is set to 0 there).
    """

    beta: np.ndarray
    eta: np.ndarray
    wheel_speed: np.ndarray
    parametrizable: np.ndarray


def steering_from_twist(twist, robot: RobotParams) -> SteeringState:
    """Inverse kinematics: body twists (vx, vy, omega) in the vehicle frame to wheel set-points.

    twist: (N, 3) or (3,) in (m/s, m/s, rad/s). Each wheel is aligned with its centre's velocity
    (folded to (-pi/2, pi/2]), eta = Sigma . twist / |Sigma|^2 with Sigma(beta_1, beta_2), and
    phi_dot_i = u_i . v_i / r. A zero twist gives all angles 0 and eta 0.
    """
    tw = as_rows("twist", twist, 3)
    vx = tw[..., 0:1] - tw[..., 2:3] * robot.wheel_xy[:, 1]
    vy = tw[..., 1:2] + tw[..., 2:3] * robot.wheel_xy[:, 0]
    beta = wrap_mpi2_pi2_upper(np.arctan2(vy, vx))
    wheel_speed = (np.cos(beta) * vx + np.sin(beta) * vy) / robot.wheel_radius_m
    sig, _, _ = sigma_raw(beta[..., 0], beta[..., 1], robot)
    sig = np.stack(sig, axis=-1)
    norm2 = np.einsum("...i,...i->...", sig, sig)
    ok = norm2 > SIGMA_SINGULAR_TOL ** 2
    moving = np.einsum("...i,...i->...", tw, tw) > 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        eta = np.where(ok, np.einsum("...i,...i->...", sig, tw) / np.where(ok, norm2, 1.0), 0.0)
    return SteeringState(beta=beta, eta=eta, wheel_speed=wheel_speed,
                         parametrizable=ok | ~moving)
