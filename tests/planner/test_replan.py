"""Re-planning from a moving robot: the new trajectory starts at the robot's pose and speed and
keeps the robot's limits (finite differences of the trajectory itself), a path that leaves
against the motion cannot be timed from it, and bad speeds are refused."""

import math

import numpy as np
import pytest

from fieldplan import planner
from fieldplan.controller import RobotParams
from fieldplan.planner.timed_score import travel_direction
from fieldplan.planner.timing import time_path

R0 = RobotParams.default()
CFG = planner.PlanConfig(time_budget_s=10)


def _moving(trajectory, way, after_s=5.0):
    """The first time (s) after ``after_s``, on a 0.5 s grid, where the trajectory moves the
    given way (+1 forward, -1 in reverse) faster than 0.5 m/s."""
    t = np.arange(after_s, trajectory.duration_s, 0.5)
    smp = trajectory.sample(t)
    ok = (travel_direction(smp["twist"], smp["v"]) == way) & (smp["v"] > 0.5)
    assert ok.any(), "the leg never moves that way at speed"
    return float(t[np.argmax(ok)])


@pytest.mark.parametrize("leg_index,way", [(0, 1), (1, -1)])     # forward, then reverse
def test_from_a_moving_state_the_trajectory_starts_there_and_keeps_the_limits(small_plan, small_field, leg_index, way):
    leg = small_plan.legs[leg_index]
    smp = leg.trajectory.sample(np.array([_moving(leg.trajectory, way)]))
    assert travel_direction(smp["twist"], smp["v"])[0] == way
    v = float(way * smp["v"][0])
    new = planner.Replanner(small_field, R0, CFG).plan_from(smp["pose"][0], v, leg.goal)
    assert str(new.status) == "planned", new.reason
    tr = new.trajectory
    s0 = tr.sample(np.array([0.0]))
    np.testing.assert_allclose(s0["pose"][0], smp["pose"][0], rtol=0, atol=1e-6)
    assert travel_direction(s0["twist"], s0["v"])[0] == way
    assert s0["v"][0] == pytest.approx(abs(v), abs=1e-5)
    end = tr.sample(np.array([tr.duration_s]))
    np.testing.assert_allclose(end["pose"][0][:2], leg.goal[:2], atol=1e-6)
    assert end["v"][0] < 1e-6
    # the limits, from the trajectory's own poses by central differences every 2 ms
    h = 0.002
    tt = np.arange(h, tr.duration_s - h, h)
    xm, xc, xp = (tr.xi_at(tt + d)[0][:, :2] for d in (-h, 0.0, h))
    acc = (xp - 2 * xc + xm) / h ** 2
    assert np.abs(acc).max() <= R0.max_accel_m_s2 / math.sqrt(2) * 1.003
    assert np.hypot(*((xp - xm) / (2 * h)).T).max() <= min(R0.max_speed_m_s, CFG.cruise_speed_m_s) * 1.002


def test_a_path_that_leaves_against_the_motion_cannot_be_timed_from_it(small_plan):
    path = small_plan.legs[0].trajectory.path                   # leaves forward
    assert time_path(path, R0, CFG, start_speed_m_s=0.5).success
    res = time_path(path, R0, CFG, start_speed_m_s=-0.5)
    assert not res.success and "does not leave along the robot's motion" in res.message
    res = time_path(path, R0, CFG, start_speed_m_s=R0.max_speed_m_s)      # faster than the cruise speed
    assert not res.success and "start speed exceeds" in res.message


@pytest.mark.parametrize("speed", [float("nan"), 10.0, -10.0])
def test_a_bad_start_speed_is_refused(small_plan, small_field, speed):
    leg = small_plan.legs[0]
    with pytest.raises(planner.PlanError, match="start_speed_m_s"):
        planner.plan_leg(small_field, R0, leg.start, leg.goal, CFG, start_speed_m_s=speed)


def test_given_the_trajectory_it_follows_the_rest_of_its_path_is_the_new_leg(small_plan, small_field):
    leg = small_plan.legs[0]
    smp = leg.trajectory.sample(np.array([12.0]))
    v = float(smp["v"][0])
    new = planner.Replanner(small_field, R0, CFG).plan_from(smp["pose"][0], v, leg.goal, along=leg.trajectory)
    assert new.chosen.family == "rest of the path" and str(new.status) == "planned"
    tr = new.trajectory
    s0 = tr.sample(np.array([0.0]))
    assert np.hypot(*(s0["pose"][0][:2] - smp["pose"][0][:2])) < 1e-3 and s0["v"][0] == pytest.approx(v, abs=1e-5)
    # the same geometry as the rest of the old path: every new pose lies on it
    old = leg.trajectory.path(np.linspace(0.0, leg.trajectory.path.length_m, 20001), 0)
    new_xy = tr.sample(np.linspace(0.0, tr.duration_s, 300))["pose"][:, :2]
    gap = np.min(np.hypot(new_xy[:, None, 0] - old[None, :, 0], new_xy[:, None, 1] - old[None, :, 1]), axis=1)
    assert gap.max() < 2e-3
    # off the path, the search plans instead
    th = smp["pose"][0][2]
    off = smp["pose"][0] + 0.05 * np.array([-math.sin(th), math.cos(th), 0.0])      # 5 cm to the side
    other = planner.Replanner(small_field, R0, CFG).plan_from(off, v, leg.goal, along=leg.trajectory)
    assert other.chosen is None or other.chosen.family != "rest of the path"


def test_on_a_leg_of_pieces_the_rest_is_the_cut_piece_retimed_and_the_later_pieces_as_they_were(small_field):
    """An L on bare ground (drive 3 m, turn 90 deg on the spot, drive 3 m): from a state in the
    first drive the new leg starts at that state, lies on the old path, and ends with the
    later pieces' own timing (the spin and the second drive: rest to rest, unchanged)."""
    import dataclasses

    from fieldplan.planner.path import PiecewisePath
    from fieldplan.planner.smoothing import smooth
    from fieldplan.planner.timing import time_path
    bare = dataclasses.replace(small_field, rows=(), obstacles=(), _cache={})
    n, x0, y0 = 120, 0.0, 0.0
    a = np.column_stack([np.linspace(x0, x0 + 3, n), np.full(n, y0), np.zeros(n)])
    b = np.column_stack([np.full(n, x0 + 3.0), np.full(n, y0), np.linspace(0, np.pi / 2, n)])
    c = np.column_stack([np.full(n, x0 + 3.0), np.linspace(y0, y0 + 3, n), np.full(n, np.pi / 2)])
    path = PiecewisePath([smooth(p, R0, 1e-6) for p in (a, b, c)])
    old = time_path(path, R0, CFG).trajectory
    t = 0.6 * old.trajs[0].duration_s
    smp = old.sample(np.array([t]))
    v = float(smp["v"][0])
    assert v > 0.1
    goal = path(np.array([path.length_m]), 0)[0]
    new = planner.Replanner(bare, R0, CFG).plan_from(smp["pose"][0], v, goal, along=old)
    assert new.chosen is not None and new.chosen.family == "rest of the path", new.reason
    tr = new.trajectory
    s0 = tr.sample(np.array([0.0]))
    assert np.abs(s0["pose"][0] - smp["pose"][0]).max() < 1e-3 and s0["v"][0] == pytest.approx(v, abs=1e-5)
    # the first drive's rest: from where the robot is to x0 + 3, on the line y = y0
    first = tr.parts[0].sample(np.linspace(0.0, tr.parts[0].duration_s, 200))["pose"]
    assert np.abs(first[:, 1] - y0).max() < 1e-3 and first[-1, 0] == pytest.approx(x0 + 3.0, abs=1e-3)
    # what comes after: the same timed pieces as before, second for second
    later_old = old.duration_s - old.starts[1]
    later_new = tr.duration_s - tr.starts[1]
    assert later_new == pytest.approx(later_old, abs=1e-9)
    tt = np.linspace(0.0, later_old, 400)
    assert np.abs(tr.sample(tr.starts[1] + tt)["pose"] - old.sample(old.starts[1] + tt)["pose"]).max() < 1e-9


@pytest.mark.parametrize("before_end_s", [0.3, 0.8, 1.5])
def test_braking_into_the_goal_the_rest_is_timed_from_at_most_a_hair_below_the_speed(small_plan, small_field,
                                                                                      before_end_s):
    """Drawn while the trajectory brakes to its goal (where its speed is on the edge of what
    stops in time), the rest of the path starts at the robot's speed or at most 1 % below it
    (timing.START_SLACK) and still stops at the goal within the acceleration limit."""
    from fieldplan.planner.timing import START_SLACK
    leg = small_plan.legs[0]
    smp = leg.trajectory.sample(np.array([leg.trajectory.duration_s - before_end_s]))
    v = float(smp["v"][0])
    new = planner.Replanner(small_field, R0, CFG).plan_from(smp["pose"][0], v, leg.goal, along=leg.trajectory)
    assert new.chosen is not None and new.chosen.family == "rest of the path", new.reason
    tr = new.trajectory
    v0 = float(tr.sample(np.array([0.0]))["v"][0])
    assert abs(v) * (1 - START_SLACK) - 1e-9 <= abs(v0) <= abs(v) + 1e-9 and np.sign(v0) == np.sign(v)
    end = tr.sample(np.array([tr.duration_s]))
    assert np.hypot(*(end["pose"][0][:2] - np.asarray(leg.goal)[:2])) < 1e-3 and abs(end["v"][0]) < 1e-6
    # the deceleration it asks: (v0^2 / 2) over the distance left, within the limit a_max / sqrt 2 per axis
    dist = tr.path.length_m
    assert v0 ** 2 / (2 * dist) <= R0.max_accel_m_s2 * 1.01
