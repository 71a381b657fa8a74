"""The survey: every leg between consecutive waypoints (:func:`plan_survey`), planned side by
side in worker processes (:mod:`fieldplan.pool`).

Each leg is :func:`fieldplan.planner.plan_leg` of its poses with its index, which seeds its
search, so the plan is the same for any number of workers, bit for bit (a leg whose sampling
the wall clock cut short says so, and does not change the legs after it). The workers also keep
OMPL's native objects out of the caller's process. The waypoints are checked (and ordered)
first, in the caller's process, which builds the field's indexes on the way: forked workers
start with them. The candidates a leg did not choose, their outlines and the chosen paths'
splines are pickled in the worker and, as the legs arrive, kept on disk as they come
(:mod:`fieldplan.planner.spool`), so that the caller's memory holds of a leg its scores,
reasons and timing; ``candidate.in_full()`` reads one back.
"""


from __future__ import annotations

import dataclasses
import math
import os
import time

import numpy as np

from fieldplan import pool
from fieldplan.angles import wrap_mpi_pi

from .config import PlanConfig
from .leg import plan_leg, pose_problem
from .results import PlanError, SurveyPlan
from .spool import Carrier, Spool
from .tour import order_waypoints, waypoint_pose

#: The workers are given up on when a leg takes this many times its budget (plus 2 minutes).
WORKER_SLACK = 2.0


class PlannerWorkerError(RuntimeError):
    """A worker planning a leg failed (its error output is in the message; its traceback in
    ``details``)."""

    def __init__(self, message: str, details: str = ""):
        super().__init__(message)
        self.details = details


def _plan_one(shared, leg):
    """A worker's job: the leg (index, from_id, to_id, start, goal) of ``shared`` = (field,
    robot, config), lightened for the caller's spool (the candidates it did not choose and the
    chosen path's splines pickled here, once: :class:`fieldplan.planner.spool.Carrier`)."""
    field, robot, config = shared
    index, from_id, to_id, start, goal = leg
    return plan_leg(field, robot, start, goal, config, index=index, from_id=from_id,
                    to_id=to_id).lightened(Carrier())


def stream_legs(field, robot, config, legs, workers: int = 1):
    """Plan legs (index, from_id, to_id, start, goal) in ``workers`` worker processes and yield
    each LegPlan in order as soon as it and those before it are done.

    Parameters
    ----------
    field : Field
        The field.
    robot : RobotParams
        The robot.
    config : PlanConfig
        The settings.
    legs : sequence of tuple
        (index, from_id, to_id, start pose (3,), goal pose (3,)) of each leg.
    workers : int, optional
        Processes (default 1).

    Yields
    ------
    LegPlan
        Each leg, in order.

    Raises
    ------
    PlannerWorkerError
        When a worker fails (its error) or a leg takes far longer than its budget.
    """
    limit = WORKER_SLACK * config.time_budget_s + 120.0
    try:
        for _, leg in pool.run(_plan_one, (field, robot, config), legs, workers, item_limit_s=limit):
            yield leg
    except pool.PoolError as exc:
        raise PlannerWorkerError(f"planning failed: {str(exc).removeprefix('a worker failed: ')}",
                                 exc.details) from None


def _bearing(field, w) -> str:
    if w.heading_rad is None:
        return "0 (free heading, East)"
    return f"{float(field.bearing_from_heading(w.heading_rad, [w.xy])[0]):.1f} deg"



def survey_waypoints(field, config: PlanConfig) -> list:
    """The points a survey of ``field`` visits, before any ordering: its start (the robot's gate
    or depot) when it has one, then its waypoints in the file's order.

    Parameters
    ----------
    field : Field
        The field.
    config : PlanConfig
        The settings (``return_to_start`` needs a start).

    Returns
    -------
    list of Waypoint

    Raises
    ------
    PlanError
        If there are fewer than 2 (a start counts), or ``return_to_start`` without a start.

    Examples
    --------
    >>> from fieldplan import fields, planner
    >>> field = fields.load_field(fields.example_path("small"))
    >>> [w.id for w in survey_waypoints(field, planner.PlanConfig())]
    ['P01', 'P02', 'P03']
    """
    start = field.start
    wps = ([start] if start is not None else []) + list(field.waypoints)
    if config.return_to_start and start is None:
        raise PlanError(f"field {field.name!r}: returning to the start needs a start (a point with "
                        "role 'start', or --start LON,LAT[,HEADING_DEG])")
    if len(wps) < 2:
        raise PlanError(f"field {field.name!r} has {len(wps)} waypoint(s) (a start counts), nothing to "
                        "plan: generate sampling points (fieldplan.fields.complete_field; on the command "
                        "line --waypoints grid:1ha, count:N, zones:FILE or w:N)")
    return wps


def plan_survey(field, robot, config: PlanConfig, progress=None, workers: int | None = None) -> SurveyPlan:
    """Plan every leg between consecutive waypoints (the file's order, or an optimised one).

    A field with a start (its gate or depot, ``field.start``) is left from there: the first leg
    goes from the start to the first waypoint, and with ``config.return_to_start`` a last leg
    comes back to it.

    Parameters
    ----------
    field : Field
        The field, with at least two waypoints (or one and a start).
    robot : RobotParams
        The robot.
    config : PlanConfig
        The settings.
    progress : callable, optional
        progress(0, total, None) once the waypoints are checked and ordered, then
        progress(done, total, leg) after each leg (``total`` counts every heading variant
        planned).
    workers : int, optional
        Processes planning legs side by side (default: one per core); the plan does not depend
        on it.

    Returns
    -------
    SurveyPlan
        The plan. Its legs' candidates other than the chosen ones are light (scores and reasons
        in memory, outline on disk; :meth:`Candidate.in_full` gives the path and trajectory),
        and the chosen paths' splines are on disk (read back when evaluated).

    Raises
    ------
    PlanError
        If there are too few waypoints, a waypoint where the robot cannot stand, or no start for
        ``return_to_start``.

    Examples
    --------
    >>> from fieldplan import fields, planner
    >>> from fieldplan.controller import RobotParams
    >>> field = fields.load_field(fields.example_path("small"))
    >>> plan = planner.plan_survey(field, RobotParams.default(), planner.PlanConfig(time_budget_s=10))
    >>> plan.status, [(leg.from_id, leg.to_id) for leg in plan.legs], round(plan.total_length_m)
    ('planned', [('P01', 'P02'), ('P02', 'P03')], 58)
    """
    wps = survey_waypoints(field, config)
    start = field.start
    if workers is not None and not (isinstance(workers, int) and workers >= 1):
        raise PlanError(f"workers: expected a positive whole number, got {workers!r}")
    t0 = time.perf_counter()
    # the waypoints checked and ordered here (the field's indexes are built on the way, and the
    # workers start with them)
    order = wps
    for w in order:
        why = pose_problem(field, robot, waypoint_pose(w))
        if why:
            raise PlanError(f"waypoint {w.id!r}: the robot cannot stand there with heading "
                            f"{_bearing(field, w)}: {why}")
    if config.optimize_order:
        order = order_waypoints(field, robot, order, closed=config.return_to_start)
    if config.return_to_start:
        order = list(order) + [start]
    ends = [k in (0, len(order) - 1) and w is start for k, w in enumerate(order)]
    options = [heading_options(w, config, fixed) for w, fixed in zip(order, ends)]
    legs = [(i, a.id, b.id, pa, pb) for i, (a, b) in enumerate(zip(order[:-1], order[1:]))
            for pa in options[i] for pb in options[i + 1]]
    out = []
    if progress is not None:
        progress(0, len(legs), None)
    stream = stream_legs(field, robot, config, legs, workers or os.cpu_count() or 1)
    spool = Spool()                  # the candidates not chosen, out of memory (planner.spool)
    try:
        for leg in stream:
            out.append(leg.lightened(spool))
            if progress is not None:
                progress(len(out), len(legs), leg)
    finally:
        stream.close()
    choice = fastest_headings([len(o) for o in options], out)
    chosen, k = [], 0
    for i in range(len(order) - 1):
        n_b = len(options[i + 1])
        chosen.append(out[k + choice[i] * n_b + choice[i + 1]])
        k += len(options[i]) * n_b
    turned = tuple(dict.fromkeys(w.id for w, c in zip(order, choice) if c == 1))
    if turned:
        field = _turned(field, order, options, choice)
    return SurveyPlan(field=field, robot=robot, config=config, order=tuple(w.id for w in order),
                      legs=tuple(chosen), planning_time_s=time.perf_counter() - t0, turned=turned)


def heading_options(w, config: PlanConfig, fixed: bool = False) -> list:
    """The poses a survey may take at a waypoint: its own, and turned half a turn when its
    heading may be taken either way (``w.either_way`` or ``config.waypoint_direction``).

    Parameters
    ----------
    w : Waypoint
        The waypoint.
    config : PlanConfig
        The settings.
    fixed : bool, optional
        Keep the heading as given (the survey's start: the robot stands there already).

    Returns
    -------
    list of numpy.ndarray, shape (3,)
        One or two poses, the given one first.

    Examples
    --------
    >>> from fieldplan.fields import Waypoint
    >>> from fieldplan.planner import PlanConfig
    >>> w = Waypoint("P1", (0.0, 0.0), 0.5, 0.0, -1)
    >>> [round(float(p[2]), 4) for p in heading_options(w, PlanConfig(waypoint_direction="either"))]
    [0.5, -2.6416]
    """
    pose = waypoint_pose(w)
    if fixed or w.heading_rad is None or not (w.either_way or config.waypoint_direction == "either"):
        return [pose]
    return [pose, np.array([pose[0], pose[1], wrap_mpi_pi(pose[2] + math.pi)])]


def fastest_headings(counts, legs) -> list:
    """Which heading option to take at each waypoint so that the survey plans the most legs in
    the least time: a shortest path over the options (Viterbi), the given heading first on a tie.

    Parameters
    ----------
    counts : sequence of int
        Options at each waypoint (N,).
    legs : sequence of LegPlan
        The legs of every pair of options, in the order waypoint pair, option at its start,
        option at its goal.

    Returns
    -------
    list of int
        The option taken at each waypoint (N,).

    Examples
    --------
    >>> from types import SimpleNamespace as Leg
    >>> slow, fast = Leg(success=True, duration_s=50.0), Leg(success=True, duration_s=20.0)
    >>> fastest_headings([1, 2, 1], [slow, fast, slow, fast])       # the middle one turned: 40 s, not 100
    [0, 1, 0]
    """
    best = [((0, 0.0), [k]) for k in range(counts[0])]
    at = 0
    for i in range(len(counts) - 1):
        nxt = []
        for b in range(counts[i + 1]):
            opts = []
            for a, (cost, path) in enumerate(best):
                leg = legs[at + a * counts[i + 1] + b]
                opts.append(((cost[0] + (not leg.success), cost[1] + (leg.duration_s or 0.0)), path + [b]))
            nxt.append(min(opts, key=lambda o: o[0]))
        at += counts[i] * counts[i + 1]
        best = nxt
    return min(best, key=lambda o: o[0])[1]


def _turned(field, order, options, choice):
    """The field with the headings the survey drives at the waypoints turned round."""
    heading = {w.id: float(options[k][c][2]) for k, (w, c) in enumerate(zip(order, choice)) if c == 1}
    return dataclasses.replace(field, waypoints=tuple(
        dataclasses.replace(w, heading_rad=heading[w.id]) if w.id in heading else w for w in field.waypoints))
