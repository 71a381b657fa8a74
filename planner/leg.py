"""One leg: candidates -> smoothing -> scoring -> timing -> the best accepted
(:func:`plan_leg`), in the caller's process.

OMPL's random numbers are process-global: :func:`plan_leg` re-seeds OMPL's seed generator
from the plan's seed and the leg's index (:func:`leg_seed`), so a leg is planned alike alone
or in a survey, by any worker, bit for bit, when the wall clock did not cut its sampling short
(searches stop on a count of validity checks first; the time budget is the safety net). A leg
where it did says so (LegPlan.sampling_cut_by_clock, report.json).
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from fieldplan.checks import Range, number

from .candidates import RawCandidate, leg_candidates
from .config import PlanConfig
from .path import PiecewisePath, SmoothPath
from .rails import rails
from .recheck import clear_along
from .results import Candidate, LegPlan, PlanError, count_candidates
from .scoring import score_path
from .smoothing import smooth
from .timed_score import timed_score
from .timing import min_duration_s, time_path
from .verdicts import LegStatus, Reason, ReasonKind, Verdict

#: Smoothing penalties tried in turn (a smaller one follows the sampled path more closely).
SMOOTHING_LAMBDAS = (1e-2, 1e-3, 1e-4, 1e-5)
#: Step of the clearance re-check of a smoothed path: 5x finer than the planner's.
RECHECK_FACTOR = 5
#: Largest pointwise distance (m) under which two candidate paths are the same route.
DUPLICATE_DISTANCE_M = 0.5


def leg_seed(seed: int, index: int) -> int:
    """OMPL's seed for leg ``index`` of a plan with ``seed``: a leg is sampled alike whether it
    is planned alone (:func:`plan_leg` with its index) or in a survey, by any worker."""
    return int(seed) * 1009 + int(index) + 1



def _pose(name, p):
    a = np.asarray(p, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise PlanError(f"{name}: expected a finite pose (x, y, theta) in m, m, rad, got {p!r}")
    return a


def _smooth_checked(raw: RawCandidate, field, robot, config, cleared=None):
    """A smoothed path (pieces between the stops) that keeps every clearance on a fine grid,
    or None and why; ``cleared`` keeps the verdicts of the straight runs checked
    (fieldplan.planner.recheck.clear_along), shared by the candidates of a leg."""
    bounds = [0, *raw.stops, len(raw.poses) - 1]
    pieces = []
    for a, b in zip(bounds[:-1], bounds[1:]):
        piece, why = _smooth_piece(raw.poses[a:b + 1], field, robot, config, cleared)
        if piece is None:
            return None, why
        if pieces:
            # the robot stands still at a join: start exactly where the last piece ended
            # (each fit keeps its ends only to within its error), and check it again there
            piece = piece.shifted(pieces[-1](np.array([pieces[-1].length_m]), 0)[0] - piece(np.array([0.0]), 0)[0])
            if not clear_along(piece, field.clearance(robot), config.planner_resolution_m / RECHECK_FACTOR, cleared):
                return None, "a piece moved onto its join broke clearance"
        pieces.append(piece)
    return (pieces[0] if len(pieces) == 1 else PiecewisePath(pieces)), ""


def _smooth_piece(poses, field, robot, config, cleared=None):
    step = config.planner_resolution_m / RECHECK_FACTOR
    for lam in SMOOTHING_LAMBDAS:
        path = smooth(poses, robot, lam)
        if path is None:
            return None, "degenerate path"
        q = path(np.array([0.0, path.length_m]), 0)
        ends_ok = np.allclose(q[0], poses[0], atol=0.02) and np.allclose(q[-1], poses[-1], atol=0.02)
        if ends_ok and clear_along(path, field.clearance(robot), step, cleared):
            return path, ""
    return None, "smoothing broke clearance at every smoothing level"


def _distance(p1: SmoothPath, p2: SmoothPath, rho: float = 0.8) -> float:
    """Largest pose distance (heading weighted by rho) at 64 equal fractions of s."""
    f = np.linspace(0.0, 1.0, 64)
    d = p1(f * p1.length_m, 0) - p2(f * p2.length_m, 0)
    return float(np.max(np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2 + (rho * d[:, 2]) ** 2)))


def _evaluate_raws(raws, field, robot, config, timings):
    cands = []
    kept_paths = []
    runs, cleared = {}, {}        # the straight runs scored and checked: the candidates share their rails
    for raw in raws:
        if raw.poses.shape[0] == 0:
            continue
        t0 = time.perf_counter()
        path, why = _smooth_checked(raw, field, robot, config, cleared)
        timings["smoothing_s"] += time.perf_counter() - t0
        if path is None:
            cands.append(Candidate(raw.family, raw.route, None, None, Verdict.DROPPED,
                                   (Reason(ReasonKind.SMOOTHING, why),)))
            continue
        if any(_distance(path, p) < DUPLICATE_DISTANCE_M for p in kept_paths):
            continue
        kept_paths.append(path)
        t0 = time.perf_counter()
        score = score_path(path, field, robot, config, runs)
        timings["scoring_s"] += time.perf_counter() - t0
        cands.append(Candidate(raw.family, raw.route, path, score, score.verdict, score.reasons))
    return cands


def _time_accepted(cands, robot, config, timings, start_speed_m_s=0.0):
    """Time the accepted candidates with TOPPRA, fastest-looking first: one whose least
    possible duration (:func:`min_duration_s`) exceeds the best timed one cannot be chosen and
    is left untimed (its verdict stays accepted, the reason says so). The choice is the same
    as timing them all. From a moving start every candidate is timed (the bound is for a start
    at rest)."""
    out = list(cands)
    t0 = time.perf_counter()
    bounds = {i: (min_duration_s(c.path, robot, config) if start_speed_m_s == 0.0 else 0.0)
              for i, c in enumerate(cands) if c.verdict is Verdict.ACCEPTED}
    timings["timing_s"] += time.perf_counter() - t0
    best = math.inf
    for i in sorted(bounds, key=lambda i: (bounds[i], i)):
        c, bound = cands[i], bounds[i]
        if bound > best:
            out[i] = Candidate(c.family, c.route, c.path, c.score, Verdict.ACCEPTED,
                               (Reason(ReasonKind.NOT_TIMED, f"not timed: at least {bound:.1f} s, slower "
                                       f"than the chosen {best:.1f} s"),))
            continue
        t0 = time.perf_counter()
        res = time_path(c.path, robot, config, start_speed_m_s=start_speed_m_s)
        timings["timing_s"] += time.perf_counter() - t0
        if not res.success:
            out[i] = Candidate(c.family, c.route, c.path, c.score, Verdict.REJECTED,
                               (Reason(ReasonKind.TIMING, f"timing: {res.message}"),))
            continue
        t0 = time.perf_counter()
        ts = timed_score(res.trajectory, config.controller, config.score_step_m / config.cruise_speed_m_s)
        timings["scoring_s"] += time.perf_counter() - t0
        why = timed_reasons(ts, config)
        if why:
            out[i] = Candidate(c.family, c.route, c.path, c.score, Verdict.REJECTED, why, None, ts)
            continue
        out[i] = Candidate(c.family, c.route, c.path, c.score, Verdict.ACCEPTED, (), res.trajectory, ts)
        best = min(best, res.trajectory.duration_s)
    return out


def timed_reasons(ts, config) -> tuple:
    """Why a timed trajectory cannot be driven as planned (empty when it can): kappa above the
    limit above the engagement speed, or driving in reverse where the plan is for forward.

    Parameters
    ----------
    ts : TimedScore
        A timed trajectory's score (:func:`fieldplan.planner.timed_score.timed_score`).
    config : PlanConfig
        The limit and the direction of travel.

    Returns
    -------
    tuple of Reason
    """
    out = []
    if not ts.within(config.kappa_limit):
        out.append(Reason(ReasonKind.TIMED_KAPPA, (
            f"kappa {ts.max_kappa:.3g} > {config.kappa_limit:.3g} on the timed trajectory at t = {ts.t_s:.2f} s, "
            f"s = {ts.s_m:.1f} m (x {ts.xy[0]:.1f}, y {ts.xy[1]:.1f}), speed {ts.speed_m_s:.2f} m/s (the "
            "time-optimal speed there: no timing within the robot's limits is faster)"), ts.s_m, ts.xy))
    if config.direction == "forward" and ts.reverse_from is not None:
        t, s, xy = ts.reverse_from
        out.append(Reason(ReasonKind.DIRECTION, (
            f"drives {ts.reverse_m:.1f} m in reverse ({100 * ts.reverse_share:.0f} %), from t = {t:.1f} s, "
            f"s = {s:.1f} m (x {xy[0]:.1f}, y {xy[1]:.1f}); the plan is for forward only"), s, xy))
    return tuple(out)


def _assemble_leg(index, from_id, to_id, start, goal, cands, t_start, timings, config, cut):
    accepted = [c for c in cands if c.verdict is Verdict.ACCEPTED]
    timed = [c for c in accepted if c.trajectory is not None]
    head = (index, from_id, to_id, tuple(start), tuple(goal))
    if timed:
        best = min(timed, key=lambda c: (c.trajectory.duration_s, c.score.max_kappa))
        return LegPlan(*head, LegStatus.PLANNED, f"{len(accepted)} of {len(cands)} candidates accepted",
                       best.trajectory, best, tuple(cands), time.perf_counter() - t_start,
                       dict(timings), bool(cut))
    if not cands:
        reason = "no candidate path found (unreachable within the time budget?)"
    else:
        counts = count_candidates(cands)
        kinds = [f"{counts[k]} {label}" for k, label in
                 (("rejected_kappa", "by kappa"), ("rejected_icr", "by ICR distance"),
                  ("rejected_timing", "by timing"), ("rejected_timed_kappa", "by kappa on the timed trajectory"),
                  ("rejected_direction", "for driving in reverse"), ("dropped", "dropped in smoothing")) if counts[k]]
        reason = f"all {len(cands)} candidates rejected: " + ", ".join(kinds)
        found = sum(c.path is not None for c in cands)
        if found < config.candidates_per_leg:
            # the search ended on its budget short of K: more budget is the first thing to try
            reason += (f" (only {found} of {config.candidates_per_leg} candidates found within the "
                       f"{config.time_budget_s:g} s budget: a larger time_budget_s searches further)")
    return LegPlan(*head, LegStatus.FAILED, reason, None, None, tuple(cands), time.perf_counter() - t_start,
                   dict(timings), bool(cut))


def _new_timings():
    return {"candidates_s": 0.0, "smoothing_s": 0.0, "scoring_s": 0.0, "timing_s": 0.0}


def plan_leg(field, robot, start_pose, goal_pose, config: PlanConfig, *, index: int = 0,
             from_id: str = "start", to_id: str = "goal", start_speed_m_s: float = 0.0) -> LegPlan:
    """Plan one leg between two poses, in this process.

    A start or goal where the robot cannot stand, or start and goal at one pose, give a leg
    without a search (failed with the reason, or planned with nothing to drive).

    Parameters
    ----------
    field : Field
        The field.
    robot : RobotParams
        The robot.
    start_pose, goal_pose : array_like, shape (3,)
        x, y (m), theta (rad), local metres.
    config : PlanConfig
        The settings.
    index : int, optional
        The leg's place in a survey; it seeds the search (OMPL's seed generator is reset for
        every leg), so leg k of :func:`plan_survey` is the same as ``plan_leg`` of its poses with
        ``index=k``.
    from_id, to_id : str, optional
        Names of the ends, for the report.
    start_speed_m_s : float, optional
        The robot's speed at the start pose along its body x axis, m/s (negative in reverse;
        default 0, at rest): re-planning from a moving robot. The trajectory then starts at that
        speed, on a path that leaves along the robot's motion (candidates that do not are
        rejected by timing, saying so).

    Returns
    -------
    LegPlan
        The leg.

    Raises
    ------
    PlanError
        If a pose or the start speed is not a finite number within the robot's speed limit.

    Examples
    --------
    >>> from fieldplan import fields, planner
    >>> from fieldplan.controller import RobotParams
    >>> field = fields.load_field(fields.example_path("small"))
    >>> w, cfg = field.waypoints, planner.PlanConfig(time_budget_s=10)
    >>> leg = planner.plan_leg(field, RobotParams.default(), planner.waypoint_pose(w[0]),
    ...                        planner.waypoint_pose(w[1]), cfg)
    >>> str(leg.status), leg.max_kappa <= cfg.kappa_limit, leg.min_icr_distance_m >= cfg.d_min_m
    ('planned', True, True)
    >>> leg.counts()["accepted"] >= 1
    True
    """
    start = _pose("start_pose", start_pose)
    goal = _pose("goal_pose", goal_pose)
    v0 = number("start_speed_m_s", start_speed_m_s, Range(-robot.max_speed_m_s, robot.max_speed_m_s, unit="m/s"),
                error=PlanError)
    t0 = time.perf_counter()
    try:
        return _leg(field, robot, start, goal, config, index, from_id, to_id, v0, t0)
    except MemoryError:
        # what the search and the candidates hold did not fit: this leg fails, the others go on
        return LegPlan(index, from_id, to_id, tuple(start), tuple(goal), LegStatus.FAILED,
                       "out of memory planning this leg (its candidates did not fit: plan it with fewer "
                       "candidates_per_leg, or on a machine with more memory)", None, None, (),
                       time.perf_counter() - t0, _new_timings())


def _leg(field, robot, start, goal, config, index, from_id, to_id, v0, t0) -> LegPlan:
    """plan_leg's search and candidates for checked poses."""
    early = _leg_without_search(index, from_id, to_id, start, goal, field, robot, t0)
    if early is not None and not (v0 != 0.0 and early.status is LegStatus.PLANNED):
        return early
    if early is not None:
        return dataclasses.replace(early, status=LegStatus.FAILED,
                                   reason=f"the robot moves at {v0:+.2f} m/s at the goal pose: it cannot stop there")
    from ompl import util
    # OMPL logs an error when the seed changes after the first draw, and re-seeds anyway
    util.setLogLevel(util.LOG_NONE)
    util.RNG.setSeed(leg_seed(config.seed, index))
    util.setLogLevel(util.LOG_ERROR)
    leg_rails = (tuple(rails(field, robot, start)), tuple(rails(field, robot, goal)))
    if config.direction == "forward":
        why = forward_problem(leg_rails, start, goal, from_id, to_id)
        if why:
            return LegPlan(index, from_id, to_id, tuple(start), tuple(goal), LegStatus.FAILED, why, None, None, (),
                           time.perf_counter() - t0, _new_timings(), rails=leg_rails)
    raws, cut = leg_candidates(field, robot, start, goal, config, leg_rails)
    leg = _finish_leg(index, from_id, to_id, start, goal, raws, field, robot, config,
                      time.perf_counter() - t0, cut, v0)
    return dataclasses.replace(leg, rails=leg_rails)


#: Start and goal closer than this (m, and rad of heading) are one pose: nothing to drive.
SAME_POSE_M = 1e-3
SAME_POSE_RAD = 1e-4


def pose_problem(field, robot, pose) -> str:
    """What keeps the robot from standing at a pose.

    Parameters
    ----------
    field : Field
        The field.
    robot : RobotParams
        The footprint.
    pose : array_like, shape (3,)
        x, y (m), theta (rad).

    Returns
    -------
    str
        '' when the robot can stand there; else which wheel on which band, or the body past
        free ground.
    """
    q = np.asarray(pose, dtype=float)[None]
    wheels = field.band_clearance(field.clearance(robot).wheel_points(q)[0]) - robot.wheel_width_m / 2.0
    bad = [f"wheel {i + 1} on a crop band ({-c:.2f} m in)" if c < 0 else
           f"wheel {i + 1} {c:.2f} m from a crop band (less than the {field.clearance_m:g} m margin)"
           for i, c in enumerate(wheels) if c < field.clearance_m]
    body = float(field.clearance(robot).body_clearance(q)[0])
    if body < field.clearance_m:
        bad.append(f"the body reaches {field.clearance_m - body:.2f} m past free ground (edge or obstacle)")
    return ", ".join(bad)


def forward_problem(leg_rails, start, goal, from_id="start", to_id="goal") -> str:
    """Why a leg cannot be driven forwards from its start to its goal ('' when it may be).

    Between rows the robot can only drive along its crop gap, so it leaves the start forwards
    only if the gap opens ahead of it, and reaches the goal forwards only if the goal's gap
    opens behind the goal's heading.

    Parameters
    ----------
    leg_rails : tuple of 2 sequences of Rail
        The rails of the start and of the goal (empty: not between rows).
    start, goal : array_like, shape (3,)
        The poses.
    from_id, to_id : str, optional
        Their names, for the words.

    Returns
    -------
    str
    """
    rails_a, rails_b = leg_rails
    hint = ("; direction 'either' drives it backwards, and a waypoint taken either way (--waypoint-direction "
            "either, or its 'direction' property) turns it round")
    if rails_a and not any(abs(math.remainder(r.direction - start[2], 2 * math.pi)) < 1e-6 for r in rails_a):
        return f"driving forwards the robot cannot leave {from_id}: its crop gap opens only behind it" + hint
    if rails_b and not any(abs(math.remainder(r.direction - goal[2] - math.pi, 2 * math.pi)) < 1e-6
                           for r in rails_b):
        return (f"driving forwards the robot cannot reach {to_id}: its crop gap opens only ahead of the "
                "heading it must arrive with (it would arrive backwards)" + hint)
    return ""


def _leg_without_search(index, from_id, to_id, start, goal, field, robot, t0):
    """The leg when it needs no search: a pose the robot cannot stand at (failed, saying
    why), or start and goal at the same pose (planned, nothing to drive); else None."""
    head = (index, from_id, to_id, tuple(start), tuple(goal))
    for name, p in (("start", start), ("goal", goal)):
        why = pose_problem(field, robot, p)
        if why:
            return LegPlan(*head, LegStatus.FAILED, f"the robot cannot stand at the {name} pose "
                           f"(x {p[0]:.2f}, y {p[1]:.2f}, heading {math.degrees(p[2]):.1f} deg): {why}",
                           None, None, (), time.perf_counter() - t0, _new_timings())
    d_heading = abs(math.remainder(goal[2] - start[2], 2.0 * math.pi))
    if np.hypot(*(goal[:2] - start[:2])) < SAME_POSE_M and d_heading < SAME_POSE_RAD:
        return LegPlan(*head, LegStatus.PLANNED, "start and goal are the same pose: nothing to drive", None,
                       None, (), time.perf_counter() - t0, _new_timings())
    return None


def _finish_leg(index, from_id, to_id, start, goal, raws, field, robot, config, t_cand, cut, start_speed_m_s=0.0):
    timings = _new_timings()
    timings["candidates_s"] = t_cand
    t_start = time.perf_counter() - t_cand
    cands = _evaluate_raws(raws, field, robot, config, timings)
    cands = _time_accepted(cands, robot, config, timings, start_speed_m_s)
    leg = _assemble_leg(index, from_id, to_id, start, goal, cands, t_start, timings, config, cut)
    return dataclasses.replace(leg, raw_candidates=sum(1 for r in raws if r.poses.shape[0]))

