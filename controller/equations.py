"""The model's formulas, each written once, for arrays and for the compiled closed loop alike.

Every function here is plain arithmetic in the part of numpy that numba compiles. Called with
arrays it broadcasts: :mod:`fieldplan.controller.kinematics`, :mod:`fieldplan.controller.dynamics` and
:mod:`fieldplan.controller.decoupling` build the public array API on it. the kernel modules (:mod:`fieldplan.controller.kernel_base`)
compiles the same functions with numba for scalars and inlines them into the control law, the
plants and the closed loop. So a formula changed here changes both, and there is no second copy
to keep in step (docs/model.md, section 8).

Arguments and results are tuples of components, not stacked arrays, so that one body serves
arrays and scalars; a branch is a :func:`where` with safe operands (no division by zero is
evaluated). Each function is registered with numba (``register_jitable``): called from Python it
is the plain function, referenced from compiled code it is compiled and inlined there. Angles in
rad, lengths in m; ``rp`` is a robot packed as :class:`fieldplan.controller.layouts.RobotPack`
(:func:`fieldplan.controller.dynamics.pack_robot`).
"""

from __future__ import annotations

import math

import numpy as np
from numba.extending import overload, register_jitable

from fieldplan.angles import wrap_mpi2_pi2_upper, wrap_mpi_pi_upper

from .layouts import RobotPack as RP

_formula = register_jitable
# the angle wraps of fieldplan.angles, compiled where a formula uses them
for _f in (wrap_mpi2_pi2_upper, wrap_mpi_pi_upper):
    _formula(_f)


def where(cond, a, b):
    """``a`` where ``cond``, else ``b``: numpy.where on arrays; a plain choice in compiled code
    (numba's own numpy.where would make a 0-d array of two scalars)."""
    return np.where(cond, a, b)


@overload(where)
def _where_compiled(cond, a, b):
    return lambda cond, a, b: a if cond else b

def norm2(x, y):
    """|(x, y)|: numpy.hypot on arrays; in compiled code sqrt(x^2 + y^2), within an ulp of it and
    four times faster, with hypot only where the squares would underflow or overflow."""
    return np.hypot(x, y)


@overload(norm2)
def _norm2_compiled(x, y):
    def impl(x, y):
        n = np.sqrt(x * x + y * y)
        return n if 1e-150 < n < 1e150 else np.hypot(x, y)
    return impl


#: |Sigma|^2 below this (m^2) is the crab singularity of a steering pair's chart (for the
#: paper's, beta_1 = beta_2 = +-pi/2), where the pair's angles no longer determine a motion
#: (docs/model.md, sections 5 and 9): the one tolerance of that singularity, in every chart,
#: metric and module.
SIGMA_SINGULAR_TOL2 = 1e-24


@_formula
def cos_sin(angle):
    """(cos, sin) of ``angle`` from one tan of the half angle (one transcendental call, not two)."""
    t = np.tan(0.5 * angle)
    t2 = t * t
    inv = 1.0 / (1.0 + t2)
    return (1.0 - t2) * inv, 2.0 * t * inv


#: Taylor coefficients of sin(h) / h and cos(h) in h^2, to h^16 and h^18: their remainders are
#: below 1e-19 on |h| <= pi/4.
SIN_TAYLOR = np.array([(-1.0) ** k / math.factorial(2 * k + 1) for k in range(9)])
COS_TAYLOR = np.array([(-1.0) ** k / math.factorial(2 * k) for k in range(10)])


#: |h| up to which :func:`cos_sin_taylor` with ``short`` keeps the polynomials to h^7 and h^8:
#: the remainders h^9 / 9! and h^10 / 10! are then below 1e-19 of sin h and cos h.
SHORT_TAYLOR = 1.0 / 32.0


@_formula
def cos_sin_taylor(h, short=False):
    """(cos, sin) of ``h`` for |h| <= pi/4 by the polynomials of :data:`SIN_TAYLOR` and
    :data:`COS_TAYLOR` (Horner; ``short``: for |h| <= :data:`SHORT_TAYLOR`, their terms to h^7
    and h^8): within an ulp or two, and no library call, so that a loop of them compiles to
    SIMD instructions and a small turn costs a few multiply-adds."""
    h2 = h * h
    ns, nc = (3, 4) if short else (8, 9)
    sh = SIN_TAYLOR[ns]
    for j in range(ns - 1, -1, -1):
        sh = sh * h2 + SIN_TAYLOR[j]
    ch = COS_TAYLOR[nc]
    for j in range(nc - 1, -1, -1):
        ch = ch * h2 + COS_TAYLOR[j]
    return ch, sh * h


@_formula
def safe_ratio(num, den):
    """num / den where den > 0, else 0 (den >= 0)."""
    ok = den > 0.0
    return where(ok, num / where(ok, den, 1.0), 0.0)


@_formula
def cross3(a, b):
    """a x b of two 3-tuples."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@_formula
def pair_sigma_terms(ci, si, xi, yi, cj, sj, xj, yj):
    """Sigma_p and its Jacobian columns N_i, N_j in the chart of the steering pair p = (i, j)
    (docs/model.md, section 9): wheel i at (xi, yi) steered to beta_i (cos ci, sin si), wheel j
    likewise.

    Wheel k rolls without side slip when n_k . v = 0 for the body twist v, with
    n_k = (-sin beta_k, cos beta_k, xk cos beta_k + yk sin beta_k) (its lateral velocity).
    The two constraints leave one direction, Sigma_p = n_j x n_i; N_i = n_j x dn_i/dbeta_i,
    N_j = dn_j/dbeta_j x n_i, dn_k/dbeta_k = (-cos beta_k, -sin beta_k,
    yk cos beta_k - xk sin beta_k). For the paper's pair (wheels 1, 2) this is Sigma, N1, N2 of
    (12) (:func:`sigma_terms`). Returns three 3-tuples, components in (m, m, 1).
    """
    ni = (-si, ci, xi * ci + yi * si)
    nj = (-sj, cj, xj * cj + yj * sj)
    di = (-ci, -si, yi * ci - xi * si)
    dj = (-cj, -sj, yj * cj - xj * sj)
    return cross3(nj, ni), cross3(nj, di), cross3(dj, ni)


@_formula
def sigma_terms(c1, s1, c2, s2, h, g):
    """Sigma and its Jacobian columns N1, N2 (Section 2, (12)) from cos, sin of beta_1, beta_2:
    the chart of the paper's pair (:func:`pair_sigma_terms` with wheel 1 at (-h, g), wheel 2 at
    (h, g); h = L/2, g = W/2).

    In closed form, with D = beta_1 - beta_2, S = beta_1 + beta_2 (docs/model.md, sections 2-3):
    Sigma = (g sin D - h (cos D + cos S), -h sin S, sin D),
    N1 = (h (sin S + sin D) + g cos D, -h cos S, cos D),
    N2 = (h (sin S - sin D) - g cos D, -h cos S, -cos D).
    Returns three 3-tuples (Sigma, N1, N2), components in (m, m, 1).
    """
    return pair_sigma_terms(c1, s1, -h, g, c2, s2, h, g)


@_formula
def twist_dot(a, b, rho2):
    """a . b of two body twists (3-tuples) in the metric diag(1, 1, rho2), rho2 = h^2 + g^2 the
    mean squared distance of the wheels from the body's centre: |v|^2 is the mean squared speed
    of the four wheel centres (m^2/s^2 for a twist in m/s, m/s, rad/s)."""
    return a[0] * b[0] + a[1] * b[1] + rho2 * a[2] * b[2]


@_formula
def wheel_velocity(v0, v1, v2, x, y):
    """Velocity (vx, vy) of the point (x, y) of the body moving with twist (v0, v1, v2)
    (vehicle frame): v0 - v2 y, v1 + v2 x."""
    return v0 - v2 * y, v1 + v2 * x


@_formula
def body_to_field(c, s, vx, vy):
    """R_theta^T (vx, vy): a vehicle-frame vector in the field frame, with c, s of theta."""
    return c * vx - s * vy, s * vx + c * vy


@_formula
def field_to_body(c, s, vx, vy):
    """R_theta (vx, vy): a field-frame vector in the vehicle frame, with c, s of theta."""
    return c * vx + s * vy, -s * vx + c * vy


@_formula
def wheel_axis(c, s):
    """A wheel direction (cos, sin) folded to an angle in (-pi/2, pi/2]: a wheel's direction
    is an axis, so (c, s) and (-c, -s) are the same setting."""
    k = 1.0 - 2.0 * ((c < 0.0) | ((c == 0.0) & (s < 0.0)))
    return c * k, s * k


@_formula
def wheel_direction(vx, vy):
    """The unit direction (cos, sin) of a wheel centre's velocity, (1, 0) where it is zero (the
    wheel sits on the ICR and its angle is free)."""
    n = norm2(vx, vy)
    ok = n > 0.0
    n = where(ok, n, 1.0)
    return where(ok, vx / n, 1.0), where(ok, vy / n, 0.0)


@_formula
def wheel_angle(vx, vy):
    """The steering angle (rad, in (-pi/2, pi/2]) that aligns a wheel with its velocity (vx, vy),
    the geometric form of (1)-(2): every wheel normal passes through the ICR."""
    return wrap_mpi2_pi2_upper(np.arctan2(vy, vx))


@_formula
def wheel_setting(vx, vy):
    """A wheel aligned with its centre's velocity (vx, vy): the angle of :func:`wheel_angle`
    (rad, in (-pi/2, pi/2]), its cos and sin, and the speed along the wheel's direction
    u . v (negative rolling backwards), from one arctan2 and one square root (no wrap, cos or
    sin). The direction is flipped (k = -1) where vx < 0, or vx = 0 and vy < 0. At zero
    velocity: 0, (1, 0), 0."""
    k = 1.0 - 2.0 * ((vx < 0.0) | ((vx == 0.0) & (vy < 0.0)))
    n = norm2(vx, vy)
    ok = n > 0.0
    inv = k / where(ok, n, 1.0)
    return np.arctan2(k * vy, k * vx) + 0.0, where(ok, vx * inv, 1.0), where(ok, vy * inv, 0.0), k * n


@_formula
def icr_wheel_distance(sig, rp):
    """Distance (m) from the ICR of the twist direction ``sig`` (3-tuple) to the nearest wheel
    centre: min_i |v_i| / |sig_2|, a wheel's speed over the yaw rate (finite where the ICR
    itself is far); inf for a pure translation (sig_2 = 0)."""
    xy = RP.XY
    vx, vy = wheel_velocity(sig[0], sig[1], sig[2], rp[xy], rp[xy + 1])
    best = norm2(vx, vy)
    for k in (1, 2, 3):
        vx, vy = wheel_velocity(sig[0], sig[1], sig[2], rp[xy + 2 * k], rp[xy + 2 * k + 1])
        n = norm2(vx, vy)
        best = where(n < best, n, best)
    turning = sig[2] != 0.0
    return where(turning, best / where(turning, np.abs(sig[2]), 1.0), np.inf)


@_formula
def steering_rate(vx, vy, dvx, dvy):
    """d beta / dt of a wheel whose velocity (vx, vy) changes at (dvx, dvy):
    (vx dvy - vy dvx) / |v|^2; +-inf where the wheel sits on the ICR (|v| = 0) and the ICR moves
    relative to it, 0 where it does not."""
    num = vx * dvy - vy * dvx
    den = vx * vx + vy * vy
    ok = den > 0.0
    return where(ok, num / where(ok, den, 1.0),
                    where(num == 0.0, 0.0, np.copysign(np.inf, num)))


@_formula
def _wheel_drive(c, s, x, y, sig0, sig1, sig2, w, ms0, ms1, ms2):
    """One wheel's row of J1 Sigma (4) and its share of Sigma^T E J_phi E^T."""
    j3 = x * s - y * c
    js = c * sig0 + s * sig1 + j3 * sig2
    return js, ms0 + w * c * js, ms1 + w * s * js, ms2 + w * j3 * js


@_formula
def drive_terms(sig, rp):
    """The terms of (10)-(13) for the body twist direction ``sig`` (docs/model.md, section 4).

    sig: Sigma (3-tuple), or any twist the robot moves with per unit of its speed variable.
    Each wheel's direction is its own velocity's, folded (every wheel rolls along its velocity;
    a wheel on the ICR, whose velocity is zero, contributes nothing); no angle is formed, and no
    chart of steering angles is needed. Returns (j1sig, ms, h1): j1sig the four rows of J1 Sigma
    (m per unit eta; the wheel speeds times r over eta), ms = Sigma^T (M + E J_phi E^T)
    (3-tuple), h1 = ms . Sigma of (11). The drive gains Sigma^T E of (10) are j1sig / r.
    """
    sig0, sig1, sig2 = sig
    r = rp[RP.R]
    w = rp[RP.IW] / (r * r)
    m = RP.M
    ms0 = sig0 * rp[m] + sig1 * rp[m + 3] + sig2 * rp[m + 6]
    ms1 = sig0 * rp[m + 1] + sig1 * rp[m + 4] + sig2 * rp[m + 7]
    ms2 = sig0 * rp[m + 2] + sig1 * rp[m + 5] + sig2 * rp[m + 8]
    xy = RP.XY
    vx, vy = wheel_velocity(sig0, sig1, sig2, rp[xy], rp[xy + 1])
    dx, dy = wheel_direction(vx, vy)
    ca, sa = wheel_axis(dx, dy)
    ja, ms0, ms1, ms2 = _wheel_drive(ca, sa, rp[xy], rp[xy + 1], sig0, sig1, sig2, w, ms0, ms1, ms2)
    vx, vy = wheel_velocity(sig0, sig1, sig2, rp[xy + 2], rp[xy + 3])
    dx, dy = wheel_direction(vx, vy)
    cb, sb = wheel_axis(dx, dy)
    jb, ms0, ms1, ms2 = _wheel_drive(cb, sb, rp[xy + 2], rp[xy + 3], sig0, sig1, sig2, w, ms0, ms1, ms2)
    vx, vy = wheel_velocity(sig0, sig1, sig2, rp[xy + 4], rp[xy + 5])
    dx, dy = wheel_direction(vx, vy)
    cc, sc = wheel_axis(dx, dy)
    jc, ms0, ms1, ms2 = _wheel_drive(cc, sc, rp[xy + 4], rp[xy + 5], sig0, sig1, sig2, w, ms0, ms1, ms2)
    vx, vy = wheel_velocity(sig0, sig1, sig2, rp[xy + 6], rp[xy + 7])
    dx, dy = wheel_direction(vx, vy)
    cd, sd = wheel_axis(dx, dy)
    jd, ms0, ms1, ms2 = _wheel_drive(cd, sd, rp[xy + 6], rp[xy + 7], sig0, sig1, sig2, w, ms0, ms1, ms2)
    return (ja, jb, jc, jd), (ms0, ms1, ms2), ms0 * sig0 + ms1 * sig1 + ms2 * sig2


@_formula
def dot3(a, b):
    """a . b of two 3-tuples."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@_formula
def distribute(g0, g1, g2, g3, total):
    """Wheel torques of least maximum magnitude with sum_i g_i tau_i = total (docs/model.md,
    section 4.5): tau_i = total sign(g_i) / sum_j |g_j|, all 0 where no wheel can drive."""
    scale = safe_ratio(total, np.abs(g0) + np.abs(g1) + np.abs(g2) + np.abs(g3))
    return np.sign(g0) * scale, np.sign(g1) * scale, np.sign(g2) * scale, np.sign(g3) * scale


@_formula
def drift_terms(c, s, sig, eta):
    """alpha(chi) of (15) in the field frame, its x and y components (the third is 0):
    alpha = -(dR^T/dtheta) Sigma Sigma_3 eta^2 (docs/model.md, section 4.4); c, s of theta."""
    k = sig[2] * eta * eta
    return k * (s * sig[0] + c * sig[1]), k * (s * sig[1] - c * sig[0])


@_formula
def decoupling_columns(c, s, sig, n1, n2, eta):
    """delta(chi) = R_theta^T [Sigma, N1 eta, N2 eta] of (16) as its three columns (3-tuples),
    with c, s of theta."""
    f0, f1 = body_to_field(c, s, sig[0], sig[1])
    g0, g1 = body_to_field(c, s, n1[0], n1[1])
    h0, h1 = body_to_field(c, s, n2[0], n2[1])
    return (f0, f1, sig[2]), (g0 * eta, g1 * eta, n1[2] * eta), (h0 * eta, h1 * eta, n2[2] * eta)


@_formula
def eta_of_twist(sig, v0, v1, v2):
    """The mobility input that realises the body twist (v0, v1, v2) with Sigma:
    Sigma . v / |Sigma|^2, 0 at the crab singularity (|Sigma| = 0)."""
    norm2 = dot3(sig, sig)
    ok = norm2 > SIGMA_SINGULAR_TOL2
    return where(ok, (sig[0] * v0 + sig[1] * v1 + sig[2] * v2) / where(ok, norm2, 1.0), 0.0)
