"""Smooth C2 paths s -> (x, y, theta) from sampled poses (scipy smoothing splines).

The path parameter s is a length that counts rotation too: ds^2 = dx^2 + dy^2 + (rho dtheta)^2
with rho the robot's half wheel diagonal, so a turn on the spot advances s. theta is unwrapped.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.interpolate import BSpline, make_smoothing_spline

#: Resampling step of raw poses before the spline fit (m of s).
FIT_STEP_M = 0.05


def rotation_length(robot) -> float:
    """rho (m): the half diagonal of the wheel rectangle."""
    return 0.5 * math.hypot(robot.wheelbase_m, robot.track_m)


class SmoothPath:
    """A C2 path over s in [0, length]: ``path(s, order)`` gives (N, 3) values or derivatives.

    Implements toppra's geometric-path interface (``__call__(s, order)``, ``dof``,
    ``path_interval``).
    """

    def __init__(self, splines, length):
        self._splines = splines
        self._d1 = [sp.derivative(1) for sp in splines]
        self._d2 = [sp.derivative(2) for sp in splines]
        self.length = float(length)

    @property
    def dof(self) -> int:
        return 3

    @property
    def path_interval(self):
        return np.array([0.0, self.length])

    @property
    def waypoints(self):
        return None

    def __call__(self, s, order: int = 0):
        s = np.asarray(s, dtype=float)
        sp = (self._splines, self._d1, self._d2)[order]
        return np.stack([f(s) for f in sp], axis=-1)

    def eval(self, s):
        return self(s, 0)

    def shifted(self, offset) -> "SmoothPath":
        """The same path moved by a constant ``offset`` (3,) in (x, y, theta): its derivatives
        are unchanged (a B-spline's basis sums to one, so shifting its coefficients shifts it)."""
        splines = [BSpline(sp.t, sp.c + float(d), sp.k) for sp, d in zip(self._splines, offset)]
        return SmoothPath(splines, self.length)


def parameter(poses: np.ndarray, rho: float) -> np.ndarray:
    """Cumulative s (K,) of poses (K, 3) with rotation weighted by rho."""
    d = np.diff(poses, axis=0)
    ds = np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2 + (rho * d[:, 2]) ** 2)
    return np.concatenate([[0.0], np.cumsum(ds)])


def smooth(poses: np.ndarray, robot, lam: float) -> SmoothPath | None:
    """Fit a cubic smoothing spline (penalty lam on the second derivative) to poses (K, 3).

    The end poses are kept to within the fit's error; None for a degenerate input.
    """
    poses = np.asarray(poses, dtype=float)
    if len(poses) < 2:
        return None
    rho = rotation_length(robot)
    s = parameter(poses, rho)
    if s[-1] < 1e-6:
        return None
    n = max(8, int(math.ceil(s[-1] / FIT_STEP_M)) + 1)
    u = np.linspace(0.0, s[-1], n)
    q = np.column_stack([np.interp(u, s, poses[:, k]) for k in range(3)])
    # pin the ends: heavy weights on the first and last few samples
    w = np.ones(n)
    w[:3] = w[-3:] = 1e4
    splines = [make_smoothing_spline(u, q[:, k], w=w, lam=lam) for k in range(3)]
    return SmoothPath(splines, s[-1])


def fine_grid(length: float, step: float) -> np.ndarray:
    n = max(2, int(math.ceil(length / step)) + 1)
    return np.linspace(0.0, length, n)


class PiecewisePath:
    """Smooth pieces driven one after another with a stop between them (a turn on the spot
    between two drives, say). ``path(s, order)`` over the whole length evaluates the piece
    that holds s; derivatives jump at the joins, where the robot is at rest."""

    def __init__(self, pieces):
        self.pieces = list(pieces)
        self.offsets = np.concatenate([[0.0], np.cumsum([p.length for p in self.pieces])])
        self.length = float(self.offsets[-1])

    @property
    def dof(self) -> int:
        return 3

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
                out[m] = p(np.clip(s[m] - self.offsets[k], 0.0, p.length), order)
        return out


def as_pieces(path):
    """The smooth pieces of a SmoothPath or PiecewisePath."""
    return path.pieces if isinstance(path, PiecewisePath) else [path]
