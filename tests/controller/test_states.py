"""The state a robot measures: pose, odometry twist and steering angles make the chart-free
state whose twist is the measured one and whose wheels point where the measured wheels do
(wheel velocities from the rigid-body geometry, written out here)."""

import numpy as np

from fieldplan import controller as C

R0 = C.RobotParams.default()


def geometry_angles(twist):
    """Each wheel's rolling direction for body twists (M, 3): v_i = (vx - w y_i, vy + w x_i),
    its angle folded to (-pi/2, pi/2] (a wheel's direction is an axis)."""
    xy = R0.wheel_xy
    vx = twist[:, :1] - twist[:, 2:] * xy[None, :, 1]
    vy = twist[:, 1:2] + twist[:, 2:] * xy[None, :, 0]
    return np.pi / 2 - np.mod(np.pi / 2 - np.arctan2(vy, vx), np.pi)


def axis_gap(a, b):
    return np.abs(np.pi / 2 - np.mod(np.pi / 2 - (a - b), np.pi))


def test_a_moving_robot_has_its_measured_twist_and_wheels_along_it():
    rng = np.random.default_rng(3)
    tw = rng.normal(size=(200, 3)) * [0.6, 0.4, 0.3]
    pose = rng.normal(size=(200, 3)) * [50, 50, 2]
    x = C.measured_state(pose, tw, geometry_angles(tw), R0, steering_rates=np.full((200, 4), 0.1))
    assert np.abs(x[:, 3:4] * x[:, 4:7] - tw).max() < 1e-12
    assert np.array_equal(x[:, :3], pose) and np.all(x[:, 7:11] == 0.1)
    beta = C.paper_chart(x, R0)[1]
    assert axis_gap(beta, geometry_angles(tw)).max() < 1e-9


def test_at_rest_the_direction_is_the_one_the_wheels_are_set_for():
    rng = np.random.default_rng(4)
    d = rng.normal(size=(200, 3)) * [0.6, 0.4, 0.3]
    d[0] = [0.0, 1.0, 0.0]                              # a sideways crab
    d[1] = [0.0, 0.0, 1.0]                              # a spin on the spot
    wheels = geometry_angles(d)
    x = C.measured_state(np.zeros(3), np.zeros((200, 3)), wheels, R0)
    assert np.all(x[:, 3] == 0.0)
    # the direction is the twist the wheels are set for, up to its sign and length
    cos = np.abs(np.sum(x[:, 4:7] * d, axis=1)) / np.linalg.norm(x[:, 4:7], axis=1) / np.linalg.norm(d, axis=1)
    assert cos.min() > 1 - 1e-9
    assert axis_gap(C.paper_chart(x, R0)[1], wheels).max() < 1e-9


def test_the_compiled_measurement_is_measured_state():
    """fieldplan.controller.physics_kernels.chart_free (the physics plant's and the estimator's)
    gives measured_state's state, moving, at rest and at the paper chart's crab singularity."""
    from fieldplan.controller.dynamics import pack_robot
    from fieldplan.controller.physics_kernels import chart_free
    rng = np.random.default_rng(5)
    rp = pack_robot(R0)
    cases = [(rng.normal(size=3), rng.normal(size=3) * [0.6, 0.4, 0.3], rng.uniform(-1.5, 1.5, 4)) for _ in range(50)]
    cases += [(rng.normal(size=3), np.zeros(3), rng.uniform(-1.5, 1.5, 4)) for _ in range(20)]
    cases += [(np.zeros(3), np.zeros(3), np.full(4, np.pi / 2))]
    out = np.empty(11)
    for pose, tw, wheels in cases:
        rates = rng.normal(size=4)
        chart_free(*pose, *tw, wheels[0], wheels[1], *rates, rp, out)
        np.testing.assert_allclose(out, C.measured_state(pose, tw, wheels, R0, rates), atol=1e-12)
