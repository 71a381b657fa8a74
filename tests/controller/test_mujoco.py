"""The robot in MuJoCo against the paper's kinematics and dynamics and against mechanics worked
out by hand: rim speed and ground speed, the ICR of a steady turn from the geometry of (1)-(2),
the acceleration under a torque step from (13)'s masses, the rolling resistance, the actuator
limits, gravity on a slope and friction that holds or gives way; and a run at half the time
step that agrees within a millimetre."""

import math

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from fieldplan import controller as C  # noqa: E402

R0 = C.RobotParams.default()
G = 9.81


def start(robot, twist=(0.0, 0.0, 0.0), terrain=None, at_rest=None):
    x0 = C.state_from_twist([0.0, 0.0, 0.0], twist, robot, at_rest=at_rest)
    return C.MujocoPlant(robot, terrain=terrain or C.TerrainSpec()).start(0, x0)


def hold(run, torques, rates, seconds):
    for _ in range(int(round(seconds / 0.01))):
        run.apply(np.broadcast_to(torques, (4,)), np.broadcast_to(rates, (4,)), 0.01)


def test_the_model_loads_with_the_robot_files_names_masses_and_limits():
    robot = R0.replace(steering_joints=("s1", "s2", "s3", "s4"), drive_joints=("d1", "d2", "d3", "d4"),
                       max_steering_angle_rad=1.2)
    m = mujoco.MjModel.from_xml_string(C.robot_mjcf(robot))
    assert [m.joint(f"s{k}").name for k in range(1, 5)] == ["s1", "s2", "s3", "s4"]
    assert m.body_subtreemass[m.body("base_link").id] == pytest.approx(robot.total_mass_kg, abs=0.05)
    np.testing.assert_allclose(m.jnt_range[m.joint("s1").id], [-1.2, 1.2])
    np.testing.assert_allclose(m.actuator_ctrlrange[4], [-robot.max_drive_torque_nm, robot.max_drive_torque_nm])
    # the wheels where the project numbers them: 1 rear-left, 2 front-left, 3 front-right, 4 rear-right
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    base = d.xpos[m.body("base_link").id]
    xy = np.array([d.xpos[m.body(f"wheel_{k}").id][:2] - base[:2] for k in range(1, 5)])
    np.testing.assert_allclose(xy, robot.wheel_xy, atol=1e-12)
    # the whole robot's yaw inertia about the reference point is (7)'s I_f + m_w sum l_i^2
    izz = 0.0
    for b in range(1, m.nbody):
        rot = d.ximat[b].reshape(3, 3)
        inertia = rot @ np.diag(m.body_inertia[b]) @ rot.T
        r = d.xipos[b][:2] - base[:2]
        izz += inertia[2, 2] + m.body_mass[b] * (r @ r)
    assert izz == pytest.approx(robot.frame_inertia_kgm2 + robot.wheel_mass_kg * np.sum(robot.ell ** 2), rel=2e-3)


def test_a_straight_run_at_cruise_speed_rolls_without_slip_against_its_rolling_resistance():
    """Torque Crr m g r / 4 a wheel holds 0.8 m/s; the rim speed r phi_dot is the ground speed
    within 1 %."""
    robot = R0
    run = start(robot, (0.8, 0.0, 0.0))
    m_total = robot.total_mass_kg + 0.04
    hold(run, robot.rolling_resistance * m_total * G * robot.wheel_radius_m / 4, 0.0, 5.0)
    pose, twist, wheels, _ = run.measure()
    spin = run.data.qvel[[run.model.jnt_dofadr[run.model.joint(j).id] for j in robot.drive_joints]]
    assert twist[0] == pytest.approx(0.8, rel=0.02) and abs(twist[1]) < 1e-3 and abs(twist[2]) < 1e-3
    np.testing.assert_allclose(robot.wheel_radius_m * spin, twist[0], rtol=0.01)
    assert pose[0] == pytest.approx(4.0, rel=0.02)


def test_coasting_slows_at_the_rolling_resistance_over_the_rolling_mass():
    """a = Crr m g / (m + 4 I_w / r^2): the wheels' spin inertia is carried along."""
    robot = R0.replace(rolling_resistance=0.05)
    run = start(robot, (1.0, 0.0, 0.0))
    hold(run, 0.0, 0.0, 2.0)
    m = robot.total_mass_kg + 0.04
    a = robot.rolling_resistance * m * G / (m + 4 * robot.wheel_inertia_kgm2 / robot.wheel_radius_m ** 2)
    assert (1.0 - run.measure()[1][0]) / 2.0 == pytest.approx(a, rel=0.01)


def test_a_torque_step_accelerates_as_13_says():
    """From rest, tau on every wheel: m_eff a = 4 tau / r with m_eff = m + 4 I_w / r^2 (the
    translational part of (13))."""
    robot = R0.replace(rolling_resistance=0.0)
    run = start(robot, at_rest=(1.0, 0.0, 0.0))
    hold(run, 20.0, 0.0, 1.0)
    m = robot.total_mass_kg + 0.04
    a = 4 * 20.0 / robot.wheel_radius_m / (m + 4 * robot.wheel_inertia_kgm2 / robot.wheel_radius_m ** 2)
    assert run.measure()[1][0] == pytest.approx(a * 1.0, rel=0.02)


def test_a_steady_turn_at_fixed_wheel_angles_turns_about_the_icr_of_the_geometry():
    """Wheels set for an ICR at (0.4, 3) m (each normal to its line to the ICR, (1)-(2)),
    driven by a small torque: the measured twist turns about that point."""
    robot = R0
    icr = np.array([0.4, 3.0])
    w = 0.8 / math.hypot(*icr)
    run = start(robot, (w * icr[1], -w * icr[0], w))
    hold(run, 2.0, 0.0, 4.0)
    _, twist, wheels, _ = run.measure()
    got = np.array([-twist[1] / twist[2], twist[0] / twist[2]])
    assert np.hypot(*(got - icr)) < 0.03
    # and the wheels still point normal to their lines to the ICR
    xy = robot.wheel_xy
    normal = np.arctan2(xy[:, 0] - icr[0], -(xy[:, 1] - icr[1]))
    assert np.abs(np.remainder(wheels - normal + np.pi / 2, np.pi) - np.pi / 2).max() < 2e-3


def test_the_actuators_keep_the_steering_rate_and_torque_limits():
    robot = R0
    run = start(robot, at_rest=(1.0, 0.0, 0.0))
    run.apply(np.full(4, 500.0), np.full(4, 10.0), 0.2)
    rates = run.measure()[3]
    assert np.abs(rates).max() <= robot.max_steering_rate_rad_s * 1.01 and np.abs(rates).min() > 0.9 * robot.max_steering_rate_rad_s
    force = run.data.actuator_force[4:8]
    np.testing.assert_allclose(force, robot.max_drive_torque_nm)


@pytest.mark.parametrize("slope_deg, holds", [(10.0, True), (45.0, False)])
def test_on_a_slope_friction_holds_the_robot_or_gives_way(slope_deg, holds):
    """Wheels across the slope (they cannot roll down it): friction holds the robot while
    tan(slope) < mu (0.8: 38.7 degrees) and lets it slide beyond."""
    robot = R0
    terrain = C.TerrainSpec(slope_deg=slope_deg, uphill_deg=0.0)
    run = start(robot, terrain=terrain, at_rest=(0.0, 1.0, 0.0))      # wheels pointing sideways
    hold(run, 0.0, 0.0, 2.0)
    moved = abs(run.measure()[0][0])
    assert (moved < 0.01) if holds else (moved > 1.0)


def test_wheels_down_a_grade_roll_with_gravity_along_it():
    """Straight wheels on a 5 degree grade, no torque: a = g sin(s) m / m_eff - the rolling
    resistance g cos(s) Crr m / m_eff."""
    robot = R0
    run = start(robot, terrain=C.TerrainSpec(slope_deg=5.0, uphill_deg=180.0), at_rest=(1.0, 0.0, 0.0))
    hold(run, 0.0, 0.0, 2.0)
    m = robot.total_mass_kg + 0.04
    m_eff = m + 4 * robot.wheel_inertia_kgm2 / robot.wheel_radius_m ** 2
    s = math.radians(5.0)
    a = G * m * (math.sin(s) - robot.rolling_resistance * math.cos(s)) / m_eff
    assert run.measure()[1][0] == pytest.approx(2.0 * a, rel=0.02)


def test_half_the_time_step_agrees_within_a_millimetre():
    robot = R0
    ref = C.CurveReference(speed_m_s=0.8, min_radius_m=2.0, straight_m=4.0)
    ctl = C.FeedbackLinearizingController(robot)
    step = C.mjcf.TIMESTEP_S
    a = C.simulate(ref, robot, ctl, C.MujocoPlant(robot, timestep_s=step))
    b = C.simulate(ref, robot, ctl, C.MujocoPlant(robot, timestep_s=step / 2))
    assert a.status == b.status == "tracked"
    assert np.hypot(*(a.pose[:, :2] - b.pose[:, :2]).T).max() < 1e-3


def test_the_compiled_control_period_is_the_trackers_loop_step_for_step():
    """simulate's physics loop (one compiled call per control period) against the loop a robot
    runs, written out here: measure, Tracker.command with the steering angles, hold the command
    for the period."""
    robot = R0
    ref = C.CurveReference(speed_m_s=0.8, min_radius_m=2.0, straight_m=4.0)
    ctl = C.FeedbackLinearizingController(robot, C.ControllerSpec(steering_pair="best"))
    res = C.simulate(ref, robot, ctl, C.MujocoPlant(robot))
    tracker = C.Tracker(ref, robot, ctl, 0.01, 1e12, math.pi)
    run = C.MujocoPlant(robot).start(0, C.initial_state(ref, robot))
    poses = []
    for k in range(len(res.t)):
        x = run.state().copy()
        poses.append(x[:3])
        out = tracker.command(k * 0.01, x, run.encoders()[0])
        run.advance(out, tracker.raw, 0.01, True)
    assert res.status == "tracked"
    np.testing.assert_array_equal(np.array(poses), res.pose)
