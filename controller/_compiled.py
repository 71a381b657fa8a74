"""The closed loop of :func:`controller.simulate_batch` compiled with numba: one loop per run.

The same arithmetic as the array path (the controller law of control.py, the plants of
plants.py, classical RK4 with the command held over the period), written per run in scalars so
it runs without temporaries. It is what ``simulate_batch(engine="compiled")`` uses; the array
path stays the reference, and tests hold the two equal to 1e-9.

Packed parameters, commands and records are float64 arrays laid out as controller.layouts
names them (RobotPack, ControllerPack, Cmd, Rec); status codes are controller.control's.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .layouts import LOW_SPEED, SINGULAR, TRACKING, Cmd, ControllerPack as CP, Rec, RobotPack as RP

# plant kinds
UNCERTAIN, FULL_DYNAMICS = 0, 1
#: Size of the scratch space of _command.
W_SIZE = 36
CMD_SIZE, REC_SIZE = int(Cmd.SIZE), int(Rec.SIZE)

_HALF_PI = 0.5 * math.pi
# IEEE arithmetic (inf and nan, no ZeroDivisionError) as in the array path; the helpers are
# inlined into the loop (one compiled function, no call overhead), compiled once and cached.
_jit = njit(cache=True, error_model="numpy", inline="always")
_jit_entry = njit(cache=True, error_model="numpy")


def pack_robot(robot) -> np.ndarray:
    """The robot as RobotPack (controller.layouts)."""
    from .dynamics import inertia_matrix
    out = np.empty(RP.SIZE)
    out[RP.H], out[RP.G] = 0.5 * robot.wheelbase_m, 0.5 * robot.track_m
    out[RP.R], out[RP.IW] = robot.wheel_radius_m, robot.wheel_inertia_kgm2
    out[RP.RATE], out[RP.TORQUE] = robot.max_steering_rate_rad_s, robot.max_drive_torque_nm
    out[RP.SPIN] = robot.max_wheel_speed_rad_s
    out[RP.M:RP.M + 9] = inertia_matrix(robot).ravel()
    out[RP.XY:RP.XY + 8] = np.asarray(robot.wheel_xy, dtype=float).ravel()
    return out


def pack_controller(ctl) -> np.ndarray:
    """The controller's gains and thresholds as ControllerPack (controller.layouts)."""
    out = np.empty(CP.SIZE)
    out[CP.KP:CP.KP + 3], out[CP.KD:CP.KD + 3] = ctl.kp, ctl.kd
    out[CP.ENGAGEMENT], out[CP.STEER_GAIN] = ctl.engagement_speed_m_s, ctl.steer_gain
    out[CP.ETA_GAIN], out[CP.KAPPA_SINGULAR] = ctl.eta_gain, ctl.kappa_singular
    return out


@_jit
def _mod(x, y):
    """numpy's float remainder (sign of the divisor)."""
    r = np.fmod(x, y)
    if r != 0.0:
        if (r < 0.0) != (y < 0.0):
            r += y
    else:
        r = math.copysign(0.0, y)
    return r


@_jit
def _fold(a):
    return _HALF_PI - _mod(_HALF_PI - a, math.pi)


@_jit
def _wrap(a):
    return math.pi - _mod(math.pi - a, 2.0 * math.pi)


@_jit
def _cos_sin(a):
    t = math.tan(0.5 * a)
    t2 = t * t
    inv = 1.0 / (1.0 + t2)
    return (1.0 - t2) * inv, 2.0 * t * inv


@_jit
def _axis(c, s):
    """A wheel direction (cos, sin) folded to an angle in (-pi/2, pi/2] (kinematics._fold)."""
    if c < 0.0 or (c == 0.0 and s < 0.0):
        return -c, -s
    return c, s


@_jit
def _dot3(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@_jit
def _sigma(c1, s1, c2, s2, rp, sig, n1, n2):
    """Sigma, N1, N2 (kinematics.sigma_raw) from cos, sin of beta_1, beta_2 into the (3,)
    arrays sig, n1, n2."""
    h, g = rp[RP.H], rp[RP.G]
    cd, sd = c1 * c2 + s1 * s2, s1 * c2 - c1 * s2
    cs, ss = c1 * c2 - s1 * s2, s1 * c2 + c1 * s2
    hcs = h * cs
    gcd = g * cd
    sig[0] = g * sd - h * (cd + cs)
    sig[1] = -h * ss
    sig[2] = sd
    n1[0] = h * (ss + sd) + gcd
    n1[1] = -hcs
    n1[2] = cd
    n2[0] = h * (ss - sd) - gcd
    n2[1] = -hcs
    n2[2] = -cd


@_jit
def _drive(c1, s1, c2, s2, sig, rp, gain, j1sig, ms):
    """dynamics.drive_terms with Sigma given: gain (4,), j1sig (4,), ms (3,); returns h1.
    Each wheel's (cos, sin) is its own velocity's direction (wheels 3, 4) or beta's (1, 2),
    folded; no angle is formed."""
    r = rp[RP.R]
    w = rp[RP.IW] / (r * r)
    for k in range(3):
        ms[k] = sig[0] * rp[RP.M + k] + sig[1] * rp[RP.M + 3 + k] + sig[2] * rp[RP.M + 6 + k]
    for i in range(4):
        x, y = rp[RP.XY + 2 * i], rp[RP.XY + 2 * i + 1]
        if i == 0:
            c, s = _axis(c1, s1)
        elif i == 1:
            c, s = _axis(c2, s2)
        else:
            vx, vy = sig[0] - sig[2] * y, sig[1] + sig[2] * x
            n = math.hypot(vx, vy)
            c, s = _axis(vx / n, vy / n) if n > 0.0 else (1.0, 0.0)
        j3 = x * s - y * c
        js = c * sig[0] + s * sig[1] + j3 * sig[2]
        j1sig[i] = js
        gain[i] = js / r
        ms[0] += w * c * js
        ms[1] += w * s * js
        ms[2] += w * j3 * js
    return ms[0] * sig[0] + ms[1] * sig[1] + ms[2] * sig[2]


@_jit
def _kappa(c1, s1, c2, s2, eta, rp):
    """The 2-norm condition number of delta(chi) of (16) from cos, sin of beta_1, beta_2 and eta;
    inf where delta is singular: the one implementation of the closed form.

    beta1, beta2 in rad, eta the mobility input. kappa does not depend on theta (R_theta is
    orthogonal), and it is computed in closed form instead of by an SVD. With h = L/2, g = W/2,
    S = beta1 + beta2, D = beta1 - beta2, rotating the columns N1, N2 into (N1 +- N2)/sqrt(2) and
    the rows about z turns [Sigma, N1 eta, N2 eta] into an orthogonally equivalent matrix

        [[sin S e,      eta L / sqrt2, sqrt2 eta sin S f],
         [cos S e - h,  0,             sqrt2 eta cos S f],
         [sin D,        0,             sqrt2 eta cos D  ]],   e = g sin D - h cos D,
                                                              f = h sin D + g cos D,

    whose determinant is eta^2 L^2 cos(beta1) cos(beta2): delta is singular exactly at eta = 0
    and where wheel 1 or 2 is at 90 degrees (the ICR on the line through wheels 1 and 2). The
    eigenvalues of A^T A are the roots of l^3 - p l^2 + q l - d^2 (p = ||A||_F^2, q the sum of
    the squared 2x2 minors, both sums of squares here); the largest comes from the
    trigonometric formula, the other two from lambda_2 + lambda_3 = (q - d^2 / lambda_1) /
    lambda_1 and lambda_2 lambda_3 = d^2 / lambda_1, and kappa = lambda_1 sqrt(lambda_2) / |d|.
    Relative error about machine epsilon times kappa, as for an SVD.
    """
    h, g = rp[RP.H], rp[RP.G]
    L2 = (2.0 * h) ** 2
    cc = c1 * c2
    sp = s1 * s2
    sc = s1 * c2
    cs = c1 * s2
    cS = cc - sp
    cD = sp + cc
    sS = sc + cs
    sD = sc - cs
    e = g * sD - h * cD
    f = h * sD + g * cD
    y1 = cS * e - h
    e2 = eta * eta
    sD2, cD2, f2, sS2, y12 = sD * sD, cD * cD, f * f, sS * sS, y1 * y1
    a1 = e * e * sS2 + y12 + sD2
    p = (2.0 * (f2 + cD2) + 0.5 * L2) * e2 + a1
    q = (cS * cS * f2 + cD2) * (e2 * L2) + (sD2 + y12) * (0.5 * L2) \
        + ((f2 + 1.0) * sS2 + cc * cc * 4.0) * (2.0 * h * h)
    q *= e2
    d = e2 * (L2 * cc)
    r = d * d
    p3 = p * (1.0 / 3.0)
    m2 = max(p3 * p3 - q * (1.0 / 3.0), 0.0)
    m = math.sqrt(m2)
    if d == 0.0:
        return math.inf
    num = (p3 * p3 - 0.5 * q) * p3 + 0.5 * r
    den = m2 * m
    if den == 0.0:                  # a triple eigenvalue: the array path's 0/0 is nan, then inf
        if num == 0.0:
            return math.inf
        arg = math.copysign(1.0, num)
    else:
        arg = min(max(num / den, -1.0), 1.0)
    t = math.tan(math.acos(arg) * (1.0 / 6.0))
    t *= t
    lam1 = max((1.0 - t) / (t + 1.0) * 2.0 * m + p3, p3)
    prod = r / lam1
    ssum = (q - prod) / lam1
    disc = math.sqrt(max(ssum * ssum - 4.0 * prod, 0.0))
    out = math.sqrt((disc + ssum) * 0.5) * lam1 / abs(d)
    if not out < math.inf:          # nan or inf: singular
        return math.inf
    return out


@_jit_entry
def kappa_samples(b1, b2, eta, rp, out):
    """kappa (the closed form of :func:`_kappa`) of samples b1, b2, eta (N,) into out (N,):
    what controller.kappa computes."""
    for i in range(b1.shape[0]):
        c1, s1 = _cos_sin(b1[i])
        c2, s2 = _cos_sin(b2[i])
        out[i] = _kappa(c1, s1, c2, s2, eta[i], rp)


@_jit
def _solve3(m, b, out):
    """m (3, 3) x = b by Gaussian elimination with partial pivoting (LAPACK's getrf/getrs);
    m and b are overwritten."""
    for k in range(3):
        p = k
        for i in range(k + 1, 3):
            if abs(m[i, k]) > abs(m[p, k]):
                p = i
        if p != k:
            for j in range(3):
                m[k, j], m[p, j] = m[p, j], m[k, j]
            b[k], b[p] = b[p], b[k]
        for i in range(k + 1, 3):
            f = m[i, k] / m[k, k]
            for j in range(k + 1, 3):
                m[i, j] -= f * m[k, j]
            b[i] -= f * b[k]
    for i in range(2, -1, -1):
        s = b[i]
        for j in range(i + 1, 3):
            s -= m[i, j] * out[j]
        out[i] = s / m[i, i]


@_jit
def _command(st, xr, xdr, xddr, steer, rp, cp, w, mat, cmd):
    """The controller law (control.FeedbackLinearizingController._step) for one state.

    st (8,) state; xr, xdr, xddr (3,) reference; steer (2,) wheel angles at rest (nan: none).
    w, mat: scratch (W_SIZE,), (3, 3). Writes cmd (Cmd.SIZE,), laid out as controller.layouts.Cmd.
    """
    th, eta, b1, b2 = st[2], st[3], st[4], st[5]
    sig, n1, n2 = w[0:3], w[3:6], w[6:9]
    gain, j1sig, ms = w[9:13], w[13:17], w[17:20]
    c1, s1 = _cos_sin(b1)
    c2, s2 = _cos_sin(b2)
    _sigma(c1, s1, c2, s2, rp, sig, n1, n2)
    h1 = _drive(c1, s1, c2, s2, sig, rp, gain, j1sig, ms)
    phi_1, phi_2 = _dot3(ms, n1), _dot3(ms, n2)
    c, s = _cos_sin(th)
    xd0 = (c * sig[0] - s * sig[1]) * eta
    xd1 = (s * sig[0] + c * sig[1]) * eta
    xd2 = sig[2] * eta
    e0, e1, e2 = xr[0] - st[0], xr[1] - st[1], _wrap(xr[2] - th)
    k3 = sig[2] * eta * eta
    al0 = k3 * (s * sig[0] + c * sig[1])
    al1 = k3 * (s * sig[1] - c * sig[0])
    v = w[20:23]
    v[0] = xddr[0] + cp[CP.KD] * (xdr[0] - xd0) + cp[CP.KP] * e0 + al0
    v[1] = xddr[1] + cp[CP.KD + 1] * (xdr[1] - xd1) + cp[CP.KP + 1] * e1 + al1
    v[2] = xddr[2] + cp[CP.KD + 2] * (xdr[2] - xd2) + cp[CP.KP + 2] * e2
    kap = _kappa(c1, s1, c2, s2, eta, rp)
    speed = abs(eta) * math.sqrt(sig[0] * sig[0] + sig[1] * sig[1])
    ref_speed = math.hypot(xdr[0], xdr[1])
    low = speed < cp[CP.ENGAGEMENT] or ref_speed < cp[CP.ENGAGEMENT]
    sing = (not low) and not (kap <= cp[CP.KAPPA_SINGULAR])
    nu, z1, z2 = 0.0, 0.0, 0.0
    if not low and not sing:
        a = mat
        a[0, 0], a[1, 0], a[2, 0] = c * sig[0] - s * sig[1], s * sig[0] + c * sig[1], sig[2]
        a[0, 1], a[1, 1], a[2, 1] = (c * n1[0] - s * n1[1]) * eta, (s * n1[0] + c * n1[1]) * eta, n1[2] * eta
        a[0, 2], a[1, 2], a[2, 2] = (c * n2[0] - s * n2[1]) * eta, (s * n2[0] + c * n2[1]) * eta, n2[2] * eta
        u = w[23:26]
        b = w[26:29]
        b[0], b[1], b[2] = v[0], v[1], v[2]
        _solve3(a, b, u)
        nu, z1, z2 = u[0], u[1], u[2]
    elif low:
        rest = ref_speed < 1e-6 and abs(xdr[2]) < 1e-6
        q0, q1, q2 = (xddr[0], xddr[1], xddr[2]) if rest else (xdr[0], xdr[1], xdr[2])
        tw0, tw1, tw2 = c * q0 + s * q1, -s * q0 + c * q1, q2
        # steering_from_twist: wheels 1, 2 aligned with their velocity, eta of that Sigma
        x1, y1 = rp[RP.XY], rp[RP.XY + 1]
        x2, y2 = rp[RP.XY + 2], rp[RP.XY + 3]
        t1 = _fold(math.atan2(tw1 + tw2 * x1, tw0 - tw2 * y1))
        t2 = _fold(math.atan2(tw1 + tw2 * x2, tw0 - tw2 * y2))
        rs, rn1, rn2 = w[26:29], w[29:32], w[32:35]
        ct1, st1 = _cos_sin(t1)
        ct2, st2 = _cos_sin(t2)
        _sigma(ct1, st1, ct2, st2, rp, rs, rn1, rn2)
        norm2 = rs[0] * rs[0] + rs[1] * rs[1] + rs[2] * rs[2]
        eta_ref = (rs[0] * tw0 + rs[1] * tw1 + rs[2] * tw2) / norm2 if norm2 > 1e-24 else 0.0
        if math.isfinite(steer[0]):
            t1 = steer[0]
        if math.isfinite(steer[1]):
            t2 = steer[1]
        p0, p1, p2 = v[0] - al0, v[1] - al1, v[2]
        l0, l1, l2 = c * p0 + s * p1, -s * p0 + c * p1, p2
        n = sig[0] * sig[0] + sig[1] * sig[1] + sig[2] * sig[2]
        if n > 1e-12:
            nu = (sig[0] * l0 + sig[1] * l1 + sig[2] * l2) / n
        else:
            nu = cp[CP.ETA_GAIN] * (eta_ref - eta)
        z1 = cp[CP.STEER_GAIN] * _fold(t1 - b1)
        z2 = cp[CP.STEER_GAIN] * _fold(t2 - b2)
    cmd[Cmd.NU], cmd[Cmd.ZETA], cmd[Cmd.ZETA + 1], cmd[Cmd.KAPPA] = nu, z1, z2, kap
    cmd[Cmd.STATUS] = LOW_SPEED if low else (SINGULAR if sing else TRACKING)
    # all four steering rates (control.all_steering_rates)
    ds0 = n1[0] * z1 + n2[0] * z2
    ds1 = n1[1] * z1 + n2[1] * z2
    ds2 = n1[2] * z1 + n2[2] * z2
    peak_rate = abs(z1)
    if abs(z2) > peak_rate or math.isnan(z2):
        peak_rate = abs(z2)
    cmd[Cmd.RATES], cmd[Cmd.RATES + 1] = z1, z2
    for i in range(2, 4):
        x, y = rp[RP.XY + 2 * i], rp[RP.XY + 2 * i + 1]
        vx, vy = sig[0] - sig[2] * y, sig[1] + sig[2] * x
        dvx, dvy = ds0 - ds2 * y, ds1 + ds2 * x
        num = vx * dvy - vy * dvx
        den = vx * vx + vy * vy
        if den > 0.0:
            rate = num / den
        elif num == 0.0:
            rate = 0.0
        else:
            rate = math.copysign(math.inf, num)
        cmd[Cmd.RATES + i] = rate
        ar = abs(rate)
        if ar > peak_rate or math.isnan(ar):
            peak_rate = ar
    # torques of (13), min-max distribution (dynamics.distribute)
    total = h1 * nu + (phi_1 * z1 + phi_2 * z2) * eta
    norm1 = abs(gain[0]) + abs(gain[1]) + abs(gain[2]) + abs(gain[3])
    scale = total / norm1 if norm1 > 0.0 else 0.0
    peak_tau, peak_spin = 0.0, 0.0
    for i in range(4):
        gi = gain[i]
        sgn = 1.0 if gi > 0.0 else (-1.0 if gi < 0.0 else 0.0)
        tau = sgn * scale
        cmd[Cmd.TORQUES + i] = tau
        peak_tau = max(peak_tau, abs(tau))
        peak_spin = max(peak_spin, abs(gi * eta))
        cmd[Cmd.GAIN + i] = gi
    cmd[Cmd.CLIPPED] = 0.0 if peak_rate <= rp[RP.RATE] else 1.0
    cmd[Cmd.CLIPPED + 1] = 1.0 if peak_tau > rp[RP.TORQUE] else 0.0
    cmd[Cmd.CLIPPED + 2] = 1.0 if peak_spin > rp[RP.SPIN] else 0.0
    cmd[Cmd.PEAK_RATE] = peak_rate
    cmd[Cmd.H1] = h1
    cmd[Cmd.PHI1] = phi_1
    cmd[Cmd.PHI2] = phi_2


@_jit
def _inputs(kind, cmd, eta, rp, sat, u):
    """Plant inputs held over the period (plants.*.inputs): u = (nu or unused, zeta1, zeta2,
    tau1..tau4); rp: the robot whose limits the plant applies."""
    z1, z2 = cmd[Cmd.ZETA], cmd[Cmd.ZETA + 1]
    if sat:
        peak = cmd[Cmd.PEAK_RATE]
        lim = rp[RP.RATE]
        if peak > lim:
            k = lim / peak
            z1 *= k
            z2 *= k
    u[1], u[2] = z1, z2
    if kind == UNCERTAIN:
        nu = cmd[Cmd.NU]
        if sat:
            cor = (cmd[Cmd.PHI1] * z1 + cmd[Cmd.PHI2] * z2) * eta
            cap = rp[RP.TORQUE] * (abs(cmd[Cmd.GAIN]) + abs(cmd[Cmd.GAIN + 1]) + abs(cmd[Cmd.GAIN + 2])
                                   + abs(cmd[Cmd.GAIN + 3]))
            total = min(max(cmd[Cmd.H1] * nu + cor, -cap), cap)
            nu = (total - cor) / cmd[Cmd.H1]
        u[0] = nu
    else:
        lim = rp[RP.TORQUE]
        for i in range(4):
            tau = cmd[Cmd.TORQUES + i]
            u[3 + i] = min(max(tau, -lim), lim) if sat else tau


@_jit
def _derivative(kind, x, u, pp, rp, w, out):
    """State derivative (8,) of the plant (plants.UncertainPlant / FullDynamicsPlant.derivative).

    pp (6,): g1, g2, g3, delta_f, servo time constant, effective g1 (uncertain plant); mass
    scale, rolling-resistance force per wheel (full dynamics, pp[0], pp[1])."""
    th, eta, b1, b2 = x[2], x[3], x[4], x[5]
    sig, n1, n2 = w[0:3], w[3:6], w[6:9]
    c1, s1 = _cos_sin(b1)
    c2, s2 = _cos_sin(b2)
    _sigma(c1, s1, c2, s2, rp, sig, n1, n2)
    c, s = _cos_sin(th)
    vx, vy = sig[0] * eta, sig[1] * eta
    out[0] = c * vx - s * vy
    out[1] = s * vx + c * vy
    out[2] = sig[2] * eta
    if kind == UNCERTAIN:
        zc1, zc2 = u[1] * pp[1], u[2] * pp[2]
        tau = pp[4]
        out[3] = pp[3] * eta + pp[5] * u[0]
        if tau > 0.0:
            out[4], out[5] = x[6], x[7]
            out[6] = (zc1 - x[6]) / tau
            out[7] = (zc2 - x[7]) / tau
        else:
            out[4], out[5] = zc1, zc2
            out[6], out[7] = 0.0, 0.0
    else:
        gain, j1sig, ms = w[9:13], w[13:17], w[17:20]
        h1 = _drive(c1, s1, c2, s2, sig, rp, gain, j1sig, ms)
        scale, force = pp[0], pp[1]
        gen = gain[0] * u[3] + gain[1] * u[4] + gain[2] * u[5] + gain[3] * u[6]
        if force > 0.0:
            roll = 0.0
            for i in range(4):
                roll += math.tanh(j1sig[i] * eta / 0.01) * j1sig[i]
            gen -= force * scale * roll
        phi_1, phi_2 = _dot3(ms, n1), _dot3(ms, n2)
        out[3] = (gen - (phi_1 * u[1] + phi_2 * u[2]) * eta * scale) / (h1 * scale)
        out[4], out[5] = u[1], u[2]
        out[6], out[7] = 0.0, 0.0


@_jit_entry
def run_chunk(k0, k1, dt, substeps, threshold, table_xi, table_xd, table_xdd, table_steer,
              groups, last_step, state, kind, plant_params, saturate, rp_ctl, rp_limits, rp_plant, cp,
              alive, max_err, sq_err, max_kap, n_live, singular, diverged_at, clip_count, rec, pending):
    """Control steps k0 <= k < k1 for every run (the loop of simulate_batch).

    table_*: (G, k1 - k0, .) reference samples of the chunk; groups (M,) reference per run;
    last_step (M,) int; state (M, 8) updated in place, as are the accumulators (M,) / (M, 3);
    plant_params (M, 6) (see _derivative); robots packed: the controller's, the one whose
    limits the plant applies, the one the plant integrates.
    rec (K, REC_SIZE): the time series of a single run (one row per control step, see
    _record), or (0, REC_SIZE) for none; pending (M,) bool: a run whose state went non-finite
    at the end of the previous chunk still owes the row of its frozen state (as the array loop
    records it).
    Returns the number of runs still moving (or owing a row) after the chunk.
    """
    m = state.shape[0]
    w = np.empty(W_SIZE)
    cmd = np.empty(CMD_SIZE)
    mat = np.empty((3, 3))
    u = np.empty(8)
    x = np.empty(8)
    xt = np.empty(8)
    acc = np.empty(8)
    kd = np.empty((4, 8))
    h = dt / substeps
    moving_after = 0
    recording = rec.shape[0] > 0
    owing = 0
    for r in range(m):
        gi = groups[r]
        if pending[r]:
            pending[r] = False
            _command(state[r], table_xi[gi, 0], table_xd[gi, 0], table_xdd[gi, 0], table_steer[gi, 0],
                     rp_ctl, cp, w, mat, cmd)
            _record(rec, k0, state[r], table_xi[gi, 0], cmd)
        if not alive[r]:
            continue
        pp = plant_params[r]
        for j in range(8):
            x[j] = state[r, j]
        for k in range(k0, k1):
            if k > last_step[r] or not alive[r]:
                break
            i = k - k0
            t = k * dt
            _command(x, table_xi[gi, i], table_xd[gi, i], table_xdd[gi, i], table_steer[gi, i],
                     rp_ctl, cp, w, mat, cmd)
            if recording:
                _record(rec, k, x, table_xi[gi, i], cmd)
            e0 = table_xi[gi, i, 0] - x[0]
            e1 = table_xi[gi, i, 1] - x[1]
            pos = math.hypot(e0, e1)
            if not (pos <= threshold):
                diverged_at[r] = t
                alive[r] = False
                break
            n_live[r] += 1.0
            max_err[r] = max(max_err[r], pos)
            sq_err[r] += pos * pos
            if cmd[Cmd.STATUS] != LOW_SPEED:
                kv = cmd[Cmd.KAPPA]
                max_kap[r] = kv if (math.isnan(kv) or kv > max_kap[r]) else max_kap[r]
            if cmd[Cmd.STATUS] == SINGULAR:
                singular[r] = True
            for j in range(3):
                clip_count[r, j] += cmd[Cmd.CLIPPED + j]
            if k >= last_step[r]:
                break
            _inputs(kind, cmd, x[3], rp_limits, saturate, u)
            for j in range(8):
                xt[j] = x[j]
            for _ in range(substeps):
                # classical RK4 (simulate._rk4) with the inputs held; one call site, so the
                # plant is compiled in once
                for stage in range(4):
                    if stage == 0:
                        for j in range(8):
                            acc[j] = xt[j]
                    else:
                        a = h if stage == 3 else 0.5 * h
                        for j in range(8):
                            acc[j] = xt[j] + a * kd[stage - 1, j]
                    _derivative(kind, acc, u, pp, rp_plant, w, kd[stage])
                for j in range(8):
                    xt[j] = xt[j] + (h / 6.0) * (kd[0, j] + 2.0 * kd[1, j] + 2.0 * kd[2, j] + kd[3, j])
            finite = True
            for j in range(8):
                if not math.isfinite(xt[j]):
                    finite = False
            if not finite:
                diverged_at[r] = t + dt
                alive[r] = False
                if recording:
                    # the array loop records the frozen state once more, at the next step
                    if i + 1 < k1 - k0:
                        _command(x, table_xi[gi, i + 1], table_xd[gi, i + 1], table_xdd[gi, i + 1],
                                 table_steer[gi, i + 1], rp_ctl, cp, w, mat, cmd)
                        _record(rec, k + 1, x, table_xi[gi, i + 1], cmd)
                    else:
                        pending[r] = True
                        owing += 1
                break
            for j in range(8):
                x[j] = xt[j]
        for j in range(8):
            state[r, j] = x[j]
        if alive[r] and k1 <= last_step[r]:
            moving_after += 1
    return moving_after + owing


#: Columns of a recorded row: state x, y, theta, eta, beta1, beta2; reference x, y, theta;
#: kappa, nu, zeta (2), steering rates (4), wheel torques (4), clipped flags (3), status.
@_jit
def _record(rec, k, x, xr, cmd):
    """Step k of a run's time series: rec[k] laid out as controller.layouts.Rec."""
    for j in range(6):
        rec[k, Rec.STATE + j] = x[j]
    for j in range(3):
        rec[k, Rec.REF + j] = xr[j]
    rec[k, Rec.KAPPA] = cmd[Cmd.KAPPA]
    rec[k, Rec.NU], rec[k, Rec.ZETA], rec[k, Rec.ZETA + 1] = cmd[Cmd.NU], cmd[Cmd.ZETA], cmd[Cmd.ZETA + 1]
    for j in range(4):
        rec[k, Rec.RATES + j] = cmd[Cmd.RATES + j]
        rec[k, Rec.TORQUES + j] = cmd[Cmd.TORQUES + j]
    for j in range(3):
        rec[k, Rec.CLIPPED + j] = cmd[Cmd.CLIPPED + j]
    rec[k, Rec.STATUS] = cmd[Cmd.STATUS]
