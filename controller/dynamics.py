"""Dynamics of the mobility input eta: equations (6)-(13) with the errata of docs/model.md (4.3, 4.5).

(10): h1(beta) eta_dot + Phi1(beta) zeta eta = Sigma^T E tau_phi, with E = J1^T J2^{-1} (3x4),
h1 = Sigma^T (M + E J_phi E^T) Sigma (11) and Phi1 = Sigma^T (M + E J_phi E^T) N (12). Wheel spin
rates are positive when the wheel rolls along u_i = (cos beta_i, sin beta_i):
phi_dot = J1 Sigma eta / r, so the drive power tau . phi_dot equals eta Sigma^T E tau.
Shapes: angles and eta (N,), zeta (N, 2), torques (N, 4) in N m.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from . import equations as eq
from ._arrays import ModelInputError, as_rows, broadcast_samples
from .kinematics import cos_sin, wheel_angles_from_sigma
from .layouts import RobotPack as RP
from .params import RobotParams


def inertia_matrix(robot: RobotParams) -> np.ndarray:
    """M of (7): [[m, 0, mu_s], [0, m, mu_c], [mu_s, mu_c, I_f + m_w sum l_i^2]].

    The printed (3, 3) entry has gamma_i^2 where the parallel-axis term l_i^2 belongs
    (docs/model.md, section 4.3).

    Parameters
    ----------
    robot : RobotParams
        The robot.

    Returns
    -------
    numpy.ndarray, shape (3, 3)
        Entries in kg, kg m and kg m^2.
    """
    m = robot.total_mass_kg
    izz = robot.frame_inertia_kgm2 + robot.wheel_mass_kg * float(np.sum(robot.ell ** 2))
    return np.array([[m, 0.0, robot.mu_s], [0.0, m, robot.mu_c], [robot.mu_s, robot.mu_c, izz]])


@functools.lru_cache(maxsize=32)
def pack_robot(robot: RobotParams) -> np.ndarray:
    """The robot as the kernels read it, float64 (RobotPack.SIZE,) laid out as
    :class:`fieldplan.controller.layouts.RobotPack` (read-only; one array per robot, cached)."""
    out = np.empty(RP.SIZE)
    out[RP.H], out[RP.G] = 0.5 * robot.wheelbase_m, 0.5 * robot.track_m
    out[RP.R], out[RP.IW] = robot.wheel_radius_m, robot.wheel_inertia_kgm2
    out[RP.RATE], out[RP.TORQUE] = robot.max_steering_rate_rad_s, robot.max_drive_torque_nm
    out[RP.SPIN] = robot.max_wheel_speed_rad_s
    out[RP.M:RP.M + 9] = inertia_matrix(robot).ravel()
    out[RP.XY:RP.XY + 8] = np.asarray(robot.wheel_xy, dtype=float).ravel()
    out[RP.RHO2] = robot.rho_m ** 2
    out.flags.writeable = False
    return out


def rolling_jacobian(beta: np.ndarray, robot: RobotParams) -> np.ndarray:
    """J1(beta) of (4): row i = (cos b_i, sin b_i, l_i sin(b_i - gamma_i)).

    Parameters
    ----------
    beta : array_like, shape (N, 4)
        The four steering angles in rad.
    robot : RobotParams
        The robot (wheel positions).

    Returns
    -------
    numpy.ndarray, shape (N, 4, 3)
        Rows in (1, 1, m).
    """
    b = np.asarray(beta, dtype=float)
    x, y = robot.wheel_xy[:, 0], robot.wheel_xy[:, 1]
    c, s = np.cos(b), np.sin(b)
    return np.stack([c, s, x * s - y * c], axis=-1)


def coupling_matrix(beta: np.ndarray, robot: RobotParams) -> np.ndarray:
    """E = J1^T J2^{-1} of (10), with J2 = r I.

    Parameters
    ----------
    beta : array_like, shape (N, 4)
        The four steering angles in rad.
    robot : RobotParams
        The robot.

    Returns
    -------
    numpy.ndarray, shape (N, 3, 4)
        Entries in 1/m and 1 (third row).
    """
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
    b1, b2 = np.broadcast_arrays(np.asarray(b1, dtype=float), np.asarray(b2, dtype=float))
    c1, s1 = cos_sin(b1)
    c2, s2 = cos_sin(b2)
    sig_t, n1, n2 = eq.sigma_terms(c1, s1, c2, s2, 0.5 * robot.wheelbase_m, 0.5 * robot.track_m)
    j1sig, ms, h1 = eq.drive_terms(sig_t, pack_robot(robot))
    sig = np.stack(sig_t, -1)
    nmat = np.stack([np.stack(n1, -1), np.stack(n2, -1)], -1)
    ms_a = np.stack(ms, -1)
    j1sig = np.stack(j1sig, -1)
    return DriveTerms(sig=sig, nmat=nmat, beta=wheel_angles_from_sigma(sig_t, b1, b2, robot),
                      j1sig=j1sig, ms=ms_a, h1=h1, phi1=np.einsum("...i,...ij->...j", ms_a, nmat),
                      gain=j1sig / robot.wheel_radius_m)


def drive_terms_along(sig: np.ndarray, nmat: np.ndarray, robot: RobotParams):
    """h1, Phi1 and the drive gains of :class:`DriveTerms` for Sigma (N, 3) and N(beta) (N, 3, 2)
    already known (a :class:`fieldplan.controller.motion.PathMotion`'s), in one compiled pass
    (:func:`fieldplan.controller.motion_kernels.drive_samples`; unchecked).

    Returns
    -------
    h1 : numpy.ndarray, shape (N,)
    phi1 : numpy.ndarray, shape (N, 2)
    gain : numpy.ndarray, shape (N, 4)

    Examples
    --------
    >>> from fieldplan.controller.motion import path_motion
    >>> r = RobotParams.default()
    >>> m = path_motion([[0.0, 0.0, 0.0]], [[1.0, 0.0, 0.5]], robot=r)
    >>> h1, phi1, gain = drive_terms_along(m.sigma, m.sigma_jacobian, r)
    >>> d = drive_terms(m.beta[:, 0], m.beta[:, 1], r)
    >>> bool(np.allclose(h1, d.h1) and np.allclose(phi1, d.phi1) and np.allclose(gain, d.gain))
    True
    """
    from .motion_kernels import drive_samples
    n = sig.shape[0]
    h1, phi1, gain = np.empty(n), np.empty((n, 2)), np.empty((n, 4))
    drive_samples(np.ascontiguousarray(sig, dtype=float), np.ascontiguousarray(nmat[..., 0], dtype=float),
                  np.ascontiguousarray(nmat[..., 1], dtype=float), pack_robot(robot), h1, phi1, gain)
    return h1, phi1, gain


def _effective_mass_terms(beta1, beta2, robot):
    b1, b2 = broadcast_samples(beta1=beta1, beta2=beta2)
    return b1, b2, drive_terms(b1, b2, robot)


def h1(beta1, beta2, robot: RobotParams) -> np.ndarray:
    """h1(beta) = Sigma^T (M + E J_phi E^T) Sigma of (11).

    Parameters
    ----------
    beta1, beta2 : float or array_like, shape (N,)
        Steering angles of wheels 1 and 2 in rad.
    robot : RobotParams
        The robot.

    Returns
    -------
    numpy.ndarray, shape (N,)
        kg m^2 per unit eta^2.

    Raises
    ------
    ModelInputError
        If an angle is not finite or the shapes do not broadcast to (N,).
    """
    return _effective_mass_terms(beta1, beta2, robot)[2].h1


def phi1(beta1, beta2, robot: RobotParams) -> np.ndarray:
    """Phi1(beta) = Sigma^T (M + E J_phi E^T) N(beta) of (12).

    Parameters
    ----------
    beta1, beta2 : float or array_like, shape (N,)
        Steering angles of wheels 1 and 2 in rad.
    robot : RobotParams
        The robot.

    Returns
    -------
    numpy.ndarray, shape (N, 2)
        One entry per steering rate zeta_1, zeta_2.

    Raises
    ------
    ModelInputError
        If an angle is not finite or the shapes do not broadcast to (N,).
    """
    return _effective_mass_terms(beta1, beta2, robot)[2].phi1


def drive_gain(beta1, beta2, robot: RobotParams) -> np.ndarray:
    """a = Sigma^T E: the total generalized force on eta is a . tau_phi (10).

    Parameters
    ----------
    beta1, beta2 : float or array_like, shape (N,)
        Steering angles of wheels 1 and 2 in rad.
    robot : RobotParams
        The robot.

    Returns
    -------
    numpy.ndarray, shape (N, 4)
        One gain per wheel, m per unit eta over m (dimensionless per N m of torque per m).

    Raises
    ------
    ModelInputError
        If an angle is not finite or the shapes do not broadcast to (N,).
    """
    return _effective_mass_terms(beta1, beta2, robot)[2].gain


def torque_distribution(beta1, beta2, total, robot: RobotParams) -> np.ndarray:
    """Wheel torques of least maximum magnitude with Sigma^T E tau = total.

    tau_i = total sign(a_i) / sum_j |a_j| with a = Sigma^T E (docs/model.md, section 4.5: the
    paper's sigma is the sum of absolute values). Where no wheel can drive eta (all a_i = 0) the
    torques are 0.

    Parameters
    ----------
    beta1, beta2 : float or array_like, shape (N,)
        Steering angles of wheels 1 and 2 in rad.
    total : float or array_like, shape (N,)
        The generalized force on eta to deliver.
    robot : RobotParams
        The robot.

    Returns
    -------
    numpy.ndarray, shape (N, 4)
        Torques in N m.

    Raises
    ------
    ModelInputError
        If an input is not finite or the shapes do not broadcast to (N,).
    """
    b1, b2, tot = broadcast_samples(beta1=beta1, beta2=beta2, total=total)
    return distribute(drive_gain(b1, b2, robot), tot)


def distribute(gain: np.ndarray, total: np.ndarray) -> np.ndarray:
    """tau_i = total sign(a_i) / sum_j |a_j| for gains a (N, 4) and totals (N,) (0 where a = 0)."""
    g = np.asarray(gain, dtype=float)
    return np.stack(eq.distribute(g[..., 0], g[..., 1], g[..., 2], g[..., 3], np.asarray(total, dtype=float)), -1)


def computed_torque(beta1, beta2, eta, nu, zeta, robot: RobotParams) -> np.ndarray:
    """Wheel torques of (13): the total h1 nu + Phi1 zeta eta, distributed min-max.

    With these torques (10) gives eta_dot = nu exactly (the partial linearization).

    Parameters
    ----------
    beta1, beta2, eta, nu : float or array_like, shape (N,)
        Steering angles of wheels 1, 2 (rad), the mobility input and its commanded rate.
    zeta : array_like, shape (N, 2)
        Steering rates of wheels 1, 2 in rad/s.
    robot : RobotParams
        The robot.

    Returns
    -------
    numpy.ndarray, shape (N, 4)
        Torques in N m.

    Raises
    ------
    ModelInputError
        If an input is not finite or has the wrong shape.
    """
    b1, b2, et, n = broadcast_samples(beta1=beta1, beta2=beta2, eta=eta, nu=nu)
    z = as_rows("zeta", zeta, 2)
    if z.shape[:-1] != b1.shape:
        raise ModelInputError(f"zeta: expected shape {b1.shape + (2,)}, got {z.shape}")
    d = drive_terms(b1, b2, robot)
    total = d.h1 * n + np.einsum("...i,...i->...", d.phi1, z) * et
    return distribute(d.gain, total)


def eta_acceleration(beta1, beta2, eta, zeta, tau, robot: RobotParams) -> np.ndarray:
    """eta_dot from (10) for given wheel torques and steering rates.

    Parameters
    ----------
    beta1, beta2, eta : float or array_like, shape (N,)
        Steering angles of wheels 1, 2 (rad) and the mobility input.
    zeta : array_like, shape (N, 2)
        Steering rates of wheels 1, 2 in rad/s.
    tau : array_like, shape (N, 4)
        Wheel torques in N m.
    robot : RobotParams
        The robot.

    Returns
    -------
    numpy.ndarray, shape (N,)
        eta_dot, per s.

    Raises
    ------
    ModelInputError
        If an input is not finite or has the wrong shape.
    """
    b1, b2, et = broadcast_samples(beta1=beta1, beta2=beta2, eta=eta)
    z = as_rows("zeta", zeta, 2)
    t = as_rows("tau", tau, 4)
    d = drive_terms(b1, b2, robot)
    gen = np.einsum("...i,...i->...", d.gain, t)
    return (gen - np.einsum("...i,...i->...", d.phi1, z) * et) / d.h1


def wheel_speeds(beta1, beta2, eta, robot: RobotParams) -> np.ndarray:
    """Wheel spin rates phi_dot = J1 Sigma eta / r (positive rolling along u_i).

    Parameters
    ----------
    beta1, beta2, eta : float or array_like, shape (N,)
        Steering angles of wheels 1, 2 (rad) and the mobility input.
    robot : RobotParams
        The robot.

    Returns
    -------
    numpy.ndarray, shape (N, 4)
        Spin rates in rad/s.

    Raises
    ------
    ModelInputError
        If an input is not finite or the shapes do not broadcast to (N,).
    """
    b1, b2, et = broadcast_samples(beta1=beta1, beta2=beta2, eta=eta)
    return drive_terms(b1, b2, robot).gain * et[..., None]
