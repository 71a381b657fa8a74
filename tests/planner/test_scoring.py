"""Scoring a path whose rails are kept as straight pieces: the figures of every sample driven in
order, each run's clearance found once for the paths that share it."""

import numpy as np
import pytest

from fieldplan import planner
from fieldplan.controller import ControllerSpec, RobotParams
from fieldplan.planner.path import as_pieces, sampled_runs, straight_pieces
from fieldplan.planner.scoring import kappa_and_icr, score_path, twists_of

R0 = RobotParams.default()


def _sampled(path, field, config):
    """The score's figures found the plain way: every sample of the path's grids
    (fieldplan.planner.path.sampled_runs: each straight run's, the part's between) evaluated on
    the path itself and driven through in order, all of a run's samples among them."""
    s_all, k_all, d_all, wc, bc = [], [], [], [], []
    off = 0.0
    for piece in as_pieces(path):
        runs, between = sampled_runs(piece, config.score_step_m)
        s = np.sort(np.concatenate([between] + [s0 + h for _, _, s0, h in runs]))
        q = piece(s, 0)
        k, d = kappa_and_icr(twists_of(q, piece(s, 1), config.cruise_speed_m_s, R0), R0, config.controller)
        w, b = field.clearance(R0).footprint(q)
        s_all.append(s + off)
        k_all.append(k)
        d_all.append(d)
        wc.append(w.min())
        bc.append(b.min())
        off += piece.length_m
    return np.concatenate(s_all), np.concatenate(k_all), np.concatenate(d_all), min(wc), min(bc)


@pytest.mark.parametrize("pair", ["paper", "best"])
def test_a_legs_paths_score_as_every_sample_driven_in_order(small_field, pair):
    """The small field's candidates, the rails kept as straight pieces: the score (each run's
    twist taken at two of its samples, its clearance once for the leg) is what every sample
    of the same grids gives driven in order (the best-pair controller's choice kept by its
    hysteresis through the runs), and the same with the leg's runs shared as alone."""
    cfg = planner.PlanConfig(time_budget_s=10.0, controller=ControllerSpec(steering_pair=pair))
    w = small_field.waypoints
    leg = planner.plan_leg(small_field, R0, planner.waypoint_pose(w[0]), planner.waypoint_pose(w[1]), cfg)
    paths = [c.path for c in leg.candidates if c.path is not None]
    assert len(paths) >= 4
    runs = {}
    n_runs = 0
    for path in paths:
        n_runs += sum(len(straight_pieces(p)) for p in as_pieces(path))
        shared = score_path(path, small_field, R0, cfg, runs)
        assert shared == score_path(path, small_field, R0, cfg)
        s, k, d, wc, bc = _sampled(path, small_field, cfg)
        assert shared.max_kappa == pytest.approx(k.max(), rel=1e-12)
        assert shared.min_icr_distance_m == pytest.approx(d.min(), rel=1e-12)
        assert shared.max_kappa_at_m == pytest.approx(s[np.argmax(k)], abs=1e-9)
        assert shared.min_wheel_clearance_m == pytest.approx(wc, abs=1e-9)
        assert shared.min_body_clearance_m == pytest.approx(bc, abs=1e-9)
    assert 0 < len(runs) < n_runs                  # the candidates share their rails


def test_a_straight_path_scores_as_its_line(small_field):
    """A run along a crop gap from the first waypoint, smoothed: one straight piece, scored as
    every sample of it."""
    from fieldplan.planner.smoothing import smooth
    cfg = planner.PlanConfig()
    a = planner.waypoint_pose(small_field.waypoints[0])
    t = np.linspace(0.0, 2.0, 41)[:, None]
    path = smooth(a + t * [np.cos(a[2]), np.sin(a[2]), 0.0], R0, 1e-5)
    assert straight_pieces(path) == [0] and path.spline.c.shape[1] == 1
    sc = score_path(path, small_field, R0, cfg)
    s, k, d, wc, bc = _sampled(path, small_field, cfg)
    assert len(s) == 41
    assert (sc.max_kappa, sc.min_wheel_clearance_m, sc.min_body_clearance_m) == pytest.approx((k.max(), wc, bc), rel=1e-12)
    assert sc.accepted
