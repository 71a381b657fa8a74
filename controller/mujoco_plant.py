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
from .loop_kernels import account
from .physics_kernels import controls, measure, slave_wheels
from .dynamics import pack_robot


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
        self._yaw = 0.0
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
        self._yaw = float(x[2])
        self._mj.mj_forward(self.model, d)

    def apply(self, torques, rates, duration_s: float, pair=None) -> None:
        """Hold the drive torques (4,) N m and steering rates (4,) rad/s for duration_s (a whole
        number of physics steps).

        With ``pair`` (two wheel numbers, 1-4: the pair the law was written in, whose angles
        are the state's), the other two wheels are first set to the angles (1)-(2) give them
        from the pair's measured angles (their servos' set-points; the paper's model has only
        the pair's angles as states), their rates then held as commanded.
        """
        d = self.data
        if pair is not None:
            slave_wheels(d.qpos, self._steer_q, pair[0] - 1, pair[1] - 1, self._rp, d.act)
        d.ctrl[0:4] = rates
        d.ctrl[4:8] = torques
        self._mj.mj_step(self.model, d, nstep=max(1, int(round(duration_s / self.model.opt.timestep))))

    def measure(self):
        """What the robot's sensors give: pose (3,) (x, y, the heading continued, not wrapped),
        body twist (3,) (vx, vy, omega), steering angles (4,) and rates (4,)."""
        x = self.state()
        return (x[:3].copy(), x[State.SPEED] * x[State.DIRECTION:State.DIRECTION + 3],
                self.data.qpos[self._steer_q].copy(), x[State.WHEEL_RATES:State.WHEEL_RATES + 4].copy())

    def state(self) -> np.ndarray:
        """The measured chart-free state (State.SIZE,): fieldplan.controller.measured_state of the
        pose, body twist and steering joints (compiled: fieldplan.controller.physics_kernels.measure)."""
        self._yaw = measure(self.data.qpos, self.data.qvel, self._steer_q, self._steer_v, self._yaw, self._rp,
                            self._state)
        return self._state


def _area(reference, duration_s, margin_m=5.0):
    t = np.linspace(0.0, duration_s, max(2, int(duration_s / 0.5) + 1))
    xy = reference.xi_at(t)[0][:, :2]
    return (xy[:, 0].min() - margin_m, xy[:, 1].min() - margin_m, xy[:, 0].max() + margin_m, xy[:, 1].max() + margin_m)


def mujoco_loop(refs, durs, g, state, steps_run, robot, controller, plant: MujocoPlant, dt_control_s, threshold,
                acc, rec):
    """The closed loops of simulate_batch on the physics plant: per run, every control step the
    tracker's command (fieldplan.controller.Tracker, aborts off: the run's divergence threshold
    ends it) for the measured state, recorded and summed as the compiled loop does
    (fieldplan.controller.loop_kernels.account), then the physics over the control period.
    ``acc`` (the accumulators) and ``rec`` (M, K, Rec.SIZE) or (0, 0, Rec.SIZE) are filled in
    place; ``state`` (M, State.SIZE) ends at each run's last measured state."""
    from .tracker import Tracker
    n_sub = dt_control_s / plant.timestep_s
    if abs(n_sub - round(n_sub)) > 1e-9 * n_sub:
        raise MujocoPlantError(f"dt_control_s {dt_control_s:g} s: expected a whole number of physics steps "
                               f"of {plant.timestep_s:g} s")
    n_sub = int(round(n_sub))
    trackers = {}
    pairs = np.array(STEERING_PAIRS, dtype=np.int64) - 1
    a = acc
    for r in range(len(g)):
        gi = int(g[r])
        if gi not in trackers:
            trackers[gi] = (Tracker(refs[gi], robot, controller, dt_control_s, 1e12, math.pi),
                            _area(refs[gi], durs[gi]) if plant.terrain.bump_height_m > 0 else None)
        tracker, area = trackers[gi]
        tracker.reset()
        run = plant.start(r, state[r], area)
        mj, model, data, rp = run._mj, run.model, run.data, run._rp
        x, cmd, last = run.state(), tracker.raw, int(steps_run[r])
        for k in range(last + 1):
            t = k * dt_control_s
            out = tracker.command(t, x)
            if not account(r, k, t, x, tracker.reference_pose(t), cmd, threshold, last, a["alive"], a["max_err"],
                           a["sq_err"], a["max_kap"], a["n_live"], a["singular"], a["diverged_at"], a["clip_count"],
                           rec):
                break
            p = pairs[int(cmd[Cmd.PAIR])]
            controls(out, data.qpos, run._steer_q, p[0], p[1], rp, plant.saturate, data.act, data.ctrl)
            mj.mj_step(model, data, nstep=n_sub)
            x = run.state()
            if not np.all(np.isfinite(x)):
                a["diverged_at"][r], a["alive"][r] = t + dt_control_s, False
                break
        state[r] = x
