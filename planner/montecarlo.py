"""Batch evaluation: planned against rejected candidates in Monte Carlo closed loop.

Every candidate of every leg that has a path, accepted and rejected alike, is timed with TOPPRA
(so both groups are driven alike) and tracked M times by the feedback-linearizing controller on
plants drawn from an :class:`UncertaintySpec`, vectorized per candidate with
fieldplan.controller.simulate_batch. Candidates of one leg share their rails (the straight runs along the
crop gaps), so each run covers the part where they differ: from 2 m before the robot leaves
the start's gap to 2 m after it enters the goal's, starting on the reference at speed.

One task per candidate, each with its own seed from (seed, leg, candidate), and the
candidates of a leg simulated together in one batch (one reference each): results do not depend
on how the work is spread over processes or a Dask cluster.
"""

from __future__ import annotations

import dataclasses
import math
import os
import signal
from dataclasses import dataclass

import numpy as np

from fieldplan.controller import simulate_batch
from fieldplan.controller.references import Reference
from fieldplan import FieldplanError
from fieldplan import pool
from fieldplan.checks import number
from fieldplan.outputs import Column, csv_text, finite_or_none

from .cluster import dask_map
from .rails import rail_length_m
from .timing import time_path
from .uncertainty import TRIALS, UncertaintySpec

#: Margin (m of s) kept of the rails on either side of the part where candidates differ.
RAIL_KEEP_M = 2.0


class EvaluationError(FieldplanError):
    """Bad evaluation arguments."""


class EvaluationInterrupted(KeyboardInterrupt):
    """Ctrl-C (or SIGTERM, SIGHUP) during an evaluation: ``finished`` of ``total`` candidates
    had been run; ``signum`` is the signal's number (SIGINT for Ctrl-C)."""

    def __init__(self, finished: int, total: int, signum: int = signal.SIGINT):
        super().__init__(f"{finished} of {total} candidates finished")
        self.finished, self.total, self.signum = finished, total, signum


@dataclass(frozen=True)
class Task:
    """One candidate to run ``trials`` times: the candidate itself (light, kept on disk, or
    whole), what it needs to be timed (its leg's rails, the plan's robot and configuration) and
    the plants to draw. A worker times it (:func:`prepare`) when the plan did not."""
    leg: int
    candidate: int
    family: str
    verdict: str
    max_kappa: float
    min_icr_distance_m: float
    source: object                  # the Candidate (its trajectory, or the path to time)
    rails: tuple                    # the leg's rails (start, goal): the part shared by all its candidates
    config: object                  # the plan's PlanConfig (timing limits, the controller)
    robot: object
    spec: UncertaintySpec
    trials: int
    seed: tuple
    terrain: object = None          # a TerrainSpec: the physics plant on that ground; None: the model plants
    sensing: object = None          # a SensingSpec, or None for the plant's own state


class WindowReference(Reference):
    """A part [t0, t1] of a trajectory as a reference starting at t = 0.

    Parameters
    ----------
    traj : Reference
        The trajectory.
    t0, t1 : float
        The part, s.
    """

    def __init__(self, traj, t0, t1):
        self.traj, self.t0 = traj, float(t0)
        self._duration_s = float(t1 - t0)

    @property
    def duration_s(self) -> float:
        """t1 - t0, s."""
        return self._duration_s

    def xi_at(self, t):
        """The trajectory's pose and derivatives at t0 + t (see Reference.xi_at)."""
        return self.traj.xi_at(self.t0 + np.asarray(t, dtype=float))

    def steer_at(self, t):
        """The trajectory's wheel angles at rest at t0 + t (see Reference.steer_at)."""
        return self.traj.steer_at(self.t0 + np.asarray(t, dtype=float))


def _runs_apart(task) -> bool:
    """Whether a task's runs go through the robot's loop (the physics plant, or sensing), each
    candidate apart, rather than the model plants' compiled loop, where a leg's candidates
    batch together."""
    return task.terrain is not None or (task.sensing is not None and not task.sensing.ideal)


def run_tasks(tasks) -> list[dict]:
    """Simulate several candidates (tasks with the same robot, gains, spec, plant and sensing)
    in one batch, each under its own ``trials`` drawn plants; one result dict per task. The
    numbers are the same as running each task alone (the batch is elementwise across runs; the
    robot's loop, for the physics plant or under sensing, runs each task apart, its sensing
    noise seeded by the task)."""
    prepared = [prepare(t) for t in tasks]
    untimed = [p for p in prepared if isinstance(p, dict)]
    timed = [(t, p) for t, p in zip(tasks, prepared) if not isinstance(p, dict)]
    if not timed:
        return untimed
    tasks = [t for t, _ in timed]
    draws = [t.spec.draw(np.random.default_rng(np.random.SeedSequence(list(t.seed))), t.trials) for t in tasks]
    t0 = tasks[0]
    robot = t0.robot
    ctl = t0.config.controller.controller(robot)
    refs = [WindowReference(traj, *window) for _, (traj, window) in timed]
    if _runs_apart(t0):
        dt = t0.sensing.dt_control_s if t0.sensing is not None else 0.01
        results = []
        for t, d, ref in zip(tasks, draws, refs):
            plant = t.spec.physics_plant(robot, d, t.terrain) if t.terrain is not None else t.spec.plant(robot, d)
            sensing = None if t.sensing is None else dataclasses.replace(
                t.sensing, seed=int(np.random.SeedSequence(list(t.seed)).generate_state(1)[0]))
            results.append(simulate_batch(ref, robot, ctl, plant, runs=t.trials, dt_control_s=dt, sensing=sensing))
        picks = [(res, slice(None)) for res in results]
    else:
        cat = {k: np.concatenate([d[k] for d in draws]) for k in draws[0]}
        groups = np.concatenate([np.full(t.trials, i) for i, t in enumerate(tasks)])
        res = simulate_batch(refs, robot, ctl, t0.spec.plant(robot, cat), runs=len(groups), groups=groups)
        picks = [(res, groups == i) for i in range(len(tasks))]
    out = []
    for (t, (_, window)), d, (res, sel) in zip(timed, draws, picks):
        out.append({"leg": t.leg, "candidate": t.candidate, "family": t.family, "verdict": t.verdict,
                    "max_kappa": t.max_kappa, "min_icr_distance_m": t.min_icr_distance_m,
                    "draw": d, "status": res.status[sel].astype(str), "max_error": res.max_position_error[sel],
                    "rms_error": res.rms_position_error[sel], "sim_max_kappa": res.max_kappa[sel],
                    "window_s": window})
    return out + untimed


def prepare(task: Task):
    """A task's trajectory and the window of it that is run: the plan's timing of the candidate,
    or the candidate timed now as the plan times its legs (a rejected candidate was scored, not
    timed); or, when it cannot be timed, the dict saying so (leg, candidate, family, verdict,
    reason and ``untimed`` True)."""
    c = task.source.in_full()
    traj = c.trajectory
    if traj is None:
        res = time_path(c.path, task.robot, task.config)
        if not res.success:
            return {"leg": task.leg, "candidate": task.candidate, "family": task.family,
                    "verdict": task.verdict, "reason": res.message, "untimed": True}
        traj = res.trajectory
    return traj, _window(task.rails, traj)


def run_task(task: Task) -> dict:
    """Simulate one candidate under ``task.trials`` drawn plants; per-run arrays."""
    return run_tasks([task])[0]


def _by_leg(tasks):
    """Tasks grouped per leg (one batch each): a unit of work for a worker."""
    legs = {}
    for t in tasks:
        legs.setdefault(t.leg, []).append(t)
    return list(legs.values())


def wilson(k: int, n: int, z: float = 1.959964) -> tuple:
    """Wilson score interval (lo, hi) of a binomial proportion k / n at 95 %."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, centre - half), min(1.0, centre + half))


def _window(rails, traj):
    """Times (t0, t1) of the part of a candidate off the rails its leg's candidates share."""
    la, lb = rails
    if not la or not lb:
        return (0.0, traj.duration_s)
    s_a = min(rail_length_m(r) for r in la) - RAIL_KEEP_M
    s_b = traj.path.length_m - (min(rail_length_m(r) for r in lb) - RAIL_KEEP_M)
    if s_b <= s_a:
        return (0.0, traj.duration_s)
    grid_t = np.linspace(0.0, traj.duration_s, 4001)
    s, _, _ = traj.s_at(grid_t)
    t0 = float(grid_t[np.searchsorted(s, max(s_a, 0.0))]) if s_a > 0 else 0.0
    i1 = min(np.searchsorted(s, s_b), len(grid_t) - 1)
    return (t0, float(grid_t[i1]))


def build_tasks(plan, trials: int, spec: UncertaintySpec, seed: int, terrain=None,
                sensing=None) -> list[Task]:
    """A task for every candidate with a path (timed in the workers where the plan did not
    time it, :func:`prepare`)."""
    number("trials", trials, TRIALS, error=EvaluationError)
    cfg, robot = plan.config, plan.robot
    return [Task(leg=leg.index, candidate=j, family=c.family, verdict=c.verdict,
                 max_kappa=c.score.max_kappa, min_icr_distance_m=c.score.min_icr_distance_m,
                 source=c, rails=leg.rails, config=cfg, robot=robot, spec=spec,
                 trials=trials, seed=(int(seed), leg.index, j), terrain=terrain, sensing=sensing)
            for leg in plan.legs for j, c in enumerate(leg.candidates) if c.smoothed]


@dataclass
class Evaluation:
    """The closed-loop runs of every candidate of a plan.

    Parameters
    ----------
    runs : list of dict, optional
        One result per candidate (leg, candidate, family, verdict, max_kappa,
        min_icr_distance_m, and per run status, max_error; see ``run_task``).
    skipped : list of dict, optional
        Candidates that could not be run (not timed), with why.
    kappa_limit : float, optional
        The kappa limit the plan used (certified, given or calibrated).
    kappa_source : str, optional
        Where that limit came from.
    steering_pair : str, optional
        The controller's steering pair ("paper" or "best") the runs used.
    spec : UncertaintySpec or None, optional
        The uncertainty the plants were drawn from.
    trials : int, optional
        Runs per candidate.
    interrupted : bool, optional
        True when the evaluation was stopped before all candidates ran.
    plant : str, optional
        The plants of the runs ("model", or "mujoco, terrain ...").
    sensing : str, optional
        What the controller measured.
    """
    runs: list = dataclasses.field(default_factory=list)        # per task result dicts (see run_task)
    skipped: list = dataclasses.field(default_factory=list)
    kappa_limit: float = math.nan
    kappa_source: str = ""
    steering_pair: str = "paper"
    spec: UncertaintySpec | None = None
    trials: int = 0
    interrupted: bool = False
    plant: str = "model"
    sensing: str = "ideal sensing"

    def summary(self) -> dict:
        """The evaluation as plain values: per candidate and per group (accepted, rejected).

        Returns
        -------
        dict
            ``candidates`` (runs, stable, stability_rate, wilson95 interval, median max error per
            candidate), ``overall`` (the same per group), ``kappa_limit`` and its
            ``kappa_limit_source`` (``certified_kappa_limit``: the same number, for older readers),
            ``empirical_failure_kappa`` (the least max kappa of a candidate with a failed run) and
            their ratio, ``trials_per_candidate``, ``uncertainty``, ``skipped``, ``interrupted``.
        """
        per_cand = []
        groups = {"accepted": [0, 0], "rejected": [0, 0]}
        fail_kappas = []
        for r in self.runs:
            ok = int(np.sum(r["status"] == "tracked"))
            n = len(r["status"])
            lo, hi = wilson(ok, n)
            per_cand.append({"leg": r["leg"], "candidate": r["candidate"], "family": r["family"],
                             "verdict": r["verdict"], "max_kappa": finite_or_none(r["max_kappa"]),
                             "min_icr_distance_m": finite_or_none(r["min_icr_distance_m"]), "runs": n,
                             "stable": ok, "stability_rate": ok / n, "wilson95": [lo, hi],
                             "median_max_error_m": float(np.median(r["max_error"]))})
            g = "accepted" if r["verdict"] == "accepted" else "rejected"
            groups[g][0] += ok
            groups[g][1] += n
            if ok < n:
                fail_kappas.append(r["max_kappa"])
        overall = {}
        for g, (ok, n) in groups.items():
            lo, hi = wilson(ok, n)
            overall[g] = {"runs": n, "stable": ok, "stability_rate": ok / n if n else None,
                          "wilson95": [lo, hi]}
        emp = min(fail_kappas) if fail_kappas else None
        return {"trials_per_candidate": self.trials, "uncertainty": str(self.spec), "plant": self.plant,
                "sensing": self.sensing,
                "candidates": per_cand, "skipped": self.skipped, "overall": overall,
                "kappa_limit": self.kappa_limit, "kappa_limit_source": self.kappa_source,
                "steering_pair": self.steering_pair, "certified_kappa_limit": self.kappa_limit,
                "empirical_failure_kappa": finite_or_none(emp),
                "empirical_over_certified": finite_or_none(emp / self.kappa_limit) if emp is not None else None,
                "interrupted": self.interrupted}


def evaluate(plan, trials: int = 200, uncertainty: UncertaintySpec | str | None = None, seed: int = 0,
             workers: int | None = None, scheduler: str | None = None, progress=None, terrain=None,
             sensing=None) -> Evaluation:
    """Run every candidate of a plan ``trials`` times in closed loop on plants drawn from a SPEC.

    Parameters
    ----------
    plan : SurveyPlan
        The plan (accepted and rejected candidates are all run).
    trials : int, optional
        Runs per candidate (default 200).
    uncertainty : UncertaintySpec or str, optional
        The plant box (default the plan's).
    seed : int, optional
        Seeds every draw (default 0); the result does not depend on the workers.
    workers : int, optional
        Local processes (default: the machine's cores).
    scheduler : str, optional
        Address of a Dask distributed scheduler (``tcp://host:port``) to run the same tasks on.
    progress : callable, optional
        progress(done, total) after each candidate.
    terrain : TerrainSpec, optional
        Run on the physics plant (fieldplan.controller.MujocoPlant) on this ground; the
        uncertainty then draws its masses, rolling resistance and steering lag (default: the
        model plants).
    sensing : SensingSpec, optional
        What the controller measures (default the plant's own state).

    Returns
    -------
    Evaluation
        The runs.

    Raises
    ------
    EvaluationError
        If ``trials`` or ``workers`` is not a positive integer.
    UncertaintyError
        If the physics plant is asked for with errors it has no place for (eta, steer, f).

    Examples
    --------
    >>> from fieldplan import fields, planner
    >>> from fieldplan.controller import RobotParams
    >>> field = fields.load_field(fields.example_path("small"))
    >>> plan = planner.plan_survey(field, RobotParams.default(), planner.PlanConfig(time_budget_s=10))
    >>> ev = planner.evaluate(plan, trials=3, workers=1)
    >>> acc = ev.summary()["overall"]["accepted"]
    >>> acc["stable"] == acc["runs"] > 0
    True
    """
    spec = uncertainty if isinstance(uncertainty, UncertaintySpec) else UncertaintySpec.parse(uncertainty or "")
    if workers is not None and not (isinstance(workers, int) and workers >= 1):
        raise EvaluationError(f"workers: expected a positive whole number, got {workers!r}")
    if terrain is not None:
        spec.check_physics()
    tasks = build_tasks(plan, trials, spec, seed, terrain, sensing)
    ev = Evaluation(kappa_limit=plan.config.kappa_limit,
                    kappa_source=plan.config.kappa_source,
                    steering_pair=plan.config.controller.steering_pair, spec=spec, trials=trials,
                    plant="model" if terrain is None else f"mujoco, terrain {terrain}",
                    sensing="ideal sensing" if sensing is None else str(sensing))
    if scheduler:
        results = _run_dask(tasks, scheduler, progress)
    else:
        results = _run_local(tasks, workers or os.cpu_count() or 1, progress)
    results = sorted(results, key=lambda r: (r["leg"], r["candidate"]))
    ev.runs = [r for r in results if not r.get("untimed")]
    ev.skipped = [{k: r[k] for k in ("leg", "candidate", "family", "verdict", "reason")}
                  for r in results if r.get("untimed")]
    return ev


def _run_unit(shared, unit):
    """A worker's job: the candidates of one leg (:func:`run_tasks`)."""
    return run_tasks(unit)


def _run_local(tasks, workers, progress):
    out = []
    # a leg's candidates in one batch on the model plants; each apart in the robot's loop
    units = [[t] for t in tasks] if tasks and _runs_apart(tasks[0]) else _by_leg(tasks)
    # longest first, so that the workers finish together
    units.sort(key=lambda u: -sum(t.trials * t.source.score.length_m for t in u))
    try:
        if workers == 1:
            results = (run_tasks(unit) for unit in units)
        else:
            results = (res for _, res in pool.run(_run_unit, None, units, workers, ordered=False))
        for res in results:
            out.extend(res)
            if progress:
                progress(len(out), len(tasks))
    except KeyboardInterrupt as exc:
        raise EvaluationInterrupted(len(out), len(tasks), getattr(exc, "signum", signal.SIGINT)) from None
    return out


def _run_dask(tasks, address, progress):
    out = []
    for res in dask_map(run_tasks, _by_leg(tasks), address, EvaluationError):
        out.extend(res)
        if progress:
            progress(len(out), len(tasks))
    return out


def summary_lines(summary: dict) -> list:
    """The evaluation for a person: the stability of accepted and of rejected candidates with
    their Wilson intervals, and where failures appear against the plan's kappa limit.

    Parameters
    ----------
    summary : dict
        :meth:`Evaluation.summary`.

    Returns
    -------
    list of str
    """
    def rate(g):
        if not g["runs"]:
            return "no runs"
        lo, hi = g["wilson95"]
        return f"{100 * g['stability_rate']:.1f}% stable (95% CI {100 * lo:.1f}-{100 * hi:.1f}%, {g['runs']} runs)"
    emp = summary["empirical_failure_kappa"]
    limit = (f"the plan's kappa limit {summary['kappa_limit']:.3g} ({summary['kappa_limit_source']}), "
             f"steering pair {summary['steering_pair']}")
    return [f"accepted candidates: {rate(summary['overall']['accepted'])}",
            f"rejected candidates: {rate(summary['overall']['rejected'])}",
            f"failures appear from max kappa {emp:.3g}; {limit}" if emp is not None else f"no failures; {limit}"]


#: The columns of evaluation.csv.
RUN_COLUMNS = tuple(Column(c, "s" if c in ("leg", "candidate", "family", "verdict", "status") else ".6g") for c in (
    "leg", "candidate", "family", "verdict", "max_kappa", "min_icr_distance_m", "g1", "g2", "g3", "delta_f_1_s",
    "servo_lag_s", "mass_scale", "rolling_resistance", "status", "max_error_m", "rms_error_m"))


def runs_csv(ev: Evaluation) -> str:
    """evaluation.csv, one row per run: leg, candidate, family, verdict, max kappa, min ICR
    distance, the drawn parameters, status, max and RMS position error.

    Parameters
    ----------
    ev : Evaluation
        The runs.

    Returns
    -------
    str
    """
    rows = []
    for r in ev.runs:
        d = r["draw"]
        for i in range(len(r["status"])):
            g = d["delta_g"][i]
            rows.append((r["leg"], r["candidate"], r["family"], r["verdict"], r["max_kappa"],
                         r["min_icr_distance_m"], g[0], g[1], g[2], d["delta_f"][i],
                         d["steering_lag_s"][i], d["mass_scale"][i], d["rolling_resistance"][i],
                         r["status"][i], r["max_error"][i], r["rms_error"][i]))
    return csv_text(RUN_COLUMNS, rows)
