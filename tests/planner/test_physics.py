"""A planned turn on the spot on the physics plant: the robot in MuJoCo turns on the spot where
the plan does, within a few centimetres, and the physics there is resolved by its time step
(half the step agrees within a millimetre). Before the wheels steered half a turn
round had their torques turned round, and the steering servo was damped for the step, the
robot's wheels fought in the spin and the answer changed with the step by decimetres."""

import copy
import json
import math
import warnings

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from fieldplan import controller as C, fields, planner  # noqa: E402

R0 = C.RobotParams.default()


def _turned_in_place(trajectory, dt=0.05):
    """Heading turned (rad) while the position stays put, from the sampled poses."""
    xi = trajectory.xi_at(np.arange(0.0, trajectory.duration_s, dt))[0]
    still = np.hypot(*np.diff(xi[:, :2], axis=0).T) < 1e-4
    return np.abs(np.diff(xi[:, 2]))[still].sum()


def _turn_leg(turn_deg):
    """A leg on open ground from the small example's first waypoint to the same place, the
    heading turned by turn_deg."""
    data = json.loads(fields.example_path("small").read_text())
    wps = [f for f in data["features"] if f["properties"].get("role") == "waypoint"]
    back = copy.deepcopy(wps[0])
    back["properties"].update(id="P01b", heading_deg=wps[0]["properties"]["heading_deg"] + turn_deg)
    data["features"] = [f for f in data["features"] if f["properties"].get("role") not in ("waypoint", "row")]
    data["features"] += [wps[0], back]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        f = fields.load_field(data)
    a, b = (planner.waypoint_pose(w) for w in f.waypoints)
    leg = planner.plan_leg(f, R0, a, b, planner.PlanConfig(time_budget_s=5.0))
    assert leg.success
    return leg.trajectory, a, b


@pytest.mark.parametrize("turn_deg", [180.0, 90.0, -90.0])
def test_a_planned_turn_on_the_spot_is_tracked_on_physics_at_any_step(turn_deg):
    traj, a, b = _turn_leg(turn_deg)
    assert _turned_in_place(traj) > math.radians(abs(turn_deg)) - 0.1     # on the spot
    ctl = C.FeedbackLinearizingController(R0)
    coarse = C.simulate(traj, R0, ctl, C.MujocoPlant(R0))
    fine = C.simulate(traj, R0, ctl, C.MujocoPlant(R0, timestep_s=C.mjcf.TIMESTEP_S / 2))
    assert coarse.status == fine.status == "tracked"
    assert coarse.max_position_error < 0.15
    assert np.hypot(*(coarse.pose[:, :2] - fine.pose[:, :2]).T).max() < 1e-3
    # it faces the goal's way but for the steady lag of a law without integral action under the
    # rolling resistance (about 0.1 rad: the README's "no integral action"), short of the goal
    turn = math.remainder(b[2] - a[2], 2 * math.pi)
    short = math.remainder(b[2] - coarse.pose[-1, 2], 2 * math.pi)
    assert 0.0 <= short * np.sign(turn) < 0.15


def test_wheels_steered_half_a_turn_round_still_turn_the_robot_the_laws_way():
    """The same turn on the spot with wheels 3 and 4 steered pi from the angles the law gives
    them (where a re-steer at rest may leave them): they roll the same lines backwards, so the
    robot turns as before if it is given their measured angles (their torques turned round),
    and its wheels fight (it barely turns) if not."""
    traj, a, b = _turn_leg(180.0)
    ctl = C.FeedbackLinearizingController(R0)

    def run(measured):
        tracker = C.Tracker(traj, R0, ctl, 0.01, 1e12, math.pi)
        robot = C.MujocoPlant(R0).start(0, C.initial_state(traj, R0))
        m, d = robot.model, robot.data
        for k in (2, 3):                                    # wheels 3 and 4, half a turn round
            d.qpos[m.joint(R0.steering_joints[k]).qposadr[0]] += math.pi
            d.act[k] += math.pi
        mujoco.mj_forward(m, d)
        for k in range(tracker.last_step + 1):
            x = robot.state().copy()
            angles = robot.encoders()[0]
            out = tracker.command(k * 0.01, x, angles if measured else None)
            robot.advance(out, tracker.raw, 0.01, True)
        return robot.state()[2]

    turned = abs(math.remainder(run(True) - a[2], 2 * math.pi))
    fought = abs(math.remainder(run(False) - a[2], 2 * math.pi))
    assert turned > math.pi - 0.15 and fought < 0.5 * math.pi
