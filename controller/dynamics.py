"""Dynamics of the mobility input eta: equations (6)-(13) with the errata of docs/model.md (4.3, 4.5).

(10): h1(beta) eta_dot + Phi1(beta) zeta eta = Sigma^T E tau_phi, with E = J1^T J2^{-1} (3x4),
h1 = Sigma^T (M + E J_phi E^T) Sigma (11) and Phi1 = Sigma^T (M + E J_phi E^T) N (12). Wheel spin
rates are positive when the wheel rolls along u_i = (cos beta_i, sin beta_i):
phi_dot = J1 Sigma eta / r, so the drive power tau . phi_dot equals eta Sigma^T E tau.
Shapes: angles and eta (N,), zeta (N, 2), torques (N, 4) in N m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._arrays import ModelInputError, as_rows, broadcast_samples
from .kinematics import sigma_raw, wheel_angles_from_sigma
from .params import RobotParams


def inertia_matrix(robot: RobotParams) -> np.ndarray:
    """M of (7), (3, 3): [[m, 0, mu_s], [0, m, mu_c], [mu_s, mu_c, I_f + m_w sum l_i^2]].

    The printed (3,3) entry has gamma_i^2 where the parallel-axis term l_i^2 belongs.
    """
    m = robot.total_mass_kg
    izz = robot.frame_inertia_kgm2 + robot.wheel_mass_kg * float(np.sum(robot.ell ** 2))
    return np.array([[m, 0.0, robot.mu_s], [0.0, m, robot.mu_c], [robot.mu_s, robot.mu_c, izz]])


def rolling_jacobian(beta: np.ndarray, robot: RobotParams) -> np.ndarray:
    """J1(beta) of (4), (N, 4, 3): row i = (cos b_i, sin b_i, l_i sin(b_i - gamma_i))."""
    b = np.asarray(beta, dtype=float)
    x, y = robot.wheel_xy[:, 0], robot.wheel_xy[:, 1]
    c, s = np.cos(b), np.sin(b)
    return np.stack([c, s, x * s - y * c], axis=-1)


def coupling_matrix(beta: np.ndarray, robot: RobotParams) -> np.ndarray:
    """E = J1^T J2^{-1} of (10), (N, 3, 4), with J2 = r I."""
    return np.swapaxes(rolling_jacobian(beta, robot), -1, -2) / robot.wheel_radius_m


@dataclass(frozen=True)
class DriveTerms:
    """The terms of (10)-(13) at N wheel configurations, computed once and shared.

    sig (N, 3), nmat (N, 3, 2), beta (N, 4), j1sig (N, 4) = J1 Sigma (wheel speeds per unit eta
    times r), ms (N, 3) = Sigma^T (M + E J_phi E^T), h1 (N,), phi1 (N, 2), gain (N, 4) =
    Sigma^T E.
    """

    sig: np.ndarray
    nmat: np.ndarray
    beta: np.ndarray
    j1sig: np.ndarray
    ms: np.ndarray
    h1: np.ndarray
    phi1: np.ndarray
    gain: np.ndarray


def drive_terms(b1: np.ndarray, b2: np.ndarray, robot: RobotParams) -> DriveTerms:
    """:class:`DriveTerms` for angle arrays (N,) (unchecked: callers check at the boundary)."""
    sig_t, n1, n2 = sigma_raw(b1, b2, robot)
    sig = np.stack(sig_t, -1)
    nmat = np.stack([np.stack(n1, -1), np.stack(n2, -1)], -1)
    beta = wheel_angles_from_sigma(sig_t, b1, b2, robot)
    j1 = rolling_jacobian(beta, robot)
    j1sig = np.einsum("...ij,...j->...i", j1, sig)
    r = robot.wheel_radius_m
    # (M + E J E^T) Sigma = M Sigma + I_w / r^2 J1^T (J1 Sigma); M + E J E^T is symmetric
    ms = sig @ inertia_matrix(robot) + (robot.wheel_inertia_kgm2 / r ** 2) * \
        np.einsum("...ij,...i->...j", j1, j1sig)
    return DriveTerms(sig=sig, nmat=nmat, beta=beta, j1sig=j1sig, ms=ms,
                      h1=np.einsum("...i,...i->...", ms, sig),
                      phi1=np.einsum("...i,...ij->...j", ms, nmat), gain=j1sig / r)


def _effective_mass_terms(beta1, beta2, robot):
    b1, b2 = broadcast_samples(beta1=beta1, beta2=beta2)
    return b1, b2, drive_terms(b1, b2, robot)


def h1(beta1, beta2, robot: RobotParams) -> np.ndarray:
    """h1(beta) = Sigma^T (M + E J_phi E^T) Sigma of (11), (N,) in kg m^2 per unit eta^2."""
    return _effective_mass_terms(beta1, beta2, robot)[2].h1


def phi1(beta1, beta2, robot: RobotParams) -> np.ndarray:
    """Phi1(beta) = Sigma^T (M + E J_phi E^T) N(beta) of (12), (N, 2)."""
    return _effective_mass_terms(beta1, beta2, robot)[2].phi1


def drive_gain(beta1, beta2, robot: RobotParams) -> np.ndarray:
    """a = Sigma^T E, (N, 4): the total generalized force on eta is a . tau_phi."""
    return _effective_mass_terms(beta1, beta2, robot)[2].gain


def torque_distribution(beta1, beta2, total, robot: RobotParams) -> np.ndarray:
    """Wheel torques (N, 4) N m of least maximum magnitude with Sigma^T E tau = total.

    tau_i = total sign(a_i) / sum_j |a_j| with a = Sigma^T E (docs/model.md, 4.5: the paper's sigma is the
    sum of absolute values). Where no wheel can drive eta (all a_i = 0) the torques are 0.
    """
    b1, b2, tot = broadcast_samples(beta1=beta1, beta2=beta2, total=total)
    return distribute(drive_gain(b1, b2, robot), tot)


def distribute(gain: np.ndarray, total: np.ndarray) -> np.ndarray:
    """tau_i = total sign(a_i) / sum_j |a_j| for gains a (N, 4) and totals (N,) (0 where a = 0)."""
    norm1 = np.abs(gain).sum(axis=-1)
    scale = np.divide(total, norm1, out=np.zeros_like(total), where=norm1 > 0.0)
    return np.sign(gain) * scale[..., None]


def computed_torque(beta1, beta2, eta, nu, zeta, robot: RobotParams) -> np.ndarray:
    """Wheel torques (N, 4) of (13): total h1 nu + Phi1 zeta eta, distributed min-max.

    With these torques (10) gives eta_dot = nu exactly (the partial linearization).
    """
    b1, b2, et, n = broadcast_samples(beta1=beta1, beta2=beta2, eta=eta, nu=nu)
    z = as_rows("zeta", zeta, 2)
    if z.shape[:-1] != b1.shape:
        raise ModelInputError(f"zeta: expected shape {b1.shape + (2,)}, got {z.shape}")
    d = drive_terms(b1, b2, robot)
    total = d.h1 * n + np.einsum("...i,...i->...", d.phi1, z) * et
    return distribute(d.gain, total)


def eta_acceleration(beta1, beta2, eta, zeta, tau, robot: RobotParams) -> np.ndarray:
    """eta_dot from (10) for given wheel torques tau (N, 4) and steering rates zeta (N, 2)."""
    b1, b2, et = broadcast_samples(beta1=beta1, beta2=beta2, eta=eta)
    z = as_rows("zeta", zeta, 2)
    t = as_rows("tau", tau, 4)
    d = drive_terms(b1, b2, robot)
    gen = np.einsum("...i,...i->...", d.gain, t)
    return (gen - np.einsum("...i,...i->...", d.phi1, z) * et) / d.h1


def wheel_speeds(beta1, beta2, eta, robot: RobotParams) -> np.ndarray:
    """Wheel spin rates phi_dot = J1 Sigma eta / r, (N, 4) rad/s (positive along u_i)."""
    b1, b2, et = broadcast_samples(beta1=beta1, beta2=beta2, eta=eta)
    return drive_terms(b1, b2, robot).gain * et[..., None]
