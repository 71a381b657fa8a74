"""Robustness of the feedback-linearized loop: inequality (20) and a certified kappa limit.

With the law of Section 2 applied to the uncertain plant (18), the closed loop (19) is the
nominal error dynamics z_dot = (A - BK) z driven through B by (P - I) v, P = delta Delta_g
delta^{-1}. ||P - I|| = ||delta (Delta_g - I) delta^{-1}|| <= kappa(delta) ||Delta_g - I||
(inequality (20)); a scalar part c I of Delta_g - I passes unamplified, so only the non-scalar
part counts (docs/model.md, section 7). By the small-gain theorem the loop stays stable while
kappa u gamma < 1, gamma the H-infinity norm of K (sI - (A - BK))^{-1} B.
"""

from __future__ import annotations

import numpy as np

from fieldplan import FieldplanError

from .decoupling import decoupling_matrix, kappa
from .params import RobotParams


class RobustnessError(FieldplanError):
    """Bad gains or uncertainty bound."""


def _gains(kp, kd):
    kp = np.broadcast_to(np.asarray(kp, dtype=float), (3,))
    kd = np.broadcast_to(np.asarray(kd, dtype=float), (3,))
    if not (np.all(np.isfinite(kp)) and np.all(np.isfinite(kd)) and np.all(kp > 0) and np.all(kd > 0)):
        raise RobustnessError(f"kp, kd: expected positive gains, got {kp}, {kd}")
    return kp, kd


def closed_loop_matrices(kp, kd):
    """A - BK (6, 6), B (6, 3) and K (3, 6) of (15) with K = [diag(kp), diag(kd)]."""
    kp, kd = _gains(kp, kd)
    a = np.block([[np.zeros((3, 3)), np.eye(3)], [np.zeros((3, 3)), np.zeros((3, 3))]])
    b = np.vstack([np.zeros((3, 3)), np.eye(3)])
    k = np.hstack([np.diag(kp), np.diag(kd)])
    return a - b @ k, b, k


def loop_gain_hinf(kp, kd) -> float:
    """gamma = sup_w sigma_max(K (jw I - (A - BK))^{-1} B), the loop gain of the small-gain test.

    The loop of (15) is three decoupled double integrators under PD control, so the transfer
    matrix is diagonal, T_i(s) = (kd_i s + kp_i) / (s^2 + kd_i s + kp_i), and gamma is the
    largest of their peaks. |T(jw)|^2 = (kp^2 + kd^2 x) / ((kp - x)^2 + kd^2 x) with x = w^2 has
    its one maximum on x > 0 where kd^2 x^2 + 2 kp^2 x - 2 kp^3 = 0, that is at
    x = 2 kp / (1 + sqrt(1 + 2 kd^2 / kp)) (written without the cancellation of the textbook
    root); so gamma is exact, with no frequency search.

    Parameters
    ----------
    kp, kd : float or array_like, shape (3,)
        Gains per axis (x, y, theta), 1/s^2 and 1/s.

    Returns
    -------
    float
        gamma.

    Raises
    ------
    RobustnessError
        If a gain is not positive and finite.

    Examples
    --------
    >>> round(loop_gain_hinf(4.0, 4.0) ** 2, 12)      # the peak at w^2 = 2: 48 / 36
    1.333333333333
    """
    kp, kd = _gains(kp, kd)
    x = 2.0 * kp / (1.0 + np.sqrt(1.0 + 2.0 * kd ** 2 / kp))
    return float(np.sqrt(np.max((kp ** 2 + kd ** 2 * x) / ((kp - x) ** 2 + kd ** 2 * x))))


def nonscalar_uncertainty(delta_g) -> float:
    """Largest non-scalar part of Delta_g - I: min over c of max_i |g_i - 1 - c|.

    A scalar part c I of Delta_g - I passes the loop unamplified (docs/model.md, section 7).

    Parameters
    ----------
    delta_g : array_like, shape (3,) or (M, 3)
        Multipliers (g1, g2, g3), one case or several (the worst is taken).

    Returns
    -------
    float
        The bound u.
    """
    g = np.atleast_2d(np.asarray(delta_g, dtype=float))
    return float(np.max((g.max(-1) - g.min(-1)) / 2.0))


def certified_kappa_limit(kp=4.0, kd=4.0, uncertainty=0.06) -> float:
    """kappa_cert = 1 / (gamma u): below it along a path the loop is stable for every Delta_g whose
    non-scalar relative error is at most ``uncertainty``.

    Sufficient, not necessary.

    Parameters
    ----------
    kp, kd : float or array_like, shape (3,), optional
        Gains per axis, 1/s^2 and 1/s (default 4 and 4).
    uncertainty : float, optional
        The non-scalar bound u; the default 0.06 is the paper's case, +-10 % on eta and +-2 % on
        the steering rates (worst non-scalar part (0.10 + 0.02) / 2).

    Returns
    -------
    float
        The certified limit (14.4 for the defaults).

    Raises
    ------
    RobustnessError
        If ``uncertainty`` is not positive or a gain is not.
    """
    u = float(uncertainty)
    if not (np.isfinite(u) and u > 0):
        raise RobustnessError(f"uncertainty: expected a positive relative bound, got {uncertainty!r}")
    return 1.0 / (loop_gain_hinf(kp, kd) * u)


def perturbation_bound(beta1, beta2, eta, delta_g, robot: RobotParams):
    """Both sides of inequality (20) along samples.

    Parameters
    ----------
    beta1, beta2, eta : float or array_like, shape (N,)
        Steering angles of wheels 1, 2 (rad) and the mobility input.
    delta_g : array_like, shape (3,)
        One multiplier triple (g1, g2, g3).
    robot : RobotParams
        The robot.

    Returns
    -------
    bound : numpy.ndarray, shape (N,)
        kappa(delta) sigma_max(Delta_g - I).
    actual : numpy.ndarray, shape (N,)
        ||delta (Delta_g - I) delta^{-1}||_2 (inf where delta is singular).

    Raises
    ------
    RobustnessError
        If ``delta_g`` is not three multipliers.
    """
    g = np.asarray(delta_g, dtype=float)
    if g.shape != (3,):
        raise RobustnessError(f"delta_g: expected three multipliers, got shape {g.shape}")
    k = kappa(beta1, beta2, eta, robot)
    bound = k * np.max(np.abs(g - 1.0))
    d = decoupling_matrix(np.zeros_like(np.asarray(beta1, dtype=float)), beta1, beta2, eta, robot)
    d = np.atleast_3d(d) if d.ndim == 2 else d
    actual = np.full(k.shape, np.inf)
    ok = np.isfinite(k)
    if ok.any():
        p = d[ok] @ np.diag(g - 1.0) @ np.linalg.inv(d[ok])
        actual[ok] = np.linalg.norm(p, ord=2, axis=(-2, -1))
    return bound, actual
