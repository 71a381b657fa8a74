"""kappa(delta) in closed form, compiled (docs/model.md, section 5): of the paper's delta from
the wheel angles of wheels 1 and 2 (:func:`kappa_samples`), of any 3x3 matrix from its columns
(:func:`kappa_columns`), of delta in a steering pair's chart, and the pair the controller that
chooses its pair takes (:func:`choose_pair`, :func:`pair_kappa_samples`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from fieldplan import angles
from fieldplan.jit import key_by_sources

from . import equations as eq
from . import kernel_base, layouts
from .kernel_base import (N_PAIRS, PAIR_WHEELS, chart, chart_of_axes, cos_sin, cos_sin_taylor, cross3, dot3,
                          jit, jit_alloc, jit_entry, jit_inline, pair_sigma_terms, twist_dot, wheel_axis_at)
from .layouts import ControllerPack as CP, RobotPack as RP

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
_PI_LO = 1.2246467991473532e-16          # pi - float(pi), for the reduction mod pi


@jit_inline
def _cos_third_acos(a):
    """cos(acos(a) / 3) for a in [-1, 1], by :data:`_COS_THIRD_ACOS` (Clenshaw)."""
    u = 2.0 * math.sqrt(0.5 * (1.0 + a)) - 1.0
    b1, b2 = 0.0, 0.0
    for k in range(_COS_THIRD_ACOS.shape[0] - 1, 0, -1):
        b1, b2 = 2.0 * u * b1 - b2 + _COS_THIRD_ACOS[k], b1
    return u * b1 - b2 + _COS_THIRD_ACOS[0]


@jit_inline
def _cos_sin_mod_pi(b):
    """(cos, sin) of ``b`` up to a common sign (that of b reduced mod pi to [-pi/2, pi/2]), by
    polynomials of the half angle: no library call, so that a loop of them compiles to SIMD
    instructions. kappa does not change when both of a wheel's cos and sin change sign."""
    k = math.floor(b * (1.0 / math.pi) + 0.5)
    ch, sh = cos_sin_taylor(0.5 * ((b - k * math.pi) - k * _PI_LO))
    return (ch - sh) * (ch + sh), 2.0 * sh * ch


@jit_inline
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


@jit_inline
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


@jit_inline
def kappa_columns(a, b, c):
    """kappa of the 3x3 matrix with columns a, b, c (3-tuples) by :func:`_kappa_pqd`: the 2x2
    minors are the components of the columns' pairwise cross products."""
    ab, bc, ca = cross3(a, b), cross3(b, c), cross3(c, a)
    p = dot3(a, a) + dot3(b, b) + dot3(c, c)
    q = dot3(ab, ab) + dot3(bc, bc) + dot3(ca, ca)
    return _kappa_pqd(p, q, dot3(a, bc))


#: Relative margin of :func:`kappa_at_least`: its bounds decide only where they clear the
#: threshold by more than the rounding of the closed form (a few 1e-16), so that its answer
#: agrees with :func:`kappa_columns` computed in floating point.
_BOUND_MARGIN = 1.0 - 1e-9


@jit_inline
def _norm_bounds(a, b, c):
    """What the squared norms of the columns a, b, c bound (:func:`kappa_at_least`):
    (lambda_1 >= max(p / 3, the largest), lambda_3 <= the smallest)."""
    na, nb, nc = dot3(a, a), dot3(b, b), dot3(c, c)
    return max((na + nb + nc) * (1.0 / 3.0), na, nb, nc), min(na, nb, nc)


@jit_inline
def kappa_at_least(a, b, c, t2):
    """True where the kappa of the 3x3 matrix A with columns a, b, c (3-tuples) is surely at
    least sqrt(t2), decided from bounds without the cubic of :func:`_kappa_pqd` (False: not
    sure). With lambda_1 >= lambda_2 >= lambda_3 the eigenvalues of A^T A, p, q, d as there and
    m the largest squared 2x2 minor (docs/model.md, section 9):

    - lambda_1 >= p / 3 and lambda_1 >= ||a||^2 (a diagonal entry of A^T A), likewise b, c;
    - lambda_3 <= ||a||^2 (likewise b, c), lambda_3 <= 3 d^2 / q (q <= 3 lambda_1 lambda_2) and
      lambda_3 <= d^2 / m (sigma_1 sigma_2 >= |a x b|, the area two columns span);

    so kappa^2 = lambda_1 / lambda_3 >= the ratio of the two. Division-free: kappa^2 >= t2 is
    sure where lambda_1's bound times the margin reaches t2 times any one of lambda_3's. The
    columns' norms alone (no cross product) decide most cases, so they are tried first.
    A singular A (d = 0) with t2 finite is sure (its kappa is inf)."""
    low1, high3 = _norm_bounds(a, b, c)
    low1 *= _BOUND_MARGIN
    if low1 >= t2 * high3:
        return True
    ab, bc, ca = cross3(a, b), cross3(b, c), cross3(c, a)
    mab, mbc, mca = dot3(ab, ab), dot3(bc, bc), dot3(ca, ca)
    d = dot3(a, bc)
    r = d * d
    return low1 * (mab + mbc + mca) >= 3.0 * t2 * r or low1 * max(mab, mbc, mca) >= t2 * r


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def kappa_samples(b1, b2, eta, rp, out):
    """kappa (:func:`_kappa`) of samples b1, b2, eta (N,) into out (N,): what fieldplan.controller.kappa
    computes. The loop compiles to SIMD instructions, with fused multiply-adds allowed (the
    closed loop's kappa may differ from it in the last bits)."""
    for i in range(b1.shape[0]):
        c1, s1 = _cos_sin_mod_pi(b1[i])
        c2, s2 = _cos_sin_mod_pi(b2[i])
        out[i] = _kappa(c1, s1, c2, s2, eta[i], rp)

@jit_inline
def _delta_columns(sig, ni, nj, sigma, speed):
    """The columns of delta_p up to the rotation (which keeps kappa) for the motion of that
    speed: Sigma_p, N_i eta, N_j eta with eta = speed / sigma (three 3-tuples), and whether the
    chart is regular (sigma != 0; else eta is 0)."""
    regular = sigma * sigma > eq.SIGMA_SINGULAR_TOL2
    eta = speed / sigma if regular else 0.0
    return sig, (ni[0] * eta, ni[1] * eta, ni[2] * eta), (nj[0] * eta, nj[1] * eta, nj[2] * eta), regular


@jit_inline
def columns_kappa(sig, ni, nj, sigma, speed):
    """kappa of delta_p (:func:`_delta_columns`) for the motion of that speed; inf where the
    chart is singular (sigma = 0)."""
    if not sigma * sigma > eq.SIGMA_SINGULAR_TOL2:
        return math.inf
    a, b, c, _ = _delta_columns(sig, ni, nj, sigma, speed)
    return kappa_columns(a, b, c)


@jit_inline
def chart_kappa(u0, u1, u2, speed, pair, rp):
    """kappa of delta in the pair's chart for the motion speed * u; inf where the chart is
    singular."""
    _, _, _, _, sig, ni, nj, sigma = chart(u0, u1, u2, pair, rp)
    return columns_kappa(sig, ni, nj, sigma, speed)


@jit_inline
def _target_kappa(target, speed, pair, rp):
    """kappa of delta in the pair's chart with the wheels at the angles ``target`` (4,) (where
    the law steers them at low speed), for a motion of that speed."""
    i, j = PAIR_WHEELS[pair, 0], PAIR_WHEELS[pair, 1]
    ci, si = cos_sin(target[i])
    cj, sj = cos_sin(target[j])
    sig, ni, nj = pair_sigma_terms(ci, si, rp[RP.XY + 2 * i], rp[RP.XY + 2 * i + 1],
                                    cj, sj, rp[RP.XY + 2 * j], rp[RP.XY + 2 * j + 1])
    sigma = math.sqrt(twist_dot(sig, sig, rp[RP.RHO2]))
    return columns_kappa(sig, ni, nj, sigma, speed)


@jit_inline
def _pair_score(u0, u1, u2, axes, at, pair, target, aiming, rp):
    """How well the pair's chart serves: kappa at the state (the four wheels' axes ``axes``,
    :func:`wheel_axes`), and while the law steers the wheels to ``target`` (``aiming``) the
    larger of that and kappa at the target (a pair singular where the wheels are going cannot
    take them there)."""
    ci, si, cj, sj = pair_axes(axes, pair)
    _, _, _, _, sig, ni, nj, sigma = chart_of_axes(u0, u1, u2, ci, si, cj, sj, pair, rp)
    k = columns_kappa(sig, ni, nj, sigma, at)
    if aiming:
        k = max(k, _target_kappa(target, at, pair, rp))
    return k


@jit_inline
def wheel_axes(u0, u1, u2, rp):
    """The four wheels' axes (cos, sin) for the twist direction, as 8 floats."""
    c0, s0 = wheel_axis_at(u0, u1, u2, 0, rp)
    c1, s1 = wheel_axis_at(u0, u1, u2, 1, rp)
    c2, s2 = wheel_axis_at(u0, u1, u2, 2, rp)
    c3, s3 = wheel_axis_at(u0, u1, u2, 3, rp)
    return (c0, s0, c1, s1, c2, s2, c3, s3)


@jit_inline
def pair_axes(axes, pair):
    """The axes (ci, si, cj, sj) of the pair's two wheels among the four of :func:`wheel_axes`."""
    i, j = PAIR_WHEELS[pair, 0], PAIR_WHEELS[pair, 1]
    return axes[2 * i], axes[2 * i + 1], axes[2 * j], axes[2 * j + 1]


@jit_inline
def compared_speed(speed, cp):
    """The speed (m/s) at which :func:`choose_pair` compares the pairs: the motion's, or the
    engagement speed (at least CHART_MIN_SPEED) when slower, so that a choice exists at rest."""
    return max(abs(speed), cp[CP.ENGAGEMENT], CHART_MIN_SPEED)


@jit_inline
def score_is_kappa(score, speed, cp):
    """Whether :func:`choose_pair`'s score is kappa of its pair's chart at the motion of this
    speed: scored (>= 0) at that very speed (not raised to :func:`compared_speed`). Where the
    law also steers towards a target the score is not kappa alone: the caller checks that."""
    return score >= 0.0 and compared_speed(speed, cp) == abs(speed)


@jit_inline
def _scaled_columns(u0, u1, u2, axes, at, pair, rp):
    """:func:`_delta_columns` of the pair's chart at the state (the four wheels' axes ``axes``,
    :func:`wheel_axes`) for a motion of speed ``at``."""
    ci, si, cj, sj = pair_axes(axes, pair)
    _, _, _, _, sig, ni, nj, sigma = chart_of_axes(u0, u1, u2, ci, si, cj, sj, pair, rp)
    return _delta_columns(sig, ni, nj, sigma, at)


@jit_inline
def _column_bound2(a, b, c):
    """A lower bound of kappa^2 of the matrix with columns a, b, c from their norms alone
    (:func:`kappa_at_least`'s first test): max(p / 3, the largest squared norm) over the
    smallest squared norm (inf where a column vanishes)."""
    low1, high3 = _norm_bounds(a, b, c)
    return low1 / high3 if high3 > 0.0 else math.inf


@jit_inline
def choose_pair(u0, u1, u2, speed, previous, target, aiming, rp, cp):
    """The steering pair of the law at the motion speed * u: the controller's fixed pair, or the
    best-conditioned one (docs/model.md, section 9), kept while its score is within the
    hysteresis ratio of the best (:func:`_pair_score`: at low speed also where the wheels are
    steered to). Pairs are compared at :func:`compared_speed`; previous < 0: none yet.

    Returns (pair, score): the pair's score (kappa at the compared speed, inf where singular),
    or -1.0 for a fixed pair (not scored).

    The previous pair is kept without scoring the others exactly where each of them is surely
    at least its score over the ratio (:func:`kappa_at_least`; a singular chart is): the same
    choice as scoring all six, at a fraction of the cost.
    """
    mode = int(cp[CP.PAIR_MODE])
    if mode >= 0:
        return mode, -1.0
    return choose_of_axes(u0, u1, u2, wheel_axes(u0, u1, u2, rp), speed, previous, target, aiming, rp, cp)


@jit_inline
def choose_of_axes(u0, u1, u2, axes, speed, previous, target, aiming, rp, cp):
    """:func:`choose_pair` of a controller that chooses its pair, with the four wheels' axes
    ``axes`` (:func:`wheel_axes`) at hand: each wheel's found once, for all six pairs (and for
    the law's chart of the pair chosen)."""
    at = compared_speed(speed, cp)
    if previous >= 0:
        # the others' bounds first: they do not wait for the previous pair's score
        bound2 = math.inf
        for p in range(N_PAIRS):
            if p != previous:
                a, b, c, regular = _scaled_columns(u0, u1, u2, axes, at, p, rp)
                if regular:
                    bound2 = min(bound2, _column_bound2(a, b, c))
        k_prev = _pair_score(u0, u1, u2, axes, at, previous, target, aiming, rp)
        t = k_prev / cp[CP.HYSTERESIS]
        if t < math.inf:
            t2 = t * t
            if bound2 * _BOUND_MARGIN >= t2:
                return previous, k_prev
            kept = True
            for p in range(N_PAIRS):
                if p != previous:
                    a, b, c, regular = _scaled_columns(u0, u1, u2, axes, at, p, rp)
                    if regular and not kappa_at_least(a, b, c, t2):
                        kept = False
                        break
            if kept:
                return previous, k_prev
    best, k_best, k_prev = 0, math.inf, math.inf
    for p in range(N_PAIRS):
        k = _pair_score(u0, u1, u2, axes, at, p, target, aiming, rp)
        if p == previous:
            k_prev = k
        if k < k_best:
            best, k_best = p, k
    if previous < 0 or previous == best:
        return best, k_best
    return (previous, k_prev) if k_prev <= cp[CP.HYSTERESIS] * k_best else (best, k_best)


@jit_alloc
def pair_kappa_samples(u, speed, rp, cp, kappa, pair):
    """The controller's steering pair (:func:`choose_pair`, with its hysteresis, sample after
    sample) and kappa of delta in that pair's chart along a sampled motion: directions u (N, 3),
    speeds (N,), into kappa (N,) and pair (N,) int."""
    pair_kappa_rows(u, speed, rp, cp, kappa, pair, np.zeros(4))


@jit
def pair_kappa_rows(u, speed, rp, cp, kappa, pair, none):
    """:func:`pair_kappa_samples` with the wheel angles of no target, none (4,)."""
    previous = -1
    for k in range(u.shape[0]):
        p, k_p = choose_pair(u[k, 0], u[k, 1], u[k, 2], speed[k], previous, none, False, rp, cp)
        # the choice's score is this kappa where the compared speed is the sample's
        kappa[k] = k_p if score_is_kappa(k_p, speed[k], cp) else chart_kappa(u[k, 0], u[k, 1], u[k, 2],
                                                                          speed[k], p, rp)
        pair[k] = p
        previous = p


@jit_entry
def chart_kappa_samples(u, speed, pair, rp, kappa):
    """kappa of delta in given pairs' charts (:func:`chart_kappa`) along a sampled motion:
    directions u (N, 3), speeds (N,), pairs (N,) int, into kappa (N,)."""
    for k in range(u.shape[0]):
        kappa[k] = chart_kappa(u[k, 0], u[k, 1], u[k, 2], speed[k], pair[k], rp)



key_by_sources(globals(), (eq, layouts, angles, kernel_base))
