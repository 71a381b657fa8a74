"""The 4WD4WS robot of Bendtsen, Andersen, Pedersen (2002): model, kappa, tracking control."""

from fieldplan import FieldplanError

from ._arrays import ModelInputError
from .control import Command, ControllerError, FeedbackLinearizingController, all_steering_rates
from .plants import FullDynamicsPlant, PlantError, UncertainPlant
from .robustness import (certified_kappa_limit, loop_gain_hinf, nonscalar_uncertainty,
                         perturbation_bound)
from .closed_loop import BatchResult, RunStatus, SimResult, SimulationError, simulate, simulate_batch
from .dynamics import (coupling_matrix, computed_torque, drive_gain, eta_acceleration, h1,
                       inertia_matrix, phi1, rolling_jacobian, torque_distribution, wheel_speeds)
from .decoupling import decoupling_matrix, drift, kappa, pair_kappa
from .kinematics import (SteeringState, icr, resteer_time, icr_wheel_distance, sigma, sigma_jacobian,
                         steering_from_twist, wheel_angles, wheel_turn)
from .params import RobotParams, RobotParamsError
from .layouts import STEERING_PAIRS
from .states import paper_chart, state_from_steering, state_from_twist, twist_norm

__all__ = ["FieldplanError", 
    "coupling_matrix", "computed_torque", "drive_gain", "eta_acceleration", "h1",
    "inertia_matrix", "phi1", "rolling_jacobian", "torque_distribution", "wheel_speeds",
    "Command", "ControllerError", "FeedbackLinearizingController", "all_steering_rates",
    "FullDynamicsPlant", "PlantError", "UncertainPlant", "certified_kappa_limit",
    "loop_gain_hinf", "nonscalar_uncertainty", "perturbation_bound", "BatchResult", "RunStatus",
    "SimResult", "SimulationError", "simulate", "simulate_batch",
    "ModelInputError", "RobotParams", "RobotParamsError", "SteeringState",
    "decoupling_matrix", "drift", "icr", "resteer_time", "icr_wheel_distance", "kappa", "sigma",
    "sigma_jacobian", "steering_from_twist", "wheel_angles", "wheel_turn",
    "STEERING_PAIRS", "paper_chart", "state_from_steering", "state_from_twist", "twist_norm",
    "pair_kappa",
]
