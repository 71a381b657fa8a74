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

from .calibration import Calibration, CalibrationError, calibrate
from .manoeuvres import Manoeuvre, ManoeuvreKind
from .config import PLANNERS, PlanConfig, PlanConfigError
from .farm import FarmError, plan_fields
from .leg import plan_leg, pose_problem
from .montecarlo import Evaluation, EvaluationError, evaluate
from .path import SmoothPath
from .plan_file import PlanFileError, read_plan, write_plan
from .results import Candidate, LegPlan, PlanError, SurveyPlan
from .ros import RosExportError, RosFrames, utm_zone, write_bag
from .scoring import Score, score_path
from .survey import plan_survey, survey_waypoints
from .timing import TimingResult, time_path
from .tour import order_waypoints, waypoint_pose
from .replan import Replanner
from .runner import RunEvent, RunState, SurveyRunner
from .trajectory import ChainTrajectory, Dwell, TimedSequence, Trajectory, legs_sequence, survey_trajectory
from .uncertainty import UncertaintyError, UncertaintySpec
from .verdicts import LegStatus, Reason, ReasonKind, Verdict

__all__ = ["Calibration", "CalibrationError", "Manoeuvre", "ManoeuvreKind", "calibrate", "Candidate",
           "ChainTrajectory", "Replanner", "RunEvent", "RunState", "SurveyRunner", "Dwell", "TimedSequence", "survey_trajectory", "legs_sequence", "evaluate", "Evaluation", "EvaluationError", "FarmError",
           "FieldplanError", "RosFrames", "utm_zone", "LegPlan", "LegStatus", "order_waypoints", "plan_fields",
           "plan_leg", "plan_survey", "PlanConfig", "PlanConfigError", "PlanError", "PLANNERS",
           "PlanFileError", "pose_problem", "read_plan", "Reason", "ReasonKind", "RosExportError", "Score", "score_path", "SmoothPath",
           "SurveyPlan", "survey_waypoints", "time_path", "TimingResult", "Trajectory", "UncertaintyError",
           "UncertaintySpec", "Verdict", "waypoint_pose", "write_bag", "write_plan"]
