"""What a plan's folder holds: every output file of a survey plan by name, each made only when
it is written (:func:`fieldplan.outputs.write_files` writes them: the plan file in a thread,
the others made beside it)."""

from __future__ import annotations

from fieldplan import fields
from fieldplan.outputs import Deferred, dumps_json

from . import page, plots, report
from .plan_file import plan_into


def plan_files(plan, helper=None) -> dict:
    """The outputs of a plan, file name -> what :func:`fieldplan.outputs.write_files` takes:
    the plan file and trajectory.csv as writers (an array, a leg at a time), the others as
    :class:`fieldplan.outputs.Deferred` contents. Nothing is made yet, but for a ``helper``'s
    pictures: what they draw is taken of the plan now and the helper starts drawing them.

    Parameters
    ----------
    plan : fieldplan.planner.SurveyPlan
        The plan.
    helper : fieldplan.helper.Helper, optional
        A helper process (ready to draw: :func:`fieldplan.planner.plots.warm_up`) that draws
        the pictures beside the caller; if it fails, a picture is drawn here instead.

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
        "map.png": _picture(plan, plots.map_data, plots.draw_map, helper),
        "kappa.png": _picture(plan, plots.kappa_data, plots.draw_kappa, helper),
        "plan.html": Deferred(lambda: page.plan_html(plan)),
    }


def _picture(plan, data, draw, helper) -> Deferred:
    """The picture ``draw(data(plan))``: drawn when it is made, or with a ``helper`` drawn by it
    from now on (its data taken now) and drawn here if the helper ended without it (an error
    of the drawing raised here the same either way)."""
    if helper is None:
        return Deferred(lambda: draw(data(plan)))
    from fieldplan.helper import HelperError
    taken = data(plan)
    call = helper.submit(draw, taken)

    def made():
        try:
            return call.result()
        except HelperError:
            return draw(taken)
    return Deferred(made)
