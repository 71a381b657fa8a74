"""The planner: OMPL candidates around crop rows, C2 smoothing, kappa and ICR scoring, TOPPRA
timing, the survey (the paper's second mitigation), and the closed-loop evaluation and
calibration of plans.

>>> from fieldplan import fields, planner
>>> from fieldplan.controller import RobotParams
>>> field = fields.load_field(fields.example_path("small"))
>>> w = field.waypoints
>>> cfg = planner.PlanConfig(time_budget_s=10)
>>> leg = planner.plan_leg(field, RobotParams.default(), planner.waypoint_pose(w[0]),
...                        planner.waypoint_pose(w[1]), cfg)
>>> str(leg.status), leg.max_kappa <= cfg.kappa_limit, round(leg.trajectory.duration_s) > 0
('planned', True, True)
"""

from fieldplan.errors import FieldplanError
from fieldplan.lazy import exports

#: Where each public name lives: a module is imported when one of its names is first used
#: (fieldplan.lazy).
_MODULES = {
    "calibration": ("Calibration", "CalibrationError", "calibrate"),
    "manoeuvres": ("Manoeuvre", "ManoeuvreKind"),
    "config": ("PLANNERS", "PlanConfig", "PlanConfigError"),
    "farm": ("FarmError", "plan_fields"),
    "leg": ("plan_leg", "pose_problem"),
    "montecarlo": ("Evaluation", "EvaluationError", "evaluate"),
    "path": ("SmoothPath",),
    "plan_file": ("PlanFileError", "read_plan", "write_plan"),
    "plan_folder": ("plan_files",),
    "results": ("Candidate", "LegPlan", "PlanError", "SurveyPlan"),
    "ros": ("RosExportError", "RosFrames", "utm_zone", "write_bag"),
    "scoring": ("Score", "score_path"),
    "survey": ("plan_survey", "survey_waypoints"),
    "timing": ("TimingResult", "time_path"),
    "tour": ("order_waypoints", "waypoint_pose"),
    "replan": ("Replanner",),
    "runner": ("RunEvent", "RunState", "SurveyRunner"),
    "trajectory": ("ChainTrajectory", "Dwell", "TimedSequence", "Trajectory", "legs_sequence",
                   "survey_trajectory"),
    "uncertainty": ("UncertaintyError", "UncertaintySpec"),
    "verdicts": ("LegStatus", "Reason", "ReasonKind", "Verdict"),
}
__getattr__, __dir__ = exports(__name__, _MODULES)

__all__ = ["Calibration", "CalibrationError", "Manoeuvre", "ManoeuvreKind", "calibrate", "Candidate",
           "ChainTrajectory", "Replanner", "RunEvent", "RunState", "SurveyRunner", "Dwell", "TimedSequence", "survey_trajectory", "legs_sequence", "evaluate", "Evaluation", "EvaluationError", "FarmError",
           "FieldplanError", "RosFrames", "utm_zone", "LegPlan", "LegStatus", "order_waypoints", "plan_fields",
           "plan_leg", "plan_survey", "PlanConfig", "PlanConfigError", "PlanError", "PLANNERS",
           "PlanFileError", "plan_files", "pose_problem", "read_plan", "Reason", "ReasonKind", "RosExportError", "Score", "score_path", "SmoothPath",
           "SurveyPlan", "survey_waypoints", "time_path", "TimingResult", "Trajectory", "UncertaintyError",
           "UncertaintySpec", "Verdict", "waypoint_pose", "write_bag", "write_plan"]
