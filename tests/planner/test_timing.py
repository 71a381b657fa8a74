"""fieldplan.planner.timing's row reductions against numpy's own, NaN and infinities included."""

import numpy as np
import pytest

from fieldplan.planner import path_kinematics, timing


def test_row_reductions_are_numpys():
    rng = np.random.default_rng(5)
    for shape in [(0, 4), (1, 4), (257, 4), (1000, 6), (50, 1)]:
        a = rng.normal(size=shape)
        a[rng.random(shape) < 0.05] = np.nan
        a[rng.random(shape) < 0.05] = np.inf
        a[rng.random(shape) < 0.05] = -np.inf
        assert np.array_equal(timing._row_min(a), a.min(axis=1), equal_nan=True)
        assert np.array_equal(timing._row_max(a), a.max(axis=1), equal_nan=True)


def _rails_and_turn(rail_a=40.0, rail_b=30.0, radius=4.0):
    """Poses along a rail of rail_a m (0.1 m steps), a half turn of ``radius`` to the left
    (5 cm steps) and a rail of rail_b m back, heading along the motion."""
    ta = np.arange(0.0, rail_a + 1e-9, 0.1)
    a = np.column_stack([ta, np.zeros_like(ta), np.zeros_like(ta)])
    phi = np.linspace(0.0, np.pi, int(np.pi * radius / 0.05) + 1)[1:]
    mid = np.column_stack([rail_a + radius * np.sin(phi), radius * (1.0 - np.cos(phi)), phi])
    tb = np.arange(0.1, rail_b + 1e-9, 0.1)
    b = np.column_stack([rail_a - tb, np.full_like(tb, 2 * radius), np.full_like(tb, np.pi)])
    return np.concatenate([a, mid, b])


def test_a_path_with_straight_runs_is_timed_as_with_every_sample_computed():
    """The re-verification grid's positions on a straight run take their interval's start's
    kinematics (computed are its ends and middle): each figure is the one computed at the
    position itself, bit for bit; the timing is the one of every sample computed, the same
    speeds to the bit; and the worst excess the re-verification finds is the same."""
    from fieldplan import controller, planner
    from fieldplan.planner.smoothing import smooth
    robot = controller.RobotParams.default()
    cfg = planner.PlanConfig()
    path = smooth(_rails_and_turn(), robot, 1e-3)
    grid = timing.solver_grid(path.length_m)
    dense, kept, source = path_kinematics.dense_samples(path, grid, timing.VERIFY_SUB)
    assert len(kept) < 0.6 * len(dense)                       # most of it along the rails
    full = path_kinematics.path_kinematics(path, dense, robot)
    part = path_kinematics.path_kinematics(path, dense[kept], robot)
    for name in ("dq", "ddq", "beta", "eta", "spin", "dbeta", "torque_a", "torque_b", "torque_cap"):
        assert np.array_equal(getattr(part, name)[source], getattr(full, name), equal_nan=True), name
    res = timing.time_path(path, robot, cfg)
    assert res.success
    every = timing.dense_samples
    try:
        timing.dense_samples = lambda p, g, sub: (lambda d: (d, np.arange(len(d)), np.arange(len(d))))(
            np.linspace(0.0, p.length_m, sub * (len(g) - 1) + 1))
        plain = timing.time_path(path, robot, cfg)
    finally:
        timing.dense_samples = every
    assert np.array_equal(res.trajectory.sd, plain.trajectory.sd)
    v_max = min(robot.max_speed_m_s, cfg.cruise_speed_m_s)
    fast = timing.Trajectory(path, grid, 1.05 * res.trajectory.sd, robot, cfg.controller)   # over the limits
    assert timing.verify_limits(fast, robot, v_max, full) > 0.04
    for traj in (res.trajectory, fast):
        assert timing.verify_limits(traj, robot, v_max, part) == pytest.approx(
            timing.verify_limits(traj, robot, v_max, full), rel=1e-12, abs=1e-15)
