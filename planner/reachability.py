"""TOPPRA's reachability analysis (H. Pham, Q.-C. Pham, "A new approach to time-optimal path
parameterization based on reachability analysis", IEEE T-RO 2018) for a path whose limits at
each grid point are rows |a u + b x| <= 1 and 0 <= x <= x_max (u the path acceleration on the
interval after the grid point, x = s_dot^2 at it), compiled: the controllable sets backward
from the end, then the greedy pass forward from the start, as the ``toppra`` package computes
them with its Seidel solver (the same steps, safety margins and fallbacks), in one loop
without a Python call per grid point.

Each step's linear program has two variables (u, x): its feasible x form an interval, found by
eliminating u (Fourier-Motzkin: every pair of a row bounding u from above and one bounding it
from below gives a bound on x), so each step is exact up to rounding.
"""

from __future__ import annotations

import numpy as np

from fieldplan.jit import kernel_alloc

#: toppra's constants: the forward pass keeps each next x at least TINY (and 0.01 %) inside what
#: the greedy step reaches, and reduces a state it cannot leave by up to MAX_TRIES steps of
#: 0.1 %; a start speed within SMALL of the controllable set is taken as in it.
TINY = 1e-8
SMALL = 1e-5
MAX_TRIES = 10
#: Relative slack under which an empty interval (rounding) counts as the single point.
ROUND_TOL = 1e-12


@kernel_alloc
def _x_interval(a, b, x_lo, x_hi, two_delta, nxt_lo, nxt_hi):
    """The x in [x_lo, x_hi] for which some u keeps every row |a_j u + b_j x| <= 1 and
    nxt_lo <= x + two_delta u <= nxt_hi: (lo, hi), lo > hi when there are none."""
    m = a.shape[0]
    lo, hi = x_lo, x_hi
    # rows p u + q x <= r: the rows both ways, then the next grid point's set both ways
    n = 2 * m + 2
    p = np.empty(n)
    q = np.empty(n)
    r = np.empty(n)
    for j in range(m):
        p[2 * j], q[2 * j], r[2 * j] = a[j], b[j], 1.0
        p[2 * j + 1], q[2 * j + 1], r[2 * j + 1] = -a[j], -b[j], 1.0
    p[2 * m], q[2 * m], r[2 * m] = two_delta, 1.0, nxt_hi
    p[2 * m + 1], q[2 * m + 1], r[2 * m + 1] = -two_delta, -1.0, -nxt_lo
    for j in range(n):
        if p[j] == 0.0:                     # a bound on x alone
            if q[j] > 0.0:
                hi = min(hi, r[j] / q[j])
            elif q[j] < 0.0:
                lo = max(lo, r[j] / q[j])
            elif r[j] < 0.0:
                return 1.0, 0.0
            continue
        if p[j] < 0.0:
            continue
        for k in range(n):                  # j bounds u from above, k from below
            if p[k] >= 0.0:
                continue
            coef = p[j] * q[k] - p[k] * q[j]
            rhs = p[j] * r[k] - p[k] * r[j]
            if coef > 0.0:
                hi = min(hi, rhs / coef)
            elif coef < 0.0:
                lo = max(lo, rhs / coef)
            elif rhs < 0.0:
                return 1.0, 0.0
    if lo > hi and lo - hi <= ROUND_TOL * max(1.0, abs(hi)):
        lo = hi
    return lo, hi


@kernel_alloc
def controllable_sets(a, b, x_max, deltas, x_end):
    """The controllable sets K (N + 1, 2) of squared path speeds, backward from K_N = [x_end,
    x_end]: K_i the x at grid point i from which the end is reachable (toppra's
    ``compute_controllable_sets``; the lower end clipped at 0). nan from the first grid point
    where none is (uncontrollable).

    Parameters
    ----------
    a, b : numpy.ndarray, shape (N + 1, M)
        The rows |a u + b x| <= 1 at each grid point.
    x_max : numpy.ndarray, shape (N + 1,)
        Upper bounds of x (lower: 0).
    deltas : numpy.ndarray, shape (N,)
        Grid spacings, m.
    x_end : float
        The squared path speed at the end.
    """
    n = deltas.shape[0]
    k = np.full((n + 1, 2), np.nan)
    k[n, 0] = k[n, 1] = x_end
    for i in range(n - 1, -1, -1):
        lo, hi = _x_interval(a[i], b[i], 0.0, x_max[i], 2.0 * deltas[i], k[i + 1, 0], k[i + 1, 1])
        if lo > hi:
            break
        k[i, 0], k[i, 1] = max(lo, 0.0), hi
    return k


@kernel_alloc
def _u_interval(a, b, x, two_delta, nxt_lo, nxt_hi):
    """The u that keep every row at this x and x + two_delta u within [nxt_lo, nxt_hi]."""
    lo = (nxt_lo - x) / two_delta
    hi = (nxt_hi - x) / two_delta
    for j in range(a.shape[0]):
        aj, bx = a[j], b[j] * x
        if aj > 0.0:
            hi = min(hi, (1.0 - bx) / aj)
            lo = max(lo, (-1.0 - bx) / aj)
        elif aj < 0.0:
            hi = min(hi, (-1.0 - bx) / aj)
            lo = max(lo, (1.0 - bx) / aj)
        elif abs(bx) > 1.0 + ROUND_TOL:
            return 1.0, 0.0
    return lo, hi


@kernel_alloc
def forward_pass(a, b, k, deltas, x_start):
    """The greedy pass: from x_start, at each grid point the largest u that keeps the next x in
    its controllable set, that x taken TINY and 0.01 % inside what u reaches and clipped to
    the set (toppra's ``compute_parameterization``); a grid point it cannot leave has its x
    reduced by 0.1 % (at least TINY) up to MAX_TRIES times.

    Returns
    -------
    x : numpy.ndarray, shape (N + 1,)
        Squared path speeds; nan from where the pass failed.
    u : numpy.ndarray, shape (N,)
        Path accelerations.
    """
    n = deltas.shape[0]
    xs = np.full(n + 1, np.nan)
    us = np.zeros(n)
    xs[0] = x_start
    tries = 0
    i = 0
    while i < n:
        two_delta = 2.0 * deltas[i]
        lo, hi = _u_interval(a[i], b[i], xs[i], two_delta, k[i + 1, 0], k[i + 1, 1])
        if lo > hi + ROUND_TOL * max(1.0, abs(hi)):
            if tries < MAX_TRIES:
                xs[i] = max(xs[i] - TINY, 0.999 * xs[i])
                tries += 1
                continue
            return xs, us
        tries = 0
        us[i] = hi
        nxt = xs[i] + two_delta * hi
        nxt = max(nxt - TINY, 0.9999 * nxt)
        xs[i + 1] = min(k[i + 1, 1], max(k[i + 1, 0], nxt))
        i += 1
    return xs, us


def parameterize(a, b, x_max, grid, sd_start: float, sd_end: float):
    """The time-optimal path speeds on ``grid`` (TOPPRA: controllable sets, then the greedy
    pass) from sd_start to sd_end.

    Parameters
    ----------
    a, b : numpy.ndarray, shape (N + 1, M)
        Rows |a u + b s_dot^2| <= 1 at each grid point (u the path acceleration on the interval
        after it).
    x_max : numpy.ndarray, shape (N + 1,)
        Upper bounds of s_dot^2 at the grid points.
    grid : numpy.ndarray, shape (N + 1,)
        Grid points, m of s, increasing.
    sd_start, sd_end : float
        Path speeds at the ends, >= 0.

    Returns
    -------
    sd : numpy.ndarray, shape (N + 1,) or None
        Path speeds; None when the start is not controllable, the pass failed, or a limit, the
        grid or an end speed is not a number (nan, or inf for a row).
    k : numpy.ndarray, shape (N + 1, 2)
        The controllable sets (nan where there are none).

    Examples
    --------
    A 1 m path from rest to rest with |u| <= 1 m/s^2: s_dot^2 = 2 u s rises to 1 (m/s)^2 at
    the middle and falls back (bang-bang; the greedy pass keeps 0.01 % a step inside).

    >>> grid = np.linspace(0.0, 1.0, 101)
    >>> ones = np.ones((101, 1))
    >>> sd, k = parameterize(ones, 0.0 * ones, np.full(101, 4.0), grid, 0.0, 0.0)
    >>> round(float(sd.max()), 3), float(k[50, 1]), float(k[75, 1])
    (1.0, 1.0, 0.5)
    """
    a, b = np.ascontiguousarray(a, dtype=float), np.ascontiguousarray(b, dtype=float)
    x_max = np.ascontiguousarray(x_max, dtype=float)
    deltas = np.diff(np.asarray(grid, dtype=float))
    if not (np.isfinite(a).all() and np.isfinite(b).all() and not np.isnan(x_max).any()
            and np.all(deltas > 0.0) and np.isfinite(sd_start) and np.isfinite(sd_end)):
        return None, np.full((len(x_max), 2), np.nan)          # no timing of undefined limits
    k = controllable_sets(a, b, x_max, deltas, float(sd_end) ** 2)
    x0 = float(sd_start) ** 2
    if np.isnan(k).any() or x0 + SMALL < k[0, 0] or k[0, 1] + SMALL < x0:
        return None, k
    xs, _ = forward_pass(a, b, k, deltas, x0)
    if np.isnan(xs).any():
        return None, k
    return np.sqrt(xs), k
