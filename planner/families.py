"""Candidate families: the ways the headland part of a leg is searched, one class each.

- :class:`Dubins` (``dubins-R``): car-like motion on a Dubins space of turning radius R,
  heading along the path (or against it when the robot drives in reverse along both rails);
  the shortest Dubins path, and in the rounds after the first RRTConnect;
- :class:`SpinDubins` (``spin-dubins-R``, ``dubins-spin-R``): a turn on the spot at the start
  (or the end) and car-like motion, where the robot leaves driving one way round and must
  arrive the other;
- :class:`FreeSE2` (``se2-PLANNER``): free-heading SE(2) motion (crab and counter-phase turns
  allowed);
- :class:`Positions` (``xy-POLICY``): a position path in R^2, then a heading policy:
  ``along`` the path, ``fixed`` along the rows, or ``blend`` from start to goal heading;
- :class:`Crab` (``crab``): for a controller that chooses its steering pair only, a straight
  sideways shift at a fixed heading from one crop gap to another across the headland, the robot
  at rest at both ends to re-steer, instead of a turn (it leaves its gap forwards and enters the
  other backwards).

A family is a frozen dataclass with its rail ends; ``name``, ``rank`` (its place in a round),
``lead`` (it gets LEAD_SHARE of the first round's budget), ``reuses_route`` (the route it finds is
also driven by the other families' motions), ``motion`` (the kind of motion it searches for,
:func:`car_like_motion` or :func:`positions_motion`, the key by which a leg's search knows that a
found route already drives it), ``first_round_search`` (it searches in the first round: not on a
Dubins space, where a search runs to its budget on a headland while car-like motion comes from
the lanes and the found routes) and ``stops`` (its paths can hold a turn on the spot, where the
robot comes to rest) say how the search treats it, and ``sample`` runs one query; with
``search`` False only its part without a search (the first round's share spent on the others).
:func:`families` lists them for a leg; a new family is one class and one line there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from fieldplan.angles import wrap_mpi_pi

from .assembly import unwrap
from .dubins import motion_checker as dubins_motion_checker
from .lanes import corner_joins, spin_joins
from .rails import RailEnds
from .search import shortest_dubins, solve, spin_poses

#: Heading policies of a position path.
POLICIES = ("along", "blend", "fixed")
#: The status of a query made without its search.
NOT_SEARCHED = "not searched: this motion along this route is known"


def car_like_motion(radius: float) -> tuple:
    """The key of car-like motion at a turning radius (m): a :class:`Dubins` family's, and that
    of a found route driven with Dubins arcs of that radius through its corners.

    >>> car_like_motion(2) == Dubins(None, 2.0).motion
    True
    """
    return ("car-like", float(radius))


def positions_motion(policy: str) -> tuple:
    """The key of a position path with a heading policy (:data:`POLICIES`): a :class:`Positions`
    family's, and that of a found route's positions with the policy's headings.

    >>> positions_motion("blend") == Positions(None, "blend").motion
    True
    """
    return ("positions", policy)


@dataclass(frozen=True)
class SearchContext:
    """What every query of a leg shares: the field, the robot, the configuration, and the
    state validity checks (a pose; a position at the given headings)."""

    field: object
    robot: object
    config: object
    pose_valid: Callable
    position_valid: Callable


@dataclass(frozen=True)
class Family:
    """One way of searching the headland part between ``ends``."""

    ends: RailEnds
    rank = 0
    lead = False
    reuses_route = False
    stops = False
    motion = None
    first_round_search = True

    @property
    def name(self) -> str:
        raise NotImplementedError

    def sample(self, ctx: SearchContext, budget_s, checks, shortest, spent, search=True):
        """One query: (poses (K, 3) of the headland part, or None; OMPL's status text); with
        ``search`` False none of its OMPL search."""
        raise NotImplementedError

    def joins(self, full) -> tuple:
        """Indices into the whole leg's poses where the robot comes to rest: its turns on the
        spot when the family's paths can hold them."""
        return spin_joins(full) if self.stops else ()


@dataclass(frozen=True)
class Dubins(Family):
    radius: float = 1.0
    rank = 1
    # on Foulum none of the first round's 68 searches on a Dubins space found a path (an
    # eighth of the planning time); on 59 random fields an eighth to a fifth
    first_round_search = False

    @property
    def name(self) -> str:
        return "dubins-%g" % self.radius

    @property
    def motion(self):
        return car_like_motion(self.radius)

    def sample(self, ctx, budget_s, checks, shortest, spent, search=True, offset=None):
        """The shortest Dubins path first (when ``shortest``), then (when ``search``) RRTConnect
        on a Dubins space, the robot's heading ``offset`` (default: the rail's) from the motion
        direction."""
        from ompl import base as ob
        e = self.ends
        res = ctx.config.planner_resolution_m
        offset = e.off_a if offset is None else offset
        start, goal = (e.pa[0], e.pa[1], e.ma), (e.pb[0], e.pb[1], e.mb)

        def valid(x, y, th):
            return ctx.pose_valid(x, y, th + offset)

        def all_valid(q):
            return ctx.field.clearance(ctx.robot).all_clear(q + np.array([0.0, 0.0, offset]))

        poses, status = None, ""
        if shortest:
            poses = shortest_dubins(self.radius, start, goal, all_valid, res)
            status = "Exact solution" if poses is not None else ""
        if poses is None and not search:
            return None, NOT_SEARCHED
        if poses is None:
            bound = dubins_motion_checker(ctx.field.clearance(ctx.robot))

            def edge(p0, p1, step):
                return bound(p0, p1, (self.radius, step, offset))
            poses, status = solve(ob.DubinsStateSpace(self.radius), valid, start, goal, "RRTConnect",
                                  budget_s, checks, res, ctx.field, spent=spent, dubins_edge=edge)
        if poses is not None:
            poses[:, 2] = unwrap(poses[:, 2]) + offset
        return poses, status


@dataclass(frozen=True)
class SpinDubins(Family):
    """A turn on the spot by pi where the robot leaves its rail (``spin_first``) or reaches the
    goal's, and a Dubins path with the other end's heading offset."""

    radius: float = 1.0
    spin_first: bool = True
    stops = True
    first_round_search = False                      # its search is a Dubins family's

    @property
    def rank(self) -> int:
        return 2 if self.spin_first else 1

    @property
    def name(self) -> str:
        return ("spin-dubins-%g" if self.spin_first else "dubins-spin-%g") % self.radius

    @property
    def motion(self):
        # a turn where the robot leaves, then car-like: what a route's guided Dubins drives
        return car_like_motion(self.radius) if self.spin_first else None

    def sample(self, ctx, budget_s, checks, shortest, spent, search=True):
        e = self.ends
        offset = e.off_b if self.spin_first else e.off_a
        best = None
        for turn in (math.pi, -math.pi):
            spun = spin_poses(e.pa, turn) if self.spin_first else \
                spin_poses(np.array([e.pb[0], e.pb[1], e.pb[2] - turn]), turn)
            if not all(ctx.pose_valid(*p) for p in spun[:: max(1, len(spun) // 40)]) or not all(
                    ctx.pose_valid(*p) for p in spun[-1:]):
                continue
            best = spun
            break
        if best is None:
            return None, "no room to turn on the spot"
        dub, status = Dubins(e, self.radius).sample(ctx, budget_s, checks, shortest, spent, search, offset=offset)
        if dub is None:
            return None, status
        dub[:, 2] = unwrap(dub[:, 2])
        if self.spin_first:
            dub[:, 2] += best[-1, 2] - dub[0, 2]
            return np.concatenate([best, dub[1:]]), status
        dub[:, 2] += best[0, 2] - dub[-1, 2]
        return np.concatenate([dub, best[1:]]), status


@dataclass(frozen=True)
class FreeSE2(Family):
    planner: str = "RRTConnect"
    reuses_route = True

    @property
    def rank(self) -> int:
        return 0 if self.lead else 5

    @property
    def lead(self) -> bool:
        # free-heading RRTConnect (vectorized motion checks) finds long headland routes best
        return self.planner == "RRTConnect"

    @property
    def name(self) -> str:
        return f"se2-{self.planner}"

    def sample(self, ctx, budget_s, checks, shortest, spent, search=True):
        from ompl import base as ob
        e, field, robot = self.ends, ctx.field, ctx.robot
        return solve(ob.SE2StateSpace(), ctx.pose_valid, e.pa, e.pb, self.planner, budget_s,
                     checks if self.lead else checks // 4, ctx.config.planner_resolution_m, field,
                     motion=(field.clearance(robot).edge_checker(ctx.config.planner_resolution_m), 1),
                     spent=spent)


@dataclass(frozen=True)
class Positions(Family):
    policy: str = "along"
    reuses_route = True

    @property
    def rank(self) -> int:
        return {"along": 3, "blend": 4, "fixed": 6}[self.policy]

    @property
    def name(self) -> str:
        return f"xy-{self.policy}"

    @property
    def motion(self):
        return positions_motion(self.policy)

    def sample(self, ctx, budget_s, checks, shortest, spent, search=True):
        from ompl import base as ob
        e, field, robot = self.ends, ctx.field, ctx.robot
        h0, h1 = e.pa[2], e.pb[2]
        if self.policy == "fixed" and abs(wrap_mpi_pi(h0 - h1)) > 1e-6:
            return None, "fixed heading needs equal start and goal headings"
        if not search:
            return None, NOT_SEARCHED

        edge_clear = field.clearance(robot).edge_checker(ctx.config.planner_resolution_m)

        def edge(x0, y0, _t0, x1, y1, _t1):
            # the positions clear at the start heading and at the goal heading (each held along
            # the edge: its wrap is of zero)
            n = edge_clear(x0, y0, h0, x1, y1, h0)
            return n if n < 0 else edge_clear(x0, y0, h1, x1, y1, h1)
        poses, status = solve(ob.RealVectorStateSpace(2), ctx.position_valid((h0, h1)), e.pa, e.pb,
                              "RRTConnect", budget_s, checks, ctx.config.planner_resolution_m, field,
                              motion=(edge, 2), spent=spent)
        if poses is not None:
            poses[:, 2] = headings(poses[:, :2], self.policy, h0, h1, e.off_a, e.off_b)
            if abs(wrap_mpi_pi(poses[-1, 2] - h1)) > 1e-6:
                # a position path too short to turn the heading (start and goal at one place)
                return None, f"the {self.policy} heading does not reach the goal's along this position path"
        return poses, status


@dataclass(frozen=True)
class Crab(Family):
    """A straight shift from rail A's end to rail B's at one heading: sideways across the
    headland when the gaps' ends face each other, with a turn on the spot by pi at B's end
    when B is to be entered the other way round. The poses are checked every planner
    resolution (the smoothed path is checked again); the robot stops at the corners and for the
    turn."""

    rank = 1
    stops = True

    @property
    def name(self) -> str:
        return "crab"

    def sample(self, ctx, budget_s, checks, shortest, spent, search=True):
        e = self.ends
        turn = wrap_mpi_pi(e.pb[2] - e.pa[2])
        n = max(2, int(math.ceil(e.gap_m / ctx.config.planner_resolution_m)) + 1)
        u = np.linspace(0.0, 1.0, n)[:, None]
        poses = np.column_stack([e.pa[:2] + u * (e.pb[:2] - e.pa[:2]), np.full(n, e.pa[2])])
        if abs(turn) > 1e-6:
            if abs(abs(turn) - math.pi) > 1e-6:
                return None, "a crab joins rail ends whose headings are equal or opposite"
            for d in (turn, -turn):
                spun = spin_poses(poses[-1], d)
                if ctx.field.clearance(ctx.robot).all_clear(spun):
                    break
            else:
                return None, "no room to turn on the spot"
            poses = np.concatenate([poses, spun[1:]])
        spent.append((len(poses), False))
        if not ctx.field.clearance(ctx.robot).all_clear(poses):
            return None, "no room to shift sideways"
        return poses, "Exact solution (crab)"

    def joins(self, full) -> tuple:
        return tuple(sorted(set(spin_joins(full)) | set(corner_joins(full))))


def families(ends: RailEnds, config) -> list[Family]:
    """The families searched between ``ends``, in their order within a rank."""
    out: list[Family] = []
    if not ends.reverses:
        out += [Dubins(ends, r) for r in config.turning_radii_m]
    else:
        # the robot leaves driving one way round and must arrive the other: turn on the spot
        # (ICR at the centre, far from every wheel) where it leaves the rail, then drive
        # car-like; or drive car-like and turn where it reaches the goal's rail
        for r in config.turning_radii_m:
            out += [SpinDubins(ends, r, True), SpinDubins(ends, r, False)]
    if config.controller.steering_pair == "best" and ends.rail_a is not None and ends.rail_b is not None:
        # the controller that chooses its steering pair can shift sideways between the gaps
        # (the paper's pair cannot: a crab is singular in its chart)
        out.append(Crab(ends))
    out += [FreeSE2(ends, p) for p in config.planners]
    out += [Positions(ends, p) for p in POLICIES]
    return out


def headings(xy, policy, h0, h1, offset0, offset1):
    """Heading along a position path by policy (xy (K, 2)): ``along`` the motion (plus an
    offset blended from start to goal), ``fixed`` at h0, or ``blend`` from h0 to h1."""
    seg = np.diff(xy, axis=0)
    length = np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])
    frac = length / length[-1] if length[-1] > 0 else np.zeros(len(xy))
    if policy == "blend":
        dh = wrap_mpi_pi(h1 - h0)
        return h0 + frac * dh
    if policy == "fixed":
        return np.full(len(xy), h0)
    motion = np.arctan2(seg[:, 1], seg[:, 0])
    motion = np.concatenate([motion, motion[-1:]])
    motion = unwrap(motion)
    off = offset0 + frac * wrap_mpi_pi(offset1 - offset0)
    return motion + off


def policy_on_route(poses, policy, ends: RailEnds, field, robot):
    """The positions of a found route (K, 3) with headings by ``policy``; None when the
    policy cannot join the end headings or a pose is not clear."""
    pa, pb = ends.pa, ends.pb
    h0, h1 = pa[2], pb[2]
    if policy == "fixed" and abs(wrap_mpi_pi(h0 - h1)) > 1e-6:
        return None
    out = poses.copy()
    out[:, 2] = headings(poses[:, :2], policy, h0, h1, ends.off_a, ends.off_b)
    out[:, 2] += pa[2] - out[0, 2]
    if abs(wrap_mpi_pi(out[-1, 2] - h1)) > 1e-6 or not field.clearance(robot).all_clear(out):
        return None
    return out
