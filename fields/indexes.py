"""The indexes the compiled footprint queries read (fieldplan.fields.footprint): crop-row
segments binned into cells (:class:`RowIndex`), and the signed distance to the edge of free
ground on a raster (:class:`FreeGroundRaster`). Built from a field's geometry once, on first
use (:meth:`fieldplan.fields.Field.row_index`, :meth:`~fieldplan.fields.Field.free_ground_raster`),
and carried with the field to worker processes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely

from fieldplan.jit import kernel

from . import footprint
from .distance import signed_distance

#: A row index up to this size (bytes) lists every cell of its grid, so that a query finds its
#: cell by the cell's id; a larger one (a large, sparsely planted bounding box) lists only the
#: cells some row reaches and finds them by binary search.
DENSE_ROW_INDEX_BYTES = 64 * 2 ** 20


@dataclass
class RowIndex:
    """Row segments binned into square cells, each cell with its id iy * nx + ix and its padded
    list of segment ids (-1 empty), sorted by id: every cell of the grid when that fits in
    DENSE_ROW_INDEX_BYTES (row = id), else only the cells that some segment reaches, so the
    index grows with the rows, not with the field's bounding box. Packed for the compiled
    queries (fieldplan.fields.footprint).

    Parameters
    ----------
    table : numpy.ndarray of int64, shape (U, 1 + K)
        Per cell: its id, then its segment ids (-1: none).
    segs : numpy.ndarray, shape (S, 6)
        Per segment: start (2), vector (2), squared length, half band width (m).
    nx, ny : int
        The grid's size in cells.
    x0, y0 : float
        Its corner, local metres.
    cell : float
        The cell's side, m.
    reach : float
        Distance (m) beyond which a cell's list may be incomplete: farther distances are
        reported as this lower bound.
    """

    table: np.ndarray
    segs: np.ndarray
    nx: int
    ny: int
    x0: float
    y0: float
    cell: float
    reach: float


@dataclass
class FreeGroundRaster:
    """Signed distance (m) to the edge of free ground (inside the boundary, off keep-out zones),
    positive inside, on a grid.

    Parameters
    ----------
    values : numpy.ndarray of float32, shape (ny, nx)
        The distances, m.
    x0, y0 : float
        The grid's first point, local metres.
    res : float
        Its spacing, m.
    """

    values: np.ndarray
    x0: float
    y0: float
    res: float


def row_index(rows, bounds) -> RowIndex | None:
    """The cell index of crop rows.

    Parameters
    ----------
    rows : sequence of Row
        The rows (centrelines and band widths).
    bounds : tuple of 4 floats
        (minx, miny, maxx, maxy) of the field, local metres: the grid covers it and the rows.

    Returns
    -------
    RowIndex or None
        None without rows.
    """
    if not rows:
        return None
    segs, half = [], []
    for r in rows:
        c = np.asarray(r.line.coords)[:, :2]
        segs.append(np.stack([c[:-1], c[1:]], 1))
        half.append(np.full(len(c) - 1, r.width_m / 2.0))
    segs = np.concatenate(segs)
    half = np.concatenate(half)
    keep = np.linalg.norm(segs[:, 1] - segs[:, 0], axis=1) > 1e-9
    segs, half = segs[keep], half[keep]
    cell = 1.0                      # m: a cell lists the few rows within reach of it
    reach = 0.5                     # distances beyond this are reported as this lower bound
    minx, miny, maxx, maxy = bounds
    minx, miny = min(minx, segs[..., 0].min()) - 1, min(miny, segs[..., 1].min()) - 1
    maxx, maxy = max(maxx, segs[..., 0].max()) + 1, max(maxy, segs[..., 1].max()) + 1
    nx, ny = int(np.ceil((maxx - minx) / cell)), int(np.ceil((maxy - miny) / cell))
    # each segment goes into every cell its capsule of radius (reach + half width) touches:
    # per strip of cells in y, the x-range of the segment clipped to the strip's y-range
    # widened by the radius (a superset, exact enough to keep the lists short)
    rad = reach + half
    ay, by = segs[:, 0, 1], segs[:, 1, 1]
    iy_lo = np.floor((np.minimum(ay, by) - rad - miny) / cell).astype(np.int64).clip(0, ny - 1)
    iy_hi = np.floor((np.maximum(ay, by) + rad - miny) / cell).astype(np.int64).clip(0, ny - 1)
    nstrip = iy_hi - iy_lo + 1
    sid = np.repeat(np.arange(len(segs)), nstrip)
    iy = iy_lo[sid] + (np.arange(nstrip.sum()) - np.repeat(np.cumsum(nstrip) - nstrip, nstrip))
    y_lo = miny + iy * cell - rad[sid]
    y_hi = miny + (iy + 1) * cell + rad[sid]
    a, b = segs[sid, 0], segs[sid, 1]
    dy = b[:, 1] - a[:, 1]
    flat = np.abs(dy) < 1e-12
    with np.errstate(divide="ignore", invalid="ignore"):
        t0 = np.where(flat, 0.0, (y_lo - a[:, 1]) / dy)
        t1 = np.where(flat, 1.0, (y_hi - a[:, 1]) / dy)
    tmin = np.clip(np.minimum(t0, t1), 0.0, 1.0)
    tmax = np.clip(np.maximum(t0, t1), 0.0, 1.0)
    xa = a[:, 0] + tmin * (b[:, 0] - a[:, 0])
    xb = a[:, 0] + tmax * (b[:, 0] - a[:, 0])
    ix_lo = np.floor((np.minimum(xa, xb) - rad[sid] - minx) / cell).astype(np.int64).clip(0, nx - 1)
    ix_hi = np.floor((np.maximum(xa, xb) + rad[sid] - minx) / cell).astype(np.int64).clip(0, nx - 1)
    ncell = ix_hi - ix_lo + 1
    sid2 = np.repeat(sid, ncell)
    ix = np.repeat(ix_lo, ncell) + (np.arange(ncell.sum()) - np.repeat(np.cumsum(ncell) - ncell, ncell))
    cell_id = np.repeat(iy, ncell) * nx + ix
    order = np.lexsort((sid2, cell_id))
    cell_id, seg_id = cell_id[order], sid2[order]
    starts = np.searchsorted(cell_id, cell_id, side="left")
    slot = np.arange(len(cell_id)) - starts
    k = int(slot.max()) + 1 if len(slot) else 1
    ids, row = np.unique(cell_id, return_inverse=True)
    table = np.full((len(ids), 1 + k), -1, dtype=np.int64)
    table[:, 0] = ids
    table[row, 1 + slot] = seg_id
    if nx * ny * (1 + k) * 8 <= DENSE_ROW_INDEX_BYTES:
        # every cell of the grid a row of its own, found by its id without a search
        dense = np.full((nx * ny, 1 + k), -1, dtype=np.int64)
        dense[:, 0] = np.arange(nx * ny)
        dense[ids] = table
        table = dense
    d = segs[:, 1] - segs[:, 0]
    packed = np.column_stack([segs[:, 0], d, np.einsum("ij,ij->i", d, d), half])
    return RowIndex(table=table, segs=np.ascontiguousarray(packed), nx=nx, ny=ny, x0=float(minx),
                    y0=float(miny), cell=cell, reach=reach)


def free_ground_raster(free, bounds) -> FreeGroundRaster:
    """The signed distance to the edge of ``free`` on a grid 2 m beyond ``bounds``, its spacing
    at least 5 cm and at most 2.5 million points.

    Parameters
    ----------
    free : shapely.Polygon or shapely.MultiPolygon
        Free ground, local metres.
    bounds : tuple of 4 floats
        (minx, miny, maxx, maxy) of the field.

    Returns
    -------
    FreeGroundRaster
    """
    minx, miny, maxx, maxy = bounds
    area = (maxx - minx + 4) * (maxy - miny + 4)
    res = max(0.05, float(np.sqrt(area / 2.5e6)))
    x0, y0 = minx - 2.0, miny - 2.0
    nx, ny = int(np.ceil((maxx + 2 - x0) / res)) + 1, int(np.ceil((maxy + 2 - y0) / res)) + 1
    xs = x0 + np.arange(nx) * res
    ys = y0 + np.arange(ny) * res
    values = signed_distance(grid_contains(free, xs, ys), res)
    return FreeGroundRaster(values=values, x0=x0, y0=y0, res=res)


#: A grid point this close (m) to a polygon's edge along its row, or a row this close to a
#: vertex's height, is decided by shapely itself in :func:`grid_contains`.
GRID_EDGE_TOLERANCE_M = 1e-6


def grid_contains(geometry, xs, ys) -> np.ndarray:
    """``shapely.contains_xy(geometry, x, y)`` at every point of the grid xs x ys, by rows.

    Each row counts the polygon edges it crosses left of each point (even-odd: a point inside
    has crossed an odd number of rings' edges, holes included); a point within
    GRID_EDGE_TOLERANCE_M of a crossing, or on a row that close to a vertex's height, gets
    shapely's answer instead, so the result is shapely's (a point on the boundary is not
    contained) at a small share of the cost of asking shapely for every point.

    Parameters
    ----------
    geometry : shapely.Polygon or shapely.MultiPolygon
        The area.
    xs : numpy.ndarray, shape (W,)
        Increasing x of the grid's columns.
    ys : numpy.ndarray, shape (H,)
        y of its rows.

    Returns
    -------
    numpy.ndarray of bool, shape (H, W)
        True where the point is inside.
    """
    xs, ys = np.ascontiguousarray(xs, dtype=float), np.ascontiguousarray(ys, dtype=float)
    rings = [shapely.get_coordinates(r) for p in shapely.get_parts(geometry) if not p.is_empty
             for r in (p.exterior, *p.interiors)]
    out = np.zeros((len(ys), len(xs)), dtype=bool)
    if not rings:
        return out
    a = np.concatenate([r[:-1] for r in rings])
    b = np.concatenate([r[1:] for r in rings])
    unsure = np.zeros_like(out)
    _grid_crossings(np.ascontiguousarray(a), np.ascontiguousarray(b), np.sort(a[:, 1]), xs, ys,
                    GRID_EDGE_TOLERANCE_M, out, unsure, np.empty(len(a)))
    if unsure.any():
        jj, ii = np.nonzero(unsure)
        out[jj, ii] = shapely.contains_xy(geometry, xs[ii], ys[jj])
    return out


@kernel
def _grid_crossings(a, b, heights, xs, ys, tol, out, unsure, xc):
    """grid_contains' even-odd count, row by row: into ``out`` (H, W) whether a point has
    crossed an odd number of the edges a -> b (E, 2) left of it, into ``unsure`` whether it is
    within ``tol`` of a crossing or on a row within ``tol`` of a vertex's height (``heights``,
    the edges' start heights sorted); xc (E,) is scratch."""
    for j in range(len(ys)):
        y = ys[j]
        if _count_below(heights, y + tol) > _count_below(heights, y - tol):    # a vertex at this height
            for i in range(len(xs)):
                unsure[j, i] = True
            continue
        n = 0
        for e in range(len(a)):
            if min(a[e, 1], b[e, 1]) < y < max(a[e, 1], b[e, 1]):
                xc[n] = a[e, 0] + (y - a[e, 1]) * (b[e, 0] - a[e, 0]) / (b[e, 1] - a[e, 1])
                n += 1
        for m in range(1, n):                       # sorted (a row crosses few edges)
            x, k = xc[m], m
            while k > 0 and xc[k - 1] > x:
                xc[k] = xc[k - 1]
                k -= 1
            xc[k] = x
        k = 0
        for i in range(len(xs)):
            x = xs[i]
            while k < n and xc[k] < x:
                k += 1
            out[j, i] = k % 2 == 1
            if n:
                unsure[j, i] = min(abs(x - xc[max(k - 1, 0)]), abs(xc[min(k, n - 1)] - x)) < tol


@kernel
def _count_below(sorted_values, v):
    """How many of ``sorted_values`` are below ``v`` (numpy.searchsorted's left side)."""
    lo, hi = 0, len(sorted_values)
    while lo < hi:
        mid = (lo + hi) // 2
        if sorted_values[mid] < v:
            lo = mid + 1
        else:
            hi = mid
    return lo


#: Empty inputs of the compiled queries: no rows, no wheels or no body discs to check.
NO_TABLE = np.zeros((0, 2), np.int64)
NO_SEGS = np.zeros((0, 6))


def kernel_params(rows: RowIndex | None, raster: FreeGroundRaster | None, disc_radius=None) -> np.ndarray:
    """The packed scalars of fieldplan.fields.footprint's kernels (footprint.P_SIZE,).

    Parameters
    ----------
    rows : RowIndex or None
        The row index (None: no rows).
    raster : FreeGroundRaster or None
        The free-ground raster (None: not needed).
    disc_radius : float, optional
        The radius of the body's discs, m (with ``raster``).

    Returns
    -------
    numpy.ndarray, shape (footprint.P_SIZE,)
    """
    prm = np.zeros(footprint.P_SIZE)
    if rows is not None:
        prm[[footprint.P_NX, footprint.P_NY, footprint.P_X0, footprint.P_Y0, footprint.P_CELL,
             footprint.P_REACH]] = rows.nx, rows.ny, rows.x0, rows.y0, rows.cell, rows.reach
    if raster is not None:
        prm[[footprint.P_SX0, footprint.P_SY0, footprint.P_SRES, footprint.P_RADIUS]] = \
            raster.x0, raster.y0, raster.res, disc_radius
    return prm
