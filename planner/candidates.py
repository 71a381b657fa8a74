"""Candidate paths for one leg: the search that schedules the families.

A leg from a waypoint between rows runs along its gap to the headland (fieldplan.planner.rails),
across the headland and along the goal's gap. The headland part comes from rounds over the search
families (fieldplan.planner.families, OMPL queries in fieldplan.planner.search) until K distinct
candidates are found, the round limit or the budget is reached, counting the headland lanes, built
without a search (fieldplan.planner.lanes), which fill up what the search leaves; the lanes are
made as far as they are counted or taken, in their fixed order. The budget is a count of validity
checks, so the result does not depend on the machine's speed; the clock bounds the leg. Every route
a free search finds is also driven car-like (Dubins arcs through its corners) and with the other
heading policies; a family whose motion is driven so along its route is not searched in the first
round (it would look for the same: only its shortest Dubins path is tried), nor is one on a Dubins
space (``Family.first_round_search``: such a search runs to its budget on a headland); later rounds
search them.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from fieldplan.angles import wrap_mpi_pi

from .assembly import signature as path_signature
from .assembly import unwrap
from .families import (POLICIES, Positions, SearchContext, car_like_motion, families, policy_on_route,
                       positions_motion)
from .lanes import guided_dubins, headland_paths, spin_joins
from .rails import in_crop, rail_ends

@dataclass(frozen=True)
class RawCandidate:
    """One sampled path: poses (K, 3) (x, y, theta unwrapped) from start to goal."""

    family: str
    route: int
    poses: np.ndarray
    planner_status: str
    stops: tuple = ()          # indices into poses where the robot comes to rest (joins)
    #: the poses at 64 equal arc-length fractions (for telling candidates apart; made of the
    #: poses when not given), or None for no poses
    signature: np.ndarray | None = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        if self.poses.shape[0] and self.signature is None:
            object.__setattr__(self, "signature", path_signature(self.poses))

    def near(self, signature) -> bool:
        """Whether a path of this ``signature`` is within DISTINCT_M of this candidate."""
        return self.signature is not None and _signature_distance(self.signature, signature) < DISTINCT_M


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


#: Share of the leg's budget of the lead family (free-heading RRTConnect) in the first round.
LEAD_SHARE = 0.5


def _signature_distance(a, b, rho: float = 0.8) -> float:
    """Largest distance between two path signatures, in m with heading differences weighted
    by rho (paths that share their rails differ only in the headland, so a mean would hide
    that; the same line driven crabwise or turning differs in heading only, which matters for
    kappa)."""
    diff = a - b
    return float(np.max(np.sqrt(diff[:, 0] ** 2 + diff[:, 1] ** 2 + (rho * diff[:, 2]) ** 2)))


def leg_candidates(field, robot, start, goal, config, leg_rails) -> tuple[list[RawCandidate], bool]:
    """Sample candidate paths for one leg from pose ``start`` to pose ``goal`` (x, y, theta),
    whose rails (fieldplan.planner.rails.rails of each) are ``leg_rails`` = (start's, goal's).

    Returns the raw (unsmoothed) candidates (an empty list when nothing was found) and whether
    the wall clock cut the sampling short (the leg's time budget ran out, or a search stopped on
    its share of it rather than on its count of validity checks): only then can the same seed
    give a different result on another run or machine.
    """
    t_end = time.monotonic() + config.time_budget_s
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    routes = rail_ends(*leg_rails, start, goal, forward=config.direction == "forward")

    pose_valid = field.clearance(robot).pose_checker()

    def position_valid(headings):
        # a position path has no heading yet: it must be clear at the start and goal headings
        # (the heading policy's result is checked again after smoothing)
        def valid(x, y, _):
            for h in headings:
                if not pose_valid(x, y, h):
                    return False
            return True
        return valid

    ctx = SearchContext(field, robot, config, pose_valid, position_valid)
    out: list[RawCandidate] = []
    direct = _direct(field, robot, start, goal)
    if direct is not None:
        out.append(RawCandidate("direct", 0, direct, "Exact solution"))
    # car-like runs round the headland along fixed lanes: no search, so long legs (hundreds of
    # metres of headland, where a sampling search spends its budget) get routes by
    # construction; they count towards K from the start and fill up what the search leaves,
    # made only as far as they are asked for (_Lanes)
    lanes = _Lanes(routes, field, robot, config, list(out))
    spare = {}                    # number of searched candidates -> lanes distinct from them
    fams = [f for ends in routes for f in families(ends, config)]
    # interleave routes so that a short budget still sees both
    fams.sort(key=lambda f: (f.rank, f.ends.route))
    n_lead = sum(f.lead for f in fams) or 1
    # rounds over the families until K distinct candidates, the round limit or the budget;
    # the budget is counted in validity checks (CHECKS_PER_BUDGET_S per second of it), so the
    # result does not depend on the machine's speed; the clock bounds the leg
    pool = config.time_budget_s * CHECKS_PER_BUDGET_S
    used, clock_cut = 0, False
    motions = {}                  # route -> the motions (Family.motion) driven along it so far
    attempts = [(r, fam) for r in range(MAX_ROUNDS) for fam in fams]
    for i, (rnd, fam) in enumerate(attempts):
        distinct = sum(1 for c in out if c.poses.shape[0])
        if rnd > 0 and distinct < config.candidates_per_leg:
            if len(out) not in spare:
                spare[len(out)] = len(lanes.distinct_from(out, config.candidates_per_leg - distinct))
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
        # the first round gives every family a fair share (the lead family LEAD_SHARE of the
        # budget, the others the rest); later rounds split what is left
        in_round = len(fams) - (i % len(fams))
        if rnd == 0:
            share = pool * (LEAD_SHARE if fam.lead else (1 - LEAD_SHARE) / max(1, len(fams) - n_lead))
        else:
            share = left / in_round
        checks = int(max(MIN_QUERY_CHECKS, min(left, share)))
        budget = min(left_s, CLOCK_SLACK * checks / CHECKS_PER_BUDGET_S)
        spent = []
        # a family whose motion is known along this route (a found route driven car-like or by
        # a heading policy) would search for the same, and one on a Dubins space searches to
        # its budget: the first round runs only their part without a search (the shortest
        # Dubins path); later rounds, short of K, search
        shortest_only = rnd == 0 and (not fam.first_round_search or (
            fam.motion is not None and fam.motion in motions.get(fam.ends.route, ())))
        poses, status = fam.sample(ctx, budget, checks, rnd == 0, spent, not shortest_only)
        used += sum(n for n, _ in spent)
        clock_cut |= any(by_clock for _, by_clock in spent)
        ends = fam.ends
        if poses is None:
            if rnd == 0:
                out.append(RawCandidate(fam.name, ends.route, np.empty((0, 3)), status))
            continue
        # align the planned part with the rails' headings (unwrap across the joins)
        poses[:, 2] = unwrap(poses[:, 2])
        poses[:, 2] += ends.pa[2] - poses[0, 2]
        found = [(fam.name, poses, fam.joins)]
        if fam.reuses_route:
            # car-like motion along the route this search found (Dubins arcs through its corners)
            for r in config.turning_radii_m:
                g = guided_dubins(poses, r, ends, field, robot, config)
                if g is not None:
                    found.append((f"dubins-{r:g}-guided", g, spin_joins))
                    motions.setdefault(ends.route, set()).add(car_like_motion(r))
            # and the other heading policies on the same positions (a long headland route is
            # costly to find and cheap to re-use)
            for policy in POLICIES:
                if isinstance(fam, Positions) and fam.policy == policy:
                    continue
                p = policy_on_route(poses, policy, ends, field, robot)
                if p is not None:
                    found.append((f"{policy}-on-{fam.name}", p, None))
                    motions.setdefault(ends.route, set()).add(positions_motion(policy))
        for fam_name, p, joins in found:
            full = ends.assemble(p)
            sig = path_signature(full)
            if any(c.near(sig) for c in out):
                continue
            out.append(RawCandidate(fam_name, ends.route, full, status, joins(full) if joins else (), sig))
    fill = config.candidates_per_leg - sum(1 for o in out if o.poses.shape[0])
    return out + lanes.distinct_from(out, max(0, fill)), clock_cut


class _Lanes:
    """The headland lanes of a leg (fieldplan.planner.lanes.headland_paths of each of its
    ``routes``, at most K a route, none within DISTINCT_M of an earlier one or of ``taken``),
    made in that order as far as :meth:`distinct_from` asks: the first lanes distinct from
    the search's candidates are the same as when every lane is made first, and most legs ask
    for a few or none (the search finds K). Made without the clock (a bounded amount of work:
    no search), so that they do not depend on how long the search took."""

    def __init__(self, routes, field, robot, config, taken):
        self.made: list[RawCandidate] = []
        self._more = self._making(routes, field, robot, config, taken)

    def _making(self, routes, field, robot, config, taken):
        for ends in routes:
            found = 0
            for name, full in headland_paths(ends, field, robot, config):
                sig = path_signature(full)
                if any(c.near(sig) for c in taken + self.made):
                    continue
                self.made.append(RawCandidate(name, ends.route, full, "Exact solution (headland lane)",
                                              spin_joins(full), sig))
                yield
                found += 1
                if found >= config.candidates_per_leg:
                    break

    def distinct_from(self, found, n: int) -> list[RawCandidate]:
        """The first ``n`` lanes farther than DISTINCT_M from every path in ``found`` (fewer
        when there are not so many)."""
        out, k = [], 0
        while len(out) < n and (k < len(self.made) or next(self._more, False) is None):
            c = self.made[k]
            k += 1
            if not any(o.near(c.signature) for o in found):
                out.append(c)
        return out


def _direct(field, robot, start, goal):
    """A straight run when start and goal share a gap (or free ground) and a heading."""
    if abs(wrap_mpi_pi(start[2] - goal[2])) > 1e-6:
        return None
    d = goal[:2] - start[:2]
    length = float(np.hypot(*d))
    if length < 1e-6:
        return None
    # motion along the heading axis only (a 4WS robot could crab, but not across rows)
    if abs(math.sin(math.atan2(d[1], d[0]) - start[2])) > 1e-3 and in_crop(field, robot, start):
        return None
    n = max(2, int(length / 0.05) + 1)
    f = np.linspace(0.0, 1.0, n)
    poses = np.column_stack([start[0] + f * d[0], start[1] + f * d[1], np.full(n, start[2])])
    if not field.clearance(robot).all_clear(poses):
        return None
    return poses
