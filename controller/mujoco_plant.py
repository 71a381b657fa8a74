"""The physics plant: the robot in MuJoCo (fieldplan.controller.mjcf), on flat or rough ground,
driven by the commands every plant takes (drive torques, steering rates) and measured as a robot
measures itself (pose, body twist, steering angles: fieldplan.controller.measured_state).

Its closed loop is the tracking runtime (:class:`fieldplan.controller.Tracker`, the law a robot
runs) at the control period, the physics stepped in between with the command held:
:func:`fieldplan.controller.simulate` and :func:`~fieldplan.controller.simulate_batch` run it
when given a :class:`MujocoPlant`, with the same summaries and series as the other plants. The
law's steering-rate command is scaled down together for all four wheels to the rate limit, as
the other plants do (the servo's own range then never cuts one wheel alone); each drive motor
clips its torque at the limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fieldplan import FieldplanError

from .kinematics import steering_from_twist
from .layouts import STEERING_PAIRS, Cmd, State
from .mjcf import TIMESTEP_S, TerrainSpec, robot_mjcf
from .params import RobotParams
from .physics_kernels import controls, measure, period
from .dynamics import pack_robot


_PAIRS = np.array(STEERING_PAIRS, dtype=np.int64) - 1


class MujocoPlantError(FieldplanError):
    """Bad physics-plant parameters."""


@dataclass(frozen=True)
class MujocoPlant:
    """The robot in MuJoCo: one run per robot.

    Parameters
    ----------
    robot : RobotParams or sequence of RobotParams
        The physical robot of each run (its masses, tyres, limits may differ from the
        controller's nominal robot).
    terrain : TerrainSpec, optional
        The ground (default flat).
    timestep_s : float, optional
        The physics step, s (default fieldplan.controller.mjcf.TIMESTEP_S); the control period
        must be a whole number of them.
    saturate : bool, optional
        Scale the steering-rate command to the limit (default True; the motors clip their
        torque whatever this says).

    Examples
    --------
    >>> from fieldplan import controller as C
    >>> robot = C.RobotParams.default()
    >>> ref = C.CurveReference(speed_m_s=0.8, min_radius_m=2.0, straight_m=4.0)
    >>> res = C.simulate(ref, robot, C.FeedbackLinearizingController(robot), C.MujocoPlant(robot))
    >>> res.status, bool(res.max_position_error < 0.1)
    ('tracked', True)
    """

    robot: object
    terrain: TerrainSpec = TerrainSpec()
    timestep_s: float = TIMESTEP_S
    saturate: bool = True

    def __post_init__(self):
        robots = (self.robot,) if isinstance(self.robot, RobotParams) else tuple(self.robot)
        if not robots or not all(isinstance(r, RobotParams) for r in robots):
            raise MujocoPlantError("robot: expected a RobotParams or a sequence of them")
        if not isinstance(self.terrain, TerrainSpec):
            raise MujocoPlantError(f"terrain: expected a TerrainSpec, got {type(self.terrain).__name__}")
        if not (isinstance(self.timestep_s, (int, float)) and 1e-5 <= self.timestep_s <= 0.01):
            raise MujocoPlantError(f"timestep_s: expected a number in [1e-05, 0.01] s, got {self.timestep_s!r}")
        object.__setattr__(self, "robots", robots)

    @property
    def runs(self) -> int:
        return len(self.robots)

    def start(self, k: int, state, area=None) -> "MujocoRun":
        """Run k's simulation, at a chart-free state.

        Parameters
        ----------
        k : int
            The run (its robot).
        state : array_like, shape (State.SIZE,)
            Where it starts: the pose, the twist speed * direction (the wheels steered along it
            and rolling with it).
        area : tuple of 4 floats, optional
            xmin, ymin, xmax, ymax (m) the ground's bumps must cover.

        Returns
        -------
        MujocoRun
            The simulation, at that state.
        """
        return MujocoRun(self.robots[k if self.runs > 1 else 0], self.terrain, self.timestep_s, state, area)


class MujocoRun:
    """One MuJoCo simulation of the robot: :meth:`apply` holds a command for a time,
    :meth:`measure` and :meth:`state` read the robot as its sensors would."""

    def __init__(self, robot: RobotParams, terrain: TerrainSpec, timestep_s: float, state, area=None):
        import mujoco
        self._mj = mujoco
        self.robot = robot
        self.model = mujoco.MjModel.from_xml_string(robot_mjcf(robot, terrain, area, timestep_s))
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._steer_q = np.array([m.jnt_qposadr[m.joint(j).id] for j in robot.steering_joints])
        self._steer_v = np.array([m.jnt_dofadr[m.joint(j).id] for j in robot.steering_joints])
        self._drive_v = np.array([m.jnt_dofadr[m.joint(j).id] for j in robot.drive_joints])
        self._yaw = np.zeros(1)                                # the heading continued, rad
        d = self.data
        self._qpos, self._qvel, self._act, self._ctrl = d.qpos, d.qvel, d.act, d.ctrl     # views of MjData
        self._nstep = {}
        self._rp = pack_robot(robot)
        self._state = np.zeros(State.SIZE)
        self.reset(state)

    def _ground_z(self, x, y) -> float:
        """The ground's height under (x, y), m."""
        d = self._mj.MjData(self.model)
        hit = np.zeros(1, dtype=np.int32)
        dist = self._mj.mj_ray(self.model, d, np.array([x, y, 10.0]), np.array([0.0, 0.0, -1.0]), None, 1, -1, hit)
        return 10.0 - dist if dist >= 0 else 0.0

    def reset(self, state) -> None:
        """Put the robot at a chart-free state (see :meth:`MujocoPlant.start`)."""
        x = np.asarray(state, dtype=float)
        d, r = self.data, self.robot.wheel_radius_m
        self._mj.mj_resetData(self.model, d)
        c, s = math.cos(x[State.THETA]), math.sin(x[State.THETA])
        lowest = max(self._ground_z(x[0] + c * px - s * py, x[1] + s * px + c * py) for px, py in self.robot.wheel_xy)
        d.qpos[0:3] = x[0], x[1], lowest + r + 1e-3
        d.qpos[3:7] = math.cos(x[2] / 2), 0.0, 0.0, math.sin(x[2] / 2)
        direction = x[State.DIRECTION:State.DIRECTION + 3]
        twist = x[State.SPEED] * direction
        d.qpos[self._steer_q] = d.act[0:4] = steering_from_twist(direction, self.robot).beta
        d.qvel[0:3] = c * twist[0] - s * twist[1], s * twist[0] + c * twist[1], 0.0
        d.qvel[3:6] = 0.0, 0.0, twist[2]
        d.qvel[self._drive_v] = steering_from_twist(twist, self.robot).wheel_speed
        self._yaw[0] = float(x[2])
        self._mj.mj_forward(self.model, d)

    def apply(self, torques, rates, duration_s: float) -> None:
        """Hold the drive torques (4,) N m and steering rates (4,) rad/s for duration_s (a whole
        number of physics steps), as given: no slaving, no scaling (the motors clip at their
        limits). A tracker's commands go through :meth:`advance`.
        """
        out = np.concatenate([np.broadcast_to(np.asarray(torques, dtype=float), 4),
                              np.broadcast_to(np.asarray(rates, dtype=float), 4)])
        controls(out, self._qpos, self._steer_q, -1, -1, self._rp, False, self._act, self._ctrl)
        self._mj.mj_step(self.model, self.data, nstep=max(1, int(round(duration_s / self.model.opt.timestep))))

    def measure(self):
        """What the robot's sensors give: pose (3,) (x, y, the heading continued, not wrapped),
        body twist (3,) (vx, vy, omega), steering angles (4,) and rates (4,)."""
        x = self.state()
        return (x[:3].copy(), x[State.SPEED] * x[State.DIRECTION:State.DIRECTION + 3],
                self.data.qpos[self._steer_q].copy(), x[State.WHEEL_RATES:State.WHEEL_RATES + 4].copy())

    def encoders(self):
        """The wheels' encoders: steering angles (4,) rad, spin rates (4,) rad/s, steering
        rates (4,) rad/s."""
        d = self.data
        return d.qpos[self._steer_q].copy(), d.qvel[self._drive_v].copy(), d.qvel[self._steer_v].copy()

    def true_pose(self) -> np.ndarray:
        """The pose (3,) a fix measures: x, y (m), the heading continued (rad)."""
        return self.state()[:3].copy()

    def advance(self, out, cmd, dt_s: float, saturate: bool) -> None:
        """Hold a tracker's command for dt_s (a whole number of physics steps): its torques and
        steering rates (out, fieldplan.controller.Out), the wheels outside the law's pair
        (cmd's, fieldplan.controller.layouts.Cmd) slaved to it."""
        p = _PAIRS[int(cmd[Cmd.PAIR])]
        controls(out, self._qpos, self._steer_q, p[0], p[1], self._rp, saturate, self._act, self._ctrl)
        n = self._nstep.get(dt_s)
        if n is None:
            n = self._nstep[dt_s] = max(1, int(round(dt_s / self.model.opt.timestep)))
        self._mj.mj_step(self.model, self.data, nstep=n)

    def state(self) -> np.ndarray:
        """The measured chart-free state (State.SIZE,): fieldplan.controller.measured_state of the
        pose, body twist and steering joints (compiled: fieldplan.controller.physics_kernels.measure)."""
        self._yaw[0] = measure(self._qpos, self._qvel, self._steer_q, self._steer_v, self._yaw[0], self._rp,
                               self._state)
        return self._state

    def track(self, tracker, r: int, last: int, threshold_m: float, sums, saturate: bool) -> np.ndarray:
        """Run the closed loop of ``tracker`` (a fieldplan.controller.Tracker) on this robot under
        ideal sensing, control steps 0 .. last, each one compiled call (the measured state, the
        tracker's command, its accounting as run r into ``sums``, the controls:
        fieldplan.controller.physics_kernels.period) and the physics over the tracker's control
        period; as a loop of :meth:`state`, ``tracker.command`` and :meth:`advance` does. Returns
        the last measured state (State.SIZE,).

        Parameters
        ----------
        tracker : Tracker
            The tracking runtime.
        r : int
            The run's index into the accumulators.
        last : int
            The last control step.
        threshold_m : float
            The divergence bound on the position error, m.
        sums : tuple
            The accumulators of fieldplan.controller.loop_kernels.account, alive .. rec.
        saturate : bool
            Scale the steering rates to the limit.
        """
        dt = tracker.dt_control_s
        n = self._nstep.get(dt)
        if n is None:
            n = self._nstep[dt] = max(1, int(round(dt / self.model.opt.timestep)))
        head, tail = tracker.kernel_args
        rest = (*head, *tail, r, threshold_m, last, *sums, self._qpos, self._qvel, self._steer_q, self._steer_v,
                self._yaw, self._rp, self._state, np.empty(4), _PAIRS, saturate, self._act, self._ctrl)
        step, model, data = self._mj.mj_step, self.model, self.data
        for k in range(last + 1):
            if not period(k, k * dt, *rest):
                break
            step(model, data, n)
        return self._state
