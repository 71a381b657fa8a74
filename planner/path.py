"""Smooth C2 paths s -> (x, y, theta) (cubic splines, made of sampled poses by
fieldplan.planner.smoothing): a path, a chain of them with stops between, where a path is
sampled (its straight runs on grids of their own), its outline.

The path parameter s is a length that counts rotation too: ds^2 = dx^2 + dy^2 + (rho dtheta)^2
with rho the robot's half wheel diagonal, so a turn on the spot advances s. theta is unwrapped.
"""

from __future__ import annotations

import math

import numpy as np
import shapely

from fieldplan.angles import wrap_mpi_pi
from fieldplan.errors import FieldplanError

from .spline import Spline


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


def parameter(poses: np.ndarray, rho: float) -> np.ndarray:
    """Cumulative s (K,) of poses (K, 3) with rotation weighted by rho."""
    d = np.diff(poses, axis=0)
    ds = np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2 + (rho * d[:, 2]) ** 2)
    return np.concatenate([[0.0], np.cumsum(ds)])


def straight_pieces(path) -> list[int]:
    """The pieces of a SmoothPath's spline that are straight runs without turning (no second
    or third power, theta constant: how fieldplan.planner.smoothing.smooth keeps a crop gap's rail), of its first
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
    >>> from fieldplan.planner.smoothing import smooth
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
    >>> from fieldplan.planner.smoothing import smooth
    >>> t = np.linspace(0.0, 1.0, 401)
    >>> runs, between = sampled_runs(smooth(np.column_stack([40 * t, 5 * np.clip(t - 0.5, 0, None) ** 2, 0 * t]),
    ...                                     RobotParams.default(), 1e-4), 0.05)
    >>> [(j, s0, len(h)) for _, j, s0, h in runs], round(float(between[0]), 9), round(float(between[-1]), 3)
    ([(0, 0.0, 201)], 10.0, 40.052)
    """
    c, x = path.spline.c, path.spline.x
    runs = []
    for j in straight_pieces(path):
        length = min(x[j + 1], path.length_m) - x[j]
        key = (c[3, j, :2].tobytes(), float(wrap_mpi_pi(c[3, j, 2])), c[2, j].tobytes(), round(length * 1e9))
        runs.append((key, j, float(x[j]), fine_grid(length, step)))
    lo, hi = between_runs(path)
    return runs, (lo + fine_grid(hi - lo, step) if hi > lo else np.zeros(0))


def between_runs(path) -> tuple[float, float]:
    """Where a SmoothPath's part between its straight runs (:func:`straight_pieces`) starts and
    ends, m of s: 0 and its length without runs; s < the start is on the first run (the
    spline's first piece, half-open), s >= the end on the last (its last piece). A path that is
    one run starts and ends its part between at its length.

    Examples
    --------
    >>> from fieldplan.controller import RobotParams
    >>> from fieldplan.planner.smoothing import smooth
    >>> t = np.linspace(0.0, 1.0, 401)
    >>> lo, hi = between_runs(smooth(np.column_stack([40 * t, 5 * np.clip(t - 0.5, 0, None) ** 2, 0 * t]),
    ...                              RobotParams.default(), 1e-4))
    >>> round(float(lo), 9), round(float(hi), 3)
    (10.0, 40.052)
    """
    x, runs = path.spline.x, straight_pieces(path)
    lo = x[1] if 0 in runs else 0.0
    hi = x[-2] if len(x) > 2 and len(x) - 2 in runs else path.length_m
    return lo, hi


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
