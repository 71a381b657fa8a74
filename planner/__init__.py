"""The planner: OMPL candidates around crop rows, C2 smoothing, kappa and ICR scoring, TOPPRA
timing, the survey (the paper's second mitigation)."""

from fieldplan import FieldplanError

from .calibration import Calibration, CalibrationError, Manoeuvre, ManoeuvreKind, calibrate
from .config import PLANNERS, PlanConfig, PlanConfigError
from .montecarlo import Evaluation, EvaluationError, evaluate
from .farm import FarmError, plan_fields
from .path import SmoothPath
from .scoring import Score, score_path
from .survey import (Candidate, LegPlan, PlanError, SurveyPlan, order_waypoints, plan_leg,
                     plan_survey, pose_problem, waypoint_pose)
from .ros import RosExportError, frame_ids, write_bag
from .timing import Trajectory, TimingResult, time_path
from .uncertainty import UncertaintyError, UncertaintySpec
from .verdicts import LegStatus, Reason, ReasonKind, Verdict

__all__ = ["Calibration", "CalibrationError", "Manoeuvre", "ManoeuvreKind", "calibrate", "Candidate", "evaluate", "Evaluation", "EvaluationError", "FarmError", "FieldplanError",
           "frame_ids", "LegPlan", "LegStatus", "order_waypoints", "plan_fields", "plan_leg",
           "plan_survey", "PlanConfig", "PlanConfigError", "PlanError", "PLANNERS", "pose_problem",
           "Reason", "ReasonKind", "RosExportError", "Score", "score_path", "SmoothPath",
           "SurveyPlan", "time_path", "TimingResult", "Trajectory", "UncertaintyError",
           "UncertaintySpec", "Verdict", "waypoint_pose", "write_bag"]
