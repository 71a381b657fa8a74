"""The calibrated kappa limit: recovered where it is known by construction, and honoured by the
planner."""

import json
import math
import warnings

import numpy as np
import pytest

from fieldplan import fields
from fieldplan import planner
from fieldplan.controller import ControllerError, ControllerSpec, RobotParams
from fieldplan.planner import PlanConfig, PlanConfigError
from fieldplan.planner.calibration import BINS_PER_DECADE, calibrate, default_spec, error_budget_m, summarize
from fieldplan.planner.manoeuvres import ManoeuvreKind, manoeuvres
from fieldplan.planner.verdicts import ReasonKind

R0 = RobotParams.default()


def test_limits_of_runs_whose_failures_and_errors_are_set():
    """Runs that fail exactly above kappa 1e4 and whose error is 1e-3 sqrt(kappa): kappa_stable
    is the bin edge at 1e4, kappa_precise the last bin edge below (budget / 1e-3)^2."""
    rng = np.random.default_rng(0)
    k = 10.0 ** rng.uniform(0.0, 8.0, 40000)
    tracked = k <= 1e4
    err = 1e-3 * np.sqrt(k)
    budget = 0.05                                          # kappa* = 2500
    cal = summarize(k, tracked, err, budget)
    assert cal.kappa_stable == pytest.approx(1e4) and cal.kappa_stable_point == pytest.approx(1e4)
    edge = 10.0 ** (math.floor(math.log10(2500.0) * BINS_PER_DECADE) / BINS_PER_DECADE)
    assert cal.kappa_precise == pytest.approx(edge) and cal.kappa_precise_point == pytest.approx(edge)
    assert cal.limit == (pytest.approx(edge), "kappa_precise")
    for b in cal.bins:                                     # the fits are monotone
        assert 0.0 <= b["tracked_fit"] <= 1.0
    fits = [b["tracked_fit"] for b in cal.bins]
    assert all(a >= b for a, b in zip(fits, fits[1:]))
    # too few runs for a 1 % bound: the conservative limit is lower than the point estimate
    few = summarize(k[:600], tracked[:600], err[:600], budget)
    assert few.kappa_stable is None or few.kappa_stable < few.kappa_stable_point


def test_the_nominal_plant_fails_only_where_the_law_declares_delta_singular():
    """With a perfect model the linearization is exact: the runs fail only where kappa passes
    the controller's kappa_singular (1e8), so the point estimate of kappa_stable is 1e8."""
    cal = calibrate(R0, uncertainty="nominal", trials=1, per_kind=12)
    assert cal.kappa_stable_point == pytest.approx(1e8)
    for m in cal.provenance["manoeuvres"]:
        if m["max_kappa"] is not None and m["max_kappa"] < 1e8 / 1.5:
            assert m["tracked"] == m["runs"], m


def test_the_manoeuvres_span_kappa_and_bring_the_icr_to_wheel_4():
    lib = manoeuvres(R0, per_kind=12)
    assert {m.kind for m in lib} == set(ManoeuvreKind)
    k = {kind: [] for kind in ManoeuvreKind}
    icr = []
    for m in lib:
        kap, d = m.max_kappa(R0, ControllerSpec())
        k[m.kind].append(kap)
        if m.kind is ManoeuvreKind.WHEEL4:
            icr.append(d)
    for kind in (ManoeuvreKind.LINE12_OUTSIDE, ManoeuvreKind.LINE12_INSIDE, ManoeuvreKind.CRAB):
        assert min(k[kind]) < 100 and max(k[kind]) > 1e8, kind
    assert max(k[ManoeuvreKind.WHEEL4]) < 10 and min(icr) < 0.01     # kappa is blind to it
    assert error_budget_m(R0) == pytest.approx(0.115)


def test_the_planner_plans_with_a_calibration_file(tmp_path):
    path = tmp_path / "calibration.json"
    path.write_text(json.dumps({"limit": 3.0, "limit_from": "kappa_precise"}))
    cfg = PlanConfig(kappa_max=f"calibrated:{path}", time_budget_s=18.0)
    assert cfg.kappa_limit == 3.0 and str(path) in cfg.kappa_source and "kappa_precise" in cfg.kappa_source
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        small = fields.load_field(fields.example_path("small"))
    w = small.waypoints
    leg = planner.plan_leg(small, R0, planner.waypoint_pose(w[0]), planner.waypoint_pose(w[1]), cfg)
    scored = [c for c in leg.candidates if c.score is not None]
    assert scored
    for c in scored:
        if c.score.max_kappa > 3.0:
            assert not c.score.accepted and any(r.kind is ReasonKind.KAPPA for r in c.score.reasons)
    if leg.chosen is not None:
        assert leg.chosen.score.max_kappa <= 3.0
    with pytest.raises(PlanConfigError, match="calibration file"):
        PlanConfig(kappa_max=f"calibrated:{tmp_path / 'missing.json'}")
    (tmp_path / "none.json").write_text(json.dumps({"limit": None}))
    with pytest.raises(PlanConfigError, match="no kappa limit"):
        PlanConfig(kappa_max=f"calibrated:{tmp_path / 'none.json'}")


def test_the_default_plants_carry_the_robot_s_steering_lag(tmp_path):
    robot = R0.replace(steering_lag_s=0.05)
    spec = default_spec(robot)
    assert (spec.eta, spec.steer, spec.lag) == (0.1, 0.02, 0.05)
    cal = calibrate(robot, trials=1, per_kind=4)
    assert "lag=0.05" in cal.provenance["uncertainty"]
    # the robot file carries it
    robot.to_toml(tmp_path / "robot.toml")
    assert RobotParams.from_toml(tmp_path / "robot.toml").steering_lag_s == 0.05
    assert default_spec(R0).lag == 0.0


def test_a_calibration_is_for_one_controller(tmp_path):
    """The best-pair controller's calibration: its library's kappa stays low (the manoeuvres
    that drive the paper's kappa to 1e9 are regular in another pair's chart), and a file is
    only taken for the controller it calibrates."""
    best = calibrate(R0, uncertainty="nominal", trials=1, per_kind=4, controller=ControllerSpec(steering_pair="best"))
    paper = calibrate(R0, uncertainty="nominal", trials=1, per_kind=4)
    assert best.provenance["steering_pair"] == "best" and paper.provenance["steering_pair"] == "paper"
    kap = lambda cal: max(m["max_kappa"] or math.inf for m in cal.provenance["manoeuvres"])
    assert kap(paper) > 1e6 and kap(best) < 20
    data = dict(best.as_dict(), limit=10.0, limit_from="kappa_stable")   # one run each: no limit yet
    path = tmp_path / "calibration.json"
    path.write_text(json.dumps(data))
    assert PlanConfig(kappa_max=f"calibrated:{path}", controller=ControllerSpec(steering_pair="best")).kappa_limit == 10.0
    with pytest.raises(PlanConfigError, match="steering pair 'best', not 'paper'"):
        PlanConfig(kappa_max=f"calibrated:{path}")
    with pytest.raises(ControllerError, match="steering_pair"):
        PlanConfig(controller=ControllerSpec(steering_pair="wheels 1 and 4"))


def test_the_library_run_in_parts_is_the_one_batch_and_says_how_far_it_is():
    from fieldplan.controller import simulate_batch
    calls = []
    cal = calibrate(R0, trials=3, per_kind=2, workers=1, progress=lambda done, total: calls.append((done, total)))
    lib = manoeuvres(R0, 0.8, 2)
    spec = default_spec(R0)
    groups = np.repeat(np.arange(len(lib)), 3)
    plant = spec.plant(R0, spec.draw(np.random.default_rng(0), len(groups)))
    res = simulate_batch(lib, R0, ControllerSpec().controller(R0), plant, groups=groups)
    tracked = [int((res.status[groups == i] == "tracked").sum()) for i in range(len(lib))]
    assert [m["tracked"] for m in cal.provenance["manoeuvres"]] == tracked
    assert calls[0] == (0, len(lib)) and calls[-1] == (len(lib), len(lib)) and sorted(calls) == calls
    # the parts on two worker processes: the same runs
    two = calibrate(R0, trials=3, per_kind=2, workers=2)
    assert [m["tracked"] for m in two.provenance["manoeuvres"]] == tracked
    assert two.bins == cal.bins


def test_on_physics_the_well_conditioned_manoeuvres_are_tracked():
    """The manoeuvre library on the MuJoCo robot (its nominal masses, flat ground): every
    manoeuvre whose max kappa is inside the certified limit of the paper's case is tracked, as
    on the model plants; the calibration says it ran on physics."""
    from fieldplan import controller as C
    robot = C.RobotParams.default()
    cal = planner.calibrate(robot, uncertainty="nominal", trials=1, per_kind=3, terrain=C.TerrainSpec())
    limit = planner.PlanConfig().kappa_limit
    per = cal.provenance["manoeuvres"]
    inside = [m for m in per if m["max_kappa"] is not None and m["max_kappa"] <= limit]
    assert len(inside) >= 3 and all(m["tracked"] == m["runs"] for m in inside)
    assert cal.provenance["plant"] == "mujoco, terrain flat"
