"""Smoothing sampled poses into a SmoothPath (fieldplan.planner.path): the natural cubic
smoothing spline (Reinsch's method, compiled), and the paths of a leg fitted with their straight
ends (a crop gap's rails) kept as their lines (:func:`smooth`).
"""

from __future__ import annotations

import math

import numpy as np

from fieldplan.jit import kernel, kernel_alloc

from .path import SmoothPath, parameter
from .spline import Spline

#: Resampling step of raw poses before the spline fit (m of s).
FIT_STEP_M = 0.05
#: How much of a straight run at a path's end (a crop gap's rail) is fitted with the curved
#: part it leads to (m of s; the rest is kept as its line: :func:`smooth`), and how far a pose
#: may lie off a straight run's line (m, rad) and be on it.
STRAIGHT_MARGIN_M = 10.0
STRAIGHT_TOL_M = 1e-9


def smoothing_spline(x, y, w, lam) -> Spline:
    """The natural cubic smoothing spline of data y (n, d) at knots x (n,) with weights w (n,):
    the minimizer of sum_i w_i |y_i - f(x_i)|^2 + lam int |f''|^2 (the problem of
    scipy.interpolate.make_smoothing_spline, solved for all d columns at once).

    Reinsch's method: with h the knot spacings, Q (n, n - 2) the second-difference matrix and R
    (n - 2, n - 2) the tridiagonal Gram matrix of the natural spline's second derivatives
    gamma, (R + lam Q^T W^-1 Q) gamma = Q^T y is a banded (pentadiagonal) positive definite
    system, and the fitted values are g = y - lam W^-1 Q gamma (:func:`_reinsch`, compiled).
    Returns a Spline over x."""
    x = np.ascontiguousarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    y2 = np.ascontiguousarray(y.reshape(len(x), -1))
    c = np.empty((4, len(x) - 1, y2.shape[1]))
    _reinsch(x, y2, 1.0 / np.ascontiguousarray(w, dtype=float), float(lam), c)
    return Spline(c.reshape((4, len(x) - 1) + y.shape[1:]), x)


@kernel_alloc
def _reinsch(x, y, winv, lam, c):
    """:func:`smoothing_spline`'s solve for x (n,), y (n, d), winv (n,) into c (4, n - 1, d):
    the pentadiagonal system's bands, its Cholesky factor U (U^T U, as LAPACK's pbsv: each
    row scaled by its pivot's reciprocal, the trailing block updated), the two triangular
    solves, then g and the pieces' coefficients."""
    n, d = y.shape
    m = n - 2
    h = np.empty(n - 1)
    for i in range(n - 1):
        h[i] = x[i + 1] - x[i]
    # Q's column j has r0[j], r1[j], r2[j] in rows j, j + 1, j + 2
    r0, r1, r2 = np.empty(m), np.empty(m), np.empty(m)
    for j in range(m):
        r0[j] = 1.0 / h[j]
        r2[j] = 1.0 / h[j + 1]
        r1[j] = -r0[j] - r2[j]
    d0, d1, d2 = np.empty(m), np.zeros(m), np.zeros(m)      # the diagonal, the next two
    for j in range(m):
        d0[j] = (h[j] + h[j + 1]) / 3.0 + lam * (r0[j] ** 2 * winv[j] + r1[j] ** 2 * winv[j + 1]
                                                 + r2[j] ** 2 * winv[j + 2])
        if j + 1 < m:
            d1[j] = h[j + 1] / 6.0 + lam * (r1[j] * r0[j + 1] * winv[j + 1] + r2[j] * r1[j + 1] * winv[j + 2])
        if j + 2 < m:
            d2[j] = lam * r2[j] * r0[j + 2] * winv[j + 2]
    gamma = np.zeros((n, d))
    for j in range(m):
        for k in range(d):
            gamma[j + 1, k] = r0[j] * y[j, k] + r1[j] * y[j + 1, k] + r2[j] * y[j + 2, k]
    for j in range(m):                                      # U: U[j, j], U[j, j + 1], U[j, j + 2]
        ajj = math.sqrt(d0[j])
        d0[j] = ajj
        inv = 1.0 / ajj
        d1[j] *= inv
        d2[j] *= inv
        if j + 1 < m:
            d0[j + 1] -= d1[j] * d1[j]
            if j + 2 < m:
                d1[j + 1] -= d1[j] * d2[j]
                d0[j + 2] -= d2[j] * d2[j]
    for k in range(d):
        for j in range(m):                                  # U^T z = rhs
            v = gamma[j + 1, k]
            if j >= 1:
                v -= d1[j - 1] * gamma[j, k]
            if j >= 2:
                v -= d2[j - 2] * gamma[j - 1, k]
            gamma[j + 1, k] = v / d0[j]
        for j in range(m - 1, -1, -1):                      # U gamma = z
            v = gamma[j + 1, k]
            if j + 1 < m:
                v -= d1[j] * gamma[j + 2, k]
            if j + 2 < m:
                v -= d2[j] * gamma[j + 3, k]
            gamma[j + 1, k] = v / d0[j]
    g = np.empty((n, d))                                    # the fitted values: y - lam W^-1 Q gamma
    for k in range(d):
        for i in range(n):
            qg = (r0[i] * gamma[i + 1, k] if i < m else 0.0) + (r1[i - 1] * gamma[i, k] if 1 <= i <= m else 0.0) \
                + (r2[i - 2] * gamma[i - 1, k] if 2 <= i <= m + 1 else 0.0)
            g[i, k] = y[i, k] - lam * winv[i] * qg
    cubic_pieces(x, g, gamma, c)


@kernel_alloc
def cubic_pieces(x, g, gamma, c):
    """The coefficients c (4, n - 1, d) (highest power first, as scipy's PPoly) of the cubic
    spline through values g (n, d) at knots x (n,) with second derivatives gamma (n, d) there:
    how :func:`smoothing_spline` makes its pieces, and how a plan file rebuilds them from the
    values and second derivatives it keeps (fieldplan.planner.plan_file)."""
    for k in range(g.shape[1]):
        for i in range(x.shape[0] - 1):
            hh = x[i + 1] - x[i]
            c[0, i, k] = (gamma[i + 1, k] - gamma[i, k]) / (6.0 * hh)
            c[1, i, k] = gamma[i, k] / 2.0
            c[2, i, k] = (g[i + 1, k] - g[i, k]) / hh - hh * (2.0 * gamma[i, k] + gamma[i + 1, k]) / 6.0
            c[3, i, k] = g[i, k]


@kernel
def straight_start(poses, s, tol):
    """Where the straight run that starts a sampled path ends: the index of its last pose
    (0: the path does not start straight).

    A run is straight when its poses lie on the line of its first segment, parametrised by s,
    to within ``tol`` (m, rad), with one heading (a crop gap's rail, driven without turning).

    Parameters
    ----------
    poses : numpy.ndarray, shape (K, 3)
        x, y (m), theta (rad, unwrapped).
    s : numpy.ndarray, shape (K,)
        Their positions along the path (:func:`parameter`), m.
    tol : float
        m (and rad).

    Returns
    -------
    int

    Examples
    --------
    >>> q = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 1, 0]])
    >>> straight_start(q, parameter(q, 0.8), 1e-9)
    2
    """
    k = poses.shape[0]
    if k < 2 or not s[1] > 0.0 or abs(poses[1, 2] - poses[0, 2]) > tol:
        return 0
    for i in range(2, k):
        for j in range(3):
            if not abs(poses[i, j] - (poses[0, j] + s[i] * ((poses[1, j] - poses[0, j]) / s[1]))) <= tol:
                return i - 1
    return k - 1


def _line_piece(start, end, length):
    """The coefficients (4, 1, 3) of the straight piece from pose ``start`` to ``end`` over
    ``length`` (m of s)."""
    c = np.zeros((4, 1, 3))
    c[2, 0] = (np.asarray(end) - start) / length
    c[3, 0] = start
    return c


def _fit(poses, s, lam, start=None, end=None):
    """The smoothing spline (knots from s[0]) of poses (K, 3) at positions s (K,): resampled
    every FIT_STEP_M at most, the ends pinned (heavy weights on the first and last few
    samples); with ``start`` or ``end`` (3,), its value at that end replaced by it (where a
    straight run's line joins it: the fit is that line there to rounding, and the pieces are
    made again from the values and second derivatives, so that the line and the fit meet
    exactly and a plan file rebuilds every piece bit for bit)."""
    n = max(8, int(math.ceil((s[-1] - s[0]) / FIT_STEP_M)) + 1)
    u = np.linspace(s[0], s[-1], n)
    q = np.column_stack([np.interp(u, s, poses[:, k]) for k in range(3)])
    w = np.ones(n)
    w[:3] = w[-3:] = 1e4
    sp = smoothing_spline(u, q, w, lam)
    if start is None and end is None:
        return sp
    g = np.vstack([sp.c[3], sp(u[-1:])])                # the values at the knots
    gamma = np.vstack([2.0 * sp.c[1], np.zeros((1, 3))])    # the second derivatives (natural ends)
    if start is not None:
        g[0] = start
    if end is not None:
        g[-1] = end
    c = np.empty_like(sp.c)
    cubic_pieces(u, g, gamma, c)
    return Spline(c, u)


def smooth(poses: np.ndarray, robot, lam: float) -> SmoothPath | None:
    """Fit a cubic smoothing spline (penalty lam on the second derivative) to poses (K, 3).

    The end poses are kept to within the fit's error; None for a degenerate input. A straight
    run at either end (:func:`straight_start`: a crop gap's rail) longer than STRAIGHT_MARGIN_M
    is kept as its line, one piece, and only the part between, with STRAIGHT_MARGIN_M of each
    run, is fitted: a smoothing spline's departure from straight data decays within a few
    (lam FIT_STEP_M)^(1/4) (0.15 m at lam 1e-2), so at the margin's end the fit is the run's line
    to rounding (its second derivative nil there: a natural end) and the path is C2; a path
    straight throughout is its line.

    Parameters
    ----------
    poses : numpy.ndarray, shape (K, 3)
        x, y (m), theta (rad, unwrapped), in the order driven.
    robot : RobotParams
        Its rho_m weighs rotation in the path length.
    lam : float
        The smoothing penalty.

    Returns
    -------
    SmoothPath or None

    Examples
    --------
    >>> from fieldplan.controller import RobotParams
    >>> t = np.linspace(0.0, 1.0, 401)
    >>> bend = np.column_stack([40 * t, 5 * np.clip(t - 0.5, 0, None) ** 2, 0 * t])     # 20 m straight, then a bend
    >>> p = smooth(bend, RobotParams.default(), 1e-4)
    >>> p.spline.c[:2, 0].tolist(), round(float(p.spline.x[1]), 9)  # the first 10 m one straight piece
    ([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]], 10.0)
    """
    poses = np.asarray(poses, dtype=float)
    if len(poses) < 2:
        return None
    s = parameter(poses, robot.rho_m)
    if s[-1] < 1e-6:
        return None
    k = len(poses) - 1
    a = straight_start(poses, s, STRAIGHT_TOL_M)
    if a == k:                                           # straight throughout: its line
        return SmoothPath(Spline(_line_piece(poses[0], poses[-1], s[-1]), np.array([0.0, s[-1]])), s[-1])
    back = np.ascontiguousarray(poses[::-1])
    s_back = parameter(back, robot.rho_m)               # the end's run measured from the end, as its own
    b = straight_start(back, s_back, STRAIGHT_TOL_M)
    # the fit's ends: a pose STRAIGHT_MARGIN_M into each run, or the path's end for a short run
    lo = int(np.searchsorted(s, s[a] - STRAIGHT_MARGIN_M, side="right")) - 1
    hi = int(np.searchsorted(s_back, s_back[b] - STRAIGHT_MARGIN_M, side="right")) - 1
    lo, hi = max(lo, 0), max(hi, 0)
    mid = _fit(poses[lo:k + 1 - hi], s[lo:k + 1 - hi], lam, poses[lo] if lo else None, back[hi] if hi else None)
    cs, xs = [mid.c], [mid.x]
    if lo:
        cs.insert(0, _line_piece(poses[0], poses[lo], s[lo]))
        xs.insert(0, np.array([0.0]))
    length = s[k - hi] + s_back[hi]
    if hi:
        cs.append(_line_piece(back[hi], back[0], s_back[hi]))
        xs.append(np.array([length]))
    return SmoothPath(Spline(np.concatenate(cs, axis=1), np.concatenate(xs)), length)
