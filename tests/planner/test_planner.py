"""The planner's promises, each checked independently of the planner's own derivatives."""

import math
import os
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
import shapely

from fieldplan import controller
from fieldplan import fields
from fieldplan import planner
from fieldplan.controller import ControllerSpec
from fieldplan.planner import PlanConfig, PlanConfigError
from fieldplan.planner.smoothing import smooth
from fieldplan.planner.scoring import score_path
from fieldplan.planner.timing import min_duration_s, time_path

R0 = controller.RobotParams.default()


@pytest.fixture(scope="module")
def small(small_field):
    return small_field


@pytest.fixture(scope="module")
def leg(small):
    w = small.waypoints
    return planner.plan_leg(small, R0, planner.waypoint_pose(w[0]), planner.waypoint_pose(w[1]),
                            PlanConfig(time_budget_s=18.0))


def exact_clear(f, poses, robot):
    """Wheel discs off the buffered bands and the body rectangle inside free ground (shapely)."""
    bands = shapely.union_all([r.line.buffer(r.width_m / 2 + robot.wheel_width_m / 2 + f.clearance_m)
                               for r in f.rows])
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    wx, wy = robot.wheel_xy[:, 0], robot.wheel_xy[:, 1]
    px = poses[:, :1] + c[:, None] * wx - s[:, None] * wy
    py = poses[:, 1:2] + s[:, None] * wx + c[:, None] * wy
    wheels_ok = ~shapely.intersects_xy(bands, px.ravel(), py.ravel()).reshape(-1, 4).any(1)
    free = f.free.buffer(-f.clearance_m)
    hl, hw = robot.body_length_m / 2, robot.body_width_m / 2
    corners = np.array([(-hl, -hw), (hl, -hw), (hl, hw), (-hl, hw)])
    xs = poses[:, :1] + c[:, None] * corners[:, 0] - s[:, None] * corners[:, 1]
    ys = poses[:, 1:2] + s[:, None] * corners[:, 0] + c[:, None] * corners[:, 1]
    rects = shapely.polygons(np.stack([xs, ys], -1))
    return wheels_ok & shapely.contains(free, rects)


def test_config_validation_names_the_setting():
    for kw, name in [(dict(candidates_per_leg=0), "candidates_per_leg"), (dict(time_budget_s=-1), "time_budget_s"),
                     (dict(kappa_max=0.5), "kappa_max"), (dict(planners=("Nope",)), "planners"),
                     (dict(cruise_speed_m_s=float("nan")), "cruise_speed_m_s"), (dict(seed=-3), "seed"),
                     (dict(turning_radii_m=(0.0,)), "turning_radii_m"), (dict(optimize_order="yes"), "optimize_order")]:
        with pytest.raises(PlanConfigError, match=name):
            PlanConfig(**kw)
    assert issubclass(PlanConfigError, ValueError)
    assert PlanConfig().kappa_limit == pytest.approx(controller.certified_kappa_limit(4, 4, 0.06))


def test_leg_is_planned_with_distinct_candidates(leg):
    assert leg.status == "planned", leg.reason
    with_path = [c for c in leg.candidates if c.path is not None]
    assert len(with_path) >= 4
    assert leg.chosen.verdict == "accepted"
    # the chosen one is the fastest accepted: those left untimed are slower when timed
    acc = [c for c in leg.candidates if c.verdict == "accepted"]
    durations = [c.trajectory.duration_s if c.trajectory is not None else
                 time_path(c.path, R0, PlanConfig()).trajectory.duration_s for c in acc]
    assert leg.trajectory.duration_s == min(durations)
    for c, d in zip(acc, durations):
        if c.trajectory is None:
            assert [r.kind for r in c.reasons] == ["not_timed"] and d > leg.trajectory.duration_s


def test_emitted_trajectory_keeps_wheels_off_rows_and_body_on_the_field(small, leg):
    tr = leg.trajectory
    s = np.arange(0.0, tr.path.length_m, 0.01)                         # 1 cm
    poses = tr.path(s, 0)
    assert exact_clear(small, poses, R0).all()
    # and every candidate that kept a path is clear too (smoothing never breaks clearance)
    for c in leg.candidates:
        if c.path is not None:
            q = c.path(np.arange(0.0, c.path.length_m, 0.02), 0)
            assert exact_clear(small, q, R0).all(), c.family


def test_emitted_trajectory_keeps_every_limit(leg):
    """Finite differences of the sampled trajectory against RobotParams."""
    tr = leg.trajectory
    dt = 0.005
    t = np.arange(0.0, tr.duration_s, dt)
    smp = tr.sample(t)
    xy = smp["pose"][:, :2]
    v = np.hypot(*np.gradient(xy, dt, axis=0).T)
    acc = np.gradient(np.gradient(xy, dt, axis=0), dt, axis=0)
    tol = 1.02                                    # finite differences on a 5 ms grid
    cfg = PlanConfig()
    assert v.max() <= min(R0.max_speed_m_s, cfg.cruise_speed_m_s) * tol
    inner = slice(5, -5)                          # one-sided differences at the ends
    assert np.abs(acc[inner]).max() <= R0.max_accel_m_s2 / math.sqrt(2) * tol + 0.02
    beta = smp["beta"]
    dbeta = (np.diff(beta, axis=0) + np.pi / 2) % np.pi - np.pi / 2
    moving = smp["v"][1:] > 0.02
    assert np.abs(dbeta[moving]).max() / dt <= R0.max_steering_rate_rad_s * tol
    assert np.abs(smp["wheel_speed"]).max() <= R0.max_wheel_speed_rad_s * tol
    # drive torques of (13) with nu = d eta / dt and zeta = d beta_12 / dt
    eta = smp["eta"]
    nu = np.gradient(eta, dt)
    zeta = np.gradient(np.unwrap(beta[:, :2] * 2, axis=0) / 2, dt, axis=0)
    tau = controller.computed_torque(beta[:, 0], beta[:, 1], eta, nu, zeta, R0)
    assert np.abs(tau[inner]).max() <= R0.max_drive_torque_nm * tol


def test_kappa_bounded_where_engaged_and_the_controller_tracks(leg):
    cfg = PlanConfig()
    tr = leg.trajectory
    smp = tr.sample(np.linspace(0, tr.duration_s, 3000))
    engaged = smp["v"] > cfg.controller.engagement_speed_m_s
    assert engaged.mean() > 0.8
    assert smp["kappa"][engaged].max() <= cfg.kappa_limit
    assert smp["icr_distance_m"].min() >= cfg.d_min_m
    res = controller.simulate(tr, R0, controller.FeedbackLinearizingController(R0), controller.UncertainPlant(R0))
    assert res.status == "tracked" and res.max_position_error < 0.05


def test_same_seed_same_plan(small, leg):
    w = small.waypoints
    again = planner.plan_leg(small, R0, planner.waypoint_pose(w[0]), planner.waypoint_pose(w[1]),
                             PlanConfig(time_budget_s=18.0))
    t = np.linspace(0, leg.trajectory.duration_s, 500)
    assert again.trajectory.duration_s == leg.trajectory.duration_s
    np.testing.assert_array_equal(again.trajectory.sample(t)["pose"], leg.trajectory.sample(t)["pose"])
    assert [c.family for c in again.candidates] == [c.family for c in leg.candidates]
    # every candidate, not only the chosen one: searches stop on their count of checks
    assert not leg.sampling_cut_by_clock and not again.sampling_cut_by_clock
    for a, b in zip(again.candidates, leg.candidates):
        assert (a.path is None) == (b.path is None)
        if a.path is not None:
            assert a.path.length_m == b.path.length_m
            np.testing.assert_array_equal(a.path_xy, b.path_xy)


def test_tight_kappa_limit_rejects_all_and_says_why(small):
    w = small.waypoints
    res = planner.plan_leg(small, R0, planner.waypoint_pose(w[1]), planner.waypoint_pose(w[2]),
                           PlanConfig(time_budget_s=9.0, kappa_max=1.05))
    assert res.status == "failed" and res.trajectory is None
    assert "by kappa" in res.reason
    assert all(c.verdict != "accepted" for c in res.candidates)
    assert all(any(r.kind is planner.ReasonKind.KAPPA for r in c.reasons) for c in res.candidates
               if c.verdict == "rejected")
    # short of K candidates, the reason says the budget ended the search
    found = sum(c.path is not None for c in res.candidates)
    assert ("larger time_budget_s" in res.reason) == (found < 8)
    few = planner.plan_leg(small, R0, planner.waypoint_pose(w[1]), planner.waypoint_pose(w[2]),
                           PlanConfig(time_budget_s=3.0, kappa_max=1.05, candidates_per_leg=40))
    n = sum(c.path is not None for c in few.candidates)
    assert few.status == "failed" and f"only {n} of 40 candidates found within the 3 s budget" in few.reason


def test_unreachable_goal_fails_within_the_budget(small):
    # a goal pose across the rows (wheels on the crop bands): nothing can reach it
    w = small.waypoints
    goal = np.array([w[2].xy[0], w[2].xy[1], 0.0])
    t0 = time.perf_counter()
    res = planner.plan_leg(small, R0, planner.waypoint_pose(w[0]), goal, PlanConfig(time_budget_s=6.0))
    elapsed = time.perf_counter() - t0
    assert res.status == "failed" and "cannot stand at the goal pose" in res.reason
    assert "wheel 1 " in res.reason and "crop band" in res.reason
    assert elapsed < 1.0                       # no search for a pose nobody can reach


def test_bad_poses_are_named(small):
    with pytest.raises(planner.PlanError, match="start_pose"):
        planner.plan_leg(small, R0, [0, 0], [1, 1, 0], PlanConfig())
    with pytest.raises(planner.PlanError, match="goal_pose"):
        planner.plan_leg(small, R0, [0, 0, 0], [np.nan, 1, 0], PlanConfig())


def test_timing_matches_the_bang_coast_bang_closed_form():
    L = 12.0
    poses = np.column_stack([np.linspace(0, L, 200), np.zeros(200), np.zeros(200)])
    path = smooth(poses, R0, 1e-4)
    cfg = PlanConfig(cruise_speed_m_s=0.8)
    res = time_path(path, R0, cfg)
    assert res.success, res.message
    a = R0.max_accel_m_s2 / math.sqrt(2)       # per-axis box limit along x
    v = 0.8
    expected = L / v + v / a
    assert res.trajectory.duration_s == pytest.approx(expected, rel=0.01)


def test_score_of_a_circle_matches_the_published_kappa():
    # heading along a 1 m radius circle at 1 m/s: kappa about 3.9 (docs/model.md, section 5)
    th = np.linspace(0, np.pi, 400)
    poses = np.column_stack([np.cos(th - np.pi / 2), np.sin(th - np.pi / 2) + 1.0, th])
    path = smooth(poses, R0, 1e-7)

    class Open:
        """Open ground: 10 m of clearance everywhere."""
        rows = ()
        clearance_m = 0.0

        def clearance(self, robot):
            return self

        def footprint(self, q):
            return np.full(len(q), 10.0), np.full(len(q), 10.0)

    sc = score_path(path, Open(), R0, PlanConfig(cruise_speed_m_s=1.0))
    assert sc.max_kappa == pytest.approx(3.93, abs=0.05)
    assert sc.accepted
    # away from the spline's ends the twist is the circle's: ICR 1 m to the left of the centre
    from fieldplan.planner.scoring import body_twists, kappa_and_icr
    mid = np.linspace(0.3, 0.7, 50) * path.length_m
    k, d = kappa_and_icr(body_twists(path, mid, 1.0, R0), R0, ControllerSpec())
    s = controller.steering_from_twist([1.0, 0.0, 1.0], R0)
    np.testing.assert_allclose(d, controller.icr_wheel_distance(s.beta[0], s.beta[1], R0), rtol=2e-3)
    np.testing.assert_allclose(k, controller.kappa(s.beta[0], s.beta[1], s.eta, R0), rtol=2e-3)


def test_optimised_order_is_a_shorter_tour_from_the_first_waypoint():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        f = fields.load_field(fields.example_path("foulum"))
    from fieldplan.planner.tour import order_waypoints, rail_distance
    wps = list(f.waypoints)[:6]
    order = order_waypoints(f, R0, wps)
    assert order[0] is wps[0] and sorted(w.id for w in order) == sorted(w.id for w in wps)
    cost = lambda seq: sum(rail_distance(f, R0, a, b) for a, b in zip(seq[:-1], seq[1:]))
    assert cost(order) <= cost(wps) + 1e-9
    # and no single segment reversal (2-opt move) shortens it further
    for i in range(1, len(order) - 1):
        for j in range(i + 1, len(order)):
            alt = order[:i] + order[i:j + 1][::-1] + order[j + 1:]
            assert cost(alt) >= cost(order) - 1e-6


def test_stops_between_pieces_leave_time_to_resteer_and_the_controller_tracks_through_them():
    """Drive 3 m, turn 90 deg on the spot, drive 3 m: at each stop the pose is held for at
    least the re-steering time at the rate limit (wheel angles from geometry), and the
    closed loop tracks the chain through both stops, nominally and under the paper's 10 %."""
    from fieldplan.planner.path import PiecewisePath
    n = 120
    a = np.column_stack([np.linspace(0, 3, n), np.zeros(n), np.zeros(n)])
    b = np.column_stack([np.full(n, 3.0), np.zeros(n), np.linspace(0, np.pi / 2, n)])
    c = np.column_stack([np.full(n, 3.0), np.linspace(0, 3, n), np.full(n, np.pi / 2)])
    path = PiecewisePath([smooth(p, R0, 1e-6) for p in (a, b, c)])
    res = time_path(path, R0, PlanConfig(cruise_speed_m_s=0.8))
    assert res.success, res.message
    traj = res.trajectory
    t = np.linspace(0, traj.duration_s, 40001)
    smp = traj.sample(t)
    still = (smp["v"] < 1e-9) & (np.abs(smp["omega"]) < 1e-9)
    # the held stretches inside the run (runs of 'still' away from the two ends)
    d = np.diff(np.r_[0, still.astype(int), 0])
    runs = zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1)
    holds = [(t[i], t[j]) for i, j in runs if i > 0 and j < len(t) - 1]
    assert len(holds) == 2
    xy = R0.wheel_xy
    spin = np.pi / 2 - np.mod(np.pi / 2 - np.arctan2(xy[:, 0], -xy[:, 1]), np.pi)
    need = np.abs(spin).max() / R0.max_steering_rate_rad_s       # straight <-> spin, each wheel alone
    for t0, t1 in holds:
        assert t1 - t0 >= need
        k = (t >= t0) & (t <= t1)
        assert np.ptp(smp["pose"][k], axis=0).max() < 1e-9
    ctl = controller.FeedbackLinearizingController(R0)
    for g in [(1.0, 1.0, 1.0), (1.1, 0.98, 0.98), (0.9, 1.02, 1.02)]:
        sim = controller.simulate(traj, R0, ctl, controller.UncertainPlant(R0, delta_g=g))
        assert sim.status == "tracked" and sim.max_position_error < 0.05, (g, sim.message)
    # the compiled loop goes through the stops (wheel angles given at rest) and the spin as the
    # array oracle of the law and the loop does
    from tests.controller import array_reference
    plant = controller.UncertainPlant(R0, delta_g=[(1.0, 1.0, 1.0), (1.1, 0.98, 0.98), (0.9, 1.02, 1.02)])
    a = array_reference.simulate_batch([traj], R0, ctl, plant, np.zeros(3, int))
    b = controller.simulate_batch(traj, R0, ctl, plant)
    assert list(a["status"]) == list(b.status) == ["tracked"] * 3
    np.testing.assert_allclose(b.max_position_error, a["max_position_error"], rtol=1e-9)
    np.testing.assert_allclose(b.rms_position_error, a["rms_position_error"], rtol=1e-9)


def test_heading_policies_on_a_found_route_follow_their_geometry():
    from fieldplan.planner.families import policy_on_route
    from fieldplan.planner.rails import RailEnds

    class Open:
        """Open ground: every pose clear."""
        def clearance(self, robot):
            return self

        def all_clear(self, q):
            return True

    def ends(pa, pb):
        return RailEnds(0, None, None, pa, pb, pa[2], pb[2], 0.0, 0.0)

    # an L: 4 m east, then 3 m north
    xy = np.r_[np.column_stack([np.linspace(0, 4, 41), np.zeros(41)]),
               np.column_stack([np.full(30, 4.0), np.linspace(0.1, 3, 30)])]
    route = np.column_stack([xy, np.zeros(len(xy))])
    pa, pb = np.array([0.0, 0.0, 0.0]), np.array([4.0, 3.0, np.pi / 2])
    along = policy_on_route(route, "along", ends(pa, pb), Open(), R0)
    np.testing.assert_allclose(along[:40, 2], 0.0, atol=1e-12)
    np.testing.assert_allclose(along[41:, 2], np.pi / 2, atol=1e-12)
    np.testing.assert_array_equal(along[:, :2], xy)
    blend = policy_on_route(route, "blend", ends(pa, pb), Open(), R0)
    arc = np.r_[0, np.cumsum(np.hypot(*np.diff(xy, axis=0).T))]
    np.testing.assert_allclose(blend[:, 2], np.pi / 2 * arc / arc[-1], atol=1e-12)
    assert policy_on_route(route, "fixed", ends(pa, pb), Open(), R0) is None
    fixed = policy_on_route(route, "fixed", ends(pa, np.array([4.0, 3.0, 0.0])), Open(), R0)
    np.testing.assert_allclose(fixed[:, 2], 0.0, atol=1e-12)



def test_the_first_round_searches_no_motion_already_driven_along_its_route(small, monkeypatch):
    # every query and every re-use of a found route logged in order; the rule checked on the
    # log: in the first round a family searches (OMPL) exactly when it is not on a Dubins space
    # and no earlier re-use drove its motion (car-like at its radius, or positions with its
    # heading policy) on its route; later rounds search every family
    from fieldplan.planner import candidates, families
    events, rounds = [], {}

    def logged(cls):
        real = cls.sample

        def sample(self, ctx, budget_s, checks, shortest, spent, search=True):
            key = (self.name, self.ends.route)
            rounds[key] = rounds.get(key, -1) + 1
            out = real(self, ctx, budget_s, checks, shortest, spent, search)
            events.append(("query", self.ends.route, self.motion, rounds[key], search, out[1],
                           isinstance(self, (families.Dubins, families.SpinDubins))))
            return out
        monkeypatch.setattr(cls, "sample", sample)
    for cls in (families.Dubins, families.SpinDubins, families.FreeSE2, families.Positions):
        logged(cls)
    real_guided, real_policy = candidates.guided_dubins, candidates.policy_on_route

    def guided(poses, radius, ends, *a):
        g = real_guided(poses, radius, ends, *a)
        if g is not None:
            events.append(("driven", ends.route, ("car-like", radius)))
        return g

    def policy(poses, name, ends, *a):
        p = real_policy(poses, name, ends, *a)
        if p is not None:
            events.append(("driven", ends.route, ("positions", name)))
        return p
    monkeypatch.setattr(candidates, "guided_dubins", guided)
    monkeypatch.setattr(candidates, "policy_on_route", policy)
    w = small.waypoints
    for k in (8, 20):                        # K reached in the first round; later rounds too
        cfg = PlanConfig(time_budget_s=18.0, candidates_per_leg=k)
        args = (small, R0, planner.waypoint_pose(w[0]), planner.waypoint_pose(w[1]), cfg)
        planner.plan_leg(*args)              # kernels compiled and loaded: the clock cuts nothing
        events.clear()
        rounds.clear()
        leg = planner.plan_leg(*args)
        assert not leg.sampling_cut_by_clock
        driven, skipped, later_dubins = set(), 0, 0
        for e in events:
            if e[0] == "driven":
                driven.add(e[1:])
                continue
            _, route, motion, rnd, search, status, dubins_space = e
            if rnd == 0:
                known = motion is not None and (route, motion) in driven
                assert search == (not known and not dubins_space), e
                skipped += known
                if known or dubins_space:
                    assert status in ("", families.NOT_SEARCHED, "Exact solution", "no room to turn on the spot"), e
            else:
                assert search, e
            later_dubins += rnd > 0 and dubins_space
        assert skipped >= 1                  # the leg has such a family: the rule was exercised
        assert leg.success
        if k == 8:
            assert leg.raw_candidates >= k
        else:                                # short of K after the first round: searched later
            assert later_dubins >= 1 and any(e[0] == "query" and e[3] > 0 and e[6] and e[5] == "Exact solution"
                                             for e in events)


def test_a_leg_takes_the_first_headland_lanes_distinct_from_its_searched_candidates(monkeypatch):
    """The lanes a leg's candidates end with are those the rule names when every lane is made
    first (each route's headland paths in order, at most K a route, none near an earlier one or
    the direct run): the first K - (searched candidates) of them not near a searched one;
    fewer lanes are made than that list holds."""
    from fieldplan.planner import candidates
    from fieldplan.planner.lanes import headland_paths
    from fieldplan.planner.rails import rail_ends, rails
    f = fields.load_field(fields.example_path("foulum"))
    w = f.waypoints
    made = []

    def counted(*a, **k):
        for out in headland_paths(*a, **k):
            made.append(out[0])
            yield out
    monkeypatch.setattr(candidates, "headland_paths", counted)
    lazier = 0
    for i, k in ((0, 8), (5, 8), (11, 8), (11, 20)):
        cfg = PlanConfig(time_budget_s=60.0, candidates_per_leg=k)
        start, goal = planner.waypoint_pose(w[i]), planner.waypoint_pose(w[i + 1])
        leg_rails = (tuple(rails(f, R0, start)), tuple(rails(f, R0, goal)))
        made.clear()
        raws, cut = candidates.leg_candidates(f, R0, start, goal, cfg, leg_rails)
        assert not cut
        lane = [c.planner_status.endswith("(headland lane)") for c in raws]
        searched = [c for c, is_lane in zip(raws, lane) if not is_lane]
        every, yielded = [c for c in searched if c.family == "direct"], 0
        for ends in rail_ends(*leg_rails, start, goal, forward=cfg.direction == "forward"):
            found = 0
            for name, full in headland_paths(ends, f, R0, cfg):
                yielded += 1
                c = candidates.RawCandidate(name, ends.route, full, "")
                if any(o.near(c.signature) for o in every):
                    continue
                every.append(c)
                found += 1
                if found >= k:
                    break
        every = [c for c in every if c.family != "direct"]
        fill = k - sum(1 for c in searched if c.poses.shape[0])
        want = [c for c in every if not any(o.near(c.signature) for o in searched)][:max(0, fill)]
        got = [c for c, is_lane in zip(raws, lane) if is_lane]
        assert [(c.family, c.route) for c in got] == [(c.family, c.route) for c in want], (i, k)
        assert all(np.array_equal(a.poses, b.poses) for a, b in zip(got, want))
        assert len(made) <= yielded                     # a part of what making them all makes
        lazier += len(made) < yielded
    assert lazier >= 1


def test_headland_routes_go_both_ways_round_on_their_lanes():
    from fieldplan.planner.lanes import LANE_JOIN_M, headland_routes
    f = fields.load_field(fields.example_path("foulum"))
    pa, pb = np.array([25.0, -118.0, 0.0]), np.array([-80.0, 130.0, 0.0])
    routes = headland_routes(f, pa, pb)
    assert [r[0] for r in routes] == sorted(r[0] for r in routes)
    by_lane = {}
    for length, name, xy in routes:
        _, way, dist = name.split("-")
        lane = f.headland_lane(float(dist[:-1]))
        inner = xy[1:-1]
        # the route's lane part lies on the lane, the route starts and ends at the rail ends
        assert shapely.distance(lane, shapely.points(inner)).max() < 1e-9
        assert np.array_equal(xy[0], pa[:2]) and np.array_equal(xy[-1], pb[:2])
        assert length == pytest.approx(np.hypot(*np.diff(xy, axis=0).T).sum())
        by_lane.setdefault(dist, {})[way] = np.hypot(*np.diff(inner, axis=0).T).sum()
    assert set(by_lane) == {"2m", "3m", "4m"}                 # the middle of the 6 m headland, +-1 m
    for dist, ways in by_lane.items():
        # the two ways round cover the lane but for the four joins (chords of the round
        # corners are a little shorter than the lane's arcs)
        total = f.headland_lane(float(dist[:-1])).length
        assert ways["ccw"] + ways["cw"] == pytest.approx(total - 4 * LANE_JOIN_M, abs=0.5)


def test_a_leg_across_hundreds_of_metres_of_headland_gets_k_routes_and_is_planned():
    """Foulum P12 -> P13 leaves south (a pond blocks its gap northwards) and must enter P13's
    gap from the north (the small pond blocks it from the south): 590 m or more of headland."""
    f = fields.load_field(fields.example_path("foulum"))
    wp = {w.id: w for w in f.waypoints}
    cfg = PlanConfig(time_budget_s=15.0)
    leg = planner.plan_leg(f, R0, planner.waypoint_pose(wp["P12"]), planner.waypoint_pose(wp["P13"]), cfg)
    assert leg.status == "planned", leg.reason
    paths = [c for c in leg.candidates if c.path is not None]
    assert len(paths) >= cfg.candidates_per_leg
    traj = leg.trajectory
    assert traj.path.length_m > 580
    poses = traj.sample(np.linspace(0, traj.duration_s, 20001))["pose"]
    assert exact_clear(f, poses, R0).all()


@pytest.fixture(scope="module")
def timed_candidates(small, leg):
    """Every candidate path of two legs timed by TOPPRA (accepted and rejected alike)."""
    w = small.waypoints
    other = planner.plan_leg(small, R0, planner.waypoint_pose(w[1]), planner.waypoint_pose(w[2]),
                             PlanConfig(time_budget_s=18.0), index=1)
    out = []
    for c in leg.candidates + other.candidates:
        if c.path is not None:
            res = time_path(c.path, R0, PlanConfig())
            if res.success:
                out.append(res.trajectory)
    assert len(out) >= 10
    return out


def test_the_least_duration_bounds_every_timing_from_below_and_closely(timed_candidates):
    """min_duration_s never exceeds what TOPPRA gives (the planner leaves a path untimed on it),
    for the candidates of two legs, a straight run (the bang-coast-bang closed form) and a
    chain with two stops (their re-steering holds counted as the chain counts them)."""
    from fieldplan.planner.path import PiecewisePath
    cfg = PlanConfig()
    ratios = []
    for tr in timed_candidates:
        bound = min_duration_s(tr.path, R0, cfg)
        assert 0.0 < bound <= tr.duration_s
        ratios.append(bound / tr.duration_s)
    assert np.median(ratios) > 0.95 and min(ratios) > 0.8          # close: it prunes
    L, v = 12.0, 0.8
    line = smooth(np.column_stack([np.linspace(0, L, 200), np.zeros(200), np.zeros(200)]), R0, 1e-4)
    a = R0.max_accel_m_s2 / math.sqrt(2)
    fast = PlanConfig(cruise_speed_m_s=v)
    assert min_duration_s(line, R0, fast) == pytest.approx(L / v + v / a, rel=0.01)
    assert min_duration_s(line, R0, fast) <= time_path(line, R0, fast).trajectory.duration_s
    n = 120
    pieces = [np.column_stack([np.linspace(0, 3, n), np.zeros(n), np.zeros(n)]),
              np.column_stack([np.full(n, 3.0), np.zeros(n), np.linspace(0, np.pi / 2, n)]),
              np.column_stack([np.full(n, 3.0), np.linspace(0, 3, n), np.full(n, np.pi / 2)])]
    chain = PiecewisePath([smooth(p, R0, 1e-6) for p in pieces])
    timed = time_path(chain, R0, fast).trajectory
    holds = sum(p.duration_s for p in timed.parts[1::2])
    bound = min_duration_s(chain, R0, fast)
    assert holds > 2.0 and timed.duration_s - 0.05 * (timed.duration_s - holds) <= bound <= timed.duration_s


def test_body_acceleration_holds_between_grid_points_sampled_every_2_ms(timed_candidates):
    """Second differences of the positions every 2 ms (so at both sides of every TOPPRA grid
    point, where the path acceleration jumps) against the component limits a_max / sqrt 2."""
    h = 0.002
    lim = R0.max_accel_m_s2 / math.sqrt(2)
    worst = 0.0
    for tr in timed_candidates:
        t = np.arange(h, tr.duration_s - h, h)
        xm, xc, xp = (tr.xi_at(t + d)[0][:, :2] for d in (-h, 0.0, h))
        acc = (xp - 2 * xc + xm) / h ** 2
        worst = max(worst, float(np.abs(acc).max()) / lim)
        # the speed along the path too, where a grid point's bound is the smallest around it
        v = np.hypot(*((xp - xm) / (2 * h)).T)
        assert v.max() <= min(R0.max_speed_m_s, PlanConfig().cruise_speed_m_s) * 1.002
    assert worst <= 1.003, f"an acceleration component reached {worst:.4f} of its limit"


def test_the_plan_is_the_same_for_one_and_two_workers_and_for_a_leg_planned_alone(small):
    cfg = PlanConfig(time_budget_s=18.0)
    seen = []
    one = planner.plan_survey(small, R0, cfg, workers=1)
    two = planner.plan_survey(small, R0, cfg, workers=2,
                              progress=lambda d, n, leg: seen.append((d, n, None if leg is None else leg.index)))
    n = len(small.waypoints) - 1
    # the waypoints checked, then each leg reported once, in order
    assert seen == [(0, n, None)] + [(k + 1, n, k) for k in range(n)]
    w = small.waypoints
    alone = planner.plan_leg(small, R0, planner.waypoint_pose(w[1]), planner.waypoint_pose(w[2]), cfg, index=1)
    for a, b in zip(one.legs, two.legs):
        assert [c.family for c in a.candidates] == [c.family for c in b.candidates]
        t = np.linspace(0.0, a.trajectory.duration_s, 500)
        assert a.trajectory.duration_s == b.trajectory.duration_s
        np.testing.assert_array_equal(a.trajectory.sample(t)["pose"], b.trajectory.sample(t)["pose"])
    leg = one.legs[1]
    assert [c.family for c in alone.candidates] == [c.family for c in leg.candidates]
    t = np.linspace(0.0, leg.trajectory.duration_s, 500)
    np.testing.assert_array_equal(alone.trajectory.sample(t)["pose"], leg.trajectory.sample(t)["pose"])


_FORKED_WORKERS = """
import os, sys, tempfile, warnings
from fieldplan import controller, fields, planner
import fieldplan.planner.survey as survey

def broken(*args, **kwargs):
    raise RuntimeError("the leg broke here")

def children():
    out = set()
    for task in os.listdir("/proc/self/task"):
        with open(f"/proc/self/task/{task}/children") as fh:
            out |= set(fh.read().split())
    return out

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    small = fields.load_field(fields.example_path("small"))
robot, config = controller.RobotParams.default(), planner.PlanConfig(time_budget_s=18.0)
good = planner.plan_survey(small, robot, config, workers=2)
w = small.waypoints
alone = planner.plan_leg(small, robot, planner.waypoint_pose(w[1]), planner.waypoint_pose(w[2]), config, index=1)
t = [0.0, 1.0, alone.trajectory.duration_s / 2, alone.trajectory.duration_s]
print("same:", (good.legs[1].trajectory.sample(t)["pose"] == alone.trajectory.sample(t)["pose"]).all()
      and good.legs[1].trajectory.duration_s == alone.trajectory.duration_s)
survey.plan_leg = broken              # the forked workers run this one
try:
    planner.plan_survey(small, controller.RobotParams.default(), planner.PlanConfig(time_budget_s=18.0),
                        workers=2)
except survey.PlannerWorkerError as exc:
    print("error:", exc)
    print("traceback:", "Traceback" in exc.details and "in broken" in exc.details)
print("children:", len(children()), "left:", len(os.listdir(tempfile.gettempdir())))
"""


def test_forked_workers_plan_as_plan_leg_and_a_failing_one_ends_the_survey(tmp_path):
    """In a process of its own with no other thread (so that its workers are forked): a survey's
    leg is plan_leg's of its poses, and a leg that raises in a worker ends plan_survey with
    PlannerWorkerError naming the worker's error, neither a worker process nor its folder left."""
    import subprocess
    import sys
    env = dict(os.environ, TMPDIR=str(tmp_path))
    out = subprocess.run([sys.executable, "-c", _FORKED_WORKERS], capture_output=True, text=True, env=env,
                         timeout=300, cwd=str(Path(planner.__file__).resolve().parents[1]))
    assert out.returncode == 0, out.stderr
    lines = out.stdout.strip().splitlines()
    assert lines[0] == "same: True"                          # forked workers plan as plan_leg does
    assert lines[1].startswith("error: planning failed:") and "the leg broke here" in lines[1]
    assert lines[2] == "traceback: True"                     # the worker's whole traceback, for -v
    assert lines[-1] == "children: 0 left: 0"


def test_spin_joins_are_the_ends_of_the_turns_on_the_spot():
    from fieldplan.planner.lanes import spin_joins
    straight = np.column_stack([np.linspace(0, 2, 21), np.zeros(21), np.zeros(21)])
    spin = np.column_stack([np.full(16, 2.0), np.zeros(16), np.linspace(0, 1.5, 16)])
    small = np.column_stack([np.full(6, 2.0), np.zeros(6), np.linspace(0.0, 0.4, 6)])
    back = np.column_stack([2.0 + np.linspace(0, 1, 11) * math.cos(1.9), np.linspace(0, 1, 11) * math.sin(1.9),
                            np.full(11, 1.9)])
    poses = np.concatenate([straight, spin[1:], back[1:]])
    assert spin_joins(poses) == (20, 35)                 # the spin's first and last pose
    # a turn on the spot smaller than min_turn_rad is no join; one at an end of the path neither
    back2 = np.column_stack([2.0 + np.linspace(0, 1, 11) * math.cos(0.4), np.linspace(0, 1, 11) * math.sin(0.4),
                             np.full(11, 0.4)])
    poses2 = np.concatenate([straight, small[1:], back2[1:]])
    assert spin_joins(poses2) == ()
    assert spin_joins(np.concatenate([spin, back[1:]])) == (15,)


def test_a_plan_for_the_best_pair_controller_is_scored_with_its_kappa():
    """Scored with the controller it is for: at every scoring sample of the chosen path the
    best-pair controller's kappa is within its hysteresis of the best of the six pairs' SVD
    condition numbers, which is at most the paper pair's; and the evaluation runs that
    controller."""
    from fieldplan import controller as C
    from fieldplan.planner.path import as_pieces, fine_grid
    from fieldplan.planner.scoring import body_twists
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        small = fields.load_field(fields.example_path("small"))
    w = small.waypoints
    cfg = planner.PlanConfig(time_budget_s=10.0, controller=ControllerSpec(steering_pair="best"))
    leg = planner.plan_leg(small, R0, planner.waypoint_pose(w[0]), planner.waypoint_pose(w[1]), cfg)
    assert leg.chosen is not None and leg.chosen.score.max_kappa <= cfg.kappa_limit
    worst_best, worst_paper = 0.0, 0.0
    for piece in as_pieces(leg.chosen.path):
        tw = body_twists(piece, fine_grid(piece.length_m, cfg.score_step_m), cfg.cruise_speed_m_s, R0)
        beta = C.steering_from_twist(tw, R0).beta
        svd = []
        for i, j in C.STEERING_PAIRS:
            (xi, yi), (xj, yj) = R0.wheel_xy[i - 1], R0.wheel_xy[j - 1]
            b_i, b_j = beta[:, i - 1], beta[:, j - 1]
            sig, ni, nj = (np.stack(a, -1) for a in C.equations.pair_sigma_terms(
                np.cos(b_i), np.sin(b_i), xi, yi, np.cos(b_j), np.sin(b_j), xj, yj))
            n2 = np.einsum("ni,ni->n", sig, sig)
            eta = np.einsum("ni,ni->n", sig, tw) / np.where(n2 > 0, n2, 1.0)
            s = np.linalg.svd(np.stack([sig, ni * eta[:, None], nj * eta[:, None]], -1), compute_uv=False)
            with np.errstate(divide="ignore", invalid="ignore"):
                svd.append(np.where(n2 > 1e-24, s[:, 0] / s[:, 2], np.inf))
        svd = np.array(svd)
        k = C.pair_kappa(tw, R0, C.ControllerSpec(steering_pair="best"))[0]
        assert np.all(k <= C.ControllerSpec().pair_hysteresis * svd.min(axis=0) * (1 + 1e-6))
        worst_best = max(worst_best, k.max())
        worst_paper = max(worst_paper, svd[0].max())
    # the score samples its straight runs and the part between on grids of their own, as fine:
    # the largest kappa differs by what sampling a smooth peak 5 cm apart misses (a millionth)
    assert leg.chosen.score.max_kappa == pytest.approx(worst_best, rel=1e-4)
    assert worst_best <= C.ControllerSpec().pair_hysteresis * worst_paper


def test_corner_joins_are_where_the_direction_of_travel_turns():
    from fieldplan.planner.lanes import corner_joins
    # north 3 steps, then east 2 steps (heading held), then a turn on the spot
    poses = np.array([[0, 0, 1.0], [0, 1, 1.0], [0, 2, 1.0], [1, 2, 1.0], [2, 2, 1.0], [2, 2, 2.0], [2, 2, 3.0]])
    assert corner_joins(poses) == (2,)
    assert corner_joins(poses[:3]) == ()                  # straight: no corner
    gentle = np.column_stack([np.cos(np.linspace(0, 0.5, 20)), np.sin(np.linspace(0, 0.5, 20)), np.zeros(20)])
    assert corner_joins(gentle) == ()                     # a curve turns little per step


def test_a_crab_shift_is_offered_only_for_the_best_pair_controller():
    """The crab family: a straight shift at a fixed heading between the rails' ends (sideways to
    the rows), with the robot at rest at both corners (and for the turn on the spot when the
    other gap is entered the other way round), clear of the crop, scored with the controller's
    kappa; the paper's controller gets no such candidate (a crab is singular in its chart)."""
    from fieldplan.planner.path import as_pieces
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        small = fields.load_field(fields.example_path("small"))
    w = small.waypoints
    a, b = planner.waypoint_pose(w[0]), planner.waypoint_pose(w[1])
    paper = planner.plan_leg(small, R0, a, b, PlanConfig(time_budget_s=10.0))
    assert not any(c.family == "crab" for c in paper.candidates)
    cfg = PlanConfig(time_budget_s=10.0, controller=ControllerSpec(steering_pair="best"))
    leg = planner.plan_leg(small, R0, a, b, cfg)
    crabs = [c for c in leg.candidates if c.family == "crab" and c.score is not None and c.score.accepted]
    assert crabs
    for c in crabs:
        pieces = as_pieces(c.path)
        assert len(pieces) >= 3                              # rail A | shift (| spin) | rail B
        shifted = []
        for p in pieces:
            s = np.linspace(0.0, p.length_m, 200)
            q, dq = p(s, 0), p(s, 1)
            moving = np.hypot(dq[:, 0], dq[:, 1]) > 0.5
            if not moving.any():
                continue
            # angle between the heading and the direction of travel
            crab = np.abs(np.angle(np.exp(1j * (np.arctan2(dq[moving, 1], dq[moving, 0]) - q[moving, 2]))))
            shifted.append(np.median(np.minimum(crab, np.pi - crab)))
        assert max(shifted) > np.radians(80)                 # one piece moves sideways
        assert c.score.max_kappa <= cfg.kappa_limit and np.isfinite(c.score.max_kappa)
        q = c.path(np.linspace(0.0, c.path.length_m, 4000), 0)
        assert small.clearance(R0).all_clear(q)


def test_waypoints_at_one_place_facing_opposite_ways_are_a_turn():
    """Two waypoints at one place, facing opposite ways, on open ground: every family copes with
    the zero-length edges (a position path cannot turn the heading, so it gives no candidate), and
    the leg ends there facing the goal's way."""
    import copy
    import json
    data = json.loads(fields.example_path("small").read_text())
    wps = [f for f in data["features"] if f["properties"].get("role") == "waypoint"]
    back = copy.deepcopy(wps[0])
    back["properties"].update(id="P01b", heading_deg=wps[0]["properties"]["heading_deg"] + 180.0)
    data["features"] = [f for f in data["features"] if f["properties"].get("role") not in ("waypoint", "row")]
    data["features"] += [wps[0], back]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        f = fields.load_field(data)
    a, b = (planner.waypoint_pose(w) for w in f.waypoints)
    leg = planner.plan_leg(f, R0, a, b, PlanConfig(time_budget_s=5.0))
    assert leg.success and not any(c.family.startswith("xy-") for c in leg.candidates if c.path is not None)
    end = leg.trajectory.sample([leg.duration_s])["pose"][0]
    assert np.hypot(*(end[:2] - b[:2])) < 0.02 and abs(math.remainder(end[2] - b[2], 2 * math.pi)) < 1e-3


def test_a_leg_out_of_memory_fails_with_its_reason_and_the_survey_goes_on(small_field, monkeypatch):
    """A leg whose candidates do not fit in memory is a failed leg saying so, not a crash; the
    legs after it are planned."""
    import fieldplan.planner.leg as leg_module
    calls, real = [], leg_module.leg_candidates

    def first_runs_out(*args, **kwargs):
        calls.append(1)
        if len(calls) == 1:
            raise MemoryError()
        return real(*args, **kwargs)

    monkeypatch.setattr(leg_module, "leg_candidates", first_runs_out)
    plan = planner.plan_survey(small_field, controller.RobotParams.default(), PlanConfig(time_budget_s=10),
                               workers=1)
    assert [leg.status for leg in plan.legs] == ["failed", "planned"] and plan.status == "partial"
    assert plan.legs[0].reason.startswith("out of memory planning this leg")
