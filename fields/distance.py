"""The exact Euclidean distance transform of a grid mask, compiled: for every cell, the distance
(in cells) to the nearest cell where the mask is False, as ``scipy.ndimage.distance_transform_edt``
gives it, in two linear passes (Felzenszwalb and Huttenlocher, "Distance transforms of sampled
functions", Theory of Computing 8, 2012): down and up each column the distance to the nearest
False cell of the column, then along each row the lower envelope of the parabolas
``(p - q)^2 + f(q)`` over the columns' squared distances ``f``.

Every squared distance is a whole number summed in integers; the parabolas' intersections
are quotients n / (2 d) of whole numbers (|n| below (H + W)^2 + W^2, 0 < d < W), whose order a
float keeps (two different ones differ by at least 1 / (4 W^2), far more than a rounding), so
the envelope and each distance are exact: the square root of the same integer as scipy's.
"""

from __future__ import annotations

import numpy as np

from fieldplan.errors import FieldplanError
from fieldplan.jit import kernel


def distance_to_false(mask) -> np.ndarray:
    """The distance (in cells) from each cell of ``mask`` to the nearest cell where it is False:
    0 there, inf everywhere when no cell is False.

    Parameters
    ----------
    mask : array_like of bool, shape (H, W)
        The grid.

    Returns
    -------
    numpy.ndarray of float64, shape (H, W)
        ``sqrt(dy^2 + dx^2)`` to the nearest False cell (dy, dx whole numbers of cells).

    Raises
    ------
    FieldplanError
        If ``mask`` is not 2-D.

    Examples
    --------
    >>> distance_to_false([[True, True, False], [True, True, True]]).round(3).tolist()
    [[2.0, 1.0, 0.0], [2.236, 1.414, 1.0]]
    >>> distance_to_false([[True]]).tolist()
    [[inf]]
    """
    m = _grid(mask)
    out = np.zeros(m.shape)
    if m.size:
        _distances(m, out, *_scratch(m.shape), 1.0, 0.0, 1.0)
    return out


def signed_distance(inside, spacing: float) -> np.ndarray:
    """The signed distance from each cell of a grid of spacing ``spacing`` to the edge between
    its ``inside`` cells and the others, taken half a cell in from the outermost cells'
    centres: ``d * spacing - spacing / 2`` inside and ``-(d * spacing - spacing / 2)``
    outside, d the :func:`distance_to_false` of ``inside`` and of ``~inside`` (the same numbers,
    rounded to float32 once); both written by one pass each into one grid (a field's free
    ground raster has millions of cells: no grid of float64 distances is made).

    Parameters
    ----------
    inside : array_like of bool, shape (H, W)
        The grid.
    spacing : float
        Its spacing, m.

    Returns
    -------
    numpy.ndarray of float32, shape (H, W)
        Positive inside, negative outside; +inf everywhere when every cell is inside, -inf
        when none is.

    Raises
    ------
    FieldplanError
        If ``inside`` is not 2-D.

    Examples
    --------
    >>> signed_distance([[True, True, False, False]], 0.5).tolist()
    [[0.75, 0.25, -0.25, -0.75]]
    """
    m = _grid(inside)
    out = np.empty(m.shape, np.float32)
    if m.size:
        scratch = _scratch(m.shape)
        shift = 0.5 * spacing
        _distances(m, out, *scratch, spacing, shift, 1.0)
        _distances(~m, out, *scratch, spacing, shift, -1.0)
    return out


def _grid(mask) -> np.ndarray:
    m = np.ascontiguousarray(mask, dtype=np.bool_)
    if m.ndim != 2:
        raise FieldplanError(f"mask: expected a 2-D grid, got shape {m.shape}")
    return m


def _scratch(shape) -> tuple:
    """The scratch of :func:`_distances` for a grid of ``shape``: the columns' distances (a
    cell count, at most H + W) and the envelope's arrays."""
    h, w = shape
    return np.empty((h, w), np.int32), np.empty(w, np.int64), np.empty(w, np.int64), np.empty(w + 1)


@kernel
def _distances(mask, out, sq, f, v, z, scale, shift, sign):
    """Into ``out`` (H, W), at the True cells of ``mask`` only, ``sign * (d * scale - shift)``
    of d the distance to the nearest False cell (inf where none); sq (H, W), f, v (W,) and
    z (W + 1,) are scratch."""
    h, w = mask.shape
    # columns: the distance to the nearest False cell above or below (h + w: none in the column)
    far = h + w
    for i in range(h):                     # down the columns, a row at a time
        for j in range(w):
            if not mask[i, j]:
                sq[i, j] = 0
            else:
                sq[i, j] = far if i == 0 else min(sq[i - 1, j] + 1, far)
    for i in range(h - 2, -1, -1):         # and up
        for j in range(w):
            if sq[i + 1, j] + 1 < sq[i, j]:
                sq[i, j] = sq[i + 1, j] + 1
    # rows: the lower envelope of the parabolas (p - q)^2 + f(q) of the columns that have one
    for i in range(h):
        k = -1
        for q in range(w):
            dq = np.int64(sq[i, q])
            if dq >= far:
                continue
            f[q] = dq * dq
            if k < 0:
                k = 0
                v[0] = q
                z[0] = -np.inf
                z[1] = np.inf
                continue
            while True:                      # z[0] = -inf ends it
                r = v[k]
                s = ((f[q] + q * q) - (f[r] + r * r)) / (2.0 * (q - r))
                if s > z[k]:
                    break
                k -= 1
            k += 1
            v[k] = q
            z[k] = s
            z[k + 1] = np.inf
        if k < 0:
            for p in range(w):
                out[i, p] = sign * (np.inf * scale - shift)
            continue
        k = 0
        for p in range(w):
            while z[k + 1] < p:
                k += 1
            if mask[i, p]:
                r = v[k]
                out[i, p] = sign * (np.sqrt(np.float64((p - r) * (p - r) + f[r])) * scale - shift)
