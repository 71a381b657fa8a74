"""The chart-free state of the robot (fieldplan.controller.layouts.State) and its paper chart.

The state is the pose, a signed speed and the direction of the body twist (unit length in the
metric of :func:`fieldplan.controller.equations.twist_dot`): the twist is speed * direction and every
wheel rolls along its velocity, so the direction also fixes the four steering angles, at rest
as in motion, for a sideways crab as for a turn about a wheel. The paper's coordinates
(eta, beta_1, beta_2) are one chart of it, singular where the ICR lies on the line through
wheels 1 and 2 (docs/model.md, section 9). Shapes: (M, .) or one state without the M axis.
"""

from __future__ import annotations

import numpy as np

from . import equations as eq
from ._arrays import ModelInputError, as_rows
from .kinematics import steering_from_twist
from .dynamics import pack_robot
from .layouts import Chart, State
from .params import RobotParams

STATE_SIZE = int(State.SIZE)


def twist_norm(twist, robot: RobotParams) -> np.ndarray:
    """|v| of body twists in the metric of :func:`fieldplan.controller.equations.twist_dot`: the root mean
    square speed of the four wheel centres, m/s.

    Parameters
    ----------
    twist : array_like, shape (M, 3) or (3,)
        (vx, vy, omega) in m/s, m/s, rad/s, vehicle frame.
    robot : RobotParams
        The robot.

    Returns
    -------
    numpy.ndarray, shape (M,)
        The norm, m/s.

    Raises
    ------
    ModelInputError
        If the twist has the wrong shape or is not finite.
    """
    tw = as_rows("twist", twist, 3)
    t = (tw[..., 0], tw[..., 1], tw[..., 2])
    return np.sqrt(eq.twist_dot(t, t, robot.rho_m ** 2))


def state_from_twist(pose, twist, robot: RobotParams, at_rest=None) -> np.ndarray:
    """The chart-free state of a robot at ``pose`` moving with body twist ``twist``.

    Parameters
    ----------
    pose : array_like, shape (M, 3) or (3,)
        x, y (m), theta (rad), field frame.
    twist : array_like, shape (M, 3) or (3,)
        (vx, vy, omega) in m/s, m/s, rad/s, vehicle frame.
    robot : RobotParams
        The robot.
    at_rest : array_like, shape (M, 3) or (3,), optional
        Where the twist is zero, the twist whose direction the wheels are set for (default
        straight ahead, (1, 0, 0)).

    Returns
    -------
    numpy.ndarray, shape (M, State.SIZE)
        x, y, theta, speed, direction, and steering rates of 0.

    Raises
    ------
    ModelInputError
        If an argument has the wrong shape or is not finite.
    """
    p = as_rows("pose", pose, 3)
    tw = as_rows("twist", twist, 3)
    rest = as_rows("at_rest", (1.0, 0.0, 0.0) if at_rest is None else at_rest, 3)
    p, tw, rest = np.broadcast_arrays(p, tw, rest)
    n = twist_norm(tw, robot)
    n_rest = twist_norm(rest, robot)
    if np.any((n == 0) & (n_rest == 0)):
        raise ModelInputError("at_rest: expected a non-zero twist where the twist is zero")
    moving = n > 0
    direction = np.where(moving[..., None], tw / np.where(moving, n, 1.0)[..., None],
                         rest / np.where(n_rest > 0, n_rest, 1.0)[..., None])
    out = np.zeros(p.shape[:-1] + (STATE_SIZE,))
    out[..., State.X:State.THETA + 1] = p
    out[..., State.SPEED] = n
    out[..., State.DIRECTION:State.DIRECTION + 3] = direction
    return out


def state_from_steering(pose, eta, beta1, beta2, robot: RobotParams) -> np.ndarray:
    """The chart-free state of the paper's coordinates: twist Sigma(beta_1, beta_2) eta, the
    direction Sigma / |Sigma| and the speed |Sigma| eta (signed).

    Where Sigma is zero (beta_1 = beta_2 = +-pi/2, the crab the paper's chart cannot
    describe) the wheels point sideways, the direction is the sideways translation and the
    speed 0.

    Parameters
    ----------
    pose : array_like, shape (M, 3) or (3,)
        x, y (m), theta (rad).
    eta : float or array_like, shape (M,)
        The mobility input.
    beta1, beta2 : float or array_like, shape (M,)
        Steering angles of wheels 1, 2, rad.
    robot : RobotParams
        The robot.

    Returns
    -------
    numpy.ndarray, shape (M, State.SIZE)
        The state.

    Raises
    ------
    ModelInputError
        If an argument has the wrong shape or is not finite.
    """
    p = as_rows("pose", pose, 3)
    et, b1, b2 = (np.asarray(a, dtype=float) for a in (eta, beta1, beta2))
    if not all(np.all(np.isfinite(a)) for a in (et, b1, b2)):
        raise ModelInputError("eta, beta1, beta2: expected finite values")
    from . import plant_kernels
    p, et, b1, b2 = np.broadcast_arrays(p, *(a[..., None] for a in (et, b1, b2)))
    shape = p.shape[:-1]
    y = np.zeros(shape + (int(Chart.SIZE),))
    y[..., Chart.X:Chart.THETA + 1] = p
    y[..., Chart.ETA], y[..., Chart.BETA], y[..., Chart.BETA + 1] = et[..., 0], b1[..., 0], b2[..., 0]
    y = np.ascontiguousarray(y.reshape(-1, int(Chart.SIZE)))
    out = np.empty((len(y), STATE_SIZE))
    plant_kernels.chart_states(y, np.zeros(len(y), dtype=np.int64), pack_robot(robot), out)
    return out.reshape(shape + (STATE_SIZE,))


#: Below this twist norm (m/s) a measured robot is at rest: its direction is the wheels'.
REST_SPEED_M_S = 1e-3


def measured_state(pose, twist, wheel_angles, robot: RobotParams, steering_rates=None) -> np.ndarray:
    """The chart-free state of what a robot measures: its pose (localization), its body twist
    (odometry) and its steering angles (the steering joints' positions).

    Moving, the direction is the twist's (:func:`state_from_twist`); at rest (twist norm below
    REST_SPEED_M_S) it is the one the wheels are set for, through wheels 1 and 2 (the paper's
    Sigma(beta_1, beta_2), :func:`state_from_steering`, a sideways crab included).

    Parameters
    ----------
    pose : array_like, shape (M, 3) or (3,)
        x, y (m), theta (rad), field frame.
    twist : array_like, shape (M, 3) or (3,)
        (vx, vy, omega) in m/s, m/s, rad/s, vehicle frame (a ROS odometry message's twist).
    wheel_angles : array_like, shape (M, 4) or (4,)
        Steering angles of wheels 1-4, rad.
    robot : RobotParams
        The robot.
    steering_rates : array_like, shape (M, 4) or (4,), optional
        The steering joints' rates, rad/s (default 0).

    Returns
    -------
    numpy.ndarray, shape (M, State.SIZE) or (State.SIZE,)

    Raises
    ------
    ModelInputError
        If an argument has the wrong shape or is not finite.

    Examples
    --------
    >>> from fieldplan.controller import RobotParams
    >>> robot = RobotParams.default()
    >>> x = measured_state([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [np.pi / 2] * 4, robot)   # wheels sideways, at rest
    >>> float(x[3]), np.round(x[4:7] / np.abs(x[4:7]).max(), 6).tolist()
    (0.0, [0.0, 1.0, 0.0])
    """
    p = as_rows("pose", pose, 3)
    tw = as_rows("twist", twist, 3)
    b = as_rows("wheel_angles", wheel_angles, 4)
    rates = as_rows("steering_rates", np.zeros(4) if steering_rates is None else steering_rates, 4)
    p, tw = np.broadcast_arrays(p, tw)
    b = np.broadcast_to(b, p.shape[:-1] + (4,))
    moving = twist_norm(tw, robot) > REST_SPEED_M_S
    rest = None if np.all(moving) else \
        state_from_steering(p, 0.0, b[..., 0], b[..., 1], robot)[..., State.DIRECTION:State.DIRECTION + 3]
    out = state_from_twist(p, np.where(moving[..., None], tw, 0.0), robot, at_rest=rest)
    out[..., State.SPEED] = np.where(moving, out[..., State.SPEED], 0.0)
    out[..., State.WHEEL_RATES:State.WHEEL_RATES + 4] = rates
    return out


def paper_chart(state, robot: RobotParams):
    """The paper's coordinates of chart-free states: eta and the four wheel angles (the plants'
    ``chart`` gives any pair's).

    Parameters
    ----------
    state : array_like, shape (M, >= 7) or (>= 7,)
        Chart-free states (fieldplan.controller.layouts.State).
    robot : RobotParams
        The robot.

    Returns
    -------
    eta : numpy.ndarray, shape (M,)
        speed / sigma with Sigma(beta_1, beta_2) = sigma * direction; 0 where the paper's
        chart is singular (Sigma = 0).
    beta : numpy.ndarray, shape (M, 4)
        Steering angles of the four wheels, rad in (-pi/2, pi/2].

    Raises
    ------
    ModelInputError
        If the states have the wrong shape or are not finite.
    """
    st = np.asarray(state, dtype=float)
    if st.shape[-1:] < (7,) or st.ndim not in (1, 2) or not np.all(np.isfinite(st[..., :7])):
        raise ModelInputError(f"state: expected finite values of shape (M, >= 7), got {st.shape}")
    from . import plant_kernels
    rows = np.zeros((int(np.prod(st.shape[:-1], dtype=int)), STATE_SIZE))
    rows[:, :7] = st[..., :7].reshape(-1, 7)
    y = np.empty((len(rows), int(Chart.SIZE)))
    plant_kernels.plant_charts(rows, np.zeros((len(rows), 8)), pack_robot(robot), y)    # the paper's pair
    beta = steering_from_twist(st[..., State.DIRECTION:State.DIRECTION + 3], robot).beta
    return y[:, Chart.ETA].reshape(st.shape[:-1]), beta
