"""The robot's motion at samples of body twists, compiled: the wheel set-points of
:func:`fieldplan.controller.kinematics.steering_from_twist` and, with the twists' rates, the
rates of :func:`fieldplan.controller.motion.path_motion`, in one loop over the samples on the
formulas of :mod:`fieldplan.controller.equations` (no array temporaries). Compiled on first use
and cached on disk (:func:`fieldplan.jit.key_by_sources`), with IEEE arithmetic as numpy's and
no contraction into fused multiply-adds: a translation's Sigma_3 = sin(beta_1 - beta_2) is then
exactly 0 (no ICR), as the array formulas give it.
"""

from __future__ import annotations

from fieldplan import angles
from fieldplan.jit import kernel, key_by_sources

from . import equations as eq
from . import layouts
from .layouts import RobotPack as RP

@kernel
def motion_samples(twist, rate, rp, beta, eta, wheel_speed, sigma, n1, n2, icr, flags, beta_rate, eta_rate):
    """The wheel set-points and the chart of the paper's pair at N body twists, and with their
    rates the wheels' steering rates and eta's rate (the formulas of
    :func:`fieldplan.controller.motion.path_motion`).

    Parameters
    ----------
    twist : numpy.ndarray, shape (N, 3)
        Body twists (vx, vy, omega), vehicle frame.
    rate : numpy.ndarray, shape (N, 3) or (0, 3)
        Their rates (per unit of the parameter); no rows: the rates are not computed.
    rp : numpy.ndarray, shape (RobotPack.SIZE,)
        The robot (:func:`fieldplan.controller.dynamics.pack_robot`).
    beta, wheel_speed : numpy.ndarray, shape (N, 4)
        Out: wheel angles (rad, (-pi/2, pi/2]) and spin rates (rad per unit of the parameter).
    eta : numpy.ndarray, shape (N,)
        Out: eta = Sigma . twist / |Sigma|^2 (0 where |Sigma| = 0).
    sigma, n1, n2 : numpy.ndarray, shape (N, 3)
        Out: Sigma(beta_1, beta_2) and its Jacobian columns N1, N2 of (12).
    icr : numpy.ndarray, shape (N,)
        Out: the ICR's distance to the nearest wheel centre, m (inf: a translation).
    flags : numpy.ndarray of bool, shape (N, 2)
        Out: parametrizable (|Sigma|^2 above the crab's tolerance, or a zero twist) and regular
        (|Sigma|^2 above it).
    beta_rate : numpy.ndarray, shape (N, 4) or (0, 4)
        Out (with rates): d beta_i / d parameter, +-inf where a wheel sits on a moving ICR.
    eta_rate : numpy.ndarray, shape (N,) or (0,)
        Out (with rates): d eta / d parameter, 0 where not regular.
    """
    n = twist.shape[0]
    with_rate = rate.shape[0] == n and n > 0
    h, g, r = rp[RP.H], rp[RP.G], rp[RP.R]
    c0 = s0 = c1 = s1 = 0.0                  # the paper's pair's wheels' axes
    for i in range(n):
        vx, vy, w = twist[i, 0], twist[i, 1], twist[i, 2]
        for k in range(4):
            x, y = rp[RP.XY + 2 * k], rp[RP.XY + 2 * k + 1]
            wx, wy = eq.wheel_velocity(vx, vy, w, x, y)
            b, c, s, u = eq.wheel_setting(wx, wy)
            beta[i, k] = b
            if k == 0:
                c0, s0 = c, s
            elif k == 1:
                c1, s1 = c, s
            wheel_speed[i, k] = u / r
            if with_rate:
                dwx, dwy = eq.wheel_velocity(rate[i, 0], rate[i, 1], rate[i, 2], x, y)
                beta_rate[i, k] = eq.steering_rate(wx, wy, dwx, dwy)
        sig, d1, d2 = eq.sigma_terms(c0, s0, c1, s1, h, g)
        for j in range(3):
            sigma[i, j], n1[i, j], n2[i, j] = sig[j], d1[j], d2[j]
        e = eq.eta_of_twist(sig, vx, vy, w)
        eta[i] = e
        icr[i] = eq.icr_wheel_distance(sig, rp)
        size2 = eq.dot3(sig, sig)
        regular = size2 > eq.SIGMA_SINGULAR_TOL2
        flags[i, 0] = regular or (vx * vx + vy * vy + w * w) == 0.0
        flags[i, 1] = regular
        if with_rate:
            b1, b2 = beta_rate[i, 0], beta_rate[i, 1]
            resid = (rate[i, 0] - (d1[0] * b1 + d2[0] * b2) * e, rate[i, 1] - (d1[1] * b1 + d2[1] * b2) * e,
                     rate[i, 2] - (d1[2] * b1 + d2[2] * b2) * e)
            eta_rate[i] = eq.dot3(sig, resid) / size2 if regular else 0.0



@kernel
def drive_samples(sigma, n1, n2, rp, h1, phi1, gain):
    """The drive terms of (10)-(13) along a motion (:func:`fieldplan.controller.equations.drive_terms`
    of each Sigma): h1 (N,) of (11), Phi1 = Sigma^T (M + E J_phi E^T) N (N, 2) of (12) and the
    drive gains Sigma^T E (N, 4) of (10), for Sigma and its Jacobian columns N1, N2 (N, 3)."""
    r = rp[RP.R]
    for i in range(sigma.shape[0]):
        j1sig, ms, h = eq.drive_terms((sigma[i, 0], sigma[i, 1], sigma[i, 2]), rp)
        h1[i] = h
        phi1[i, 0] = eq.dot3(ms, (n1[i, 0], n1[i, 1], n1[i, 2]))
        phi1[i, 1] = eq.dot3(ms, (n2[i, 0], n2[i, 1], n2[i, 2]))
        for k in range(4):
            gain[i, k] = j1sig[k] / r

key_by_sources(globals(), (eq, layouts, angles))
