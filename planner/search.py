"""OMPL queries for one part of a leg (``from ompl import base, geometric``): a planner run
between two poses with the field's footprint as the validity check, the shortest Dubins or
Reeds-Shepp path, and a turn on the spot.

Validity is the field's wheel and body footprint query (compiled; an edge is one call, checked
coarse to fine). Only EXACT solutions count. The OMPL objects live in function scope and the
callbacks capture plain data only (a module-level OMPL object or a closure over one leaks at
exit). OMPL's random numbers are process-global: the caller seeds its seed generator for every
leg (fieldplan.planner.survey.plan_leg), so the same seed gives the same paths.
"""

from __future__ import annotations

import math
import time

import numpy as np

from fieldplan.angles import wrap_mpi_pi

from .dubins import dubins_poses


def _space_bounds(field, ob):
    b = ob.RealVectorBounds(2)
    minx, miny, maxx, maxy = field.boundary.bounds
    b.setLow(0, minx)
    b.setHigh(0, maxx)
    b.setLow(1, miny)
    b.setHigh(1, maxy)
    return b

def _planner(name, si, og):
    """An OMPL geometric planner by name."""
    return {"RRTConnect": og.RRTConnect, "RRTstar": og.RRTstar, "BITstar": og.BITstar,
            "KPIECE1": og.KPIECE1, "LBKPIECE1": og.LBKPIECE1}[name](si)

def _motion_validator(si, ob, edge_check, per_pose, counter, se2):
    """A MotionValidator that checks an edge in one compiled call, ``edge_check(x0, y0, t0, x1,
    y1, t1)`` -> the poses checked (negative when one is blocked; the count and the heading's
    wrap computed in the call: fieldplan.fields.Clearance.edge_checker), not one Python call per
    state; an edge of n poses checked at ``per_pose`` headings each counts 1 + per_pose n / 50
    checks."""

    class Motion(ob.MotionValidator):
        def checkMotion(self, a, b):
            if se2:
                n = edge_check(a.getX(), a.getY(), a.getYaw(), b.getX(), b.getY(), b.getYaw())
            else:
                n = edge_check(a[0], a[1], 0.0, b[0], b[1], 0.0)
            counter[0] += 1 + (per_pose * abs(n)) // 50
            return n > 0

    return Motion(si)

def _dubins_motion_validator(si, ob, space, edge_check, counter):
    """A MotionValidator for a Dubins space: OMPL's discrete check of an edge (the same
    states, order and count) in one compiled call, ``edge_check(p0, p1, (longest valid
    segment,))`` -> states checked (negative when one is blocked); each state counts one."""

    class Motion(ob.MotionValidator):
        step = None

        def checkMotion(self, a, b):
            if self.step is None:                     # known once the space is set up
                self.step = space.getLongestValidSegmentLength()
            n = edge_check((a.getX(), a.getY(), a.getYaw()), (b.getX(), b.getY(), b.getYaw()), self.step)
            counter[0] += abs(n)
            return n > 0

    return Motion(si)

def solve(space, validity, start, goal, planner_name, budget_s, max_checks, resolution_m, field,
           motion=None, range_m=8.0, spent=None, dubins_edge=None):
    """Run one OMPL query; returns (poses (K, 3) or None, status string). The query stops at
    ``max_checks`` validity checks or, as a safety net, after ``budget_s``; ``spent`` (a list)
    receives (checks used, whether the clock stopped it).

    validity(x, y, theta) checks one state; motion = (check(x0, y0, t0, x1, y1, t1) -> int, k)
    an edge checked at k headings a pose, used as the motion validator where the space
    interpolates linearly (SE2, R^2; the headings 0 in R^2): the poses it checked, negative
    when one is blocked (fieldplan.fields.Clearance.edge_checker, at ``resolution_m``); it
    counts as 1 + k n / 50 checks. dubins_edge(p0, p1,
    step) -> int checks an edge of a Dubins space as OMPL would, state by state
    (fieldplan.planner.dubins.motion_clear bound to the field), each state counting one check.
    """
    from ompl import base as ob
    from ompl import geometric as og

    space.setBounds(_space_bounds(field, ob))
    ss = og.SimpleSetup(space)
    counter = [0]

    if isinstance(space, ob.SE2StateSpace):
        def check(state):
            counter[0] += 1
            return validity(state.getX(), state.getY(), state.getYaw())
    else:
        def check(state):
            counter[0] += 1
            return validity(state[0], state[1], None)

    ss.setStateValidityChecker(check)
    si = ss.getSpaceInformation()
    si.setStateValidityCheckingResolution(max(resolution_m / space.getMaximumExtent(), 1e-6))
    if motion is not None:
        edge_check, per_pose = motion
        si.setMotionValidator(_motion_validator(si, ob, edge_check, per_pose, counter,
                                                isinstance(space, ob.SE2StateSpace)))
    if dubins_edge is not None:
        si.setMotionValidator(_dubins_motion_validator(si, ob, space, dubins_edge, counter))
    a, b = space.allocState(), space.allocState()
    for st, p in ((a, start), (b, goal)):
        if hasattr(st, "setXY"):
            st.setXY(float(p[0]), float(p[1]))
            st.setYaw(wrap_mpi_pi(float(p[2])))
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
    return interpolated_poses(space, path, ob, og), text


def interpolated_poses(space, path, ob, og):
    """The poses of a solution path interpolated as OMPL's PathGeometric.interpolate() does.

    validSegmentCount(s1, s2) - 1 states between two vertices, at t = j / n. A linear space (SE2: x,
    y and the shorter way round in yaw; R^2, whose heading is nan) is interpolated here from its
    vertices with OMPL's arithmetic in numpy (the same poses to the bit); a Dubins space by OMPL
    along its curves.

    Parameters
    ----------
    space : ompl.base.StateSpace
        The space the path lives in (SE2, Dubins or R^2).
    path : ompl.geometric.PathGeometric
        The path, not interpolated (a Dubins path is interpolated in place).
    ob, og : module
        ``ompl.base`` and ``ompl.geometric``.

    Returns
    -------
    numpy.ndarray, shape (K, 3)
        x, y (m), heading (rad; nan in R^2).
    """
    if isinstance(space, ob.DubinsStateSpace):
        path.interpolate()
        return np.array([[s.getX(), s.getY(), s.getYaw()] for s in path.getStates()])
    states = path.getStates()
    se2 = isinstance(space, ob.SE2StateSpace)
    v = np.array([[s.getX(), s.getY(), s.getYaw()] if se2 else [s[0], s[1], np.nan] for s in states])
    pieces = []
    for i in range(len(states) - 1):
        n = max(1, int(space.validSegmentCount(states[i], states[i + 1])))   # a zero-length edge: its vertex
        t = np.arange(n) / float(n)                    # j / n; j = 0 is the vertex itself
        p0, p1 = v[i], v[i + 1]
        block = np.empty((n, 3))
        block[:, 0] = p0[0] + (p1[0] - p0[0]) * t
        block[:, 1] = p0[1] + (p1[1] - p0[1]) * t
        if se2:
            diff = p1[2] - p0[2]
            if abs(diff) <= math.pi:
                block[:, 2] = p0[2] + diff * t
            else:                                      # the shorter way round (SO2's interpolate)
                diff = 2.0 * math.pi - diff if diff > 0.0 else -2.0 * math.pi - diff
                yaw = p0[2] - diff * t
                yaw = np.where(yaw > math.pi, yaw - 2.0 * math.pi, np.where(yaw < -math.pi, yaw + 2.0 * math.pi, yaw))
                block[:, 2] = yaw
        else:
            block[:, 2] = np.nan
        block[0] = p0                                  # the vertex as it is
        pieces.append(block)
    pieces.append(v[-1:])
    return np.concatenate(pieces)

def spin_poses(pose, d_heading, step_rad=0.02):
    """Poses (K, 3) of a turn on the spot by d_heading (rad)."""
    n = max(2, int(math.ceil(abs(d_heading) / step_rad)) + 1)
    return np.column_stack([np.full(n, pose[0]), np.full(n, pose[1]), pose[2] + np.linspace(0.0, d_heading, n)])

def shortest_dubins(radius, start, goal, valid, resolution_m, reeds_shepp=False):
    """The shortest Dubins (or Reeds-Shepp) path between two poses as poses (K, 3) every
    ``resolution_m``, or None when ``valid(poses)`` says they are not all clear (valid=None:
    no check). Dubins paths in closed form (fieldplan.planner.dubins, OMPL's construction); Reeds-Shepp
    paths from OMPL's ReedsSheppStateSpace."""
    if not reeds_shepp:
        a = (float(start[0]), float(start[1]), wrap_mpi_pi(float(start[2])))
        poses = dubins_poses(radius, a, (float(goal[0]), float(goal[1]), wrap_mpi_pi(float(goal[2]))),
                             resolution_m)
        return None if valid is not None and not valid(poses) else poses
    from ompl import base as ob
    from ompl import geometric as og
    space = ob.ReedsSheppStateSpace(radius)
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
        st.setYaw(wrap_mpi_pi(float(p[2])))
    length = space.distance(a, z)
    if not math.isfinite(length):
        return None
    path = og.PathGeometric(si, a, z)
    path.interpolate(max(2, int(math.ceil(length / resolution_m)) + 1))
    poses = np.array([[s.getX(), s.getY(), s.getYaw()] for s in path.getStates()])
    if valid is not None and not valid(poses):
        return None
    return poses
