"""Many fields: plan each field of a farm export, on this machine or on a Dask cluster.

Locally the fields are planned one after another, each with its legs side by side on every
core (plan_survey's workers); on a cluster each field is one task (its legs planned in the
task's own worker process). A field's plan does not depend on where it was planned: legs carry
their own seeds.
"""

from __future__ import annotations

import os

from fieldplan import FieldplanError
from .cluster import dask_map
from .survey import plan_survey


class FarmError(FieldplanError):
    """Planning several fields cannot start (a cluster out of reach); the message says why."""


def _plan_task(task):
    name, field, robot, config = task
    return name, plan_survey(field, robot, config, workers=1)


def plan_fields(tasks, robot, workers: int | None = None, scheduler: str | None = None, progress=None):
    """Plan several fields, yielding each as it finishes.

    Parameters
    ----------
    tasks : sequence of (str, Field, PlanConfig)
        Name, field and settings of each field.
    robot : RobotParams
        The robot.
    workers : int, optional
        Local leg processes (default: all cores).
    scheduler : str, optional
        A Dask scheduler address (``tcp://host:port``) to plan the fields on instead.
    progress : callable, optional
        progress(done, total, name) after each field.

    Yields
    ------
    name : str
        The field's name.
    plan : SurveyPlan
        Its plan.
    """
    tasks = list(tasks)
    if not scheduler:
        for k, (name, field, config) in enumerate(tasks):
            plan = plan_survey(field, robot, config, workers=workers or os.cpu_count() or 1)
            if progress:
                progress(k + 1, len(tasks), name)
            yield name, plan
        return
    results = dask_map(_plan_task, [(n, f, robot, c) for n, f, c in tasks], scheduler, FarmError)
    for k, (name, plan) in enumerate(results):
        if progress:
            progress(k + 1, len(tasks), name)
        yield name, plan
