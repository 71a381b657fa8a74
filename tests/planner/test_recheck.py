"""The re-check of a smoothed path (fieldplan.planner.recheck): the verdict of checking every pose of
its grids (each straight run's, the part's between), against checking each of them."""

import math
from types import SimpleNamespace

import numpy as np

from fieldplan import controller, planner
from fieldplan.fields import footprint
from fieldplan.planner.path import fine_grid, sampled_runs
from fieldplan.planner.smoothing import smooth
from fieldplan.planner.recheck import clear_along

R0 = controller.RobotParams.default()


def _paths(field, rng, count):
    """Smoothed paths from the waypoints out: along the gap, bending across rows, wandering
    into the headland or off the field, turning on the spot."""
    starts = [planner.waypoint_pose(w) for w in field.waypoints]
    for k in range(count):
        a = starts[k % len(starts)]
        n = 60
        length = rng.uniform(0.5, 12.0)
        bend = rng.normal(0.0, 0.15) * (k % 3 != 0)               # a third run straight along the gap
        t = np.linspace(0.0, 1.0, n)
        heading = a[2] + bend * t * length
        step = length / (n - 1)
        xy = a[:2] + np.cumsum(np.column_stack([np.cos(heading), np.sin(heading)]) * step, axis=0) - \
            np.array([np.cos(heading[0]), np.sin(heading[0])]) * step
        theta = heading + (rng.uniform(-0.5, 0.5) * t if k % 4 == 1 else 0.0)
        poses = np.column_stack([xy, theta])
        if k % 5 == 2:                                            # and a turn on the spot at its end
            spin = np.column_stack([np.repeat(xy[-1:], 20, axis=0), theta[-1] + np.linspace(0.0, math.pi, 20)])
            poses = np.concatenate([poses, spin[1:]])
        path = smooth(poses, R0, 10.0 ** rng.uniform(-5, -2))
        if path is not None:
            yield path


def _grid(path, step):
    runs, between = sampled_runs(path, step)
    return np.sort(np.concatenate([between] + [s0 + h for _, _, s0, h in runs]))


def test_the_verdict_is_that_of_checking_every_grid_pose(small_field):
    rng = np.random.default_rng(7)
    cl = small_field.clearance(R0)
    verdicts = []
    shared = {}
    for path in _paths(small_field, rng, 150):
        for step in (0.01, 0.05):
            every = cl.all_clear(path(_grid(path, step), 0))
            assert clear_along(path, cl, step) == every
            assert clear_along(path, cl, step, shared) == every      # runs met before: their verdicts kept
            verdicts.append(every)
    # both verdicts well represented (the paths run into rows and off the field as often as not)
    assert 0.2 < np.mean(verdicts) < 0.8


def test_a_run_blocked_at_its_two_tightest_grid_poses_is_found(small_field):
    # a straight run along a gap, and the wheel margin raised to the slack of its third
    # tightest grid pose: exactly two poses are blocked, each among poses the others cover
    cl = small_field.clearance(R0)
    a = planner.waypoint_pose(small_field.waypoints[0])
    path = smooth(a + np.linspace(0.0, 3.0, 61)[:, None] * [math.cos(a[2]), math.sin(a[2]), 0.0], R0, 1e-5)
    q = path(fine_grid(path.length_m, 0.01), 0)
    slack = np.array([footprint.pose_slack(*p, *cl.inputs) for p in q])
    assert slack.min() > 0 and clear_along(path, cl, 0.01)
    third = np.sort(slack)[2]
    raised = SimpleNamespace(inputs=cl.inputs[:6] + (cl.inputs[6] + third, cl.inputs[7] + third))
    blocked = [not footprint.pose_clear(*p, *raised.inputs) for p in q]
    assert sum(blocked) == 2
    assert not clear_along(path, raised, 0.01)
    assert footprint.all_clear(np.ascontiguousarray(q), *raised.inputs) is False
    just = SimpleNamespace(inputs=cl.inputs[:6] + (cl.inputs[6] + 0.999 * slack.min(), cl.inputs[7] + 0.999 * slack.min()))
    assert clear_along(path, just, 0.01) and footprint.all_clear(np.ascontiguousarray(q), *just.inputs)
