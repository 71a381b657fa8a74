"""fieldplan: trajectories for a four-wheel-driven, four-wheel-steered field robot that keep
its feedback-linearization controller well-conditioned.

One package, four rooms: :mod:`fieldplan.controller` (the robot model of Bendtsen, Andersen and
Pedersen 2002, the tracking law, plants and the closed-loop simulator), :mod:`fieldplan.fields`
(field files in, the metric world, plans out), :mod:`fieldplan.planner` (candidates, smoothing,
scoring, timing, the survey, evaluation) and :mod:`fieldplan.cli` (the command line). This
module holds what all of them share (the base error, angle wraps, outputs, range checks, the
worker pool) and, for mission software, the calls it makes first:

>>> import fieldplan
>>> field = fieldplan.load_field(fieldplan.example_path("small"))
>>> robot = fieldplan.RobotParams.default()
>>> field.name, len(field.waypoints)
('small', 3)

The names below are loaded on first use, so ``import fieldplan`` stays light.
"""

from __future__ import annotations

import importlib

from .errors import FieldplanError

__version__ = "0.1.0"

#: What ``import fieldplan`` exposes, and the subpackage each name comes from.
_API = {
    "load_field": "fields", "read_fields": "fields", "complete_field": "fields",
    "example_path": "fields", "Field": "fields", "save_plan": "fields", "ReadSettings": "fields",
    "plan_survey": "planner", "plan_leg": "planner", "PlanConfig": "planner",
    "SurveyPlan": "planner", "LegPlan": "planner", "evaluate": "planner", "calibrate": "planner",
    "UncertaintySpec": "planner", "read_plan": "planner",
    "RobotParams": "controller", "ControllerSpec": "controller",
    "FeedbackLinearizingController": "controller", "simulate": "controller",
    "simulate_batch": "controller",
}


def __getattr__(name):
    if name in _API:
        value = getattr(importlib.import_module(f"{__name__}.{_API[name]}"), name)
        globals()[name] = value
        return value
    if name in ("controller", "fields", "planner", "cli"):
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module 'fieldplan' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_API) | {"controller", "fields", "planner", "cli"})


__all__ = ["FieldplanError", "__version__", *_API]
