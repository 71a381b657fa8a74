"""Planned legs read back from trajectory.csv as references for fieldplan.controller.simulate."""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline

from fieldplan import FieldplanError
from fieldplan.controller.references import Reference
from .report import COLUMNS


class TableError(FieldplanError):
    """A trajectory table that is not one fieldplan wrote."""


def read_table(path) -> np.ndarray:
    try:
        with open(path, encoding="utf-8") as fh:
            header = fh.readline().strip().split(",")
            if tuple(header) != COLUMNS:
                raise TableError(f"{path!r}: expected the columns {', '.join(COLUMNS)}")
            data = np.genfromtxt(fh, delimiter=",", dtype=float)
    except OSError as exc:
        raise TableError(f"cannot read {path!r}: {exc.strerror or exc}") from None
    return np.atleast_2d(data) if data.size else np.empty((0, len(COLUMNS)))


class TableReference(Reference):
    """x, y, theta of one leg against time as C2 splines, beginning and ending at rest
    (clamped first derivative).

    Parameters
    ----------
    t : array_like, shape (K,)
        Times, s (increasing).
    pose : array_like, shape (K, 3)
        x, y (m), theta (rad) at those times.
    """

    def __init__(self, t, pose):
        t = np.asarray(t, dtype=float) - t[0]
        self._duration_s = float(t[-1])
        self._sp = CubicSpline(t, pose, axis=0, bc_type="clamped")
        self._d1 = self._sp.derivative(1)
        self._d2 = self._sp.derivative(2)

    @property
    def duration_s(self) -> float:
        """The leg's time, s."""
        return self._duration_s

    def xi_at(self, t):
        """(xi, xi_dot, xi_ddot) at times t (N,) s, each (N, 3)."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration_s)
        return self._sp(t), self._d1(t), self._d2(t)


def legs_from_table(table: np.ndarray):
    """[(leg index, TableReference)] for each leg in the table."""
    out = []
    ti, li = COLUMNS.index("t_s"), COLUMNS.index("leg")
    cols = [COLUMNS.index(c) for c in ("x_m", "y_m", "theta_rad")]
    for leg in np.unique(table[:, li]).astype(int):
        rows = table[table[:, li] == leg]
        t = rows[:, ti]
        keep = np.r_[True, np.diff(t) > 1e-9]
        if keep.sum() >= 4:
            out.append((int(leg), TableReference(t[keep], rows[keep][:, cols])))
    return out
