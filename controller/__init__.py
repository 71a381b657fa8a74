"""The 4WD4WS robot of Bendtsen, Andersen, Pedersen (2002): model, kappa, tracking control."""

from ._arrays import ModelInputError
from .dynamics import (coupling_matrix, computed_torque, drive_gain, eta_acceleration, h1,
                       inertia_matrix, phi1, rolling_jacobian, torque_distribution, wheel_speeds)
from .decoupling import decoupling_matrix, drift, kappa
from .kinematics import (SteeringState, icr, icr_wheel_distance, sigma, sigma_jacobian,
                         steering_from_twist, wheel_angles)
from .params import RobotParams, RobotParamsError

__all__ = [
    "coupling_matrix", "computed_torque", "drive_gain", "eta_acceleration", "h1",
    "inertia_matrix", "phi1", "rolling_jacobian", "torque_distribution", "wheel_speeds",
    "ModelInputError", "RobotParams", "RobotParamsError", "SteeringState",
    "decoupling_matrix", "drift", "icr", "icr_wheel_distance", "kappa", "sigma",
    "sigma_jacobian", "steering_from_twist", "wheel_angles",
]
