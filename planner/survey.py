"""The survey: every leg between consecutive waypoints (:func:`plan_survey`), planned side by
side in worker processes (:mod:`fieldplan.pool`).

Each leg is :func:`fieldplan.planner.plan_leg` of its poses with its index, which seeds its
search, so the plan is the same for any number of workers, bit for bit (a leg whose sampling
the wall clock cut short says so, and does not change the legs after it). The workers also keep
OMPL's native objects out of the caller's process. The waypoints are checked (and ordered)
first, in the caller's process, which builds the field's indexes on the way: forked workers
start with them.
"""


from __future__ import annotations

import os
import time

from fieldplan import pool

from .config import PlanConfig
from .leg import plan_leg, pose_problem
from .results import PlanError, SurveyPlan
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
    robot, config)."""
    field, robot, config = shared
    index, from_id, to_id, start, goal = leg
    return plan_leg(field, robot, start, goal, config, index=index, from_id=from_id, to_id=to_id)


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
    legs = [(i, a.id, b.id, waypoint_pose(a), waypoint_pose(b))
            for i, (a, b) in enumerate(zip(order[:-1], order[1:]))]
    out = []
    stream = stream_legs(field, robot, config, legs, workers or os.cpu_count() or 1)
    try:
        for leg in stream:
            out.append(leg)
            if progress is not None:
                progress(len(out), len(legs), leg)
    finally:
        stream.close()
    return SurveyPlan(field=field, robot=robot, config=config, order=tuple(w.id for w in order),
                      legs=tuple(out), planning_time_s=time.perf_counter() - t0)
