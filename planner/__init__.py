"""The planner: OMPL candidates around crop rows, C2 smoothing, kappa and ICR scoring, TOPPRA
timing, the survey (the paper's second mitigation)."""

from .config import PLANNERS, PlanConfig, PlanConfigError
from .evaluate import Evaluation, EvaluationError, evaluate
from .path import SmoothPath
from .scoring import Score, score_path
from .survey import (Candidate, LegPlan, PlanError, SurveyPlan, order_waypoints, plan_leg,
                     plan_survey, pose_problem, waypoint_pose)
from .timing import Trajectory, TimingResult, time_path

__all__ = ["PLANNERS", "Candidate", "Evaluation", "EvaluationError", "evaluate", "LegPlan", "PlanConfig", "PlanConfigError", "PlanError",
           "Score", "SmoothPath", "SurveyPlan", "TimingResult", "Trajectory", "order_waypoints",
           "plan_leg", "plan_survey", "pose_problem", "score_path", "time_path", "waypoint_pose"]
