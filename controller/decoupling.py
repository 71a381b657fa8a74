"""Decoupling matrix delta(chi) of (16), drift alpha(chi), and the condition number kappa.

xi_ddot = delta(chi) [nu, zeta]^T - alpha(chi) (equation (15)), with chi = (theta, beta_1,
beta_2, eta). Shapes: inputs (N,) or scalars; delta (N, 3, 3), alpha (N, 3).
"""

from __future__ import annotations

import numpy as np

from ._arrays import broadcast_samples
from .kinematics import cos_sin, sigma_raw
from .params import RobotParams

#: Samples per block in :func:`kappa`: keeps the temporaries in cache.
_KAPPA_BLOCK = 32768


def decoupling_matrix(theta, beta1, beta2, eta, robot: RobotParams) -> np.ndarray:
    """delta(chi) = R_theta^T [Sigma(beta), N(beta) eta] of (16), shape (N, 3, 3).

    Columns: d xi_ddot / d nu (= R^T Sigma), d xi_ddot / d zeta_1, d xi_ddot / d zeta_2.
    """
    th, b1, b2, et = broadcast_samples(theta=theta, beta1=beta1, beta2=beta2, eta=eta)
    sig, n1, n2 = sigma_raw(b1, b2, robot)
    local = np.stack([np.stack(sig, -1), np.stack(n1, -1) * et[..., None],
                      np.stack(n2, -1) * et[..., None]], axis=-1)
    return rotation_transpose(th) @ local


def drift(theta, beta1, beta2, eta, robot: RobotParams) -> np.ndarray:
    """alpha(chi) of (15), shape (N, 3), derived from d/dt (R_theta^T Sigma eta).

    d/dt(R^T Sigma eta) = R^T (Sigma eta_dot + N zeta eta) + (dR^T/dtheta) Sigma eta theta_dot,
    theta_dot = Sigma_3 eta, so alpha = -(dR^T/dtheta) Sigma Sigma_3 eta^2 (field frame). The
    printed (17) is this in the vehicle frame with the opposite sign and a sin for a cos
    (docs/model.md, section 4.4).
    """
    th, b1, b2, et = broadcast_samples(theta=theta, beta1=beta1, beta2=beta2, eta=eta)
    (s1, s2, s3), _, _ = sigma_raw(b1, b2, robot)
    c, s = np.cos(th), np.sin(th)
    k = s3 * et * et
    return np.stack([k * (s * s1 + c * s2), k * (s * s2 - c * s1), np.zeros_like(k)], axis=-1)


def rotation_transpose(theta: np.ndarray) -> np.ndarray:
    """R_theta^T (vehicle to field), shape (N, 3, 3)."""
    c, s = np.cos(theta), np.sin(theta)
    z, o = np.zeros_like(c), np.ones_like(c)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


def kappa(beta1, beta2, eta, robot: RobotParams) -> np.ndarray:
    """2-norm condition number of delta(chi) of (16), shape (N,); inf where delta is singular.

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
    b1, b2, et = broadcast_samples(beta1=beta1, beta2=beta2, eta=eta)
    shape = b1.shape
    b1, b2, et = (np.ravel(a) for a in (b1, b2, et))
    out = np.empty(b1.shape)
    for start in range(0, b1.size, _KAPPA_BLOCK):
        sl = slice(start, start + _KAPPA_BLOCK)
        out[sl] = _kappa_block(b1[sl], b2[sl], et[sl], robot)
    return out.reshape(shape)


def _kappa_block(b1, b2, eta, robot):
    """kappa for one block; the formulas of :func:`kappa`, written with in-place updates.

    p = |a1|^2 + eta^2 (L^2/2 + 2 (f^2 + cos^2 D)), |a1|^2 = sin^2 S e^2 + y1^2 + sin^2 D,
    y1 = cos S e - h;  q = eta^2 [L^2/2 (sin^2 D + y1^2) + eta^2 L^2 (cos^2 D + cos^2 S f^2)
    + 2 h^2 (4 cos^2 b1 cos^2 b2 + sin^2 S (1 + f^2))];  d = eta^2 L^2 cos b1 cos b2.
    Temporaries, not arithmetic, are most of the cost at this size, hence the style.
    """
    h, g = 0.5 * robot.wheelbase_m, 0.5 * robot.track_m
    L2 = robot.wheelbase_m ** 2
    c1, s1 = cos_sin(b1)
    c2, s2 = cos_sin(b2)
    cc = c1 * c2
    sp = s1 * s2
    sc = s1 * c2
    c1 *= s2                                      # c1 s2
    cS = cc - sp
    cD = sp
    cD += cc
    sS = sc + c1
    sD = sc
    sD -= c1
    e = g * sD
    e -= h * cD
    f = h * sD
    f += g * cD
    y1 = cS * e
    y1 -= h
    e2 = eta * eta
    sD *= sD                                      # sin^2 D
    cD *= cD                                      # cos^2 D
    f *= f
    sS *= sS
    y1 *= y1
    e *= e
    e *= sS
    e += y1
    e += sD                                       # |a1|^2
    p = f + cD
    p *= 2.0
    p += 0.5 * L2
    p *= e2
    p += e
    cS *= cS
    cS *= f
    cS += cD
    cS *= e2 * L2                                 # eta^2 L^2 (cos^2 D + cos^2 S f^2)
    sD += y1
    sD *= 0.5 * L2
    cS += sD
    f += 1.0
    f *= sS
    cc2 = cc * cc
    cc2 *= 4.0
    f += cc2
    f *= 2.0 * h * h
    cS += f
    q = cS
    q *= e2
    d = e2 * (L2 * cc)
    r = d * d
    # largest root of l^3 - p l^2 + q l - r (all roots real and >= 0)
    p3 = p * (1.0 / 3.0)
    m2 = p3 * p3
    m2 -= q * (1.0 / 3.0)
    np.maximum(m2, 0.0, out=m2)                   # -a/3 of the depressed cubic
    m = np.sqrt(m2)
    with np.errstate(divide="ignore", invalid="ignore"):
        arg = p3 * p3
        arg -= 0.5 * q
        arg *= p3
        arg += 0.5 * r
        m2 *= m
        arg /= m2
        np.clip(arg, -1.0, 1.0, out=arg)
        # cos(arccos(arg) / 3) through t = tan(arccos(arg) / 6): one vectorised tan
        t = np.arccos(arg)
        t *= 1.0 / 6.0
        np.tan(t, out=t)
        t *= t
        lam1 = 1.0 - t
        t += 1.0
        lam1 /= t
        lam1 *= 2.0
        lam1 *= m
        lam1 += p3
        np.maximum(lam1, p3, out=lam1)
        prod = r / lam1                            # lambda_2 lambda_3
        ssum = q - prod
        ssum /= lam1                               # lambda_2 + lambda_3
        disc = ssum * ssum
        disc -= 4.0 * prod
        np.maximum(disc, 0.0, out=disc)
        np.sqrt(disc, out=disc)
        disc += ssum
        disc *= 0.5                                # lambda_2
        np.sqrt(disc, out=disc)
        disc *= lam1
        np.abs(d, out=d)
        disc /= d
    disc[~(disc < np.inf)] = np.inf                # d == 0: singular
    return disc
