"""The tracking runtime: a loop of Tracker.command on a plant is simulate's closed loop (the same
law on the same reference samples, to 1e-12), an error past its bound stops the robot within
its limits, and the end holds the pose."""

import numpy as np
import pytest

from fieldplan import controller as C
from fieldplan.controller.dynamics import pack_robot
from fieldplan.controller.loop_kernels import plant_step

R0 = C.RobotParams.default()


def drive(tracker, plant, x0, steps, dt=0.01, t0=0.0):
    """The robot's loop from t0: measure, command, let the plant move for a control period."""
    lim, integ, pp = pack_robot(plant.robot), pack_robot(plant.integrated_robot), plant.packed(1)[0]
    x, nxt = np.array(x0, dtype=float), np.empty(len(x0))
    xs, outs = [], []
    for k in range(steps + 1):
        out = tracker.command(t0 + k * dt, x)
        xs.append(x.copy())
        outs.append(out.copy())
        if k == steps:
            break
        plant_step(int(plant.kind), x, tracker.raw, lim, bool(plant.saturate), pp, integ, dt, 1, nxt)
        x, nxt = nxt, x
    return np.array(xs), np.array(outs)


PLANTS = {
    "paper": lambda: C.UncertainPlant(R0, delta_g=(1.1, 0.98, 0.98)),
    "lag": lambda: C.UncertainPlant(R0, delta_g=(0.95, 1.02, 0.98), delta_f=0.1, steering_lag_s=0.05),
    "dynamics": lambda: C.FullDynamicsPlant(R0, R0.replace(frame_mass_kg=1.2 * R0.frame_mass_kg)),
}


@pytest.mark.parametrize("pair", ["paper", "best"])
@pytest.mark.parametrize("name", sorted(PLANTS))
def test_a_loop_of_the_tracker_is_simulate(name, pair):
    ref = C.CurveReference(speed_m_s=0.8, min_radius_m=2.0, straight_m=4.0)
    ctl = C.ControllerSpec(steering_pair=pair).controller(R0)
    plant = PLANTS[name]()
    sim = C.simulate(ref, R0, ctl, plant)
    xs, outs = drive(C.Tracker(ref, R0, ctl), plant, C.initial_state(ref, R0), len(sim.t) - 1)
    np.testing.assert_allclose(xs[:, :3], sim.pose, rtol=0, atol=1e-12)
    np.testing.assert_allclose(xs[:, 3], sim.speed, rtol=0, atol=1e-12)
    np.testing.assert_allclose(outs[:, C.Out.TORQUES:C.Out.TORQUES + 4], sim.wheel_torques, rtol=0, atol=1e-12)
    np.testing.assert_allclose(outs[:, C.Out.RATES:C.Out.RATES + 4], sim.steering_rates, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(outs[:, C.Out.STATUS], sim.command_status)
    err = np.hypot(sim.error[:, 0], sim.error[:, 1])
    np.testing.assert_allclose(outs[:, C.Out.POSITION_ERROR], err, rtol=0, atol=1e-12)
    np.testing.assert_allclose(outs[:, C.Out.HEADING_ERROR], sim.error[:, 2], rtol=0, atol=1e-12)


def test_an_error_past_its_bound_stops_the_robot_within_its_limits():
    ref = C.CurveReference(speed_m_s=0.8, min_radius_m=2.0, straight_m=4.0)
    tr = C.Tracker(ref, R0, abort_position_m=0.3)
    x0 = C.initial_state(ref, R0)
    x0[1] += 0.4                                   # 0.4 m to the left of where it should be
    plant = PLANTS["dynamics"]()
    xs, outs = drive(tr, plant, x0, 400)
    status = outs[:, C.Out.STATUS]
    assert np.all(status == C.TrackStatus.ABORT)   # at once, and latched
    assert np.all(np.abs(outs[:, C.Out.TORQUES:C.Out.TORQUES + 4]) <= R0.max_drive_torque_nm + 1e-12)
    assert np.all(outs[:, C.Out.RATES:C.Out.RATES + 4] == 0.0)
    speed = np.abs(xs[:, 3])
    assert speed[0] > 0.7 and speed[-1] < 0.02 and np.all(np.diff(speed) <= 1e-9)   # braked to a stop
    tr.reset()
    out = tr.command(0.0, C.initial_state(ref, R0))
    assert out[C.Out.STATUS] != C.TrackStatus.ABORT


def test_after_the_end_the_tracker_holds_the_end_and_says_done():
    ref = C.CurveReference(speed_m_s=0.8, min_radius_m=2.0, straight_m=4.0)
    tr = C.Tracker(ref, R0)
    end = ref.xi_at(np.array([ref.duration_s]))[0][0]
    x = C.initial_state(ref, R0)
    x[:3] = end
    out = tr.command(ref.duration_s + 5.0, x)
    assert out[C.Out.STATUS] == C.TrackStatus.DONE and out[C.Out.POSITION_ERROR] < 1e-9


class Braking(C.Reference):
    """Straight along x at v0, braking at a constant a to rest at x = v0^2 / (2 a): its last
    sample's acceleration is the braking's, -a (the one-sided limit at the end)."""

    v0, a = 0.8, 0.35

    @property
    def duration_s(self):
        return self.v0 / self.a

    def xi_at(self, t):
        t = np.minimum(np.asarray(t, dtype=float), self.duration_s)
        z = np.zeros_like(t)
        return (np.column_stack([self.v0 * t - self.a * t * t / 2, z, z]),
                np.column_stack([self.v0 - self.a * t, z, z]), np.column_stack([z - self.a, z, z]))


def test_past_the_end_the_pose_is_held_at_rest_without_the_ends_deceleration():
    """Held with the end's deceleration as its feed-forward, the law would balance it by a
    position error of a / kp (8.75 cm here): at the end pose at rest it would push the robot
    off, and stop it there. Held at rest, the end pose takes no force and a robot off it along
    its wheels comes back."""
    ref = Braking()
    tr = C.Tracker(ref, R0)
    end = ref.xi_at(np.array([ref.duration_s]))[0][0]
    x = C.initial_state(ref, R0)
    x[:3], x[3] = end, 0.0
    out = tr.command(ref.duration_s + 1.0, x)
    assert out[C.Out.STATUS] == C.TrackStatus.DONE
    assert np.abs(out[C.Out.TORQUES:C.Out.TORQUES + 4]).max() < 1e-9
    off = x.copy()
    off[0] += ref.a / 4.0                          # where the end's deceleration would hold it
    xs, _ = drive(tr, C.UncertainPlant(R0), off, 3000, t0=ref.duration_s + 1.0)
    assert xs[0, 0] - end[0] == pytest.approx(0.0875) and abs(xs[-1, 0] - end[0]) < 1e-3


def test_bad_settings_are_refused():
    ref = C.CurveReference(speed_m_s=0.8, min_radius_m=2.0, straight_m=4.0)
    for kw in ({"dt_control_s": 0.0}, {"abort_position_m": -1.0}, {"abort_heading_rad": float("nan")}):
        with pytest.raises(C.SimulationError):
            C.Tracker(ref, R0, **kw)


def test_a_wheel_steered_half_a_turn_round_gets_its_torque_turned_round():
    """The law's wheel i rolls along its velocity under the state's direction, at the angle in
    (-pi/2, pi/2] (the geometry of (1)-(2), written out here); a wheel steered pi from it rolls
    the same line backwards, so its torque must change sign, and one steered a little off or
    not measured keeps the law's."""
    ref = C.CurveReference(speed_m_s=0.8, min_radius_m=2.0, straight_m=4.0)
    x = C.initial_state(ref, R0)
    x[3] = 0.5                                                   # moving, so that the law drives
    d = x[4:7]
    vx, vy = d[0] - d[2] * R0.wheel_xy[:, 1], d[1] + d[2] * R0.wheel_xy[:, 0]
    law = np.arctan2(vy, vx)
    law = np.where(law > np.pi / 2, law - np.pi, np.where(law <= -np.pi / 2, law + np.pi, law))
    tr = C.Tracker(ref, R0)
    base = tr.command(1.0, x).copy()
    assert np.all(np.abs(base[C.Out.TORQUES:C.Out.TORQUES + 4]) > 0)
    for wheels, sign in ((law, [1, 1, 1, 1]), (law + 0.3, [1, 1, 1, 1]), (law + [0, np.pi, 0, -np.pi], [1, -1, 1, -1]),
                         (law + np.pi, [-1, -1, -1, -1]), (np.full(4, np.nan), [1, 1, 1, 1])):
        tr.reset()
        out = tr.command(1.0, x, wheels)
        np.testing.assert_array_equal(out[C.Out.TORQUES:C.Out.TORQUES + 4], base[C.Out.TORQUES:C.Out.TORQUES + 4] * sign)
        np.testing.assert_array_equal(out[C.Out.RATES:C.Out.RATES + 4], base[C.Out.RATES:C.Out.RATES + 4])
