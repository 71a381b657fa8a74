"""Headland lanes: car-like routes round the field's edge by construction, no search, and
Dubins arcs through the corners of a route (of a lane, or of one a search found).

A lane is the field's outer edge moved inwards (``Field.headland_lane``) to the middle of the
headland and LANE_OFFSETS_M about it; a route runs from one rail's end onto a lane, along it
either way round and off it to the other rail's end. Long legs (hundreds of metres of headland,
where a sampling search spends its budget) get their routes this way.
"""

from __future__ import annotations

import math

import numpy as np
import shapely

from .assembly import unwrap
from .search import shortest_dubins, spin_poses

#: Lanes round the headland at these offsets (m) from the middle of its width; a route joins
#: its lane LANE_JOIN_M along it from a rail's end and leaves it as far before the other's;
#: routes longer than HEADLAND_DETOUR times the shortest clear one are not driven.
LANE_OFFSETS_M = (0.0, -1.0, 1.0)
LANE_JOIN_M = 4.0
LANE_STEP_M = 0.5
HEADLAND_DETOUR = 1.5
#: Corners of a route are those of its polyline simplified to this tolerance (m).
CORNER_TOLERANCE_M = 1.0


def headland_routes(field, pa, pb) -> list[tuple[float, str, np.ndarray]]:
    """Position routes from rail end ``pa`` round the headland to ``pb``, shortest first:
    (length m, name, xy (K, 2)). One per lane (distance from the field's edge: the middle of
    the headland and LANE_OFFSETS_M about it) and way round (ccw, cw): a straight join onto the
    lane, the lane every LANE_STEP_M, a straight join off it. Geometry only; the motion along
    a route (and whether it is clear) is guided_dubins'."""
    routes = []
    for off in LANE_OFFSETS_M:
        d = 0.5 * field.headland_m + off
        if d <= 0:
            continue
        lane = field.headland_lane(d)
        if lane is None:
            continue
        total = lane.length
        sa, sb = lane.project(shapely.Point(pa[:2])), lane.project(shapely.Point(pb[:2]))
        # the lane's vertices by their distance along it: points at given distances by
        # interpolation between them (what shapely.line_interpolate_point does, for many at once)
        vx = shapely.get_coordinates(lane)
        along = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(vx, axis=0).T))])
        for way, tag in ((1.0, "ccw"), (-1.0, "cw")):
            run = ((sb - sa) * way) % total - 2.0 * LANE_JOIN_M
            if run <= 0:
                continue
            s = np.mod(sa + way * (LANE_JOIN_M + np.linspace(0.0, run, max(2, int(run / LANE_STEP_M) + 1))), total)
            pts = np.column_stack([np.interp(s, along, vx[:, 0]), np.interp(s, along, vx[:, 1])])
            xy = np.vstack([pa[:2], pts, pb[:2]])
            length = float(np.hypot(*np.diff(xy, axis=0).T).sum())
            routes.append((length, abs(off), f"headland-{tag}-{d:g}m", xy))
    routes.sort(key=lambda r: (r[0], r[1]))
    return [(length, name, xy) for length, _, name, xy in routes]


def headland_paths(ends, field, robot, config):
    """Whole-leg pose paths (name, poses (K, 3)) along the headland routes between ``ends``
    (a RailEnds): Dubins arcs of each turning radius through a route's corners, shortest route
    first, none longer than HEADLAND_DETOUR times the shortest that gave one."""
    shortest = None
    for length, name, xy in headland_routes(field, ends.pa, ends.pb):
        if shortest is not None and length > HEADLAND_DETOUR * shortest:
            return
        route_xy = np.column_stack([xy, np.full(len(xy), np.nan)])
        for r in config.turning_radii_m:
            g = guided_dubins(route_xy, r, ends, field, robot, config)
            if g is None:
                continue
            shortest = length if shortest is None else shortest
            yield f"{name}-dubins-{r:g}", ends.assemble(g)


def guided_dubins(poses, radius, ends, field, robot, config):
    """Dubins arcs of ``radius`` through the corners of a route (its xy polyline simplified
    to CORNER_TOLERANCE_M) between ``ends``, heading along the motion; a turn on the spot
    first when the robot must arrive driving the other way round. Poses (K, 3) or None when a
    pose is not clear."""
    line = shapely.simplify(shapely.LineString(poses[:, :2]), CORNER_TOLERANCE_M, preserve_topology=False)
    pts = np.asarray(line.coords)
    pts = pts[np.r_[True, np.hypot(*np.diff(pts, axis=0).T) > 1e-6]]     # no repeated corner
    if len(pts) < 2:
        return None
    heads = [ends.ma]
    for k in range(1, len(pts) - 1):
        d0 = pts[k] - pts[k - 1]
        d1 = pts[k + 1] - pts[k]
        u = d0 / np.hypot(*d0) + d1 / np.hypot(*d1)
        heads.append(math.atan2(u[1], u[0]))
    heads.append(ends.mb)
    pieces = []
    offset = ends.off_a
    if ends.reverses:
        pa = ends.pa
        pieces.append(spin_poses(np.array([pa[0], pa[1], pa[2]]), math.pi)[:-1])
        offset = ends.off_b
    for k in range(len(pts) - 1):
        seg = shortest_dubins(radius, (pts[k][0], pts[k][1], heads[k]), (pts[k + 1][0], pts[k + 1][1], heads[k + 1]),
                              None, config.planner_resolution_m)
        if seg is None:
            return None
        seg[:, 2] += offset                          # continuous within a segment already
        pieces.append(seg if k == 0 else seg[1:])
    out = np.concatenate(pieces)
    out[:, 2] = unwrap(out[:, 2])
    if not field.clearance(robot).all_clear(out):
        return None
    return out


def corner_joins(poses, min_turn_rad=1.0):
    """Indices of the corners of a position path in poses (K, 3), where the direction of travel
    turns by at least min_turn_rad from one step to the next while the heading holds (a crab
    joined to a run along the rows): where the robot must come to rest and re-steer."""
    d = np.diff(poses, axis=0)
    moving = np.hypot(d[:, 0], d[:, 1]) > 1e-9
    idx = np.flatnonzero(moving)
    if len(idx) < 2:
        return ()
    ang = np.arctan2(d[idx, 1], d[idx, 0])
    turn = np.abs(np.angle(np.exp(1j * np.diff(ang))))
    corners = idx[1:][turn >= min_turn_rad]
    return tuple(int(i) for i in corners if 0 < i < len(poses) - 1)


def spin_joins(poses, min_turn_rad=1.0):
    """Start and end indices of the turns on the spot (runs of pure rotation of at least
    min_turn_rad) in poses (K, 3): where the robot must come to rest."""
    d = np.diff(poses, axis=0)
    still = (np.hypot(d[:, 0], d[:, 1]) < 1e-9) & (np.abs(d[:, 2]) > 0)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], still.astype(np.int8), [0]])))
    starts, ends = edges[0::2], edges[1::2]              # each run of still steps: [start, end)
    turn = np.abs(poses[ends, 2] - poses[starts, 2]) >= min_turn_rad
    joins = np.column_stack([starts[turn], ends[turn]]).ravel()
    return tuple(int(i) for i in joins if 0 < i < len(poses) - 1)
