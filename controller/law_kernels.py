"""The law of Section 2 compiled (docs/model.md, sections 3, 4.6, 6, 9): :func:`command` for one
state, in the chart of the steering pair it chooses, and :func:`commands` over states.
"""

from __future__ import annotations

import math

import numpy as np

from fieldplan import angles
from fieldplan.jit import key_by_sources

from . import equations as eq
from . import kappa_kernels, kernel_base, layouts
from .kappa_kernels import choose_of_axes, kappa_columns, pair_axes, score_is_kappa, wheel_axes
from .kernel_base import (PAIR_WHEELS, body_to_field, chart, chart_of_axes, cos_sin, decoupling_columns,
                          distribute, dot3, drift_terms, drive_terms, eta_of_twist, field_to_body, fold, jit,
                          jit_alloc, pair_sigma_terms, solve3, wheel_angle, wheel_rate, wheel_velocity, wrap)
from .layouts import LOW_SPEED, SINGULAR, TRACKING, Cmd, ControllerPack as CP, RobotPack as RP

#: Below this speed (m/s, the root mean square speed of the wheel centres) the robot is at rest
#: and its wheels may turn to the angles a stop gives (a dwell's re-steering).
REST_STEER_M_S = 0.05


@jit
def command(st, xr, xdr, xddr, steer, previous, rp, cp, mat, vec, cmd):
    """The law of Section 2 with feed-forward (docs/model.md, sections 3, 4.6, 6, 9) for one
    state, in the chart of the steering pair :func:`choose_pair` gives.

    [nu, zeta]^T = delta_p^{-1} (xi_ref_ddot + Kd e_dot + Kp e + alpha), e = xi_ref - xi with
    the heading error in (-pi, pi]; below the engagement speed the low-speed branch (the pair's
    wheels steered towards the reference's, nu the law projected on Sigma_p); where kappa
    exceeds the controller's limit no inverse (status SINGULAR). st (>= 7,) the chart-free
    state (fieldplan.controller.layouts.State); xr, xdr, xddr (3,) reference; steer (4,) wheel angles at
    rest (nan: none); previous: the pair of the last command (-1: none); mat (3, 3), vec (10,)
    scratch. Writes cmd (Cmd.SIZE,), laid out as fieldplan.controller.layouts.Cmd.
    """
    th, spd, u0, u1, u2 = st[2], st[3], st[4], st[5], st[6]
    c, s = cos_sin(th)
    speed = abs(spd) * math.sqrt(u0 * u0 + u1 * u1)
    ref_speed = eq.norm2(xdr[0], xdr[1])
    low = speed < cp[CP.ENGAGEMENT] or ref_speed < cp[CP.ENGAGEMENT]
    # at low speed: the wheel angles the law steers to (each wheel along the reference's
    # velocity, or its acceleration at rest; the sample's angles where it gives them)
    target = vec[0:4]
    aiming = False
    tw0, tw1, tw2 = 0.0, 0.0, 0.0
    if low:
        rest = ref_speed < 1e-6 and abs(xdr[2]) < 1e-6
        q0, q1, q2 = (xddr[0], xddr[1], xddr[2]) if rest else (xdr[0], xdr[1], xdr[2])
        tw0, tw1 = field_to_body(c, s, q0, q1)
        tw2 = q2
        aiming = tw0 != 0.0 or tw1 != 0.0 or tw2 != 0.0
        still = abs(spd) < REST_STEER_M_S
        for k in range(4):
            vx, vy = wheel_velocity(tw0, tw1, tw2, rp[RP.XY + 2 * k], rp[RP.XY + 2 * k + 1])
            target[k] = wheel_angle(vx, vy)
            if math.isfinite(steer[k]):
                if still:
                    target[k] = steer[k]
                else:
                    # the wheels turn to the angles of a stop only once the robot is at rest:
                    # until then they are held along its motion (no scrub while it moves)
                    vx, vy = wheel_velocity(u0, u1, u2, rp[RP.XY + 2 * k], rp[RP.XY + 2 * k + 1])
                    target[k] = wheel_angle(vx, vy)
                aiming = True
    mode = int(cp[CP.PAIR_MODE])
    if mode >= 0:                       # a fixed pair: its chart alone
        pair, score = mode, -1.0
        ci, si, cj, sj, sig, n1, n2, sigma = chart(u0, u1, u2, pair, rp)
    else:                               # the wheels' axes found once, for the choice and the chart
        axes = wheel_axes(u0, u1, u2, rp)
        pair, score = choose_of_axes(u0, u1, u2, axes, spd, previous, target, aiming, rp, cp)
        ai, bi, aj, bj = pair_axes(axes, pair)
        ci, si, cj, sj, sig, n1, n2, sigma = chart_of_axes(u0, u1, u2, ai, bi, aj, bj, pair, rp)
    regular = sigma * sigma > eq.SIGMA_SINGULAR_TOL2
    eta = spd / sigma if regular else 0.0
    wi, wj = PAIR_WHEELS[pair, 0], PAIR_WHEELS[pair, 1]
    j1sig, ms, h1 = drive_terms(sig, rp)
    phi_1, phi_2 = dot3(ms, n1), dot3(ms, n2)
    # the motion itself (chart-free): twist speed * u
    f0, f1 = body_to_field(c, s, spd * u0, spd * u1)
    xd0, xd1, xd2 = f0, f1, spd * u2
    e0, e1, e2 = xr[0] - st[0], xr[1] - st[1], wrap(xr[2] - th)
    al0, al1 = drift_terms(c, s, (u0, u1, u2), spd)
    v0 = xddr[0] + cp[CP.KD] * (xdr[0] - xd0) + cp[CP.KP] * e0 + al0
    v1 = xddr[1] + cp[CP.KD + 1] * (xdr[1] - xd1) + cp[CP.KP + 1] * e1 + al1
    v2 = xddr[2] + cp[CP.KD + 2] * (xdr[2] - xd2) + cp[CP.KP + 2] * e2
    if not low and score_is_kappa(score, spd, cp):
        kap = score          # the choice scored this chart at this speed (and no target: not low)
    else:
        kap = kappa_columns(sig, (n1[0] * eta, n1[1] * eta, n1[2] * eta),
                             (n2[0] * eta, n2[1] * eta, n2[2] * eta)) if regular else math.inf
    sing = (not low) and not (kap <= cp[CP.KAPPA_SINGULAR])
    nu, z1, z2 = 0.0, 0.0, 0.0
    if not low and not sing:
        # delta_p(chi) of (16): columns R^T Sigma_p, R^T N_i eta, R^T N_j eta
        cols = decoupling_columns(c, s, sig, n1, n2, eta)
        for j in range(3):
            for i in range(3):
                mat[i, j] = cols[j][i]
        b, u = vec[4:7], vec[7:10]
        b[0], b[1], b[2] = v0, v1, v2
        solve3(mat, b, u)
        nu, z1, z2 = u[0], u[1], u[2]
    elif low:
        # the reference's eta in the pair's chart (its wheels along the reference's velocity)
        vx, vy = wheel_velocity(tw0, tw1, tw2, rp[RP.XY + 2 * wi], rp[RP.XY + 2 * wi + 1])
        ct1, st1 = cos_sin(wheel_angle(vx, vy))
        vx, vy = wheel_velocity(tw0, tw1, tw2, rp[RP.XY + 2 * wj], rp[RP.XY + 2 * wj + 1])
        ct2, st2 = cos_sin(wheel_angle(vx, vy))
        rs, _, _ = pair_sigma_terms(ct1, st1, rp[RP.XY + 2 * wi], rp[RP.XY + 2 * wi + 1],
                                     ct2, st2, rp[RP.XY + 2 * wj], rp[RP.XY + 2 * wj + 1])
        eta_ref = eta_of_twist(rs, tw0, tw1, tw2)
        t1, t2 = target[wi], target[wj]
        l0, l1 = field_to_body(c, s, v0 - al0, v1 - al1)
        n = dot3(sig, sig)
        if n > eq.SIGMA_SINGULAR_TOL2:
            nu = (sig[0] * l0 + sig[1] * l1 + sig[2] * v2) / n
        else:
            nu = cp[CP.ETA_GAIN] * (eta_ref - eta)
        z1 = cp[CP.STEER_GAIN] * fold(t1 - math.atan2(si, ci))
        z2 = cp[CP.STEER_GAIN] * fold(t2 - math.atan2(sj, cj))
    cmd[Cmd.NU], cmd[Cmd.ZETA], cmd[Cmd.ZETA + 1], cmd[Cmd.KAPPA] = nu, z1, z2, kap
    cmd[Cmd.STATUS] = LOW_SPEED if low else (SINGULAR if sing else TRACKING)
    # all four steering rates
    peak_rate = 0.0
    for i in range(4):
        rate = wheel_rate(i, wi, wj, z1, z2, sig, n1, n2, rp)
        cmd[Cmd.RATES + i] = rate
        ar = abs(rate)
        if ar > peak_rate or math.isnan(ar):
            peak_rate = ar
    # torques of (13), min-max distribution
    r = rp[RP.R]
    gains = (j1sig[0] / r, j1sig[1] / r, j1sig[2] / r, j1sig[3] / r)
    taus = distribute(gains[0], gains[1], gains[2], gains[3], h1 * nu + (phi_1 * z1 + phi_2 * z2) * eta)
    peak_tau, peak_spin = 0.0, 0.0
    for i in range(4):
        cmd[Cmd.TORQUES + i] = taus[i]
        cmd[Cmd.GAIN + i] = gains[i]
        peak_tau = max(peak_tau, abs(taus[i]))
        peak_spin = max(peak_spin, abs(gains[i] * eta))
    cmd[Cmd.CLIPPED] = 0.0 if peak_rate <= rp[RP.RATE] else 1.0
    cmd[Cmd.CLIPPED + 1] = 1.0 if peak_tau > rp[RP.TORQUE] else 0.0
    cmd[Cmd.CLIPPED + 2] = 1.0 if peak_spin > rp[RP.SPIN] else 0.0
    cmd[Cmd.PEAK_RATE] = peak_rate
    cmd[Cmd.H1] = h1
    cmd[Cmd.PHI1] = phi_1
    cmd[Cmd.PHI2] = phi_2
    cmd[Cmd.ETA] = eta
    cmd[Cmd.PAIR] = pair


@jit_alloc
def commands(st, xi, xd, xdd, steer, previous, rp, cp, out):
    """The law (:func:`command`) for M states st (M, >= 7) and reference samples xi, xd, xdd
    (M, 3), steer (M, 4), the pairs of the last commands previous (M,) int (-1: none), into out
    (M, Cmd.SIZE)."""
    command_rows(st, xi, xd, xdd, steer, previous, rp, cp, out, np.empty((3, 3)), np.empty(10))


@jit
def command_rows(st, xi, xd, xdd, steer, previous, rp, cp, out, mat, vec):
    """:func:`commands` with its scratch mat (3, 3), vec (10,)."""
    for i in range(st.shape[0]):
        command(st[i], xi[i], xd[i], xdd[i], steer[i], previous[i], rp, cp, mat, vec, out[i])



key_by_sources(globals(), (eq, layouts, angles, kernel_base, kappa_kernels))
