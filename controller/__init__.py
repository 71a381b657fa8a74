"""The 4WD4WS robot of Bendtsen, Andersen, Pedersen (2002): model, kappa, tracking control.

>>> from fieldplan.controller import ControllerSpec, RobotParams, kappa
>>> robot = RobotParams.default()
>>> float(kappa(0.0, 0.0, -0.8 / robot.wheelbase_m, robot)) < 3       # straight at 0.8 m/s
True
"""

from fieldplan.errors import FieldplanError

from fieldplan.lazy import exports

#: Where each public name lives: a module is imported when one of its names is first used
#: (fieldplan.lazy).
_MODULES = {
    "_arrays": ("ModelInputError",),
    "closed_loop": ("BatchResult", "RunStatus", "SimResult", "SimulationError", "initial_state", "simulate",
                    "simulate_batch"),
    "control": ("Command", "FeedbackLinearizingController", "all_steering_rates"),
    "decoupling": ("decoupling_matrix", "drift", "kappa", "kappa_in_pairs", "pair_kappa"),
    "dynamics": ("coupling_matrix", "computed_torque", "drive_gain", "eta_acceleration", "h1",
                 "inertia_matrix", "phi1", "rolling_jacobian", "torque_distribution", "wheel_speeds"),
    "kinematics": ("SteeringState", "icr", "icr_wheel_distance", "resteer_time", "sigma", "sigma_jacobian",
                   "steering_from_twist", "wheel_angles", "wheel_turn"),
    "layouts": ("STEERING_PAIRS", "Out", "TrackStatus"),
    "motion": ("PathMotion", "path_motion"),
    "params": ("RobotParams", "RobotParamsError"),
    "plants": ("FullDynamicsPlant", "PlantError", "UncertainPlant"),
    "references": ("CurveReference", "Reference", "ShiftReference", "SpiralReference"),
    "robustness": ("certified_kappa_limit", "loop_gain_hinf", "nonscalar_uncertainty", "perturbation_bound"),
    "spec": ("CONTROL_PERIOD_S", "ControllerError", "ControllerSpec"),
    "states": ("measured_state", "paper_chart", "state_from_steering", "state_from_twist", "twist_norm"),
    "tracker": ("Tracker",),
    "mjcf": ("TerrainError", "TerrainSpec", "robot_mjcf"),
    "mujoco_plant": ("MujocoPlant", "MujocoPlantError"),
    "sensing": ("Estimator", "SensingError", "SensingSpec"),
}
__getattr__, __dir__ = exports(__name__, _MODULES)

__all__ = [
    "FieldplanError", "ModelInputError", "RobotParams", "RobotParamsError",
    "ControllerSpec", "ControllerError", "CONTROL_PERIOD_S", "Command", "FeedbackLinearizingController", "all_steering_rates",
    "FullDynamicsPlant", "PlantError", "UncertainPlant",
    "BatchResult", "RunStatus", "SimResult", "SimulationError", "simulate", "simulate_batch",
    "Reference", "CurveReference", "ShiftReference", "SpiralReference", "PathMotion", "path_motion",
    "coupling_matrix", "computed_torque", "drive_gain", "eta_acceleration", "h1",
    "inertia_matrix", "phi1", "rolling_jacobian", "torque_distribution", "wheel_speeds",
    "certified_kappa_limit", "loop_gain_hinf", "nonscalar_uncertainty", "perturbation_bound",
    "SteeringState", "decoupling_matrix", "drift", "icr", "resteer_time", "icr_wheel_distance", "kappa",
    "sigma", "sigma_jacobian", "steering_from_twist", "wheel_angles", "wheel_turn",
    "STEERING_PAIRS", "measured_state", "paper_chart", "state_from_steering", "state_from_twist", "twist_norm",
    "pair_kappa", "kappa_in_pairs", "initial_state", "Out", "Tracker", "TrackStatus",
    "MujocoPlant", "MujocoPlantError", "Estimator", "SensingError", "SensingSpec", "TerrainError", "TerrainSpec", "robot_mjcf",
]
