"""Compiled footprint queries (numba): distance to crop bands, the free-ground distance
raster, and the wheel and body clearance of poses, one loop per point or pose.

These kernels are what :class:`fieldplan.fields.Field`'s queries run; Field builds their inputs (the
row-segment cell index and the signed-distance raster) and checks arguments. A planner's
validity check calls them for one pose at a time (OMPL asks state by state), so they avoid
numpy's per-call temporaries. Compiled on first use and cached on disk.
"""

from __future__ import annotations

import math

import numpy as np

from fieldplan import angles
from fieldplan.angles import wrap_mpi_pi
from fieldplan.jit import kernel, kernel_alloc, kernel_inline, key_by_sources


#: Slots of the packed parameters (float64 array) of the kernels.
P_NX, P_NY, P_X0, P_Y0, P_CELL, P_REACH, P_SX0, P_SY0, P_SRES, P_RADIUS = range(10)
P_SIZE = 10
#: Columns of the packed segments (float64 array (S, 6)): start (2), vector (2), squared
#: length, half band width.
S_AX, S_AY, S_DX, S_DY, S_DD, S_HALF = range(6)


@kernel_inline
def _band_distance(px, py, table, segs, prm):
    """Distance from (px, py) to the nearest crop band edge (negative inside a band), at
    most the reach: the segments listed in the point's cell. table (U, 1 + K) int64: per
    cell, sorted by it, the cell id iy * nx + ix and its segment ids (-1: none); every cell
    of the grid (U = nx * ny: the row is the id) or only the occupied ones (found by binary
    search)."""
    reach = prm[P_REACH]
    nx = np.int64(prm[P_NX])
    fx = math.floor((px - prm[P_X0]) / prm[P_CELL])
    fy = math.floor((py - prm[P_Y0]) / prm[P_CELL])
    if not (fx >= 0 and fx < nx and fy >= 0 and fy < prm[P_NY]):
        return reach
    cid = np.int64(fy) * nx + np.int64(fx)
    if table.shape[0] == nx * np.int64(prm[P_NY]):
        lo = cid
    else:
        lo, hi = 0, table.shape[0]
        while lo < hi:
            mid = (lo + hi) // 2
            if table[mid, 0] < cid:
                lo = mid + 1
            else:
                hi = mid
    if lo >= table.shape[0] or table[lo, 0] != cid:
        return reach
    best = reach
    for j in range(1, table.shape[1]):
        k = table[lo, j]
        if k < 0:
            break
        rx, ry = px - segs[k, S_AX], py - segs[k, S_AY]
        dx, dy = segs[k, S_DX], segs[k, S_DY]
        t = min(max((rx * dx + ry * dy) / segs[k, S_DD], 0.0), 1.0)
        ex, ey = rx - t * dx, ry - t * dy
        dist = math.sqrt(ex * ex + ey * ey) - segs[k, S_HALF]
        if dist < best:
            best = dist
    return best


@kernel_inline
def _sdf_at(values, x0, y0, res, px, py):
    """Bilinear interpolation of the raster at (px, py); -1e3 outside it (as
    scipy.ndimage.map_coordinates with order=1, mode='constant', cval=-1e3)."""
    ny, nx = values.shape
    r = (py - y0) / res
    c = (px - x0) / res
    if not (r >= 0.0 and r <= ny - 1 and c >= 0.0 and c <= nx - 1):
        return -1e3
    i = min(int(r), ny - 2) if ny > 1 else 0
    j = min(int(c), nx - 2) if nx > 1 else 0
    fr, fc = r - i, c - j
    v00 = values[i, j]
    v01 = values[i, min(j + 1, nx - 1)]
    v10 = values[min(i + 1, ny - 1), j]
    v11 = values[min(i + 1, ny - 1), min(j + 1, nx - 1)]
    return (v00 * (1.0 - fc) + v01 * fc) * (1.0 - fr) + (v10 * (1.0 - fc) + v11 * fc) * fr


@kernel
def band_clearance(points, table, segs, prm, out):
    """out[i] = distance (m) of points (N, 2) to the nearest band edge, at most the reach."""
    for i in range(points.shape[0]):
        out[i] = _band_distance(points[i, 0], points[i, 1], table, segs, prm)


@kernel
def pose_clearance(poses, wheel_xy, disc_offsets, table, segs, sdf, prm, out):
    """For poses (N, 3): out[i, 0] = least distance (m) of a wheel centre (wheel_xy (W, 2) in
    the vehicle frame; W = 0 or an empty table: inf) to a band edge; out[i, 1] = least value
    of the free-ground distance raster at the body discs' centres (disc_offsets (D,) along the
    body axis; D = 0: inf), minus the disc radius and the raster's cell diagonal
    (conservative)."""
    lower = prm[P_RADIUS] + prm[P_SRES] * math.sqrt(2.0)
    n_wheels = wheel_xy.shape[0] if table.shape[0] > 0 else 0
    for i in range(poses.shape[0]):
        x, y, th = poses[i, 0], poses[i, 1], poses[i, 2]
        c, s = math.cos(th), math.sin(th)
        w = math.inf
        for k in range(n_wheels):
            wx, wy = wheel_xy[k, 0], wheel_xy[k, 1]
            v = _band_distance(x + c * wx - s * wy, y + s * wx + c * wy, table, segs, prm)
            if v < w:
                w = v
        out[i, 0] = w
        b = math.inf
        for k in range(disc_offsets.shape[0]):
            o = disc_offsets[k]
            v = _sdf_at(sdf, prm[P_SX0], prm[P_SY0], prm[P_SRES], x + c * o, y + s * o) - lower
            if v < b:
                b = v
        out[i, 1] = b


@kernel_inline
def _pose_clear(x, y, th, wheel_xy, disc_offsets, table, segs, sdf, prm, wheel_margin, body_margin):
    """Whether one pose keeps every wheel centre ``wheel_margin`` from the bands and the body
    discs ``body_margin`` inside free ground (the tests of :func:`pose_clearance`): its
    :func:`pose_slack` is not negative."""
    return pose_slack(x, y, th, wheel_xy, disc_offsets, table, segs, sdf, prm, wheel_margin, body_margin) >= 0.0


@kernel
def pose_clear(x, y, th, wheel_xy, disc_offsets, table, segs, sdf, prm, wheel_margin, body_margin):
    """One pose: :func:`_pose_clear` (for a planner's state-by-state validity check)."""
    return _pose_clear(x, y, th, wheel_xy, disc_offsets, table, segs, sdf, prm, wheel_margin, body_margin)


@kernel_inline
def footprint_arm(wheel_xy, disc_offsets):
    """The farthest wheel centre or body disc from the reference point, m: a pose's change
    (dxy, dtheta) moves none of them more than |dxy| + arm |dtheta|."""
    arm = 0.0
    for k in range(wheel_xy.shape[0]):
        arm = max(arm, math.hypot(wheel_xy[k, 0], wheel_xy[k, 1]))
    for k in range(disc_offsets.shape[0]):
        arm = max(arm, abs(disc_offsets[k]))
    return arm


@kernel_inline
def _motion_pose_slack(p0, p1, f, wheel_xy, disc_offsets, table, segs, sdf, prm, wheel_margin, body_margin):
    return pose_slack(p0[0] + f * (p1[0] - p0[0]), p0[1] + f * (p1[1] - p0[1]), p0[2] + f * (p1[2] - p0[2]),
                      wheel_xy, disc_offsets, table, segs, sdf, prm, wheel_margin, body_margin)


@kernel_inline
def _cover(slack, step, n):
    """How many poses on either side a clear pose's slack covers, poses ``step`` apart (at
    most n; all of them where the poses do not move)."""
    return n if not (step > 0.0) else int(min(slack / step, float(n)))


@kernel_alloc
def motion_clear(p0, p1, n, wheel_xy, disc_offsets, table, segs, sdf, prm, wheel_margin, body_margin):
    """Whether all n poses p0 + f (p1 - p0), f = i / (n - 1), are clear, with the verdict of
    checking each, found faster: the end first, then each interval of poses not yet covered at
    its middle, coarse to fine (so a blocked motion is found after a few poses), and a clear
    pose's slack (:func:`pose_slack`) covers the poses on either side whose wheels and discs
    have moved less than it (each step moves a point at distance l from the reference point at
    most (|dxy| + l |dtheta|) / (n - 1))."""
    return motion_clear_into(p0, p1, n, np.empty((max(n, 0) + 1, 2), dtype=np.int64), wheel_xy, disc_offsets,
                             table, segs, sdf, prm, wheel_margin, body_margin)


@kernel
def motion_clear_into(p0, p1, n, queue, wheel_xy, disc_offsets, table, segs, sdf, prm, wheel_margin, body_margin):
    """:func:`motion_clear` with its queue of intervals given, queue (Q, 2) int64; where n + 1
    rows do not fit in it, the poses are checked one after another instead (each clear pose's
    slack still covering the next), with the same verdict."""
    if n < 1:
        return True
    arm = footprint_arm(wheel_xy, disc_offsets)
    inv = 1.0 / (n - 1) if n > 1 else 0.0
    step = (math.hypot(p1[0] - p0[0], p1[1] - p0[1]) + arm * abs(p1[2] - p0[2])) * inv
    slack = _motion_pose_slack(p0, p1, 1.0 if n > 1 else 0.0, wheel_xy, disc_offsets, table, segs, sdf, prm,
                               wheel_margin, body_margin)
    if not (slack >= 0.0):
        return False
    cover = _cover(slack, step, n)
    if queue.shape[0] < n + 1:
        i = 0
        while i <= n - 2 - cover:
            slack = _motion_pose_slack(p0, p1, i * inv, wheel_xy, disc_offsets, table, segs, sdf, prm,
                                       wheel_margin, body_margin)
            if not (slack >= 0.0):
                return False
            i += 1 + _cover(slack, step, n)
        return True
    head, tail = 0, 0                                 # intervals [lo, hi] still to check, FIFO
    if n - 2 - cover >= 0:
        queue[tail, 0], queue[tail, 1] = 0, n - 2 - cover
        tail += 1
    while head < tail:
        lo, hi = queue[head, 0], queue[head, 1]
        head += 1
        i = (lo + hi) // 2
        slack = _motion_pose_slack(p0, p1, i * inv, wheel_xy, disc_offsets, table, segs, sdf, prm,
                                   wheel_margin, body_margin)
        if not (slack >= 0.0):
            return False
        cover = _cover(slack, step, n)
        if lo <= i - cover - 1:
            queue[tail, 0], queue[tail, 1] = lo, i - cover - 1
            tail += 1
        if i + cover + 1 <= hi:
            queue[tail, 0], queue[tail, 1] = i + cover + 1, hi
            tail += 1
    return True


#: Lipschitz constant of the bilinear raster (each partial derivative at most 1, the raster
#: being a distance function), against which a body disc's motion is measured.
_SDF_LIPSCHITZ = math.sqrt(2.0)


@kernel_inline
def pose_slack(x, y, th, wheel_xy, disc_offsets, table, segs, sdf, prm, wheel_margin, body_margin):
    """How far (m) a pose is inside the tests of :func:`_pose_clear`: the least of each wheel
    centre's band distance minus ``wheel_margin`` and each body disc's raster value minus its
    margin over the raster's Lipschitz constant. Negative (or nan) when the pose is not clear.
    Both distances are 1-Lipschitz in the point (the band distance is min(distance, reach)),
    so a pose whose wheels and discs move less than the slack is clear too. Returns at the
    first test that fails (its negative or nan margin)."""
    c, s = math.cos(th), math.sin(th)
    lower = prm[P_RADIUS] + prm[P_SRES] * math.sqrt(2.0)
    slack = math.inf
    for k in range(disc_offsets.shape[0]):
        o = disc_offsets[k]
        v = (_sdf_at(sdf, prm[P_SX0], prm[P_SY0], prm[P_SRES], x + c * o, y + s * o) - lower - body_margin) \
            / _SDF_LIPSCHITZ
        if not (v >= 0.0):
            return v
        slack = min(slack, v)
    if table.shape[0] > 0:
        for k in range(wheel_xy.shape[0]):
            wx, wy = wheel_xy[k, 0], wheel_xy[k, 1]
            v = _band_distance(x + c * wx - s * wy, y + s * wx + c * wy, table, segs, prm) - wheel_margin
            if not (v >= 0.0):
                return v
            slack = min(slack, v)
    return slack


@kernel
def all_clear(poses, wheel_xy, disc_offsets, table, segs, sdf, prm, wheel_margin, body_margin):
    """Whether every pose of poses (N, 3) is clear (:func:`_pose_clear`), with the verdict of
    checking each pose, computed faster: a clear pose's slack (:func:`pose_slack`) covers
    the poses after it while the wheels and discs have moved less (the motion of a point at
    distance l from the reference point bounded by |dxy| + l |dtheta| per step, summed), and
    only the first pose beyond is computed. Stops at the first pose that is not clear."""
    arm = footprint_arm(wheel_xy, disc_offsets)
    n = poses.shape[0]
    i = 0
    while i < n:
        slack = pose_slack(poses[i, 0], poses[i, 1], poses[i, 2], wheel_xy, disc_offsets, table, segs,
                           sdf, prm, wheel_margin, body_margin)
        if not (slack >= 0.0):
            return False
        moved = 0.0
        j = i + 1
        while j < n:
            moved += math.hypot(poses[j, 0] - poses[j - 1, 0], poses[j, 1] - poses[j - 1, 1]) \
                + arm * abs(poses[j, 2] - poses[j - 1, 2])
            if not (moved <= slack):
                break
            j += 1
        i = j
    return True


@kernel
def pose_clear_given(wheel_xy, disc_offsets, table, segs, sdf, prm, wheel_margin, body_margin, x, y, th):
    """:func:`pose_clear` with the field's inputs first, so that ``functools.partial`` binds them
    once and a planner's state-by-state callback calls the compiled query directly."""
    return _pose_clear(x, y, th, wheel_xy, disc_offsets, table, segs, sdf, prm, wheel_margin, body_margin)


@kernel
def motion_clear_given(wheel_xy, disc_offsets, table, segs, sdf, prm, wheel_margin, body_margin, queue, p0, p1, n):
    """:func:`motion_clear_into` with the field's inputs and a queue first (as
    :func:`pose_clear_given`)."""
    return motion_clear_into(p0, p1, n, queue, wheel_xy, disc_offsets, table, segs, sdf, prm, wheel_margin,
                             body_margin)


_wrap_mpi_pi = kernel_inline(wrap_mpi_pi)


@kernel
def edge_clear_given(wheel_xy, disc_offsets, table, segs, sdf, prm, wheel_margin, body_margin, queue, resolution,
                     x0, y0, t0, x1, y1, t1):
    """An edge of a search in SE(2) from (x0, y0, t0) to (x1, y1, t1), as OMPL's SE2 space
    interpolates it: the heading turned the shorter way (t0 + wrap(t1 - t0), [-pi, pi)),
    checked at n = max(2, ceil(length / resolution) + 1) poses (:func:`motion_clear_into`),
    with the field's inputs, a queue and the resolution (m) first (as :func:`pose_clear_given`).
    Returns n when every pose is clear, -n when one is not (what the search counts)."""
    t1 = t0 + _wrap_mpi_pi(t1 - t0)
    n = max(2, int(math.ceil(math.hypot(x1 - x0, y1 - y0) / resolution)) + 1)
    if motion_clear_into((x0, y0, t0), (x1, y1, t1), n, queue, wheel_xy, disc_offsets, table, segs, sdf, prm,
                         wheel_margin, body_margin):
        return n
    return -n


# edge_clear_given compiles in the heading's wrap: its cache is keyed by that source too
key_by_sources(globals(), (angles,))
