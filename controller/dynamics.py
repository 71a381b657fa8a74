"""Dynamics of the mobility input eta: equations (6)-(13) with the errata of MODEL_NOTES.

(10): h1(beta) eta_dot + Phi1(beta) zeta eta = Sigma^T E tau_phi, with E = J1^T J2^{-1} (3x4),
h1 = Sigma^T (M + E J_phi E^T) Sigma (11) and Phi1 = Sigma^T (M + E J_phi E^T) N (12). Wheel spin
rates are positive when the wheel rolls along u_i = (cos beta_i, sin beta_i):
phi_dot = J1 Sigma eta / r, so the drive power tau . phi_dot equals eta Sigma^T E tau.
Shapes: angles and eta (N,), zeta (N, 2), torques (N, 4) in N m.
"""

from __future__ import annotations

import numpy as np

from ._arrays import ModelInputError, as_rows, broadcast_samples
from .kinematics import sigma_raw, wheel_angles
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


def _effective_mass_terms(beta1, beta2, robot):
    b1, b2 = broadcast_samples(beta1=beta1, beta2=beta2)
    sig, n1, n2 = sigma_raw(b1, b2, robot)
    sig = np.stack(sig, -1)
    nmat = np.stack([np.stack(n1, -1), np.stack(n2, -1)], -1)
    e = coupling_matrix(wheel_angles(b1, b2, robot), robot)
    mtot = inertia_matrix(robot) + robot.wheel_inertia_kgm2 * (e @ np.swapaxes(e, -1, -2))
    ms = np.einsum("...ij,...i->...j", mtot, sig)              # Sigma^T (M + E J E^T)
    return b1, b2, sig, nmat, e, ms


def h1(beta1, beta2, robot: RobotParams) -> np.ndarray:
    """h1(beta) = Sigma^T (M + E J_phi E^T) Sigma of (11), (N,) in kg m^2 per unit eta^2."""
    _, _, sig, _, _, ms = _effective_mass_terms(beta1, beta2, robot)
    return np.einsum("...i,...i->...", ms, sig)


def phi1(beta1, beta2, robot: RobotParams) -> np.ndarray:
    """Phi1(beta) = Sigma^T (M + E J_phi E^T) N(beta) of (12), (N, 2)."""
    _, _, _, nmat, _, ms = _effective_mass_terms(beta1, beta2, robot)
    return np.einsum("...i,...ij->...j", ms, nmat)


def drive_gain(beta1, beta2, robot: RobotParams) -> np.ndarray:
    """a = Sigma^T E, (N, 4): the total generalized force on eta is a . tau_phi."""
    b1, b2 = broadcast_samples(beta1=beta1, beta2=beta2)
    sig = np.stack(sigma_raw(b1, b2, robot)[0], -1)
    e = coupling_matrix(wheel_angles(b1, b2, robot), robot)
    return np.einsum("...i,...ij->...j", sig, e)


def torque_distribution(beta1, beta2, total, robot: RobotParams) -> np.ndarray:
    """Wheel torques (N, 4) N m of least maximum magnitude with Sigma^T E tau = total.

    tau_i = total sign(a_i) / sum_j |a_j| with a = Sigma^T E (MODEL_NOTES: the paper's sigma is the
    sum of absolute values). Where no wheel can drive eta (all a_i = 0) the torques are 0.
    """
    b1, b2, tot = broadcast_samples(beta1=beta1, beta2=beta2, total=total)
    a = drive_gain(b1, b2, robot)
    norm1 = np.abs(a).sum(axis=-1)
    scale = np.divide(tot, norm1, out=np.zeros_like(tot), where=norm1 > 0.0)
    return np.sign(a) * scale[..., None]


def computed_torque(beta1, beta2, eta, nu, zeta, robot: RobotParams) -> np.ndarray:
    """Wheel torques (N, 4) of (13): total h1 nu + Phi1 zeta eta, distributed min-max.

    With these torques (10) gives eta_dot = nu exactly (the partial linearization).
    """
    b1, b2, et, n = broadcast_samples(beta1=beta1, beta2=beta2, eta=eta, nu=nu)
    z = as_rows("zeta", zeta, 2)
    if z.shape[:-1] != b1.shape:
        raise ModelInputError(f"zeta: expected shape {b1.shape + (2,)}, got {z.shape}")
    _, _, sig, nmat, _, ms = _effective_mass_terms(b1, b2, robot)
    total = np.einsum("...i,...i->...", ms, sig) * n + \
        np.einsum("...i,...ij,...j->...", ms, nmat, z) * et
    return torque_distribution(b1, b2, total, robot)


def eta_acceleration(beta1, beta2, eta, zeta, tau, robot: RobotParams) -> np.ndarray:
    """eta_dot from (10) for given wheel torques tau (N, 4) and steering rates zeta (N, 2)."""
    b1, b2, et = broadcast_samples(beta1=beta1, beta2=beta2, eta=eta)
    z = as_rows("zeta", zeta, 2)
    t = as_rows("tau", tau, 4)
    _, _, sig, nmat, e, ms = _effective_mass_terms(b1, b2, robot)
    hh = np.einsum("...i,...i->...", ms, sig)
    gen = np.einsum("...i,...ij,...j->...", sig, e, t)
    return (gen - np.einsum("...i,...ij,...j->...", ms, nmat, z) * et) / hh


def wheel_speeds(beta1, beta2, eta, robot: RobotParams) -> np.ndarray:
    """Wheel spin rates phi_dot = J1 Sigma eta / r, (N, 4) rad/s (positive along u_i)."""
    b1, b2, et = broadcast_samples(beta1=beta1, beta2=beta2, eta=eta)
    sig = np.stack(sigma_raw(b1, b2, robot)[0], -1)
    j1 = rolling_jacobian(wheel_angles(b1, b2, robot), robot)
    return np.einsum("...ij,...j->...i", j1, sig) * (et / robot.wheel_radius_m)[..., None]
