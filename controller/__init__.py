"""The 4WD4WS robot of Bendtsen, Andersen, Pedersen (2002): model, kappa, tracking control.

>>> from fieldplan.controller import ControllerSpec, RobotParams, kappa
>>> robot = RobotParams.default()
>>> float(kappa(0.0, 0.0, -0.8 / robot.wheelbase_m, robot)) < 3       # straight at 0.8 m/s
True
"""

from fieldplan.errors import FieldplanError

from ._arrays import ModelInputError
from .closed_loop import (BatchResult, RunStatus, SimResult, SimulationError, initial_state, simulate,
                          simulate_batch)
from .control import Command, FeedbackLinearizingController, all_steering_rates
from .decoupling import decoupling_matrix, drift, kappa, pair_kappa
from .dynamics import (coupling_matrix, computed_torque, drive_gain, eta_acceleration, h1,
                       inertia_matrix, phi1, rolling_jacobian, torque_distribution, wheel_speeds)
from .kinematics import (SteeringState, icr, icr_wheel_distance, resteer_time, sigma, sigma_jacobian,
                         steering_from_twist, wheel_angles, wheel_turn)
from .layouts import STEERING_PAIRS
from .motion import PathMotion, path_motion
from .params import RobotParams, RobotParamsError
from .plants import FullDynamicsPlant, PlantError, UncertainPlant
from .references import CurveReference, Reference, ShiftReference, SpiralReference
from .robustness import (certified_kappa_limit, loop_gain_hinf, nonscalar_uncertainty,
                         perturbation_bound)
from .spec import ControllerError, ControllerSpec
from .states import measured_state, paper_chart, state_from_steering, state_from_twist, twist_norm
from .layouts import Out, TrackStatus
from .tracker import Tracker
from .mjcf import TerrainError, TerrainSpec, robot_mjcf
from .mujoco_plant import MujocoPlant, MujocoPlantError
from .sensing import Estimator, SensingError, SensingSpec

__all__ = [
    "FieldplanError", "ModelInputError", "RobotParams", "RobotParamsError",
    "ControllerSpec", "ControllerError", "Command", "FeedbackLinearizingController", "all_steering_rates",
    "FullDynamicsPlant", "PlantError", "UncertainPlant",
    "BatchResult", "RunStatus", "SimResult", "SimulationError", "simulate", "simulate_batch",
    "Reference", "CurveReference", "ShiftReference", "SpiralReference", "PathMotion", "path_motion",
    "coupling_matrix", "computed_torque", "drive_gain", "eta_acceleration", "h1",
    "inertia_matrix", "phi1", "rolling_jacobian", "torque_distribution", "wheel_speeds",
    "certified_kappa_limit", "loop_gain_hinf", "nonscalar_uncertainty", "perturbation_bound",
    "SteeringState", "decoupling_matrix", "drift", "icr", "resteer_time", "icr_wheel_distance", "kappa",
    "sigma", "sigma_jacobian", "steering_from_twist", "wheel_angles", "wheel_turn",
    "STEERING_PAIRS", "measured_state", "paper_chart", "state_from_steering", "state_from_twist", "twist_norm",
    "pair_kappa", "initial_state", "Out", "Tracker", "TrackStatus",
    "MujocoPlant", "MujocoPlantError", "Estimator", "SensingError", "SensingSpec", "TerrainError", "TerrainSpec", "robot_mjcf",
]
