"""The verdict on the timed trajectory (fieldplan.planner.timed_score) and the direction of
travel: the largest kappa against brute-force sampling a hundred times finer, where it is
against the speed profile, the distance driven in reverse against the path's geometry, the
heading choice against enumerating every choice, and legs rejected for kappa or reversing only
where the sampled trajectory says so."""

import dataclasses
import itertools
import math
from types import SimpleNamespace

import numpy as np
import pytest

from fieldplan import fields, planner
from fieldplan.controller import RobotParams
from fieldplan.planner.smoothing import smooth
from fieldplan.planner.survey import fastest_headings
from fieldplan.planner.timed_score import timed_score, travel_direction

ROBOT = RobotParams.default()
CFG = planner.PlanConfig()
V_ENGAGE = CFG.controller.engagement_speed_m_s


def timed(poses):
    path = smooth(np.asarray(poses, dtype=float), ROBOT, 1e-3)
    res = planner.time_path(path, ROBOT, CFG)
    assert res.success
    return res.trajectory


def brute_max(traj, dt=1e-4):
    t = np.arange(0.0, traj.duration_s, dt)
    smp = traj.sample(t)
    k = np.where(smp["v"] > V_ENGAGE, smp["kappa"], -np.inf)
    return float(k.max()), t[int(np.argmax(k))]


def test_the_largest_kappa_of_a_straight_run_is_at_the_engagement_crossing():
    x = np.linspace(0.0, 3.0, 31)
    traj = timed(np.column_stack([x, 0 * x, 0 * x]))
    ts = timed_score(traj, CFG.controller)
    straight = float(CFG.controller.kappa([[V_ENGAGE, 0.0, 0.0]], ROBOT)[0])   # driving straight at that speed
    assert abs(ts.max_kappa / straight - 1) < 1e-5
    assert abs(traj.sample([ts.t_s])["v"][0] - V_ENGAGE) < 1e-5               # the crossing itself
    k, _ = brute_max(traj)
    assert k <= ts.max_kappa * (1 + 1e-9) and k > ts.max_kappa * 0.999
    assert ts.reverse_m == 0.0 and abs(ts.distance_m - 3.0) < 1e-3


def test_the_largest_kappa_of_a_tight_turn_is_inside_it_between_the_samples():
    """A quarter turn of 0.8 m radius between straights: TOPPRA slows in it, and kappa peaks
    there, above its value at the engagement crossings."""
    a = np.linspace(0, np.pi / 2, 60)
    poses = np.vstack([np.column_stack([np.linspace(-5, 0, 50, endpoint=False), np.zeros(50), np.zeros(50)]),
                       np.column_stack([0.8 * np.sin(a), 0.8 * (1 - np.cos(a)), a]),
                       np.column_stack([np.full(50, 0.8), 0.8 + np.linspace(0, 5, 51)[1:], np.full(50, np.pi / 2)])])
    traj = timed(poses)
    ts = timed_score(traj, CFG.controller)
    k, _ = brute_max(traj)
    assert ts.max_kappa >= k * (1 - 1e-9)                    # never below what sampling finds
    assert ts.max_kappa <= k * (1 + 1e-4)                    # and finds it
    assert ts.speed_m_s > V_ENGAGE + 0.05                    # inside the turn, not at a crossing
    assert 4.0 < ts.s_m < traj.path.length_m - 4.0


def test_reverse_distance_is_the_length_driven_backwards():
    x = np.linspace(0.0, -4.0, 41)                           # heading East, driving West
    ts = timed_score(timed(np.column_stack([x, 0 * x, 0 * x])), CFG.controller)
    assert abs(ts.reverse_m - 4.0) < 1e-3 and abs(ts.reverse_share - 1) < 1e-9
    assert ts.reverse_from is not None and ts.reverse_from[0] > 0     # once above the engagement speed
    y = np.linspace(0.0, 3.0, 31)                            # a sideways crab is not reverse
    ts = timed_score(timed(np.column_stack([0 * y, y, 0 * y])), CFG.controller)
    assert ts.reverse_m == 0.0 and abs(ts.distance_m - 3.0) < 1e-3


def test_travel_direction_against_the_body_axis():
    th = np.linspace(-math.pi, math.pi, 37)
    motion = 0.3
    twist = np.column_stack([np.cos(motion - th), np.sin(motion - th), 0 * th])      # world direction 0.3 rad
    way = travel_direction(twist, np.ones_like(th))
    ahead = np.cos(motion - th) >= -1e-3
    assert np.array_equal(way > 0, ahead) and np.array_equal(way < 0, ~ahead)


def test_the_heading_choice_is_the_best_of_all_choices():
    rng = np.random.default_rng(3)
    for _ in range(20):
        counts = list(rng.integers(1, 3, rng.integers(2, 7)))
        legs = []
        for i in range(len(counts) - 1):
            for _ in range(counts[i] * counts[i + 1]):
                legs.append(SimpleNamespace(success=bool(rng.random() > 0.2), duration_s=float(rng.uniform(10, 90))))

        def cost(choice):
            n_failed, t, at = 0, 0.0, 0
            for i in range(len(counts) - 1):
                leg = legs[at + choice[i] * counts[i + 1] + choice[i + 1]]
                n_failed += not leg.success
                t += leg.duration_s if leg.success else 0.0
                at += counts[i] * counts[i + 1]
            return n_failed, t
        best = min(itertools.product(*[range(c) for c in counts]), key=cost)
        assert cost(fastest_headings(counts, legs)) == cost(best)


@pytest.fixture(scope="module")
def small(small_field):
    return small_field


def _reversing_at_speed(traj):
    smp = traj.sample(np.arange(0.0, traj.duration_s, 0.005))
    c, s = np.cos(smp["pose"][:, 2]), np.sin(smp["pose"][:, 2])
    along = c * smp["xi_dot"][:, 0] + s * smp["xi_dot"][:, 1]           # world velocity on the body x axis
    return (along < -1e-3 * smp["v"]) & (smp["v"] > V_ENGAGE)


def test_forward_plans_never_reverse_and_either_way_waypoints_are_faster(small):
    either = planner.plan_survey(small, ROBOT, planner.PlanConfig(time_budget_s=10), workers=1)
    assert any(_reversing_at_speed(leg.trajectory).any() for leg in either.legs)   # the file's headings
    forward = planner.plan_survey(small, ROBOT, planner.PlanConfig(time_budget_s=10, direction="forward"), workers=1)
    assert forward.success
    for leg in forward.legs:
        assert not _reversing_at_speed(leg.trajectory).any() and leg.reverse_m < 0.05
        for c in leg.candidates:
            if any(r.kind is planner.ReasonKind.DIRECTION for r in c.reasons):
                assert c.timed.reverse_m > 0
    turned = planner.plan_survey(small, ROBOT, planner.PlanConfig(time_budget_s=10, direction="forward",
                                                                  waypoint_direction="either"), workers=1)
    assert turned.success and turned.total_duration_s < forward.total_duration_s
    given = {w.id: w.heading_rad for w in small.waypoints}
    for w in turned.field.waypoints:                  # the headings driven: the given ones or turned round
        d = abs(math.remainder(w.heading_rad - given[w.id], 2 * math.pi))
        assert (w.id in turned.turned and abs(d - math.pi) < 1e-9) or (w.id not in turned.turned and d < 1e-12)
    for leg in turned.legs:
        assert not _reversing_at_speed(leg.trajectory).any()
        end = leg.trajectory.sample([leg.trajectory.duration_s])["pose"][0]
        w = next(w for w in turned.field.waypoints if w.id == leg.to_id)
        assert abs(math.remainder(end[2] - w.heading_rad, 2 * math.pi)) < 1e-6


def test_a_limit_between_the_cruise_and_the_timed_kappa_rejects_on_the_timed_trajectory(small):
    """kappa at the cruise speed is 2.4-3.8 here, and 8.5 where the speed crosses the
    engagement speed: a limit of 5 passes every path's cruise score and no trajectory."""
    w = small.waypoints
    cfg = planner.PlanConfig(time_budget_s=10, kappa_max=5.0)
    leg = planner.plan_leg(small, ROBOT, planner.waypoint_pose(w[0]), planner.waypoint_pose(w[1]), cfg)
    assert not leg.success and "kappa on the timed trajectory" in leg.reason
    timed_out = [c for c in leg.candidates if any(r.kind is planner.ReasonKind.TIMED_KAPPA for r in c.reasons)]
    assert timed_out
    for c in timed_out:
        assert c.score.max_kappa <= 5.0 < c.timed.max_kappa
        r = next(r for r in c.reasons if r.kind is planner.ReasonKind.TIMED_KAPPA)
        assert r.xy == c.timed.xy and abs(c.timed.speed_m_s - V_ENGAGE) < 1e-3      # at the crossing


def test_reported_max_kappa_is_the_trajectorys(small):
    plan = planner.plan_survey(small, ROBOT, planner.PlanConfig(time_budget_s=10), workers=1)
    for leg in plan.legs:
        k, _ = brute_max(leg.trajectory, dt=1e-3)
        assert k <= plan.config.kappa_limit
        assert abs(leg.max_kappa / k - 1) < 0.01 and leg.max_kappa >= k * (1 - 1e-9)
        assert leg.cruise_kappa < leg.max_kappa                  # the cruise score is not what the robot sees


def test_a_waypoints_direction_property_lets_it_be_taken_either_way(tmp_path):
    import json
    import warnings
    data = json.loads(fields.example_path("small").read_text())
    for f in data["features"]:
        if f["properties"].get("role") == "waypoint":
            f["properties"]["direction"] = "either"
    path = tmp_path / "small.geojson"
    path.write_text(json.dumps(data))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        field = fields.load_field(path)
    assert [w.either_way for w in field.waypoints] == [True, True, True]
    cfg = planner.PlanConfig(time_budget_s=10, direction="forward")
    plan = planner.plan_survey(field, ROBOT, cfg, workers=1)
    assert plan.success and plan.turned
    for leg in plan.legs:
        assert not _reversing_at_speed(leg.trajectory).any()
    # the best of the eight choices, each planned with its headings fixed
    durations = []
    for turn in itertools.product((False, True), repeat=3):
        wps = [dataclasses.replace(w, either_way=False, heading_rad=w.heading_rad + math.pi * t)
               for w, t in zip(field.waypoints, turn)]
        p = planner.plan_survey(dataclasses.replace(field, waypoints=tuple(wps)), ROBOT, cfg, workers=2)
        durations.append((not p.success, p.total_duration_s))
    assert (False, pytest.approx(plan.total_duration_s, rel=1e-9)) == min(durations)
