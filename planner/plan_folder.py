"""What a plan's folder holds: every output file of a survey plan by name, each made only when
it is written (:func:`fieldplan.outputs.write_files` writes them: the plan file in a thread,
the others made beside it)."""

from __future__ import annotations

from fieldplan import fields
from fieldplan.outputs import Deferred, dumps_json

from . import page, plots, report
from .plan_file import plan_into


def plan_files(plan) -> dict:
    """The outputs of a plan, file name -> what :func:`fieldplan.outputs.write_files` takes:
    the plan file and trajectory.csv as writers (an array, a leg at a time), the others as
    :class:`fieldplan.outputs.Deferred` contents. Nothing is made yet.

    Parameters
    ----------
    plan : fieldplan.planner.SurveyPlan
        The plan.

    Returns
    -------
    dict
        In the order they are written, plan.npz first.

    Examples
    --------
    >>> from fieldplan import fields, planner
    >>> from fieldplan.controller import RobotParams
    >>> field = fields.load_field(fields.example_path("small"))
    >>> plan = planner.plan_survey(field, RobotParams.default(), planner.PlanConfig(time_budget_s=10), workers=1)
    >>> list(plan_files(plan))
    ['plan.npz', 'plan.geojson', 'plan.gpkg', 'plan.kml', 'trajectory.csv', 'report.json', 'map.png', 'kappa.png', 'plan.html']
    """
    return {
        "plan.npz": lambda fh: plan_into(plan, fh),
        "plan.geojson": Deferred(lambda: dumps_json(fields.plan_features(plan))),
        "plan.gpkg": Deferred(lambda: fields.plan_gpkg(plan)),
        "plan.kml": Deferred(lambda: fields.plan_kml(plan, kappa_limit=plan.config.kappa_limit)),
        "trajectory.csv": lambda fh: report.write_trajectory_csv(plan, fh),
        "report.json": Deferred(lambda: dumps_json(report.survey_report(plan), indent=1)),
        "map.png": Deferred(lambda: plots.map_png(plan)),
        "kappa.png": Deferred(lambda: plots.kappa_png(plan)),
        "plan.html": Deferred(lambda: page.plan_html(plan)),
    }
