"""Motion along a path, in the robot's terms: for poses and their first two derivatives (with
respect to time, or to any path parameter), the body twist and its rate, the wheel angles and
their rates, the mobility input eta and its rate (:func:`path_motion`). The planner's timing,
scoring and timed trajectories all take the robot's motion from here, so it is written once,
on the formulas of :mod:`fieldplan.controller.equations`, compiled into one pass over the samples
(:mod:`fieldplan.controller.motion_kernels`).

With q = (x, y, theta) and q' its derivative, the body twist is v = R_theta q' (vehicle frame,
R_theta the field-to-vehicle rotation, docs/model.md, section 1) and its derivative
v' = R_theta q'' + theta' (v_y, -v_x, 0); every wheel rolls along its velocity (the geometric
form of (1)-(2)), so its angle is that velocity's direction and its rate
(w_x w_y' - w_y w_x') / |w|^2; eta = Sigma . v / |Sigma|^2 with Sigma of wheels 1 and 2, and
eta' = Sigma . (v' - N beta_12' eta) / |Sigma|^2 (from v = Sigma eta, (12)).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import equations as eq
from .kinematics import SteeringState, twist_motion
from .params import RobotParams


@dataclass(frozen=True)
class PathMotion:
    """The robot's motion at N samples of a path (result of :func:`path_motion`). Rates are per
    unit of the parameter the derivatives were taken by (per s for time derivatives, per m for
    a path length).

    Parameters
    ----------
    twist : numpy.ndarray, shape (N, 3)
        Body twist (vx, vy, omega), vehicle frame.
    steering : SteeringState
        Wheel angles (N, 4), eta (N,), wheel spin rates (N, 4) and where the paper's chart
        describes the motion (``fieldplan.controller.steering_from_twist`` of the twist).
    sigma : numpy.ndarray, shape (N, 3)
        Sigma(beta_1, beta_2) of (12).
    sigma_jacobian : numpy.ndarray, shape (N, 3, 2)
        N(beta) = [dSigma/dbeta_1, dSigma/dbeta_2].
    regular : numpy.ndarray of bool, shape (N,)
        Where the paper's chart (beta_1, beta_2, eta) describes the motion: not the crab, where
        |Sigma|^2 is below fieldplan.controller.equations.SIGMA_SINGULAR_TOL2.
    twist_rate : numpy.ndarray, shape (N, 3) or None
        d twist / d parameter (None without second derivatives).
    beta_rate : numpy.ndarray, shape (N, 4) or None
        d beta_i / d parameter; +-inf where a wheel sits on a moving ICR.
    eta_rate : numpy.ndarray, shape (N,) or None
        d eta / d parameter; 0 where the paper's chart is singular (the crab).
    icr_distance_m : numpy.ndarray, shape (N,)
        Distance from the ICR to the nearest wheel centre, m (inf for a translation;
        fieldplan.controller.icr_wheel_distance).
    """

    twist: np.ndarray
    steering: SteeringState
    sigma: np.ndarray
    sigma_jacobian: np.ndarray
    regular: np.ndarray
    twist_rate: np.ndarray | None = None
    beta_rate: np.ndarray | None = None
    eta_rate: np.ndarray | None = None
    icr_distance_m: np.ndarray | None = None

    @property
    def beta(self) -> np.ndarray:
        """Wheel angles (N, 4), rad in (-pi/2, pi/2]."""
        return self.steering.beta

    @property
    def eta(self) -> np.ndarray:
        """The mobility input (N,) (R_theta xi_dot = Sigma eta)."""
        return self.steering.eta


def body_twist(q, dq) -> np.ndarray:
    """The body twists v = R_theta q' (vehicle frame) of poses q with derivatives dq (the twist
    of :func:`path_motion`, without the rest of the motion).

    Parameters
    ----------
    q, dq : array_like, shape (N, 3)
        Poses x, y (m), theta (rad), and their derivatives.

    Returns
    -------
    numpy.ndarray, shape (N, 3)
        (vx, vy, omega) per unit of the parameter.

    Examples
    --------
    >>> body_twist([[0.0, 0.0, np.pi / 2]], [[0.0, 2.0, 0.1]]).round(12).tolist()
    [[2.0, 0.0, 0.1]]
    """
    q, dq = np.asarray(q, dtype=float), np.asarray(dq, dtype=float)
    return _twist(np.cos(q[:, 2]), np.sin(q[:, 2]), dq)


def _twist(c, sn, dq):
    vx, vy = eq.field_to_body(c, sn, dq[:, 0], dq[:, 1])
    return np.column_stack([vx, vy, dq[:, 2]])


def path_motion(q, dq, ddq=None, robot: RobotParams = None) -> PathMotion:
    """The robot's motion along poses q with derivatives dq (and ddq).

    Parameters
    ----------
    q : array_like, shape (N, 3)
        Poses x, y (m), theta (rad), field frame.
    dq : array_like, shape (N, 3)
        Their derivatives (m, m, rad per unit of the parameter).
    ddq : array_like, shape (N, 3), optional
        Their second derivatives (the rates are computed only with them).
    robot : RobotParams
        The robot.

    Returns
    -------
    PathMotion
        The twist, wheel angles and eta, and with ``ddq`` their rates.

    Examples
    --------
    A left turn of radius 2 m at 1 m/s: the twist is (1, 0, 0.5) in the vehicle frame, and on
    the circle nothing changes, neither the wheels' angles nor eta.

    >>> import numpy as np
    >>> from fieldplan.controller import RobotParams
    >>> from fieldplan.controller.motion import path_motion
    >>> th = 0.3
    >>> q, dq = [[0.0, 0.0, th]], [[np.cos(th), np.sin(th), 0.5]]
    >>> ddq = [[-0.5 * np.sin(th), 0.5 * np.cos(th), 0.0]]
    >>> m = path_motion(q, dq, ddq, RobotParams.default())
    >>> np.round(m.twist[0], 12).tolist(), np.allclose(m.beta_rate, 0.0), np.allclose(m.eta_rate, 0.0)
    ([1.0, 0.0, 0.5], True, True)
    """
    q, dq = np.asarray(q, dtype=float), np.asarray(dq, dtype=float)
    c, sn = np.cos(q[:, 2]), np.sin(q[:, 2])
    twist = _twist(c, sn, dq)
    twist_rate = None
    if ddq is not None:
        ddq = np.asarray(ddq, dtype=float)
        ax, ay = eq.field_to_body(c, sn, ddq[:, 0], ddq[:, 1])
        vx, vy, w = twist.T
        twist_rate = np.column_stack([ax + w * vy, ay - w * vx, ddq[:, 2]])
    m = twist_motion(twist, twist_rate, robot)
    st = m["steering"]
    nmat = np.stack([m["n1"], m["n2"]], -1)
    return PathMotion(twist, st, m["sigma"], nmat, m["regular"], twist_rate, m["beta_rate"], m["eta_rate"],
                      m["icr_distance_m"])
