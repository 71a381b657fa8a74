"""Candidate paths for one leg, sampled with OMPL (``from ompl import base, geometric``).

Between crop rows a robot that straddles them can only drive along its gap, so a leg from a
waypoint between rows runs along the gap to the headland (a *rail*), across the headland and
along the goal's gap. OMPL plans the headland part, in several families:

- ``dubins-R``: car-like motion on a Dubins space of turning radius R, heading along the path
  (or against it when the robot drives in reverse along both rails);
- ``se2-PLANNER``: free-heading SE(2) motion (crab and counter-phase turns allowed);
- ``xy-POLICY``: a position path in R^2 (checked with the body's enclosing disc), then a heading
  policy: ``along`` the path, ``fixed`` along the rows, or ``blend`` from start to goal heading;
- ``headland-WAY-Dm-dubins-R``: no search: a lane D m inside the field's edge, driven WAY round
  (ccw, cw) with Dubins arcs of radius R through its corners; built first, they count towards
  the K candidates sought and fill up what the search families leave.

Validity is the field's wheel and body footprint query. Only EXACT solutions count. The OMPL
objects live in function scope and callbacks capture plain data only. OMPL's random numbers are
seeded once per process (``util.RNG.setSeed``), so :func:`planner.survey` runs this module in a
fresh worker process per plan: same seed, same candidates.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import shapely

#: Step along a rail (m) and the margin driven past the last crop row before turning.
RAIL_STEP_M = 0.1
RAIL_MARGIN_M = 0.6
#: Rail steps checked at once while walking out of the crop.
RAIL_CHUNK = 512


@dataclass(frozen=True)
class RawCandidate:
    """One sampled path: poses (K, 3) (x, y, theta unwrapped) from start to goal."""

    family: str
    route: int
    poses: np.ndarray
    planner_status: str
    stops: tuple = ()          # indices into poses where the robot comes to rest (joins)
    #: the poses at 64 equal arc-length fractions (for telling candidates apart), or None
    signature: np.ndarray | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self):
        if self.poses.shape[0]:
            object.__setattr__(self, "signature", path_signature(self.poses))

    def near(self, signature) -> bool:
        """Whether a path of this ``signature`` is within DISTINCT_M of this candidate."""
        return self.signature is not None and _signature_distance(self.signature, signature) < DISTINCT_M


@dataclass(frozen=True)
class Rail:
    """A straight run from a waypoint along its gap to clear ground: poses (K, 3)."""

    poses: np.ndarray
    direction: float        # motion direction (rad) from the waypoint outwards


def _in_crop(field, robot, pose) -> bool:
    pts = field.wheel_points(np.asarray([pose]), robot)[0]
    return bool(field.rows) and bool(np.min(field.band_clearance(pts)) < 0.45)


def rails(field, robot, pose) -> list[Rail]:
    """The runs from ``pose`` along its heading axis (both ways) out of the crop.

    Empty list: the pose is not between rows (plan from it directly). A way that hits the
    boundary or an obstacle before leaving the crop gives no rail. Each way is walked
    RAIL_CHUNK steps at a time and stops where it leaves the crop or meets an obstacle, so the
    cost grows with the rail, not with the field.
    """
    pose = np.asarray(pose, dtype=float)
    if not _in_crop(field, robot, pose):
        return []
    out = []
    diag = math.hypot(*(np.subtract(field.boundary.bounds[2:], field.boundary.bounds[:2])))
    n_max = int(diag / RAIL_STEP_M) + 1
    reach = field.headland_m + 0.5 * robot.body_length_m + 1.0
    margin = int(round(RAIL_MARGIN_M / RAIL_STEP_M))
    for sign in (1.0, -1.0):
        d = pose[2] + (0.0 if sign > 0 else math.pi)
        u = np.array([math.cos(d), math.sin(d)])
        end, first_bad = None, n_max
        for k0 in range(0, n_max, RAIL_CHUNK):
            s = np.arange(k0, min(k0 + RAIL_CHUNK, n_max)) * RAIL_STEP_M
            poses = np.column_stack([pose[0] + s * u[0], pose[1] + s * u[1], np.full(len(s), pose[2])])
            ok = field.pose_clear(poses, robot)
            pts = field.wheel_points(poses, robot)
            out_of_rows = field.band_clearance(pts.reshape(-1, 2)).reshape(-1, 4).min(1) >= 0.45
            # the headland: out of the rows and near the field's edge (a clearing around an
            # obstacle inside the crop is out of the rows too, but leads nowhere)
            in_headland = out_of_rows & (field.edge_distance(poses[:, :2]) <= reach)
            bad = np.flatnonzero(~ok)
            stop = bad[0] if bad.size else len(s)
            if end is None:
                clear = np.flatnonzero(in_headland[:stop])
                if clear.size:
                    end = k0 + clear[0] + margin
            if bad.size:
                first_bad = k0 + bad[0]
            if bad.size or (end is not None and end < k0 + len(s)):
                break
        if end is None or end >= first_bad:
            continue
        s = np.arange(end + 1) * RAIL_STEP_M
        out.append(Rail(poses=np.column_stack([pose[0] + s * u[0], pose[1] + s * u[1],
                                               np.full(end + 1, pose[2])]), direction=d))
    return out


def rail_length_m(rail: Rail) -> float:
    """Length (m) of a rail: its steps of RAIL_STEP_M."""
    return (len(rail.poses) - 1) * RAIL_STEP_M


def _wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _space_bounds(field, ob):
    b = ob.RealVectorBounds(2)
    minx, miny, maxx, maxy = field.boundary.bounds
    b.setLow(0, minx)
    b.setHigh(0, maxx)
    b.setLow(1, miny)
    b.setHigh(1, maxy)
    return b


def _planner(name, si, og):
    return {"RRTConnect": og.RRTConnect, "RRTstar": og.RRTstar, "BITstar": og.BITstar,
            "KPIECE1": og.KPIECE1, "LBKPIECE1": og.LBKPIECE1}[name](si)


def _motion_validator(si, ob, motion_check, resolution_m, se2):
    """A MotionValidator that checks an edge in one compiled call (poses every resolution_m,
    coarse to fine, stopping at the first blocked one), not one Python call per state."""

    class Motion(ob.MotionValidator):
        def checkMotion(self, a, b):
            if se2:
                p0 = np.array([a.getX(), a.getY(), a.getYaw()])
                p1 = np.array([b.getX(), b.getY(), b.getYaw()])
                p1[2] = p0[2] + _wrap(p1[2] - p0[2])             # OMPL's SE2 interpolation
            else:
                p0 = np.array([a[0], a[1], 0.0])
                p1 = np.array([b[0], b[1], 0.0])
            n = max(2, int(math.ceil(math.hypot(p1[0] - p0[0], p1[1] - p0[1]) / resolution_m)) + 1)
            return bool(motion_check(p0, p1, n))

    return Motion(si)


def _solve(space, validity, start, goal, planner_name, budget_s, max_checks, resolution_m, field,
           motion=None, range_m=8.0, spent=None):
    """Run one OMPL query; returns (poses (K, 3) or None, status string). The query stops at
    ``max_checks`` validity checks or, as a safety net, after ``budget_s``; ``spent`` (a list)
    receives (checks used, whether the clock stopped it).

    validity(x, y, theta) checks one state; motion = (check(p0, p1, n) -> bool, k) an edge of
    n poses checked at k headings each, used as the motion validator where the space
    interpolates linearly (SE2, R^2); it counts as 1 + k n / 50 checks.
    """
    from ompl import base as ob
    from ompl import geometric as og

    space.setBounds(_space_bounds(field, ob))
    ss = og.SimpleSetup(space)
    counter = [0]

    def check(state):
        counter[0] += 1
        if hasattr(state, "getYaw"):
            return validity(state.getX(), state.getY(), state.getYaw())
        return validity(state[0], state[1], None)

    ss.setStateValidityChecker(check)
    si = ss.getSpaceInformation()
    si.setStateValidityCheckingResolution(max(resolution_m / space.getMaximumExtent(), 1e-6))
    if motion is not None:
        se2 = isinstance(space, ob.SE2StateSpace)
        edge_check, per_pose = motion

        def counted(p0, p1, n):
            counter[0] += 1 + (per_pose * n) // 50      # one edge costs about that many single checks
            return edge_check(p0, p1, n)

        si.setMotionValidator(_motion_validator(si, ob, counted, resolution_m, se2))
    a, b = space.allocState(), space.allocState()
    for st, p in ((a, start), (b, goal)):
        if hasattr(st, "setXY"):
            st.setXY(float(p[0]), float(p[1]))
            st.setYaw(_wrap(float(p[2])))
        else:
            st[0], st[1] = float(p[0]), float(p[1])
    ss.setStartAndGoalStates(a, b)
    planner = _planner(planner_name, si, og)
    if hasattr(planner, "setRange"):
        planner.setRange(range_m)
    ss.setPlanner(planner)
    deadline = time.monotonic() + budget_s
    ptc = ob.PlannerTerminationCondition(
        lambda: counter[0] > max_checks or time.monotonic() > deadline)
    status = ss.solve(ptc)
    text = status.asString()
    if spent is not None:
        spent.append((counter[0], counter[0] <= max_checks and time.monotonic() > deadline))
    if not ss.haveExactSolutionPath():
        return None, text
    path = ss.getSolutionPath()
    # shorten it (vertex reduction and shortcuts, bounded by step counts so the result is
    # reproducible); simplifiers can return invalid paths, so keep the original then
    simplified = og.PathGeometric(path)
    ps = og.PathSimplifier(si)
    ps.reduceVertices(simplified, 300, 60)
    ps.partialShortcutPath(simplified, 200, 60)
    ps.reduceVertices(simplified, 300, 60)
    if simplified.check():
        path = simplified
    path.interpolate()
    if hasattr(a, "getYaw"):
        poses = np.array([[s.getX(), s.getY(), s.getYaw()] for s in path.getStates()])
    else:
        poses = np.array([[s[0], s[1], np.nan] for s in path.getStates()])
    return poses, text


def _headings(xy, policy, h0, h1, offset0, offset1):
    """Heading along a position path by policy (xy (K, 2))."""
    seg = np.diff(xy, axis=0)
    length = np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])
    frac = length / length[-1] if length[-1] > 0 else np.zeros(len(xy))
    if policy == "blend":
        dh = _wrap(h1 - h0)
        return h0 + frac * dh
    if policy == "fixed":
        return np.full(len(xy), h0)
    motion = np.arctan2(seg[:, 1], seg[:, 0])
    motion = np.concatenate([motion, motion[-1:]])
    motion = np.unwrap(motion)
    off = offset0 + frac * _wrap(offset1 - offset0)
    return motion + off


def _policy_on_route(poses, policy, pa, pb, off_a, off_b, field, robot):
    """The positions of a found route (K, 3) with headings by ``policy``; None when the
    policy cannot join the end headings or a pose is not clear."""
    h0, h1 = pa[2], pb[2]
    if policy == "fixed" and abs(_wrap(h0 - h1)) > 1e-6:
        return None
    out = poses.copy()
    out[:, 2] = _headings(poses[:, :2], policy, h0, h1, off_a, off_b)
    out[:, 2] += pa[2] - out[0, 2]
    if abs(_wrap(out[-1, 2] - h1)) > 1e-6 or not field.all_clear(out, robot):
        return None
    return out


def _assemble(rail_a, middle, rail_b):
    parts = []
    if rail_a is not None:
        parts.append(rail_a.poses)
    parts.append(middle)
    if rail_b is not None:
        parts.append(rail_b.poses[::-1])
    p = np.concatenate(parts)
    keep = np.r_[True, np.any(np.abs(np.diff(p, axis=0)) > 1e-9, axis=1)]
    p = p[keep]
    p[:, 2] = np.unwrap(p[:, 2])
    return p


def leg_candidates(field, robot, start, goal, config) -> tuple[list[RawCandidate], bool]:
    """Sample candidate paths for one leg from pose ``start`` to pose ``goal`` (x, y, theta).

    Returns the raw (unsmoothed) candidates (an empty list when nothing was found) and whether
    the wall clock cut the sampling short (the leg's time budget ran out, or a search stopped on
    its share of it rather than on its count of validity checks): only then can the same seed
    give a different result on another run or machine.
    """
    t_end = time.monotonic() + config.time_budget_s
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    rails_a = rails(field, robot, start) or [None]
    rails_b = rails(field, robot, goal) or [None]
    pairs = []
    for ra in rails_a:
        for rb in rails_b:
            pa = ra.poses[-1] if ra is not None else start
            pb = rb.poses[-1] if rb is not None else goal
            pairs.append((float(np.hypot(*(pa[:2] - pb[:2]))), ra, rb))
    pairs.sort(key=lambda x: x[0])
    pairs = pairs[:2]

    def pose_valid(x, y, th):
        return field.clear_at(x, y, th, robot)

    def position_valid(headings):
        # a position path has no heading yet: it must be clear at the start and goal headings
        # (the heading policy's result is checked again after smoothing)
        def valid(x, y, _):
            return all(field.clear_at(x, y, h, robot) for h in headings)
        return valid

    out: list[RawCandidate] = []
    direct = _direct(field, robot, start, goal)
    if direct is not None:
        out.append(RawCandidate("direct", 0, direct, "Exact solution"))
    # car-like runs round the headland along fixed lanes: no search, so long legs (hundreds of
    # metres of headland, where a sampling search spends its budget) get routes by
    # construction; they count towards K from the start and fill up what the search leaves
    lanes = []
    for route, (_, ra, rb) in enumerate(pairs):
        if time.monotonic() > t_end:
            break
        lanes += _headland_candidates(route, ra, rb, start, goal, out + lanes, field, robot, config,
                                      config.candidates_per_leg, t_end)
    spare = {}                    # number of searched candidates -> lanes distinct from them
    families = []
    for route, (_, ra, rb) in enumerate(pairs):
        pa = ra.poses[-1] if ra is not None else start
        pb = rb.poses[-1] if rb is not None else goal
        # motion directions: out of A's gap, into B's gap
        ma = ra.direction if ra is not None else pa[2]
        mb = _wrap(rb.direction + math.pi) if rb is not None else pb[2]
        off_a = _wrap(pa[2] - ma)
        off_b = _wrap(pb[2] - mb)
        if abs(_wrap(off_a - off_b)) < 1e-6:
            for r in config.turning_radii_m:
                families.append(("dubins-%g" % r, route, ra, rb, pa, pb, ma, mb, off_a, off_b, r))
        else:
            # the robot leaves driving one way round and must arrive the other: turn on the
            # spot (ICR at the centre, far from every wheel) where it leaves the rail, then
            # drive car-like; or drive car-like and turn where it reaches the goal's rail
            for r in config.turning_radii_m:
                families.append(("spin-dubins-%g" % r, route, ra, rb, pa, pb, ma, mb, off_a, off_b, r))
                families.append(("dubins-spin-%g" % r, route, ra, rb, pa, pb, ma, mb, off_a, off_b, r))
        for name in config.planners:
            families.append((f"se2-{name}", route, ra, rb, pa, pb, ma, mb, off_a, off_b, name))
        for policy in ("along", "blend", "fixed"):
            families.append((f"xy-{policy}", route, ra, rb, pa, pb, ma, mb, off_a, off_b, policy))
    # interleave routes so that a short budget still sees both
    families.sort(key=lambda f: (_family_rank(f[0]), f[1]))
    n_lead = sum(name_is_lead(f[0]) for f in families) or 1
    # rounds over the families until K distinct candidates, the round limit or the budget;
    # the budget is counted in validity checks (CHECKS_PER_BUDGET_S per second of it), so the
    # result does not depend on the machine's speed; the clock is only the safety net
    pool = config.time_budget_s * CHECKS_PER_BUDGET_S
    used, clock_cut = 0, False
    attempts = [(r, fam) for r in range(MAX_ROUNDS) for fam in families]
    for i, (rnd, fam) in enumerate(attempts):
        distinct = sum(1 for c in out if c.poses.shape[0])
        if rnd > 0 and distinct < config.candidates_per_leg <= distinct + len(lanes):
            if len(out) not in spare:
                spare[len(out)] = len(_distinct_from(lanes, out))
            distinct += spare[len(out)]
        if distinct >= config.candidates_per_leg and rnd > 0:
            break
        left_s = t_end - time.monotonic()
        if left_s <= 0:
            clock_cut = True
            break
        left = pool - used
        if left < MIN_QUERY_CHECKS:
            break
        # the first round gives every family a fair share; later rounds split what is left
        in_round = len(families) - (i % len(families))
        if rnd == 0:
            # free-heading RRTConnect (vectorized motion checks) finds long headland routes
            # best: it gets LEAD_SHARE of the budget, the other families share the rest
            lead = name_is_lead(fam[0])
            share = pool * (LEAD_SHARE if lead else (1 - LEAD_SHARE) / max(1, len(families) - n_lead))
        else:
            share = left / in_round
        checks = int(max(MIN_QUERY_CHECKS, min(left, share)))
        budget = min(left_s, CLOCK_SLACK * checks / CHECKS_PER_BUDGET_S)
        name, route, ra, rb, pa, pb, ma, mb, off_a, off_b, arg = fam
        spent = []
        poses, status = _sample_family(name, arg, pa, pb, ma, mb, off_a, off_b, budget,
                                       pose_valid, position_valid, config, field, robot,
                                       shortest=rnd == 0, checks=checks, spent=spent)
        used += sum(n for n, _ in spent)
        clock_cut |= any(by_clock for _, by_clock in spent)
        if poses is None:
            if rnd == 0:
                out.append(RawCandidate(name, route, np.empty((0, 3)), status))
            continue
        # align the planned part with the rails' headings (unwrap across the joins)
        poses[:, 2] = np.unwrap(poses[:, 2])
        poses[:, 2] += pa[2] - poses[0, 2]
        found = [(name, poses)]
        if name.startswith(("se2", "xy")) and not name.endswith("guided"):
            # car-like motion along the route this search found (Dubins arcs through its corners)
            for r in config.turning_radii_m:
                g = guided_dubins(poses, r, pa, pb, ma, mb, off_a, off_b, field, robot, config)
                if g is not None:
                    found.append((f"dubins-{r:g}-guided", g))
            # and the other heading policies on the same positions (a long headland route is
            # costly to find and cheap to re-use)
            for policy in ("along", "blend", "fixed"):
                if name == f"xy-{policy}":
                    continue
                p = _policy_on_route(poses, policy, pa, pb, off_a, off_b, field, robot)
                if p is not None:
                    found.append((f"{policy}-on-{name}", p))
        for fam_name, p in found:
            full = _assemble(ra, p, rb)
            sig = path_signature(full)
            if any(c.near(sig) for c in out):
                continue
            stops = spin_joins(full) if "spin" in fam_name or "guided" in fam_name else ()
            out.append(RawCandidate(fam_name, route, full, status, stops))
    fill = config.candidates_per_leg - sum(1 for o in out if o.poses.shape[0])
    return out + _distinct_from(lanes, out)[:max(0, fill)], clock_cut


def _distinct_from(cands, found):
    """The candidates of ``cands`` farther than DISTINCT_M from every path in ``found``."""
    return [c for c in cands if not any(o.near(c.signature) for o in found)]


def _headland_candidates(route, ra, rb, start, goal, found, field, robot, config, limit, t_end=math.inf):
    """Up to ``limit`` distinct candidates along the headland routes between the ends of rails
    ra and rb: Dubins arcs of each turning radius through a route's corners, shortest route
    first, none longer than HEADLAND_DETOUR times the shortest that gave one. They fill up what
    the sampling families leave of the K candidates."""
    pa = ra.poses[-1] if ra is not None else start
    pb = rb.poses[-1] if rb is not None else goal
    ma = ra.direction if ra is not None else pa[2]
    mb = _wrap(rb.direction + math.pi) if rb is not None else pb[2]
    off_a, off_b = _wrap(pa[2] - ma), _wrap(pb[2] - mb)
    out, shortest = [], None
    for length, name, xy in headland_routes(field, pa, pb):
        if (shortest is not None and length > HEADLAND_DETOUR * shortest) or time.monotonic() > t_end:
            break
        route_xy = np.column_stack([xy, np.full(len(xy), np.nan)])
        for r in config.turning_radii_m:
            g = guided_dubins(route_xy, r, pa, pb, ma, mb, off_a, off_b, field, robot, config)
            if g is None:
                continue
            shortest = length if shortest is None else shortest
            full = _assemble(ra, g, rb)
            sig = path_signature(full)
            if any(c.near(sig) for c in found + out):
                continue
            out.append(RawCandidate(f"{name}-dubins-{r:g}", route, full, "Exact solution (headland lane)",
                                    spin_joins(full)))
            if len(out) >= limit:
                return out
    return out


def spin_joins(poses, min_turn_rad=1.0):
    """Start and end indices of the turns on the spot (runs of pure rotation of at least
    min_turn_rad) in poses (K, 3): where the robot must come to rest."""
    d = np.diff(poses, axis=0)
    still = (np.hypot(d[:, 0], d[:, 1]) < 1e-9) & (np.abs(d[:, 2]) > 0)
    joins = []
    k = 0
    while k < len(still):
        if still[k]:
            j = k
            while j < len(still) and still[j]:
                j += 1
            if abs(poses[j, 2] - poses[k, 2]) >= min_turn_rad:
                joins += [k, j]
            k = j
        else:
            k += 1
    return tuple(i for i in joins if 0 < i < len(poses) - 1)


def guided_dubins(poses, radius, pa, pb, ma, mb, off_a, off_b, field, robot, config):
    """Dubins arcs of ``radius`` through the corners of a found route (its xy polyline
    simplified to 1 m), heading along the motion; a turn on the spot first when the robot must
    arrive driving the other way round. Poses (K, 3) or None when a pose is not clear."""
    line = shapely.simplify(shapely.LineString(poses[:, :2]), 1.0, preserve_topology=False)
    pts = np.asarray(line.coords)
    pts = pts[np.r_[True, np.hypot(*np.diff(pts, axis=0).T) > 1e-6]]     # no repeated corner
    if len(pts) < 2:
        return None
    heads = [ma]
    for k in range(1, len(pts) - 1):
        d0 = pts[k] - pts[k - 1]
        d1 = pts[k + 1] - pts[k]
        u = d0 / np.hypot(*d0) + d1 / np.hypot(*d1)
        heads.append(math.atan2(u[1], u[0]))
    heads.append(mb)
    pieces = []
    offset = off_a
    if abs(_wrap(off_a - off_b)) > 1e-6:
        pieces.append(_spin(np.array([pa[0], pa[1], pa[2]]), math.pi)[:-1])
        offset = off_b
    for k in range(len(pts) - 1):
        seg = shortest_dubins(radius, (pts[k][0], pts[k][1], heads[k]), (pts[k + 1][0], pts[k + 1][1], heads[k + 1]),
                              None, config.planner_resolution_m)
        seg[:, 2] = np.unwrap(seg[:, 2]) + offset
        if seg is None:
            return None
        pieces.append(seg if k == 0 else seg[1:])
    out = np.concatenate(pieces)
    out[:, 2] = np.unwrap(out[:, 2])
    if not field.all_clear(out, robot):
        return None
    return out


#: Lanes round the headland at these offsets (m) from the middle of its width; a route joins
#: its lane LANE_JOIN_M along it from a rail's end and leaves it as far before the other's;
#: routes longer than HEADLAND_DETOUR times the shortest clear one are not driven.
LANE_OFFSETS_M = (0.0, -1.0, 1.0)
LANE_JOIN_M = 4.0
LANE_STEP_M = 0.5
HEADLAND_DETOUR = 1.5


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
        for way, tag in ((1.0, "ccw"), (-1.0, "cw")):
            run = ((sb - sa) * way) % total - 2.0 * LANE_JOIN_M
            if run <= 0:
                continue
            s = sa + way * (LANE_JOIN_M + np.linspace(0.0, run, max(2, int(run / LANE_STEP_M) + 1)))
            pts = shapely.get_coordinates(shapely.line_interpolate_point(lane, np.mod(s, total)))
            xy = np.vstack([pa[:2], pts, pb[:2]])
            length = float(np.hypot(*np.diff(xy, axis=0).T).sum())
            routes.append((length, abs(off), f"headland-{tag}-{d:g}m", xy))
    routes.sort(key=lambda r: (r[0], r[1]))
    return [(length, name, xy) for length, _, name, xy in routes]


#: Rounds over the families, and the distance (m) that makes two raw paths distinct.
MAX_ROUNDS = 4
DISTINCT_M = 0.5
#: The leg's search budget in validity checks per second of PlanConfig.time_budget_s (a batch
#: of n poses counts 1 + n / 50): a third of what a 2-core machine does in a leg's search
#: (rails, lanes and OMPL queries together: about 6,500 per second on Foulum; 7,300-9,900
#: inside the queries), so searches end on their count, not on the clock, and the plan does
#: not depend on the machine's speed or load, while the clock bounds a leg by the budget;
#: a query's clock limit is CLOCK_SLACK times its count's nominal time.
#: MIN_QUERY_CHECKS: the smallest query.
CHECKS_PER_BUDGET_S = 2_000
CLOCK_SLACK = 3.0
MIN_QUERY_CHECKS = 200


def path_signature(poses) -> np.ndarray:
    """A pose path (K, 3) resampled at 64 equal arc-length fractions, (64, 3)."""
    d = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(poses[:, :2], axis=0).T))])
    f = np.linspace(0.0, d[-1], 64)
    return np.column_stack([np.interp(f, d, poses[:, k]) for k in range(3)])


def _signature_distance(a, b, rho: float = 0.8) -> float:
    """Largest distance between two path signatures, in m with heading differences weighted
    by rho (paths that share their rails differ only in the headland, so a mean would hide
    that; the same line driven crabwise or turning differs in heading only, which matters for
    kappa)."""
    diff = a - b
    return float(np.max(np.sqrt(diff[:, 0] ** 2 + diff[:, 1] ** 2 + (rho * diff[:, 2]) ** 2)))


def _sample_family(name, arg, pa, pb, ma, mb, off_a, off_b, budget, pose_valid, position_valid,
                   config, field, robot, shortest, checks, spent=None):
    """One OMPL query of a family: poses (K, 3) or None, and the status text.

    For Dubins in the first round the shortest Dubins path itself is tried before a planner.
    """
    from ompl import base as ob
    res = config.planner_resolution_m
    if "spin" in name:
        return _spin_dubins(name, float(arg), pa, pb, ma, mb, off_a, off_b, budget, pose_valid,
                            config, field, robot, shortest, checks, spent)
    if name.startswith("dubins"):
        offset = off_a

        def valid(x, y, th, _o=offset):
            return pose_valid(x, y, th + _o)

        def all_valid(q, _o=offset):
            return field.all_clear(q + np.array([0.0, 0.0, _o]), robot)

        poses, status = None, ""
        if shortest:
            poses = shortest_dubins(float(arg), (pa[0], pa[1], ma), (pb[0], pb[1], mb), all_valid, res)
            status = "Exact solution" if poses is not None else ""
        if poses is None:
            space = ob.DubinsStateSpace(float(arg))
            poses, status = _solve(space, valid, (pa[0], pa[1], ma), (pb[0], pb[1], mb), "RRTConnect",
                                   budget, checks, res, field, spent=spent)
        if poses is not None:
            poses[:, 2] = np.unwrap(poses[:, 2]) + offset
        return poses, status
    if name.startswith("se2"):
        return _solve(ob.SE2StateSpace(), pose_valid, pa, pb, arg, budget,
                      checks if arg == "RRTConnect" else checks // 4, res, field,
                      motion=(lambda p0, p1, n: field.motion_clear(p0, p1, n, robot), 1), spent=spent)
    h0, h1 = pa[2], pb[2]
    if arg == "fixed" and abs(_wrap(h0 - h1)) > 1e-6:
        return None, "fixed heading needs equal start and goal headings"
    def edge(p0, p1, n):
        # the positions clear at the start heading and at the goal heading
        return all(field.motion_clear(np.array([p0[0], p0[1], h]), np.array([p1[0], p1[1], h]), n, robot)
                   for h in (h0, h1))
    poses, status = _solve(ob.RealVectorStateSpace(2), position_valid((h0, h1)), pa, pb,
                           "RRTConnect", budget, checks, res, field, motion=(edge, 2), spent=spent)
    if poses is not None:
        poses[:, 2] = _headings(poses[:, :2], arg, h0, h1, off_a, off_b)
    return poses, status


def _spin(pose, d_heading, step_rad=0.02):
    """Poses (K, 3) of a turn on the spot by d_heading (rad)."""
    n = max(2, int(math.ceil(abs(d_heading) / step_rad)) + 1)
    return np.column_stack([np.full(n, pose[0]), np.full(n, pose[1]), pose[2] + np.linspace(0.0, d_heading, n)])


def _spin_dubins(name, radius, pa, pb, ma, mb, off_a, off_b, budget, pose_valid, config, field,
                 robot, shortest, checks, spent=None):
    """A turn on the spot by pi at one end and a Dubins path with the other end's offset."""
    spin_first = name.startswith("spin")
    offset = off_b if spin_first else off_a
    best = None
    for turn in (math.pi, -math.pi):
        at = pa if spin_first else pb
        spun = _spin(at, turn) if spin_first else _spin(np.array([pb[0], pb[1], pb[2] - turn]), turn)
        if not all(pose_valid(*p) for p in spun[:: max(1, len(spun) // 40)]) or not all(
                pose_valid(*p) for p in spun[-1:]):
            continue
        best = spun
        break
    if best is None:
        return None, "no room to turn on the spot"
    dub, status = _sample_family("dubins-%g" % radius, radius, pa, pb, ma, mb, offset, offset, budget,
                                 pose_valid, None, config, field, robot, shortest, checks, spent)
    if dub is None:
        return None, status
    dub[:, 2] = np.unwrap(dub[:, 2])
    if spin_first:
        dub[:, 2] += best[-1, 2] - dub[0, 2]
        poses = np.concatenate([best, dub[1:]])
    else:
        dub[:, 2] += best[0, 2] - dub[-1, 2]
        poses = np.concatenate([dub, best[1:]])
    return poses, status


def shortest_dubins(radius, start, goal, valid, resolution_m, reeds_shepp=False):
    """The shortest Dubins (or Reeds-Shepp) path between two poses as poses (K, 3) every
    ``resolution_m``, or None when ``valid(poses)`` says they are not all clear (valid=None:
    no check)."""
    from ompl import base as ob
    from ompl import geometric as og
    space = ob.ReedsSheppStateSpace(radius) if reeds_shepp else ob.DubinsStateSpace(radius)
    lo, hi = np.minimum(start[:2], goal[:2]) - 4 * radius - 10, np.maximum(start[:2], goal[:2]) + 4 * radius + 10
    b = ob.RealVectorBounds(2)
    b.setLow(0, float(lo[0]))
    b.setHigh(0, float(hi[0]))
    b.setLow(1, float(lo[1]))
    b.setHigh(1, float(hi[1]))
    space.setBounds(b)
    si = ob.SpaceInformation(space)
    si.setStateValidityChecker(lambda st: True)
    si.setup()
    a, z = space.allocState(), space.allocState()
    for st, p in ((a, start), (z, goal)):
        st.setXY(float(p[0]), float(p[1]))
        st.setYaw(_wrap(float(p[2])))
    length = space.distance(a, z)
    if not math.isfinite(length):
        return None
    path = og.PathGeometric(si, a, z)
    path.interpolate(max(2, int(math.ceil(length / resolution_m)) + 1))
    poses = np.array([[s.getX(), s.getY(), s.getYaw()] for s in path.getStates()])
    if valid is not None and not valid(poses):
        return None
    return poses


#: Share of the leg's budget of the lead family (free-heading RRTConnect) in the first round.
LEAD_SHARE = 0.5


def name_is_lead(name) -> bool:
    return name == "se2-RRTConnect"


def _family_rank(name):
    order = ["se2-RRTConnect", "dubins", "spin", "xy-along", "xy-blend", "se2", "xy-fixed"]
    for i, o in enumerate(order):
        if name.startswith(o):
            return i
    return len(order)


def _direct(field, robot, start, goal):
    """A straight run when start and goal share a gap (or free ground) and a heading."""
    if abs(_wrap(start[2] - goal[2])) > 1e-6:
        return None
    d = goal[:2] - start[:2]
    length = float(np.hypot(*d))
    if length < 1e-6:
        return None
    # motion along the heading axis only (a 4WS robot could crab, but not across rows)
    if abs(math.sin(math.atan2(d[1], d[0]) - start[2])) > 1e-3 and _in_crop(field, robot, start):
        return None
    n = max(2, int(length / 0.05) + 1)
    f = np.linspace(0.0, 1.0, n)
    poses = np.column_stack([start[0] + f * d[0], start[1] + f * d[1], np.full(n, start[2])])
    if not field.all_clear(poses, robot):
        return None
    return poses
