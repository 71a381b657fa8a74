"""Smooth C2 paths s -> (x, y, theta) from sampled poses (cubic smoothing splines).

The path parameter s is a length that counts rotation too: ds^2 = dx^2 + dy^2 + (rho dtheta)^2
with rho the robot's half wheel diagonal, so a turn on the spot advances s. theta is unwrapped.
"""

from __future__ import annotations

import math

import numpy as np
import shapely

from fieldplan.angles import wrap_mpi_pi
from fieldplan.errors import FieldplanError
from fieldplan.jit import kernel, kernel_alloc

from .spline import Spline

#: Resampling step of raw poses before the spline fit (m of s).
FIT_STEP_M = 0.05
#: How much of a straight run at a path's end (a crop gap's rail) is fitted with the curved
#: part it leads to (m of s; the rest is kept as its line: :func:`smooth`), and how far a pose
#: may lie off a straight run's line (m, rad) and be on it.
STRAIGHT_MARGIN_M = 10.0
STRAIGHT_TOL_M = 1e-9


def _position(s0, length_m: float) -> float:
    """s0 as a position where the rest of a path may start (0 <= s0 < length_m), or the error."""
    s0 = float(s0)
    if not (0.0 <= s0 < length_m):
        raise FieldplanError(f"s0: expected a position in [0, {length_m:g}) m, got {s0!r}")
    return s0


def _with_derivatives(spline):
    """(spline, its first derivative, its second)."""
    return (spline, spline.derivative(1), spline.derivative(2))


class SmoothPath:
    """A C2 path over s in [0, length]: ``path(s, order)`` gives (N, 3) values or derivatives.

    Implements toppra's geometric-path interface (``__call__(s, order)``, ``dof``,
    ``path_interval``).

    Parameters
    ----------
    spline : fieldplan.planner.spline.Spline
        The three components (x, y, theta) over s.
    length : float
        The arc length, m.
    """

    def __init__(self, spline, length):
        self._kept = None
        self._here = _with_derivatives(spline)
        self.length_m = float(length)

    @property
    def _d(self):
        """The spline and its first two derivatives (read back from disk when kept there)."""
        return self._here if self._kept is None else self._kept.shared(_with_derivatives)

    @property
    def spline(self):
        """The path's :class:`~fieldplan.planner.spline.Spline` (x, y, theta over s)."""
        return self._d[0]

    def keep_in(self, spool) -> None:
        """Keep the spline on disk (:class:`fieldplan.planner.spool.Spool`) instead of in memory:
        the path stays the same, its spline read back when it is evaluated (the last few read
        stay in memory, :meth:`~fieldplan.planner.spool.Spool.shared`). A survey does this to
        the paths its legs chose once they are planned.

        Parameters
        ----------
        spool : fieldplan.planner.spool.Spool
            Where the spline is kept.

        Raises
        ------
        fieldplan.planner.spool.SpoolError
            If the disk cannot take it.

        Examples
        --------
        >>> from scipy.interpolate import CubicSpline
        >>> from fieldplan.planner.spool import Spool
        >>> sp = CubicSpline([0.0, 1.0, 2.0], np.array([[0.0, 0, 0], [1.0, 0.5, 0], [2.0, 0, 0]]))
        >>> p = SmoothPath(Spline(sp.c, sp.x), 2.0)
        >>> before = p(np.array([0.3, 1.7]), 1)
        >>> p.keep_in(Spool())
        >>> bool(np.array_equal(p(np.array([0.3, 1.7]), 1), before))
        True
        """
        if self._kept is None:
            self._kept = spool.keep(self._here[0])
            self._here = None
        else:                                       # kept by a worker: into this spool as it is
            self._kept = spool.adopt(self._kept)

    def __getstate__(self):
        # the derivatives are the spline's, made again on loading (a plan holds thousands of
        # pieces: pickled, they were more than half of a worker's result); a spline kept on
        # disk travels whole
        return {"spline": self.spline, "length": self.length_m}

    def __setstate__(self, state):
        self.__init__(state["spline"], state["length"])

    @property
    def dof(self) -> int:
        return 3

    @property
    def path_interval(self):
        return np.array([0.0, self.length_m])

    @property
    def waypoints(self):
        return None

    def __call__(self, s, order: int = 0):
        return self._d[order](np.asarray(s, dtype=float))

    def eval(self, s):
        """The pose at path positions (toppra's interface).

        Parameters
        ----------
        s : array_like, shape (N,)
            Positions along the path, m.

        Returns
        -------
        numpy.ndarray, shape (N, 3)
            x, y (m), theta (rad).
        """
        return self(s, 0)

    def after(self, s0: float) -> "SmoothPath":
        """The rest of the path from position s0 on, its own s starting at 0 there (the piece
        that holds s0 re-expanded about it: its Taylor coefficients at s0).

        Parameters
        ----------
        s0 : float
            Where the rest starts, m (0 <= s0 < length_m).

        Returns
        -------
        SmoothPath
            The path over [0, length_m - s0].

        Raises
        ------
        FieldplanError
            If s0 is not a position on the path.

        Examples
        --------
        >>> from scipy.interpolate import CubicSpline
        >>> sp = CubicSpline([0.0, 1.0, 2.0], np.array([[0.0, 0, 0], [1.0, 0.5, 0], [2.0, 0, 0]]))
        >>> p = SmoothPath(Spline(sp.c, sp.x), 2.0)
        >>> bool(np.allclose(p.after(0.5)(np.array([0.0, 1.2])), p(np.array([0.5, 1.7]))))
        True
        """
        s0 = _position(s0, self.length_m)
        x, c = self.spline.x, self.spline.c
        i = int(np.clip(np.searchsorted(x, s0, side="right") - 1, 0, len(x) - 2))
        k = c.shape[0]
        first = np.stack([self.spline.derivative(m)(s0) / math.factorial(m) if m else self.spline(s0)
                          for m in range(k)])[::-1]             # highest power first, as a Spline keeps them
        cc = np.concatenate([first[:, None, :], c[:, i + 1:, :]], axis=1)
        xx = np.concatenate([[s0], x[i + 1:]]) - s0
        return SmoothPath(Spline(cc, xx), self.length_m - s0)

    def shifted(self, offset) -> "SmoothPath":
        """The same path moved by a constant offset: the constant term of every piece moves, the
        derivatives are unchanged.

        Parameters
        ----------
        offset : array_like, shape (3,)
            (x, y, theta) in m, m, rad.

        Returns
        -------
        SmoothPath
            The moved path.
        """
        c = self.spline.c.copy()
        c[-1] += np.asarray(offset, dtype=float)
        return SmoothPath(Spline(c, self.spline.x), self.length_m)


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


def parameter(poses: np.ndarray, rho: float) -> np.ndarray:
    """Cumulative s (K,) of poses (K, 3) with rotation weighted by rho."""
    d = np.diff(poses, axis=0)
    ds = np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2 + (rho * d[:, 2]) ** 2)
    return np.concatenate([[0.0], np.cumsum(ds)])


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


def straight_pieces(path) -> list[int]:
    """The pieces of a SmoothPath's spline that are straight runs without turning (no second
    or third power, theta constant: how :func:`smooth` keeps a crop gap's rail), of its first
    and its last: their indices, in order. Along such a piece the heading and the derivatives
    are the same numbers at every s, bit for bit (the spline adds zeros to them), so what
    depends on them alone is found once a run.

    Parameters
    ----------
    path : SmoothPath
        The path.

    Returns
    -------
    list of int

    Examples
    --------
    >>> from fieldplan.controller import RobotParams
    >>> t = np.linspace(0.0, 1.0, 401)
    >>> straight_pieces(smooth(np.column_stack([40 * t, 5 * np.clip(t - 0.5, 0, None) ** 2, 0 * t]), RobotParams.default(), 1e-4))
    [0]
    """
    c = path.spline.c
    return [j for j in dict.fromkeys((0, c.shape[1] - 1))
            if not c[0, j].any() and not c[1, j].any() and c[2, j, 2] == 0.0]


def sampled_runs(path, step: float):
    """Where a SmoothPath is sampled at most ``step`` apart: each straight run at its ends
    (:func:`straight_pieces`) on a grid of its own from the run's start, which depends on the
    run alone (the paths of a leg that share a rail share its samples, and what is found of
    them), and the part between on a grid of its own.

    Parameters
    ----------
    path : SmoothPath
        The path.
    step : float
        The largest step, m of s.

    Returns
    -------
    runs : list of (tuple, int, float, numpy.ndarray)
        Each run's key (its line and its length to a nanometre, the heading's turns of 2 pi
        apart the same), its piece's index, where it starts along the path (m) and its grid
        from there (m: the path's positions are the start plus these).
    between : numpy.ndarray, shape (K,)
        The grid of the part between (empty where the runs meet or the path is one run).

    Examples
    --------
    >>> from fieldplan.controller import RobotParams
    >>> t = np.linspace(0.0, 1.0, 401)
    >>> runs, between = sampled_runs(smooth(np.column_stack([40 * t, 5 * np.clip(t - 0.5, 0, None) ** 2, 0 * t]),
    ...                                     RobotParams.default(), 1e-4), 0.05)
    >>> [(j, s0, len(h)) for _, j, s0, h in runs], round(float(between[0]), 9), round(float(between[-1]), 3)
    ([(0, 0.0, 201)], 10.0, 40.052)
    """
    c, x = path.spline.c, path.spline.x
    runs, lo, hi = [], 0.0, path.length_m
    for j in straight_pieces(path):
        length = min(x[j + 1], path.length_m) - x[j]
        key = (c[3, j, :2].tobytes(), float(wrap_mpi_pi(c[3, j, 2])), c[2, j].tobytes(), round(length * 1e9))
        runs.append((key, j, float(x[j]), fine_grid(length, step)))
        if j == 0:
            lo = x[1]
        if j == len(x) - 2 and len(x) > 2:
            hi = x[-2]
    return runs, (lo + fine_grid(hi - lo, step) if hi > lo else np.zeros(0))


def fine_grid(length: float, step: float) -> np.ndarray:
    n = max(2, int(math.ceil(length / step)) + 1)
    return np.linspace(0.0, length, n)


#: A path's outline for the plan files and pictures: x, y every OUTLINE_STEP_M of s, with the
#: points that lie within OUTLINE_TOLERANCE_M of the line through their neighbours left out.
OUTLINE_STEP_M, OUTLINE_TOLERANCE_M = 0.25, 1e-3


def outline(path) -> np.ndarray:
    """A path's x, y every 0.25 m of s, simplified to within 1 mm (Douglas-Peucker): a straight
    run along a crop gap is its two ends, a curve keeps its points.

    Parameters
    ----------
    path : SmoothPath or PiecewisePath
        The path.

    Returns
    -------
    numpy.ndarray, shape (K, 2)
        m; every sample of the path every 0.25 m lies within 1 mm of the line through these.

    Examples
    --------
    >>> from scipy.interpolate import CubicSpline
    >>> sp = CubicSpline([0.0, 5.0, 10.0], np.array([[0.0, 0, 0], [5.0, 0, 0], [10.0, 0, 0]]))
    >>> outline(SmoothPath(Spline(sp.c, sp.x), 10.0)).tolist()      # a straight run: its ends
    [[0.0, 0.0], [10.0, 0.0]]
    """
    xy = path(fine_grid(path.length_m, OUTLINE_STEP_M), 0)[:, :2]
    line = shapely.simplify(shapely.LineString(xy), OUTLINE_TOLERANCE_M, preserve_topology=False)
    return shapely.get_coordinates(line)


class PiecewisePath:
    """Smooth pieces driven one after another with a stop between them (a turn on the spot
    between two drives, say). ``path(s, order)`` over the whole length evaluates the piece
    that holds s; derivatives jump at the joins, where the robot is at rest."""

    def __init__(self, pieces):
        self.pieces = list(pieces)
        self.offsets = np.concatenate([[0.0], np.cumsum([p.length_m for p in self.pieces])])
        self.length_m = float(self.offsets[-1])

    @property
    def dof(self) -> int:
        return 3

    def after(self, s0: float):
        """The rest of the path from position s0 on, its own s starting at 0 there: the piece
        that holds s0 cut (:meth:`SmoothPath.after`), then the pieces after it.

        Parameters
        ----------
        s0 : float
            Where the rest starts, m (0 <= s0 < length_m).

        Returns
        -------
        SmoothPath or PiecewisePath
            A SmoothPath when s0 is on the last piece.

        Raises
        ------
        FieldplanError
            If s0 is not a position on the path.

        Examples
        --------
        >>> from scipy.interpolate import CubicSpline
        >>> line = SmoothPath(Spline(CubicSpline([0.0, 2.0], np.array([[0.0, 0, 0], [2.0, 0, 0]])).c, [0.0, 2.0]), 2.0)
        >>> rest = PiecewisePath([line, line.shifted([2.0, 0.0, 0.0])]).after(1.5)
        >>> len(rest.pieces), rest.length_m, rest(np.array([0.0, 0.5]))[:, 0].tolist()
        (2, 2.5, [1.5, 2.0])
        """
        s0 = _position(s0, self.length_m)
        k = int(self.piece_of(s0))
        local = s0 - self.offsets[k]
        head = self.pieces[k].after(local) if local < self.pieces[k].length_m else None
        rest = ([head] if head is not None else []) + self.pieces[k + 1:]
        return rest[0] if len(rest) == 1 else PiecewisePath(rest)

    def piece_of(self, s):
        s = np.asarray(s, dtype=float)
        return np.clip(np.searchsorted(self.offsets, s, side="right") - 1, 0, len(self.pieces) - 1)

    def __call__(self, s, order: int = 0):
        s = np.atleast_1d(np.asarray(s, dtype=float))
        idx = self.piece_of(s)
        out = np.empty((len(s), 3))
        for k, p in enumerate(self.pieces):
            m = idx == k
            if m.any():
                out[m] = p(np.clip(s[m] - self.offsets[k], 0.0, p.length_m), order)
        return out


def nearest_s(path, pose, rho: float, step_m: float = 0.05) -> float:
    """The position s (m) on a path whose pose is nearest to a given pose, in the metric of s
    (dx^2 + dy^2 + (rho dtheta)^2, dtheta wrapped): sampled every ``step_m``, then refined
    about the nearest sample 100 times finer.

    Parameters
    ----------
    path : SmoothPath or PiecewisePath
        The path.
    pose : array_like, shape (3,)
        x, y (m), theta (rad).
    rho : float
        The weight of rotation, m (the robot's rho_m).
    step_m : float, optional
        The first search's step, m.

    Returns
    -------
    float

    Examples
    --------
    >>> from scipy.interpolate import CubicSpline
    >>> line = SmoothPath(Spline(CubicSpline([0.0, 2.0], np.array([[0.0, 0, 0], [2.0, 0, 0]])).c, [0.0, 2.0]), 2.0)
    >>> round(nearest_s(line, [0.7311, 0.2, 0.0], 0.8), 3)
    0.731
    """
    pose = np.asarray(pose, dtype=float)

    def nearest(ss):
        q = path(ss, 0)
        dth = wrap_mpi_pi(q[:, 2] - pose[2])
        return int(np.argmin((q[:, 0] - pose[0]) ** 2 + (q[:, 1] - pose[1]) ** 2 + (rho * dth) ** 2))

    ss = np.linspace(0.0, path.length_m, max(2, int(path.length_m / step_m) + 1))
    k = nearest(ss)
    fine = np.linspace(ss[max(k - 1, 0)], ss[min(k + 1, len(ss) - 1)], 201)
    return float(fine[nearest(fine)])


def as_pieces(path):
    """The smooth pieces of a SmoothPath or PiecewisePath."""
    return path.pieces if isinstance(path, PiecewisePath) else [path]
