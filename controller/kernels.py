"""The control law, the plants and the integrator as scalar kernels compiled with numba: the one
implementation of each (docs/model.md, section 8).

The model's formulas come from :mod:`fieldplan.controller.equations`, compiled here for scalars and inlined;
what is written here is what only the closed loop needs: the law of Section 2 with its low-speed
branch, in the chart of a steering pair it chooses (:func:`_command`, :func:`_choose_pair`), the
plants in the chart of the command (:func:`_inputs`, :func:`_derivative`, :func:`_to_chart`,
:func:`_from_chart`), classical RK4 (:func:`_rk4`) and kappa in closed form (:func:`_kappa`
for the paper's pair, :func:`_kappa_columns` for any 3x3 matrix). Each is exposed over arrays by
a compiled loop (``commands``, ``plant_inputs``, ``plant_charts``, ``plant_derivatives``,
``plant_steps``, ``kappa_samples``, ``pair_kappa_samples``), which the public API calls
(:class:`fieldplan.controller.FeedbackLinearizingController`, :class:`fieldplan.controller.UncertainPlant`,
:class:`fieldplan.controller.FullDynamicsPlant`, :func:`fieldplan.controller.kappa`, :func:`fieldplan.controller.pair_kappa`),
and :func:`run_chunk` runs the whole closed loop of :func:`fieldplan.controller.simulate_batch` per run
without temporaries.

Packed parameters, states, commands and records are float64 arrays laid out as
fieldplan.controller.layouts names them (RobotPack, ControllerPack, PlantPack, State, Chart, Cmd, Rec);
status codes, plant kinds and steering pairs are fieldplan.controller.layouts'. Compiled on first use and
cached (docs/model.md, section 8).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from fieldplan import angles
from . import equations as eq
from .layouts import (LOW_SPEED, SINGULAR, STEERING_PAIRS, TRACKING, Chart, Cmd, ControllerPack as CP,
                      PlantKind, PlantPack as PP, Rec, RobotPack as RP)

CMD_SIZE = int(Cmd.SIZE)
CHART_SIZE = int(Chart.SIZE)
UNCERTAIN, FULL_DYNAMICS = int(PlantKind.UNCERTAIN), int(PlantKind.FULL_DYNAMICS)

# IEEE arithmetic (inf and nan, no ZeroDivisionError) as numpy's; the helpers are inlined into
# their callers (one compiled function, no call overhead), compiled once and cached.
_jit = njit(cache=True, error_model="numpy")
_jit_entry = njit(cache=True, error_model="numpy")
_jit_inline = njit(cache=True, error_model="numpy", inline="always")

_fold = _jit(angles.wrap_mpi2_pi2_upper)
_wrap = _jit(angles.wrap_mpi_pi_upper)
_cos_sin = _jit_inline(eq.cos_sin)
_wheel_velocity = _jit(eq.wheel_velocity)
_body_to_field = _jit(eq.body_to_field)
_field_to_body = _jit(eq.field_to_body)
_wheel_angle = _jit(eq.wheel_angle)
_steering_rate = _jit(eq.steering_rate)
_drive_terms = _jit(eq.drive_terms)
_dot3 = _jit(eq.dot3)
_distribute = _jit(eq.distribute)
_drift_terms = _jit(eq.drift_terms)
_eta_of_twist = _jit(eq.eta_of_twist)
_decoupling_columns = _jit(eq.decoupling_columns)
_cross3 = _jit(eq.cross3)
_pair_sigma_terms = _jit(eq.pair_sigma_terms)
_twist_dot = _jit(eq.twist_dot)
_wheel_direction = _jit(eq.wheel_direction)
_wheel_axis = _jit(eq.wheel_axis)

#: The wheels (0-based) of each steering pair of fieldplan.controller.layouts.STEERING_PAIRS.
_PAIR_WHEELS = np.array(STEERING_PAIRS, dtype=np.int64) - 1
N_PAIRS = len(STEERING_PAIRS)
#: Speed (m/s) at which the steering pairs are compared when the robot is slower (at rest every
#: kappa is infinite): the law's choice exists before the robot moves.
CHART_MIN_SPEED = 0.1


#: Chebyshev coefficients (on u = 2 y - 1) of cos(acos(y) / 3 * 2) for y in [0, 1], the
#: interpolant of degree 18 (accurate to about 3e-15; tests re-derive it): with
#: y = sqrt((1 + a) / 2), cos(acos(a) / 3) = cos(2 acos(y) / 3), a function of y analytic on
#: [0, 1], so that the largest root of the cubic needs no acos and no tan.
_COS_THIRD_ACOS = np.array([
    0.7580911654351292, 0.24933602102708843, -0.008021174548795392, 0.000655646818891105,
    -6.89243563280104e-05, 8.188877173091089e-06, -1.0466055460827361e-06, 1.4043322849628743e-07,
    -1.9510325998059317e-08, 2.7823204559010003e-09, -4.049388894375888e-10, 5.990392392655957e-11,
    -8.980856993751355e-12, 1.3616213419933693e-12, -2.07903869558753e-13, 3.2371766086438774e-14,
    -4.487638331116422e-15, 9.758276058547428e-16, 2.0451476769410778e-16])
#: Taylor coefficients of sin(h) / h and cos(h) in h^2, to h^16 and h^18: below 1e-19 on
#: |h| <= pi/4.
_SIN_TAYLOR = np.array([(-1.0) ** k / math.factorial(2 * k + 1) for k in range(9)])
_COS_TAYLOR = np.array([(-1.0) ** k / math.factorial(2 * k) for k in range(10)])
_PI_LO = 1.2246467991473532e-16          # pi - float(pi), for the reduction mod pi


@_jit_inline
def _cos_third_acos(a):
    """cos(acos(a) / 3) for a in [-1, 1], by :data:`_COS_THIRD_ACOS` (Clenshaw)."""
    u = 2.0 * math.sqrt(0.5 * (1.0 + a)) - 1.0
    b1, b2 = 0.0, 0.0
    for k in range(_COS_THIRD_ACOS.shape[0] - 1, 0, -1):
        b1, b2 = 2.0 * u * b1 - b2 + _COS_THIRD_ACOS[k], b1
    return u * b1 - b2 + _COS_THIRD_ACOS[0]


@_jit_inline
def _cos_sin_mod_pi(b):
    """(cos, sin) of ``b`` up to a common sign (that of b reduced mod pi to [-pi/2, pi/2]), by
    polynomials of the half angle: no library call, so that a loop of them compiles to SIMD
    instructions. kappa does not change when both of a wheel's cos and sin change sign."""
    k = math.floor(b * (1.0 / math.pi) + 0.5)
    h = 0.5 * ((b - k * math.pi) - k * _PI_LO)
    h2 = h * h
    sh = _SIN_TAYLOR[8]
    for j in range(7, -1, -1):
        sh = sh * h2 + _SIN_TAYLOR[j]
    sh *= h
    ch = _COS_TAYLOR[9]
    for j in range(8, -1, -1):
        ch = ch * h2 + _COS_TAYLOR[j]
    return (ch - sh) * (ch + sh), 2.0 * sh * ch


@_jit_inline
def _kappa(c1, s1, c2, s2, eta, rp):
    """The 2-norm condition number of delta(chi) of (16) from cos, sin of beta_1, beta_2 and eta;
    inf where delta is singular: the one implementation of the closed form (docs/model.md,
    section 5).

    kappa does not depend on theta (R_theta is orthogonal), and it is computed in closed form
    instead of by an SVD. With h = L/2, g = W/2, S = beta1 + beta2, D = beta1 - beta2, rotating
    the columns N1, N2 into (N1 +- N2)/sqrt(2) and the rows about z turns
    [Sigma, N1 eta, N2 eta] into an orthogonally equivalent matrix

        [[sin S e,      eta L / sqrt2, sqrt2 eta sin S f],
         [cos S e - h,  0,             sqrt2 eta cos S f],
         [sin D,        0,             sqrt2 eta cos D  ]],   e = g sin D - h cos D,
                                                              f = h sin D + g cos D,

    whose determinant is eta^2 L^2 cos(beta1) cos(beta2): delta is singular exactly at eta = 0
    and where wheel 1 or 2 is at 90 degrees (the ICR on the line through wheels 1 and 2). The
    eigenvalues of A^T A are the roots of l^3 - p l^2 + q l - d^2 (p = ||A||_F^2, q the sum of
    the squared 2x2 minors, both sums of squares here); the largest is
    p/3 + 2 m cos(acos(a) / 3) (the trigonometric formula, with cos(acos(a) / 3) from a
    polynomial), the other two follow from lambda_2 + lambda_3 = (q - d^2 / lambda_1) /
    lambda_1 and lambda_2 lambda_3 = d^2 / lambda_1, and kappa = lambda_1 sqrt(lambda_2) / |d|.
    Relative error about machine epsilon times kappa, as for an SVD. No branch: in a loop over
    samples it compiles to SIMD instructions.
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
    return _kappa_pqd(p, q, d)


@_jit_inline
def _kappa_pqd(p, q, d):
    """The 2-norm condition number of a 3x3 matrix A from p = ||A||_F^2, q = the sum of its
    squared 2x2 minors and d = det A (the coefficients of the characteristic polynomial
    l^3 - p l^2 + q l - d^2 of A^T A); inf where A is singular (docs/model.md, section 5)."""
    r = d * d
    p3 = p * (1.0 / 3.0)
    m2 = max(p3 * p3 - q * (1.0 / 3.0), 0.0)
    m = math.sqrt(m2)
    num = (p3 * p3 - 0.5 * q) * p3 + 0.5 * r
    den = m2 * m
    # a triple eigenvalue (den = 0) has lambda_1 = p/3 whatever a is
    a = min(max(num / (den if den > 0.0 else 1.0), -1.0), 1.0) if den > 0.0 else 1.0
    lam1 = max(2.0 * m * _cos_third_acos(a) + p3, p3)
    lam = lam1 if lam1 > 0.0 else 1.0
    prod = r / lam
    ssum = (q - prod) / lam
    disc = math.sqrt(max(ssum * ssum - 4.0 * prod, 0.0))
    ad = abs(d)
    out = math.sqrt((disc + ssum) * 0.5) * lam1 / (ad if ad > 0.0 else 1.0)
    return out if (ad > 0.0 and out < math.inf) else math.inf   # nan or inf: singular


@_jit_inline
def _kappa_columns(a, b, c):
    """kappa of the 3x3 matrix with columns a, b, c (3-tuples) by :func:`_kappa_pqd`: the 2x2
    minors are the components of the columns' pairwise cross products."""
    ab, bc, ca = _cross3(a, b), _cross3(b, c), _cross3(c, a)
    p = _dot3(a, a) + _dot3(b, b) + _dot3(c, c)
    q = _dot3(ab, ab) + _dot3(bc, bc) + _dot3(ca, ca)
    return _kappa_pqd(p, q, _dot3(a, bc))


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def kappa_samples(b1, b2, eta, rp, out):
    """kappa (:func:`_kappa`) of samples b1, b2, eta (N,) into out (N,): what fieldplan.controller.kappa
    computes. The loop compiles to SIMD instructions, with fused multiply-adds allowed (the
    closed loop's kappa may differ from it in the last bits)."""
    for i in range(b1.shape[0]):
        c1, s1 = _cos_sin_mod_pi(b1[i])
        c2, s2 = _cos_sin_mod_pi(b2[i])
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



@_jit_inline
def _chart(u0, u1, u2, pair, rp):
    """The steering pair's chart at the twist direction (u0, u1, u2) (docs/model.md, section 9).

    Each of the pair's wheels rolls along its velocity (folded, no angle formed). Returns
    (ci, si, cj, sj, sig, ni, nj, sigma): cos, sin of the two wheels' angles, Sigma_p, N_i, N_j
    of :func:`fieldplan.controller.equations.pair_sigma_terms`, and sigma with Sigma_p = sigma * u (the
    chart's eta is speed / sigma; sigma = 0 where the chart is singular: the ICR on the line
    through its two wheels).
    """
    i, j = _PAIR_WHEELS[pair, 0], _PAIR_WHEELS[pair, 1]
    xi, yi = rp[RP.XY + 2 * i], rp[RP.XY + 2 * i + 1]
    xj, yj = rp[RP.XY + 2 * j], rp[RP.XY + 2 * j + 1]
    vx, vy = _wheel_velocity(u0, u1, u2, xi, yi)
    dx, dy = _wheel_direction(vx, vy)
    ci, si = _wheel_axis(dx, dy)
    vx, vy = _wheel_velocity(u0, u1, u2, xj, yj)
    dx, dy = _wheel_direction(vx, vy)
    cj, sj = _wheel_axis(dx, dy)
    sig, ni, nj = _pair_sigma_terms(ci, si, xi, yi, cj, sj, xj, yj)
    h, g = rp[RP.H], rp[RP.G]
    rho2 = h * h + g * g
    sigma = _twist_dot((u0, u1, u2), sig, rho2) / _twist_dot((u0, u1, u2), (u0, u1, u2), rho2)
    return ci, si, cj, sj, sig, ni, nj, sigma


@_jit_inline
def _columns_kappa(sig, ni, nj, sigma, speed):
    """kappa of delta_p (columns Sigma_p, N_i eta, N_j eta, eta = speed / sigma) for the motion
    of that speed; inf where the chart is singular (sigma = 0)."""
    if not sigma * sigma > eq.SIGMA_SINGULAR_TOL2:
        return math.inf
    eta = speed / sigma
    return _kappa_columns(sig, (ni[0] * eta, ni[1] * eta, ni[2] * eta),
                          (nj[0] * eta, nj[1] * eta, nj[2] * eta))


@_jit_inline
def _wheel_rate(k, wi, wj, ri, rj, sig, ni, nj, rp):
    """The steering rate of wheel k while the pair's wheels wi, wj turn at ri, rj: theirs, or
    for the other two that of the wheel's velocity P_k Sigma_p as Sigma_p moves by
    N_i ri + N_j rj (+-inf for a wheel on a moving ICR)."""
    if k == wi:
        return ri
    if k == wj:
        return rj
    x, y = rp[RP.XY + 2 * k], rp[RP.XY + 2 * k + 1]
    vx, vy = _wheel_velocity(sig[0], sig[1], sig[2], x, y)
    dvx, dvy = _wheel_velocity(ni[0] * ri + nj[0] * rj, ni[1] * ri + nj[1] * rj, ni[2] * ri + nj[2] * rj, x, y)
    return _steering_rate(vx, vy, dvx, dvy)


@_jit_inline
def _chart_kappa(u0, u1, u2, speed, pair, rp):
    """kappa of delta in the pair's chart for the motion speed * u; inf where the chart is
    singular."""
    _, _, _, _, sig, ni, nj, sigma = _chart(u0, u1, u2, pair, rp)
    return _columns_kappa(sig, ni, nj, sigma, speed)


@_jit_inline
def _target_kappa(target, speed, pair, rp):
    """kappa of delta in the pair's chart with the wheels at the angles ``target`` (4,) (where
    the law steers them at low speed), for a motion of that speed."""
    i, j = _PAIR_WHEELS[pair, 0], _PAIR_WHEELS[pair, 1]
    ci, si = _cos_sin(target[i])
    cj, sj = _cos_sin(target[j])
    sig, ni, nj = _pair_sigma_terms(ci, si, rp[RP.XY + 2 * i], rp[RP.XY + 2 * i + 1],
                                    cj, sj, rp[RP.XY + 2 * j], rp[RP.XY + 2 * j + 1])
    h, g = rp[RP.H], rp[RP.G]
    sigma = math.sqrt(_twist_dot(sig, sig, h * h + g * g))
    return _columns_kappa(sig, ni, nj, sigma, speed)


@_jit_inline
def _pair_score(u0, u1, u2, at, pair, target, aiming, rp):
    """How well the pair's chart serves: kappa at the state, and while the law steers the
    wheels to ``target`` (``aiming``) the larger of that and kappa at the target (a pair singular
    where the wheels are going cannot take them there)."""
    k = _chart_kappa(u0, u1, u2, at, pair, rp)
    if aiming:
        k = max(k, _target_kappa(target, at, pair, rp))
    return k


@_jit_inline
def _choose_pair(u0, u1, u2, speed, previous, target, aiming, rp, cp):
    """The steering pair of the law at the motion speed * u: the controller's fixed pair, or the
    best-conditioned one (docs/model.md, section 9), kept while its score is within the
    hysteresis ratio of the best (:func:`_pair_score`: at low speed also where the wheels are
    steered to). Pairs are compared at the speed, or at the engagement speed (at least
    CHART_MIN_SPEED) when slower, so that a choice exists at rest; previous < 0: none yet."""
    mode = int(cp[CP.PAIR_MODE])
    if mode >= 0:
        return mode
    at = max(abs(speed), cp[CP.ENGAGEMENT], CHART_MIN_SPEED)
    best, k_best = 0, math.inf
    for p in range(N_PAIRS):
        k = _pair_score(u0, u1, u2, at, p, target, aiming, rp)
        if k < k_best:
            best, k_best = p, k
    if previous < 0 or previous == best:
        return best
    k_prev = _pair_score(u0, u1, u2, at, previous, target, aiming, rp)
    return previous if k_prev <= cp[CP.HYSTERESIS] * k_best else best


@_jit
def _command(st, xr, xdr, xddr, steer, previous, rp, cp, mat, vec, cmd):
    """The law of Section 2 with feed-forward (docs/model.md, sections 3, 4.6, 6, 9) for one
    state, in the chart of the steering pair :func:`_choose_pair` gives.

    [nu, zeta]^T = delta_p^{-1} (xi_ref_ddot + Kd e_dot + Kp e + alpha), e = xi_ref - xi with
    the heading error in (-pi, pi]; below the engagement speed the low-speed branch (the pair's
    wheels steered towards the reference's, nu the law projected on Sigma_p); where kappa
    exceeds the controller's limit no inverse (status SINGULAR). st (>= 7,) the chart-free
    state (fieldplan.controller.layouts.State); xr, xdr, xddr (3,) reference; steer (4,) wheel angles at
    rest (nan: none); previous: the pair of the last command (-1: none); mat (3, 3), vec (10,)
    scratch. Writes cmd (Cmd.SIZE,), laid out as fieldplan.controller.layouts.Cmd.
    """
    th, spd, u0, u1, u2 = st[2], st[3], st[4], st[5], st[6]
    c, s = _cos_sin(th)
    speed = abs(spd) * math.sqrt(u0 * u0 + u1 * u1)
    ref_speed = math.hypot(xdr[0], xdr[1])
    low = speed < cp[CP.ENGAGEMENT] or ref_speed < cp[CP.ENGAGEMENT]
    # at low speed: the wheel angles the law steers to (each wheel along the reference's
    # velocity, or its acceleration at rest; the sample's angles where it gives them)
    target = vec[0:4]
    aiming = False
    tw0, tw1, tw2 = 0.0, 0.0, 0.0
    if low:
        rest = ref_speed < 1e-6 and abs(xdr[2]) < 1e-6
        q0, q1, q2 = (xddr[0], xddr[1], xddr[2]) if rest else (xdr[0], xdr[1], xdr[2])
        tw0, tw1 = _field_to_body(c, s, q0, q1)
        tw2 = q2
        aiming = tw0 != 0.0 or tw1 != 0.0 or tw2 != 0.0
        for k in range(4):
            vx, vy = _wheel_velocity(tw0, tw1, tw2, rp[RP.XY + 2 * k], rp[RP.XY + 2 * k + 1])
            target[k] = _wheel_angle(vx, vy)
            if math.isfinite(steer[k]):
                target[k] = steer[k]
                aiming = True
    pair = _choose_pair(u0, u1, u2, spd, previous, target, aiming, rp, cp)
    ci, si, cj, sj, sig, n1, n2, sigma = _chart(u0, u1, u2, pair, rp)
    regular = sigma * sigma > eq.SIGMA_SINGULAR_TOL2
    eta = spd / sigma if regular else 0.0
    wi, wj = _PAIR_WHEELS[pair, 0], _PAIR_WHEELS[pair, 1]
    j1sig, ms, h1 = _drive_terms(sig, rp)
    phi_1, phi_2 = _dot3(ms, n1), _dot3(ms, n2)
    # the motion itself (chart-free): twist speed * u
    f0, f1 = _body_to_field(c, s, spd * u0, spd * u1)
    xd0, xd1, xd2 = f0, f1, spd * u2
    e0, e1, e2 = xr[0] - st[0], xr[1] - st[1], _wrap(xr[2] - th)
    al0, al1 = _drift_terms(c, s, (u0, u1, u2), spd)
    v0 = xddr[0] + cp[CP.KD] * (xdr[0] - xd0) + cp[CP.KP] * e0 + al0
    v1 = xddr[1] + cp[CP.KD + 1] * (xdr[1] - xd1) + cp[CP.KP + 1] * e1 + al1
    v2 = xddr[2] + cp[CP.KD + 2] * (xdr[2] - xd2) + cp[CP.KP + 2] * e2
    kap = _kappa_columns(sig, (n1[0] * eta, n1[1] * eta, n1[2] * eta),
                         (n2[0] * eta, n2[1] * eta, n2[2] * eta)) if regular else math.inf
    sing = (not low) and not (kap <= cp[CP.KAPPA_SINGULAR])
    nu, z1, z2 = 0.0, 0.0, 0.0
    if not low and not sing:
        # delta_p(chi) of (16): columns R^T Sigma_p, R^T N_i eta, R^T N_j eta
        cols = _decoupling_columns(c, s, sig, n1, n2, eta)
        for j in range(3):
            for i in range(3):
                mat[i, j] = cols[j][i]
        b, u = vec[4:7], vec[7:10]
        b[0], b[1], b[2] = v0, v1, v2
        _solve3(mat, b, u)
        nu, z1, z2 = u[0], u[1], u[2]
    elif low:
        # the reference's eta in the pair's chart (its wheels along the reference's velocity)
        vx, vy = _wheel_velocity(tw0, tw1, tw2, rp[RP.XY + 2 * wi], rp[RP.XY + 2 * wi + 1])
        ct1, st1 = _cos_sin(_wheel_angle(vx, vy))
        vx, vy = _wheel_velocity(tw0, tw1, tw2, rp[RP.XY + 2 * wj], rp[RP.XY + 2 * wj + 1])
        ct2, st2 = _cos_sin(_wheel_angle(vx, vy))
        rs, _, _ = _pair_sigma_terms(ct1, st1, rp[RP.XY + 2 * wi], rp[RP.XY + 2 * wi + 1],
                                     ct2, st2, rp[RP.XY + 2 * wj], rp[RP.XY + 2 * wj + 1])
        eta_ref = _eta_of_twist(rs, tw0, tw1, tw2)
        t1, t2 = target[wi], target[wj]
        l0, l1 = _field_to_body(c, s, v0 - al0, v1 - al1)
        n = _dot3(sig, sig)
        if n > 1e-12:
            nu = (sig[0] * l0 + sig[1] * l1 + sig[2] * v2) / n
        else:
            nu = cp[CP.ETA_GAIN] * (eta_ref - eta)
        z1 = cp[CP.STEER_GAIN] * _fold(t1 - math.atan2(si, ci))
        z2 = cp[CP.STEER_GAIN] * _fold(t2 - math.atan2(sj, cj))
    cmd[Cmd.NU], cmd[Cmd.ZETA], cmd[Cmd.ZETA + 1], cmd[Cmd.KAPPA] = nu, z1, z2, kap
    cmd[Cmd.STATUS] = LOW_SPEED if low else (SINGULAR if sing else TRACKING)
    # all four steering rates
    peak_rate = 0.0
    for i in range(4):
        rate = _wheel_rate(i, wi, wj, z1, z2, sig, n1, n2, rp)
        cmd[Cmd.RATES + i] = rate
        ar = abs(rate)
        if ar > peak_rate or math.isnan(ar):
            peak_rate = ar
    # torques of (13), min-max distribution
    r = rp[RP.R]
    gains = (j1sig[0] / r, j1sig[1] / r, j1sig[2] / r, j1sig[3] / r)
    taus = _distribute(gains[0], gains[1], gains[2], gains[3], h1 * nu + (phi_1 * z1 + phi_2 * z2) * eta)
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


@_jit
def _inputs(kind, cmd, rp, sat, u):
    """The plant inputs held over a control period, after the actuator limits of rp (the robot
    whose limits the plant applies): u (8,) = (nu, zeta_i, zeta_j, tau1..tau4, pair), in the
    chart of the command's steering pair; the uncertain plant reads nu and zeta, the full
    dynamics the torques and zeta.

    The steering rates of all four wheels are scaled down together until the fastest is at the
    rate limit (the other two wheels follow the pair through (1)-(2), so they cannot be clipped
    one by one); the uncertain plant caps the total drive force at four wheels at the torque
    limit (nu reduced so that (13) stays within it), the full dynamics clips each wheel's torque.
    """
    z1, z2 = cmd[Cmd.ZETA], cmd[Cmd.ZETA + 1]
    if sat:
        peak = cmd[Cmd.PEAK_RATE]
        lim = rp[RP.RATE]
        if peak > lim:
            k = lim / peak
            z1 *= k
            z2 *= k
    u[1], u[2] = z1, z2
    u[7] = cmd[Cmd.PAIR]
    if kind == UNCERTAIN:
        nu = cmd[Cmd.NU]
        eta = cmd[Cmd.ETA]
        if sat:
            cor = (cmd[Cmd.PHI1] * z1 + cmd[Cmd.PHI2] * z2) * eta
            cap = rp[RP.TORQUE] * (abs(cmd[Cmd.GAIN]) + abs(cmd[Cmd.GAIN + 1]) + abs(cmd[Cmd.GAIN + 2])
                                   + abs(cmd[Cmd.GAIN + 3]))
            total = min(max(cmd[Cmd.H1] * nu + cor, -cap), cap)
            nu = (total - cor) / cmd[Cmd.H1]
        u[0] = nu
        for i in range(4):
            u[3 + i] = 0.0
    else:
        u[0] = 0.0
        lim = rp[RP.TORQUE]
        for i in range(4):
            tau = cmd[Cmd.TORQUES + i]
            u[3 + i] = min(max(tau, -lim), lim) if sat else tau


@_jit_inline
def _to_chart(x, pair, rp, y):
    """The chart coordinates y (Chart.SIZE,) of the chart-free state x in the pair's chart:
    pose, eta = speed / sigma, the pair's wheel angles (folded) and actual rates. Returns
    whether the chart is regular there (sigma != 0); where it is not, eta is 0."""
    ci, si, cj, sj, _, _, _, sigma = _chart(x[4], x[5], x[6], pair, rp)
    regular = sigma * sigma > eq.SIGMA_SINGULAR_TOL2
    y[0], y[1], y[2] = x[0], x[1], x[2]
    y[3] = x[3] / sigma if regular else 0.0
    y[4], y[5] = math.atan2(si, ci), math.atan2(sj, cj)
    y[6], y[7] = x[7 + _PAIR_WHEELS[pair, 0]], x[7 + _PAIR_WHEELS[pair, 1]]
    return regular


@_jit_inline
def _from_chart(y, pair, rp, x):
    """The chart-free state x of chart coordinates y: direction Sigma_p / |Sigma_p|, speed
    |Sigma_p| eta (where Sigma_p vanishes, the pair's wheels both across their line: the
    translation along wheel i, at rest), and the four wheels' rates, the others' following
    the pair's through Sigma_p_dot = N_i rate_i + N_j rate_j (0 for a wheel on the ICR)."""
    wi, wj = _PAIR_WHEELS[pair, 0], _PAIR_WHEELS[pair, 1]
    xi, yi = rp[RP.XY + 2 * wi], rp[RP.XY + 2 * wi + 1]
    xj, yj = rp[RP.XY + 2 * wj], rp[RP.XY + 2 * wj + 1]
    ci, si = _cos_sin(y[4])
    cj, sj = _cos_sin(y[5])
    sig, ni, nj = _pair_sigma_terms(ci, si, xi, yi, cj, sj, xj, yj)
    h, g = rp[RP.H], rp[RP.G]
    n = math.sqrt(_twist_dot(sig, sig, h * h + g * g))
    x[0], x[1], x[2] = y[0], y[1], y[2]
    if n > 1e-12:
        x[3] = n * y[3]
        x[4], x[5], x[6] = sig[0] / n, sig[1] / n, sig[2] / n
    else:
        x[3] = 0.0
        x[4], x[5], x[6] = ci, si, 0.0
    for k in range(4):
        rate = _wheel_rate(k, wi, wj, y[6], y[7], sig, ni, nj, rp)
        x[7 + k] = rate if math.isfinite(rate) else 0.0


@_jit
def _derivative(kind, y, u, pp, rp, out):
    """d y / dt (Chart.SIZE,) of a plant in the chart of the steering pair u[7], at chart
    coordinates y with the inputs u (8,) held (:func:`_inputs`): the paper's plants, written
    for any pair (docs/model.md, section 9).

    Uncertain plant (18): xi_dot = R^T Sigma_p eta, eta_dot = Delta_f eta + g1_eff nu, the
    pair's wheels at (g2, g3) zeta, through a first-order servo lag when its time constant is
    > 0 (the actual rates y[6:8] follow the commanded). Full dynamics: eta_dot of (10) with the
    torques, on the true robot rp, all masses scaled and rolling resistance against each
    wheel's rolling (smoothed sign, 1 cm/s). pp (PlantPack.SIZE,) laid out as
    fieldplan.controller.layouts.PlantPack.
    """
    pair = int(u[7])
    th, eta = y[2], y[3]
    ci, si = _cos_sin(y[4])
    cj, sj = _cos_sin(y[5])
    wi, wj = _PAIR_WHEELS[pair, 0], _PAIR_WHEELS[pair, 1]
    sig, ni, nj = _pair_sigma_terms(ci, si, rp[RP.XY + 2 * wi], rp[RP.XY + 2 * wi + 1],
                                    cj, sj, rp[RP.XY + 2 * wj], rp[RP.XY + 2 * wj + 1])
    c, s = _cos_sin(th)
    out[0], out[1] = _body_to_field(c, s, sig[0] * eta, sig[1] * eta)
    out[2] = sig[2] * eta
    if kind == UNCERTAIN:
        zc1, zc2 = u[1] * pp[PP.G2], u[2] * pp[PP.G3]
        tau = pp[PP.SERVO_TAU]
        out[3] = pp[PP.DELTA_F] * eta + pp[PP.G1_EFFECTIVE] * u[0]
        if tau > 0.0:
            out[4], out[5] = y[6], y[7]
            out[6] = (zc1 - y[6]) / tau
            out[7] = (zc2 - y[7]) / tau
        else:
            out[4], out[5] = zc1, zc2
            out[6], out[7] = 0.0, 0.0
    else:
        j1sig, ms, h1 = _drive_terms(sig, rp)
        r = rp[RP.R]
        scale, force = pp[PP.MASS_SCALE], pp[PP.ROLL_FORCE]
        gen = j1sig[0] / r * u[3] + j1sig[1] / r * u[4] + j1sig[2] / r * u[5] + j1sig[3] / r * u[6]
        if force > 0.0:
            roll = 0.0
            for i in range(4):
                roll += math.tanh(j1sig[i] * eta / 0.01) * j1sig[i]
            gen -= force * scale * roll
        phi_1, phi_2 = _dot3(ms, ni), _dot3(ms, nj)
        out[3] = (gen - (phi_1 * u[1] + phi_2 * u[2]) * eta * scale) / (h1 * scale)
        out[4], out[5] = u[1], u[2]
        out[6], out[7] = 0.0, 0.0


@_jit
def _rk4(kind, x, u, pp, rp, h, kd, acc, y):
    """One classical fourth-order Runge-Kutta step of length h of the plant with the inputs u
    held, in the chart of their steering pair: x (State.SIZE,) is taken into the chart
    (:func:`_to_chart`), advanced there (:func:`_derivative`) and brought back
    (:func:`_from_chart`), in place. Where the chart is singular at x (the pair's command
    cannot act) the body keeps its twist, the speed drifting by Delta_f. kd (4, Chart.SIZE),
    acc, y (Chart.SIZE,) scratch."""
    pair = int(u[7])
    if not _to_chart(x, pair, rp, y):
        f = pp[PP.DELTA_F] if kind == UNCERTAIN else 0.0
        for stage in range(4):
            a = 0.0 if stage == 0 else (h if stage == 3 else 0.5 * h)
            th = x[2] + (a * kd[stage - 1, 2] if stage else 0.0)
            sp = x[3] + (a * kd[stage - 1, 3] if stage else 0.0)
            c, s = _cos_sin(th)
            kd[stage, 0], kd[stage, 1] = _body_to_field(c, s, sp * x[4], sp * x[5])
            kd[stage, 2], kd[stage, 3] = sp * x[6], f * sp
        for j in range(4):
            x[j] = x[j] + (h / 6.0) * (kd[0, j] + 2.0 * kd[1, j] + 2.0 * kd[2, j] + kd[3, j])
        return
    n = y.shape[0]
    for stage in range(4):
        if stage == 0:
            for j in range(n):
                acc[j] = y[j]
        else:
            a = h if stage == 3 else 0.5 * h
            for j in range(n):
                acc[j] = y[j] + a * kd[stage - 1, j]
        _derivative(kind, acc, u, pp, rp, kd[stage])
    for j in range(n):
        y[j] = y[j] + (h / 6.0) * (kd[0, j] + 2.0 * kd[1, j] + 2.0 * kd[2, j] + kd[3, j])
    if not (kind == UNCERTAIN and pp[PP.SERVO_TAU] > 0.0):
        # without a servo lag the wheels turn at the applied rates
        g2, g3 = (pp[PP.G2], pp[PP.G3]) if kind == UNCERTAIN else (1.0, 1.0)
        y[6], y[7] = u[1] * g2, u[2] * g3
    _from_chart(y, pair, rp, x)


@_jit_entry
def commands(st, xi, xd, xdd, steer, previous, rp, cp, out):
    """The law (:func:`_command`) for M states st (M, >= 7) and reference samples xi, xd, xdd
    (M, 3), steer (M, 4), the pairs of the last commands previous (M,) int (-1: none), into out
    (M, Cmd.SIZE)."""
    mat, vec = np.empty((3, 3)), np.empty(10)
    for i in range(st.shape[0]):
        _command(st[i], xi[i], xd[i], xdd[i], steer[i], previous[i], rp, cp, mat, vec, out[i])


@_jit_entry
def plant_inputs(kind, cmd, rp, sat, out):
    """:func:`_inputs` of commands cmd (M, Cmd.SIZE) into out (M, 8)."""
    for i in range(cmd.shape[0]):
        _inputs(kind, cmd[i], rp, sat, out[i])


@_jit_entry
def plant_charts(x, u, rp, out):
    """The chart coordinates (:func:`_to_chart`) of states x (M, State.SIZE) in the charts of
    the inputs' pairs u[:, 7], into out (M, Chart.SIZE)."""
    for i in range(x.shape[0]):
        _to_chart(x[i], int(u[i, 7]), rp, out[i])


@_jit_entry
def chart_states(y, pairs, rp, out):
    """The chart-free states (:func:`_from_chart`) of chart coordinates y (M, Chart.SIZE) in the
    charts of pairs (M,) int, into out (M, State.SIZE)."""
    for i in range(y.shape[0]):
        _from_chart(y[i], pairs[i], rp, out[i])


@_jit_entry
def plant_derivatives(kind, x, u, pp, rp, out):
    """:func:`_derivative` at the states x (M, State.SIZE), taken into the charts of the inputs
    u (M, 8), with plant packs pp (M, .), into out (M, Chart.SIZE)."""
    y = np.empty(CHART_SIZE)
    for i in range(x.shape[0]):
        _to_chart(x[i], int(u[i, 7]), rp, y)
        _derivative(kind, y, u[i], pp[i], rp, out[i])


@_jit_entry
def plant_steps(kind, x, u, pp, rp, h, substeps, out):
    """x (M, State.SIZE) advanced by ``substeps`` RK4 steps of length h each (:func:`_rk4`)
    into out."""
    n = x.shape[1]
    kd, acc, y = np.empty((4, CHART_SIZE)), np.empty(CHART_SIZE), np.empty(CHART_SIZE)
    for i in range(x.shape[0]):
        for j in range(n):
            out[i, j] = x[i, j]
        for _ in range(substeps):
            _rk4(kind, out[i], u[i], pp[i], rp, h, kd, acc, y)


@_jit_entry
def pair_kappa_samples(u, speed, rp, cp, kappa, pair):
    """The controller's steering pair (:func:`_choose_pair`, with its hysteresis, sample after
    sample) and kappa of delta in that pair's chart along a sampled motion: directions u (N, 3),
    speeds (N,), into kappa (N,) and pair (N,) int."""
    previous = -1
    none = np.zeros(4)
    for k in range(u.shape[0]):
        p = _choose_pair(u[k, 0], u[k, 1], u[k, 2], speed[k], previous, none, False, rp, cp)
        kappa[k] = _chart_kappa(u[k, 0], u[k, 1], u[k, 2], speed[k], p, rp)
        pair[k] = p
        previous = p


@_jit_entry
def run_chunk(k0, k1, dt, substeps, threshold, table_xi, table_xd, table_xdd, table_steer,
              groups, last_step, state, pairs, kind, plant_params, saturate, rp_ctl, rp_limits,
              rp_plant, cp, alive, max_err, sq_err, max_kap, n_live, singular, diverged_at,
              clip_count, rec, pending):
    """Control steps k0 <= k < k1 for every run (the loop of simulate_batch).

    At each step the law's command (:func:`_command`) is held while the plant is integrated over
    the period by ``substeps`` RK4 steps (:func:`_rk4`). table_*: (G, k1 - k0, .) reference
    samples of the chunk; groups (M,) reference per run; last_step (M,) int; state (M,
    State.SIZE) updated in place, as are the pairs of the last commands (M,) int (-1: none) and
    the accumulators (M,) / (M, 3); plant_params (M, PlantPack.SIZE); robots packed: the
    controller's, the one whose limits the plant applies, the one the plant integrates. rec
    (M, K, Rec.SIZE): the time series of every run (one row per control step, see _record), or
    (0, 0, Rec.SIZE) for none; pending (M,) bool: a run whose state went non-finite at the end
    of the previous chunk still owes the row of its frozen state.
    Returns the number of runs still moving (or owing a row) after the chunk.
    """
    m, n = state.shape[0], state.shape[1]
    cmd = np.empty(CMD_SIZE)
    mat, vec = np.empty((3, 3)), np.empty(10)
    u = np.empty(8)
    x = np.empty(n)
    xt = np.empty(n)
    acc, y = np.empty(CHART_SIZE), np.empty(CHART_SIZE)
    kd = np.empty((4, CHART_SIZE))
    h = dt / substeps
    moving_after = 0
    recording = rec.shape[0] > 0
    owing = 0
    for r in range(m):
        gi = groups[r]
        if pending[r]:
            pending[r] = False
            _command(state[r], table_xi[gi, 0], table_xd[gi, 0], table_xdd[gi, 0], table_steer[gi, 0],
                     pairs[r], rp_ctl, cp, mat, vec, cmd)
            _record(rec[r], k0, state[r], table_xi[gi, 0], cmd)
        if not alive[r]:
            continue
        pp = plant_params[r]
        for j in range(n):
            x[j] = state[r, j]
        for k in range(k0, k1):
            if k > last_step[r] or not alive[r]:
                break
            i = k - k0
            t = k * dt
            _command(x, table_xi[gi, i], table_xd[gi, i], table_xdd[gi, i], table_steer[gi, i],
                     pairs[r], rp_ctl, cp, mat, vec, cmd)
            pairs[r] = int(cmd[Cmd.PAIR])
            if recording:
                _record(rec[r], k, x, table_xi[gi, i], cmd)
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
            _inputs(kind, cmd, rp_limits, saturate, u)
            for j in range(n):
                xt[j] = x[j]
            for _ in range(substeps):
                _rk4(kind, xt, u, pp, rp_plant, h, kd, acc, y)
            finite = True
            for j in range(n):
                if not math.isfinite(xt[j]):
                    finite = False
            if not finite:
                diverged_at[r] = t + dt
                alive[r] = False
                if recording:
                    # the frozen state is recorded once more, at the next step
                    if i + 1 < k1 - k0:
                        _command(x, table_xi[gi, i + 1], table_xd[gi, i + 1], table_xdd[gi, i + 1],
                                 table_steer[gi, i + 1], pairs[r], rp_ctl, cp, mat, vec, cmd)
                        _record(rec[r], k + 1, x, table_xi[gi, i + 1], cmd)
                    else:
                        pending[r] = True
                        owing += 1
                break
            for j in range(n):
                x[j] = xt[j]
        for j in range(n):
            state[r, j] = x[j]
        if alive[r] and k1 <= last_step[r]:
            moving_after += 1
    return moving_after + owing


@_jit
def _record(rec, k, x, xr, cmd):
    """Step k of a run's time series: rec[k] laid out as fieldplan.controller.layouts.Rec."""
    for j in range(7):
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
    rec[k, Rec.PAIR] = cmd[Cmd.PAIR]
    rec[k, Rec.ETA] = cmd[Cmd.ETA]


def _key_cache_by_sources():
    """Key every cached kernel by the sources it compiles in, not only by its own code.

    numba finds a cached kernel by the kernel's own bytecode; a change to a formula of
    fieldplan.controller.equations, a layout or an angle wrap would not be seen and a stale kernel would
    be loaded. Each kernel's cache key therefore also holds a digest of those files.
    """
    import hashlib
    import pathlib
    from . import layouts
    digest = hashlib.sha256()
    for module in (eq, layouts, angles):
        digest.update(pathlib.Path(module.__file__).read_bytes())
    stamp = digest.hexdigest()
    for obj in list(globals().values()):
        cache = getattr(obj, "_cache", None)
        key = getattr(cache, "_index_key", None)
        if key is not None:
            cache._index_key = lambda sig, codegen, _key=key: _key(sig, codegen) + (stamp,)


_key_cache_by_sources()
