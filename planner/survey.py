"""Legs and the survey: candidates -> smoothing -> scoring -> timing -> the best accepted.

OMPL's random numbers are process-global, so a survey's legs are planned in worker processes
of their own (forked from the caller where that is safe, :func:`stream_legs`), OMPL's seed
generator re-seeded from the plan's seed for every leg: the same seed and configuration give
the same plan, bit for bit, for every leg whose sampling the wall clock did not cut short
(searches stop on a count of validity checks first; the time budget is the safety net). A leg
where it did says so (LegPlan.sampling_cut_by_clock, report.json), and it does not change the
legs after it. The workers also keep OMPL's native objects out of the caller's process.
"""

from __future__ import annotations

import dataclasses
import math
import os
import pickle
import signal
import subprocess
import sys
import tempfile
import threading
import time
import traceback
from dataclasses import dataclass, field

import numpy as np

from fieldplan import FieldplanError
from fieldplan.lifetime import guard, parent_alive
from .candidates import RawCandidate, leg_candidates
from .rails import rail_length_m, rails
from .config import PlanConfig
from .path import PiecewisePath, SmoothPath, fine_grid, smooth
from .scoring import Score, score_path
from .timing import Trajectory, min_duration_s, time_path
from .verdicts import LegStatus, Reason, ReasonKind, Verdict

#: Smoothing penalties tried in turn (a smaller one follows the sampled path more closely).
SMOOTHING_LAMBDAS = (1e-2, 1e-3, 1e-4, 1e-5)
#: Step of the clearance re-check of a smoothed path: 5x finer than the planner's.
RECHECK_FACTOR = 5
#: Largest pointwise distance (m) under which two candidate paths are the same route.
DUPLICATE_DISTANCE_M = 0.5


class PlanError(FieldplanError):
    """Bad planning input (poses, waypoints): the message names it."""


@dataclass(frozen=True)
class Candidate:
    """One candidate of a leg, with its scores and why it was kept or not.

    Parameters
    ----------
    family : str
        The family that proposed it (rail, lane, Dubins, OMPL...).
    route : int
        Which route of the family.
    path : SmoothPath or None
        The smoothed path (None when smoothing failed).
    score : Score or None
        Its scores.
    verdict : Verdict
        Accepted, rejected or chosen.
    reasons : tuple of Reason
        Why it was not chosen.
    trajectory : Trajectory or None, optional
        The timed path, for the candidates that were timed.
    """

    family: str
    route: int
    path: SmoothPath | None
    score: Score | None
    verdict: Verdict
    reasons: tuple               # Reason records
    trajectory: Trajectory | None = None

    @property
    def path_xy(self):
        if self.path is None:
            return None
        return self.path(fine_grid(self.path.length, 0.25), 0)[:, :2]

    @property
    def worst_xy(self):
        if self.score is None:
            return None
        kinds = {r.kind for r in self.reasons}
        if ReasonKind.ICR in kinds and ReasonKind.KAPPA not in kinds:
            return self.score.min_icr_xy
        return self.score.max_kappa_xy


@dataclass(frozen=True)
class LegPlan:
    """The plan of one leg: the chosen trajectory (or none) and all candidates.

    Parameters
    ----------
    index : int
        Its place in the survey.
    from_id, to_id : str
        The waypoints it joins.
    start, goal : tuple of 3 floats
        Poses x, y (m), theta (rad), local metres.
    status : LegStatus
        Planned or failed.
    reason : str
        Why it failed, in words ('' when planned).
    trajectory : Trajectory or None
        The chosen timed path.
    chosen : Candidate or None
        The chosen candidate.
    candidates : tuple of Candidate
        All candidates, accepted and rejected.
    planning_time_s : float
        Wall time, s.
    timings_s : dict, optional
        Wall time by stage, s.
    sampling_cut_by_clock : bool, optional
        The wall-clock budget, not the count of validity checks, ended some candidate search:
        the one case where the same seed and configuration may give another plan of this leg.
    raw_candidates : int, optional
        Distinct candidate paths the search found, before smoothing.
    """

    index: int
    from_id: str
    to_id: str
    start: tuple
    goal: tuple
    status: LegStatus
    reason: str
    trajectory: Trajectory | None
    chosen: Candidate | None
    candidates: tuple
    planning_time_s: float
    timings_s: dict = field(default_factory=dict)
    #: the wall-clock budget, not the count of validity checks, ended some candidate search:
    #: the one case where the same seed and configuration may give another plan of this leg
    sampling_cut_by_clock: bool = False
    #: distinct candidate paths the search found (before smoothing)
    raw_candidates: int = 0

    @property
    def success(self) -> bool:
        return self.status is LegStatus.PLANNED

    @property
    def path_xy(self):
        return self.chosen.path_xy if self.chosen is not None else None

    @property
    def length_m(self):
        return self.chosen.score.length_m if self.chosen is not None else None

    @property
    def duration_s(self):
        return self.trajectory.duration if self.trajectory is not None else None

    @property
    def max_kappa(self):
        return self.chosen.score.max_kappa if self.chosen is not None else None

    @property
    def min_icr_distance_m(self):
        return self.chosen.score.min_icr_distance_m if self.chosen is not None else None

    @property
    def rejected(self):
        """(path_xy, reasons) of the candidates not kept, for the plan file."""
        return [(c.path_xy, c.reasons) for c in self.candidates
                if c.verdict is Verdict.REJECTED and c.path is not None]

    def counts(self) -> dict:
        """Candidates by verdict and rejection reason kind.

        Returns
        -------
        dict
            ``{name: count}``.
        """
        return count_candidates(self.candidates)


def count_candidates(cands) -> dict:
    """Candidates by verdict and rejection reason kind (a candidate may have several)."""
    out = {"accepted": 0, "rejected_kappa": 0, "rejected_icr": 0, "rejected_timing": 0, "dropped": 0}
    for c in cands:
        if c.verdict in (Verdict.ACCEPTED, Verdict.DROPPED):
            out[c.verdict.value] += 1
            continue
        kinds = {r.kind for r in c.reasons}
        for key, kind in (("rejected_kappa", ReasonKind.KAPPA), ("rejected_icr", ReasonKind.ICR),
                          ("rejected_timing", ReasonKind.TIMING)):
            if kind in kinds:
                out[key] += 1
    return out


@dataclass(frozen=True)
class SurveyPlan:
    """All legs of a survey in order, with totals.

    Parameters
    ----------
    field : Field
        The field planned.
    robot : RobotParams
        The robot.
    config : PlanConfig
        The settings.
    order : tuple of str
        Waypoint ids in driving order.
    legs : tuple of LegPlan
        The legs.
    planning_time_s : float
        Wall time, s.
    """

    field: object
    robot: object
    config: PlanConfig
    order: tuple                 # waypoint ids in driving order
    legs: tuple
    planning_time_s: float

    @property
    def success(self) -> bool:
        return all(leg.success for leg in self.legs)

    @property
    def status(self) -> str:
        return "planned" if self.success else "partial"

    @property
    def total_length_m(self) -> float:
        return float(sum(leg.length_m or 0.0 for leg in self.legs))

    @property
    def total_duration_s(self) -> float:
        return float(sum(leg.duration_s or 0.0 for leg in self.legs))


# -- the worker ---------------------------------------------------------------------------------

class PlannerWorkerError(RuntimeError):
    """The candidate sampling process failed (its error output is in the message)."""


def leg_seed(seed: int, index: int) -> int:
    """OMPL's seed for leg ``index`` of a plan with ``seed``: a leg is sampled alike whether it
    is planned alone (:func:`plan_leg` with its index) or in a survey, by any worker."""
    return int(seed) * 1009 + int(index) + 1


def stream_legs(field_, robot, config, legs, workers: int = 1):
    """Plan legs (index, from_id, to_id, start, goal) in ``workers`` worker processes and yield
    each LegPlan in order as soon as it and those before it are done. Each worker takes the
    next leg nobody has taken yet; a leg's result depends on its own seed only, so the plan is
    the same for any number of workers. The workers and their folder end with this generator
    (closed, interrupted or failed).

    On Linux a process with no other thread forks its workers: they start at once with
    everything it has imported and computed (the field's indexes and distance raster among
    them). Elsewhere (another thread might hold a lock the fork would copy held; other systems
    fork less safely or not at all) they are fresh interpreters (fieldplan.planner._worker), which import
    the planner and read their inputs from a pickle."""
    legs = list(legs)
    with tempfile.TemporaryDirectory(prefix="fieldplan-", ignore_cleanup_errors=True) as tmp:
        procs = []
        try:
            n = max(1, min(int(workers), len(legs)))
            errs = [os.path.join(tmp, f"stderr{w}.txt") for w in range(n)]
            fork = sys.platform.startswith("linux") and threading.active_count() == 1
            if not fork:
                src = os.path.join(tmp, "in.pkl")
                with open(src + ".part", "wb") as fh:
                    pickle.dump((field_, robot, config, legs), fh, protocol=pickle.HIGHEST_PROTOCOL)
                os.replace(src + ".part", src)
            for e in errs:                           # one at a time: those started end with us
                procs.append(_ForkedWorker((field_, robot, config, legs, tmp, os.getpid(), e)) if fork
                             else _FreshWorker(src, tmp, e))
            for i in range(len(legs)):
                path = os.path.join(tmp, f"leg{i}.pkl")
                deadline = time.monotonic() + WORKER_SLACK * config.time_budget_s + 120.0
                while not os.path.exists(path):
                    if all(p.exitcode() is not None for p in procs) and not os.path.exists(path):
                        lines = []
                        for e in errs:
                            if os.path.exists(e):
                                with open(e, "rb") as fh:
                                    lines += fh.read().decode(errors="replace").strip().splitlines()
                        raise PlannerWorkerError("planning failed: " + (lines[-1] if lines else
                                                 f"exit {procs[0].exitcode()}"))
                    if time.monotonic() > deadline:
                        raise PlannerWorkerError(f"planning of leg {legs[i][0]} exceeded its budget")
                    time.sleep(0.01)
                with open(path, "rb") as fh:
                    yield pickle.load(fh)
            end = time.monotonic() + 60.0
            while any(p.exitcode() is None for p in procs) and time.monotonic() < end:
                time.sleep(0.01)
        finally:
            for p in procs:
                p.kill()


#: What ends a worker: a forked one has its handlers for these in place before any arrives.
_WORKER_SIGNALS = (signal.SIGTERM, signal.SIGHUP, signal.SIGINT)


class _ForkedWorker:
    """A worker forked from this process, running :func:`plan_legs_in_worker` (``args``)."""

    def __init__(self, args):
        # until the child has installed its own handlers the signals that end it wait (a fork
        # inherits the mask)
        old = signal.pthread_sigmask(signal.SIG_BLOCK, _WORKER_SIGNALS)
        try:
            self.pid = os.fork()
            if self.pid == 0:
                code = 1
                try:
                    plan_legs_in_worker(*args)
                    code = 0
                except BaseException:
                    traceback.print_exc()
                finally:
                    sys.stderr.flush()
                    os._exit(code)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)
        self._code = None

    def exitcode(self):
        """None while it runs, else its exit code (128 + N when signal N ended it)."""
        if self._code is None:
            pid, status = os.waitpid(self.pid, os.WNOHANG)
            if pid:
                self._code = os.waitstatus_to_exitcode(status)
                if self._code < 0:
                    self._code = 128 - self._code
        return self._code

    def kill(self):
        """End it now (if it runs) and reap it."""
        if self.exitcode() is None:
            os.kill(self.pid, signal.SIGKILL)
            os.waitpid(self.pid, 0)
            self._code = 128 + signal.SIGKILL


class _FreshWorker:
    """A worker in a fresh interpreter (fieldplan.planner._worker), its error output in ``err_path``."""

    def __init__(self, src, folder, err_path):
        with open(err_path, "wb") as err:
            self.proc = subprocess.Popen([sys.executable, "-m", "fieldplan.lifetime", str(os.getpid()), folder,
                                          "fieldplan.planner._worker", src, folder, str(os.getpid())],
                                         stdout=subprocess.DEVNULL, stderr=err)

    def exitcode(self):
        """None while it runs, else its exit code."""
        return self.proc.poll()

    def kill(self):
        """End it now (if it runs) and reap it."""
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


def plan_legs_in_worker(field_, robot, config, legs, outdir, parent, err_path=None):
    """The body of a worker process of :func:`stream_legs`: takes the next leg k nobody has
    claimed (``outdir/claim{k}``, created exclusively), plans it with :func:`plan_leg` and writes
    ``outdir/leg{k}.pkl``, the pickled LegPlan, whole (temporary file and rename); its error
    output goes to ``err_path`` when given.

    It ends with its parent: SIGTERM and SIGHUP end it (fieldplan.lifetime.guard: a parent gone
    without cleaning up, killed hard, leaves it the folder to remove), Ctrl-C is the parent's to
    handle (ignored here), and between legs it also looks whether the parent is still there."""
    if err_path is not None:
        fd = os.open(err_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        os.dup2(fd, 2)
        os.close(fd)
        sys.stderr = open(2, "w", buffering=1, closefd=False)   # whatever the caller had made of it
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    guard(parent, outdir)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _WORKER_SIGNALS)
    for k, (index, from_id, to_id, start, goal) in enumerate(legs):
        if not parent_alive(parent):
            os.kill(os.getpid(), signal.SIGTERM)     # the guard's handler cleans up and exits
        try:
            os.close(os.open(os.path.join(outdir, f"claim{k}"), os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        except FileExistsError:
            continue                                 # another worker has it
        leg = plan_leg(field_, robot, start, goal, config, index=index, from_id=from_id, to_id=to_id)
        tmp = os.path.join(outdir, f".leg{k}.tmp")
        with open(tmp, "wb") as fh:
            pickle.dump(leg, fh, protocol=pickle.HIGHEST_PROTOCOL)
        os.replace(tmp, os.path.join(outdir, f"leg{k}.pkl"))


#: The workers are given up on when a leg takes this many times its budget (plus 2 minutes).
WORKER_SLACK = 2.0


# -- one leg ------------------------------------------------------------------------------------

def _pose(name, p):
    a = np.asarray(p, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise PlanError(f"{name}: expected a finite pose (x, y, theta) in m, m, rad, got {p!r}")
    return a


def _smooth_checked(raw: RawCandidate, field_, robot, config):
    """A smoothed path (pieces between the stops) that keeps every clearance on a fine grid,
    or None and why."""
    bounds = [0, *raw.stops, len(raw.poses) - 1]
    pieces = []
    for a, b in zip(bounds[:-1], bounds[1:]):
        piece, why = _smooth_piece(raw.poses[a:b + 1], field_, robot, config)
        if piece is None:
            return None, why
        if pieces:
            # the robot stands still at a join: start exactly where the last piece ended
            # (each fit keeps its ends only to within its error), and check it again there
            piece = piece.shifted(pieces[-1](np.array([pieces[-1].length]), 0)[0] - piece(np.array([0.0]), 0)[0])
            q = piece(fine_grid(piece.length, config.planner_resolution_m / RECHECK_FACTOR), 0)
            if not field_.all_clear(q, robot):
                return None, "a piece moved onto its join broke clearance"
        pieces.append(piece)
    return (pieces[0] if len(pieces) == 1 else PiecewisePath(pieces)), ""


def _smooth_piece(poses, field_, robot, config):
    step = config.planner_resolution_m / RECHECK_FACTOR
    for lam in SMOOTHING_LAMBDAS:
        path = smooth(poses, robot, lam)
        if path is None:
            return None, "degenerate path"
        q = path(fine_grid(path.length, step), 0)
        ends_ok = np.allclose(q[0], poses[0], atol=0.02) and np.allclose(q[-1], poses[-1], atol=0.02)
        if ends_ok and field_.all_clear(q, robot):
            return path, ""
    return None, "smoothing broke clearance at every smoothing level"


def _distance(p1: SmoothPath, p2: SmoothPath, rho: float = 0.8) -> float:
    """Largest pose distance (heading weighted by rho) at 64 equal fractions of s."""
    f = np.linspace(0.0, 1.0, 64)
    d = p1(f * p1.length, 0) - p2(f * p2.length, 0)
    return float(np.max(np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2 + (rho * d[:, 2]) ** 2)))


def _evaluate_raws(raws, field_, robot, config, timings):
    cands = []
    kept_paths = []
    for raw in raws:
        if raw.poses.shape[0] == 0:
            continue
        t0 = time.perf_counter()
        path, why = _smooth_checked(raw, field_, robot, config)
        timings["smoothing_s"] += time.perf_counter() - t0
        if path is None:
            cands.append(Candidate(raw.family, raw.route, None, None, Verdict.DROPPED,
                                   (Reason(ReasonKind.SMOOTHING, why),)))
            continue
        if any(_distance(path, p) < DUPLICATE_DISTANCE_M for p in kept_paths):
            continue
        kept_paths.append(path)
        t0 = time.perf_counter()
        score = score_path(path, field_, robot, config)
        timings["scoring_s"] += time.perf_counter() - t0
        cands.append(Candidate(raw.family, raw.route, path, score, score.verdict, score.reasons))
    return cands


def _time_accepted(cands, robot, config, timings):
    """Time the accepted candidates with TOPPRA, fastest-looking first: one whose least
    possible duration (:func:`min_duration_s`) exceeds the best timed one cannot be chosen and
    is left untimed (its verdict stays accepted, the reason says so). The choice is the same
    as timing them all."""
    out = list(cands)
    t0 = time.perf_counter()
    bounds = {i: min_duration_s(c.path, robot, config) for i, c in enumerate(cands)
              if c.verdict is Verdict.ACCEPTED}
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
        res = time_path(c.path, robot, config)
        timings["timing_s"] += time.perf_counter() - t0
        if not res.success:
            out[i] = Candidate(c.family, c.route, c.path, c.score, Verdict.REJECTED,
                               (Reason(ReasonKind.TIMING, f"timing: {res.message}"),))
            continue
        t0 = time.perf_counter()
        bad = kappa_on_trajectory(res.trajectory, config)
        timings["scoring_s"] += time.perf_counter() - t0
        if bad:
            out[i] = Candidate(c.family, c.route, c.path, c.score, Verdict.REJECTED,
                               (Reason(ReasonKind.TIMING, f"timing: {bad}"),))
            continue
        out[i] = Candidate(c.family, c.route, c.path, c.score, Verdict.ACCEPTED, (), res.trajectory)
        best = min(best, res.trajectory.duration)
    return out


def kappa_on_trajectory(traj: Trajectory, config) -> str:
    """'' when kappa stays below kappa_max wherever the speed exceeds the engagement speed."""
    n = max(50, int(traj.duration / 0.02))
    smp = traj.sample(np.linspace(0.0, traj.duration, n))
    engaged = smp["v"] > config.engagement_speed_m_s
    k = np.where(engaged, smp["kappa"], 0.0)
    i = int(np.argmax(k))
    if k[i] > config.kappa_limit:
        return (f"kappa {k[i]:.3g} > {config.kappa_limit:.3g} on the timed trajectory at "
                f"t = {smp['t'][i]:.1f} s (speed {smp['v'][i]:.2f} m/s)")
    return ""


def _assemble_leg(index, from_id, to_id, start, goal, cands, t_start, timings, config, cut):
    accepted = [c for c in cands if c.verdict is Verdict.ACCEPTED]
    timed = [c for c in accepted if c.trajectory is not None]
    head = (index, from_id, to_id, tuple(start), tuple(goal))
    if timed:
        best = min(timed, key=lambda c: (c.trajectory.duration, c.score.max_kappa))
        return LegPlan(*head, LegStatus.PLANNED, f"{len(accepted)} of {len(cands)} candidates accepted",
                       best.trajectory, best, tuple(cands), time.perf_counter() - t_start,
                       dict(timings), bool(cut))
    if not cands:
        reason = "no candidate path found (unreachable within the time budget?)"
    else:
        counts = count_candidates(cands)
        kinds = [f"{counts[k]} {label}" for k, label in
                 (("rejected_kappa", "by kappa"), ("rejected_icr", "by ICR distance"),
                  ("rejected_timing", "by timing"), ("dropped", "dropped in smoothing")) if counts[k]]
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


def plan_leg(field_, robot, start_pose, goal_pose, config: PlanConfig, *, index: int = 0,
             from_id: str = "start", to_id: str = "goal") -> LegPlan:
    """Plan one leg between two poses, in this process.

    A start or goal where the robot cannot stand, or start and goal at one pose, give a leg
    without a search (failed with the reason, or planned with nothing to drive).

    Parameters
    ----------
    field_ : Field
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

    Returns
    -------
    LegPlan
        The leg.
    """
    start = _pose("start_pose", start_pose)
    goal = _pose("goal_pose", goal_pose)
    t0 = time.perf_counter()
    early = _leg_without_search(index, from_id, to_id, start, goal, field_, robot, t0)
    if early is not None:
        return early
    from ompl import util
    # OMPL logs an error when the seed changes after the first draw, and re-seeds anyway
    util.setLogLevel(util.LOG_NONE)
    util.RNG.setSeed(leg_seed(config.seed, index))
    util.setLogLevel(util.LOG_ERROR)
    raws, cut = leg_candidates(field_, robot, start, goal, config)
    return _finish_leg(index, from_id, to_id, start, goal, raws, field_, robot, config,
                       time.perf_counter() - t0, cut)


#: Start and goal closer than this (m, and rad of heading) are one pose: nothing to drive.
SAME_POSE_M = 1e-3
SAME_POSE_RAD = 1e-4


def pose_problem(field_, robot, pose) -> str:
    """What keeps the robot from standing at a pose.

    Parameters
    ----------
    field_ : Field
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
    wheels = field_.band_clearance(field_.wheel_points(q, robot)[0]) - robot.wheel_width_m / 2.0
    bad = [f"wheel {i + 1} on a crop band ({-c:.2f} m in)" if c < 0 else
           f"wheel {i + 1} {c:.2f} m from a crop band (less than the {field_.clearance_m:g} m margin)"
           for i, c in enumerate(wheels) if c < field_.clearance_m]
    body = float(field_.body_clearance(q, robot)[0])
    if body < field_.clearance_m:
        bad.append(f"the body reaches {field_.clearance_m - body:.2f} m past free ground (edge or obstacle)")
    return ", ".join(bad)


def _leg_without_search(index, from_id, to_id, start, goal, field_, robot, t0):
    """The leg when it needs no search: a pose the robot cannot stand at (failed, saying
    why), or start and goal at the same pose (planned, nothing to drive); else None."""
    head = (index, from_id, to_id, tuple(start), tuple(goal))
    for name, p in (("start", start), ("goal", goal)):
        why = pose_problem(field_, robot, p)
        if why:
            return LegPlan(*head, LegStatus.FAILED, f"the robot cannot stand at the {name} pose "
                           f"(x {p[0]:.2f}, y {p[1]:.2f}, heading {math.degrees(p[2]):.1f} deg): {why}",
                           None, None, (), time.perf_counter() - t0, _new_timings())
    d_heading = abs(math.remainder(goal[2] - start[2], 2.0 * math.pi))
    if np.hypot(*(goal[:2] - start[:2])) < SAME_POSE_M and d_heading < SAME_POSE_RAD:
        return LegPlan(*head, LegStatus.PLANNED, "start and goal are the same pose: nothing to drive", None,
                       None, (), time.perf_counter() - t0, _new_timings())
    return None


def _finish_leg(index, from_id, to_id, start, goal, raws, field_, robot, config, t_cand, cut):
    timings = _new_timings()
    timings["candidates_s"] = t_cand
    t_start = time.perf_counter() - t_cand
    cands = _evaluate_raws(raws, field_, robot, config, timings)
    cands = _time_accepted(cands, robot, config, timings)
    leg = _assemble_leg(index, from_id, to_id, start, goal, cands, t_start, timings, config, cut)
    return dataclasses.replace(leg, raw_candidates=sum(1 for r in raws if r.poses.shape[0]))


def _bearing(field_, w) -> str:
    if w.heading_rad is None:
        return "0 (free heading, East)"
    return f"{float(field_.bearing_from_heading(w.heading_rad, [w.xy])[0]):.1f} deg"


def waypoint_pose(w) -> np.ndarray:
    """The pose of a waypoint; a free heading takes 0 (East).

    Parameters
    ----------
    w : Waypoint
        The waypoint.

    Returns
    -------
    numpy.ndarray, shape (3,)
        x, y (m), theta (rad).
    """
    return np.array([w.xy[0], w.xy[1], 0.0 if w.heading_rad is None else w.heading_rad])


def plan_survey(field_, robot, config: PlanConfig, progress=None, workers: int | None = None) -> SurveyPlan:
    """Plan every leg between consecutive waypoints (the file's order, or an optimised one).

    A field with a start (its gate or depot, ``field_.start``) is left from there: the first leg
    goes from the start to the first waypoint, and with ``config.return_to_start`` a last leg
    comes back to it.

    Parameters
    ----------
    field_ : Field
        The field, with at least two waypoints (or one and a start).
    robot : RobotParams
        The robot.
    config : PlanConfig
        The settings.
    progress : callable, optional
        progress(done, total, leg) after each leg.
    workers : int, optional
        Processes planning legs side by side (default: one per core); the plan does not depend
        on it.

    Returns
    -------
    SurveyPlan
        The plan.

    Raises
    ------
    PlanError
        If there are too few waypoints, a waypoint where the robot cannot stand, or no start for
        ``return_to_start``.
    """
    start = getattr(field_, "start", None)
    wps = ([start] if start is not None else []) + list(field_.waypoints)
    if config.return_to_start and start is None:
        raise PlanError(f"field {field_.name!r}: returning to the start needs a start (a point with "
                        "role 'start', or --start)")
    if len(wps) < 2:
        raise PlanError(f"field {field_.name!r}: a survey needs at least 2 waypoints, got {len(wps)}")
    if workers is not None and not (isinstance(workers, int) and workers >= 1):
        raise PlanError(f"workers: expected a positive whole number, got {workers!r}")
    t0 = time.perf_counter()
    # the waypoints checked and ordered here (the field's indexes are built on the way, and the
    # workers start with them)
    order = wps
    for w in order:
        why = pose_problem(field_, robot, waypoint_pose(w))
        if why:
            raise PlanError(f"waypoint {w.id!r}: the robot cannot stand there with heading "
                            f"{_bearing(field_, w)}: {why}")
    if config.optimize_order:
        order = order_waypoints(field_, robot, order, closed=config.return_to_start)
    if config.return_to_start:
        order = list(order) + [start]
    legs = [(i, a.id, b.id, waypoint_pose(a), waypoint_pose(b))
            for i, (a, b) in enumerate(zip(order[:-1], order[1:]))]
    out = []
    stream = stream_legs(field_, robot, config, legs, workers or os.cpu_count() or 1)
    try:
        for leg in stream:
            out.append(leg)
            if progress is not None:
                progress(len(out), len(legs), leg)
    finally:
        stream.close()
    return SurveyPlan(field=field_, robot=robot, config=config, order=tuple(w.id for w in order),
                      legs=tuple(out), planning_time_s=time.perf_counter() - t0)


def rail_distance(field_, robot, a, b, rails_a=None, rails_b=None) -> float:
    """Cheap leg cost: along A's gap to the headland, across, along B's gap (m); the rails of
    A and B may be given (as fieldplan.planner.rails.rails finds them) when they are known."""
    pa, pb = waypoint_pose(a), waypoint_pose(b)
    ra = rails(field_, robot, pa) if rails_a is None else rails_a
    rb = rails(field_, robot, pb) if rails_b is None else rails_b
    if not ra or not rb:
        return float(np.hypot(*(pa[:2] - pb[:2])))
    best = math.inf
    for x in ra:
        for y in rb:
            best = min(best, rail_length_m(x) + rail_length_m(y) +
                       float(np.hypot(*(x.poses[-1, :2] - y.poses[-1, :2]))))
    if abs(pa[0] - pb[0]) < 0.05 and abs(pa[1] - pb[1]) > 0:       # same gap, straight run
        best = min(best, float(np.hypot(*(pa[:2] - pb[:2]))))
    return best


def order_waypoints(field_, robot, wps, closed: bool = False):
    """A driving order of waypoints: nearest-neighbour tour from the first, improved by 2-opt, on
    rail distances.

    Parameters
    ----------
    field_ : Field
        The field.
    robot : RobotParams
        The robot.
    wps : sequence of Waypoint
        The waypoints; the first stays first.
    closed : bool, optional
        The tour ends back at the first (its return leg counts).

    Returns
    -------
    list of Waypoint
        The waypoints in driving order.
    """
    n = len(wps)
    found = [rails(field_, robot, waypoint_pose(w)) for w in wps]       # each waypoint's once
    cost = np.array([[0.0 if i == j else rail_distance(field_, robot, wps[i], wps[j], found[i], found[j])
                      for j in range(n)] for i in range(n)])
    order = [0]
    left = set(range(1, n))
    while left:
        nxt = min(left, key=lambda j: cost[order[-1], j])
        order.append(nxt)
        left.remove(nxt)
    improved = True
    while improved:
        improved = False
        for i in range(1, n - 1):
            for j in range(i + 1, n):
                a, b = order[i - 1], order[i]
                c = order[j]
                d = order[j + 1] if j + 1 < n else (order[0] if closed else None)
                old = cost[a, b] + (cost[c, d] if d is not None else 0.0)
                new = cost[a, c] + (cost[b, d] if d is not None else 0.0)
                if new < old - 1e-9:
                    order[i:j + 1] = order[i:j + 1][::-1]
                    improved = True
    return [wps[i] for i in order]
