"""Batch evaluation: determinism across workers and a Dask cluster, the statistics, the CLI."""

import json
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import binomtest

from fieldplan import controller
from fieldplan import fields
from fieldplan import planner
from fieldplan.planner.montecarlo import build_tasks, evaluate, wilson
from fieldplan.planner.uncertainty import UncertaintyError, UncertaintySpec

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def plan():
    """The small example's plan cut to its first leg and four candidates, two accepted and two
    rejected (enough to check everything, quick to simulate)."""
    import dataclasses
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        f = fields.load_field(fields.example_path("small"))
    full = planner.plan_survey(f, controller.RobotParams.default(), planner.PlanConfig(time_budget_s=12.0))
    leg = full.legs[0]
    acc = [c for c in leg.candidates if c.verdict == "accepted"][:2]
    rej = [c for c in leg.candidates if c.verdict == "rejected" and c.smoothed][:2]
    leg = dataclasses.replace(leg, candidates=tuple(acc + rej))
    return dataclasses.replace(full, legs=(leg,))


def _key(ev):
    return [(r["leg"], r["candidate"], tuple(r["status"]), tuple(np.round(r["max_error"], 12))) for r in ev.runs]


def test_results_do_not_depend_on_the_workers(plan):
    a = evaluate(plan, trials=6, seed=5, workers=1)
    b = evaluate(plan, trials=6, seed=5, workers=2)
    assert _key(a) == _key(b)
    c = evaluate(plan, trials=6, seed=6, workers=1)
    assert _key(a) != _key(c)


def test_dask_local_cluster_gives_the_local_results(plan):
    """On the model plants and on the physics plant (MuJoCo on the cluster's worker)."""
    distributed = pytest.importorskip("distributed")
    physics = dict(trials=2, seed=5, uncertainty=UncertaintySpec.parse("mass=0.2,friction=0.05"),
                   terrain=controller.TerrainSpec())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cluster = distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                           host="127.0.0.1", dashboard_address=None)
    try:
        remote = evaluate(plan, trials=6, seed=5, scheduler=cluster.scheduler_address)
        remote_physics = evaluate(plan, scheduler=cluster.scheduler_address, **physics)
    finally:
        cluster.close()
    local = evaluate(plan, trials=6, seed=5, workers=1)
    assert _key(remote) == _key(local)
    local_physics = evaluate(plan, workers=1, **physics)
    assert remote_physics.summary()["plant"] == "mujoco, terrain flat"
    assert _key(remote_physics) == _key(local_physics) != _key(local)


def test_on_physics_and_under_sensing_the_runs_do_not_depend_on_the_workers(plan):
    """The physics plant (its masses and rolling resistance drawn) and the model plant under
    noisy late GNSS give the same runs on one worker and two; accepted candidates track, and
    the summary says which plant and sensing ran."""
    spec = UncertaintySpec.parse("mass=0.2,friction=0.05")
    a = evaluate(plan, trials=2, uncertainty=spec, seed=5, workers=1, terrain=controller.TerrainSpec())
    b = evaluate(plan, trials=2, uncertainty=spec, seed=5, workers=2, terrain=controller.TerrainSpec())
    assert _key(a) == _key(b)
    s = a.summary()
    assert s["overall"]["accepted"]["stable"] == s["overall"]["accepted"]["runs"] == 4
    assert s["plant"] == "mujoco, terrain flat"
    sensing = controller.SensingSpec.parse("gnss=0.02,rate=20,delay=0.08,control=50")
    c = evaluate(plan, trials=1, seed=5, workers=2, sensing=sensing)
    d = evaluate(plan, trials=1, seed=5, workers=1, sensing=sensing)
    assert _key(c) == _key(d) and c.summary()["sensing"] == str(sensing)
    with pytest.raises(UncertaintyError, match="physics plant"):
        evaluate(plan, trials=1, uncertainty="eta=0.1", terrain=controller.TerrainSpec())


def test_every_candidate_is_run_and_groups_are_counted(plan):
    ev = evaluate(plan, trials=4, seed=1, workers=1)
    with_path = sum(1 for leg in plan.legs for c in leg.candidates if c.smoothed)
    assert len(ev.runs) + len(ev.skipped) == with_path
    s = ev.summary()
    acc = sum(r["stable"] for r in s["candidates"] if r["verdict"] == "accepted")
    assert s["overall"]["accepted"]["stable"] == acc
    assert {r["verdict"] for r in ev.runs} >= {"accepted", "rejected"}


@pytest.mark.parametrize("k,n", [(0, 10), (3, 10), (10, 10), (57, 200), (199, 200)])
def test_wilson_interval_matches_scipy(k, n):
    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    lo, hi = wilson(k, n)
    assert lo == pytest.approx(ci.low, abs=1e-6) and hi == pytest.approx(ci.high, abs=1e-6)


def test_uncertainty_spec_parsing_and_draws():
    s = UncertaintySpec.parse("eta=0.1,steer=0.02")
    assert (s.eta, s.steer, s.f) == (0.1, 0.02, 0.0)
    assert s.nonscalar_bound == pytest.approx(0.06)
    d = s.draw(np.random.default_rng(0), 5000)
    assert np.all(np.abs(d["delta_g"][:, 0] - 1) <= 0.1) and np.all(np.abs(d["delta_g"][:, 1:] - 1) <= 0.02)
    assert UncertaintySpec.parse("nominal").eta == 0.0
    for bad in ("eta", "eta=x", "speed=0.1", "eta=-0.1", "eta=5"):
        with pytest.raises(UncertaintyError):
            UncertaintySpec.parse(bad)


def test_one_factory_from_a_spec_to_a_plant():
    """simulate, evaluate and plan read a SPEC one way: the actuator errors make the kinematic
    plant with every drawn value per run, mass and friction the full-dynamics plant with all
    masses and the rolling resistance drawn per run; a SPEC with both kinds is refused."""
    robot = controller.RobotParams.default()
    s = UncertaintySpec.parse("eta=0.2,steer=0.05,f=0.1,lag=0.05")
    d = s.draw(np.random.default_rng(1), 7)
    p = s.plant(robot, d)
    assert isinstance(p, controller.UncertainPlant) and p.runs == 7
    np.testing.assert_array_equal(p.delta_g, d["delta_g"])
    np.testing.assert_array_equal(p.delta_f, d["delta_f"])
    np.testing.assert_array_equal(p.steering_lag_s, d["steering_lag_s"])
    s = UncertaintySpec.parse("mass=0.3,friction=0.1")
    d = s.draw(np.random.default_rng(1), 7)
    p = s.plant(robot, d)
    assert isinstance(p, controller.FullDynamicsPlant) and p.runs == 7
    np.testing.assert_array_equal(p.mass_scale, d["mass_scale"])
    np.testing.assert_array_equal(p.rolling_resistance, d["rolling_resistance"])
    assert np.all((d["rolling_resistance"] >= 0) & (d["rolling_resistance"] <= 0.1))
    assert len(set(np.round(d["rolling_resistance"], 12))) == 7          # drawn per run
    with pytest.raises(UncertaintyError, match="full-dynamics plant, which has no eta"):
        UncertaintySpec.parse("eta=0.1,mass=0.2")
    # plan: the certified limit guards against the SPEC's non-scalar part
    a = planner.PlanConfig(uncertainty="eta=0.1,steer=0.02")
    assert a.kappa_limit == pytest.approx(controller.certified_kappa_limit(4.0, 4.0, 0.06))
    b = planner.PlanConfig(uncertainty="eta=0.2,steer=0.02")
    assert b.kappa_limit < a.kappa_limit
    with pytest.raises(planner.PlanConfigError, match="give kappa_max"):
        planner.PlanConfig(uncertainty="mass=0.2")
    assert planner.PlanConfig(uncertainty="mass=0.2", kappa_max=20.0).kappa_limit == 20.0
    with pytest.raises(planner.PlanConfigError, match="expected a SPEC"):
        planner.PlanConfig(uncertainty=0.06)


def test_a_per_run_rolling_resistance_is_each_run_alone():
    """A batch with one rolling resistance per run gives each run what it gives alone."""
    robot = controller.RobotParams.default()
    from fieldplan.controller.references import CurveReference
    ref = CurveReference(speed_m_s=0.6, straight_m=2.0)
    ctl = controller.FeedbackLinearizingController(robot)
    rr = np.array([0.0, 0.05, 0.1])
    batch = controller.simulate_batch(ref, robot, ctl, controller.FullDynamicsPlant(robot, robot, rolling_resistance=rr,
                                                                                     mass_scale=np.ones(3)))
    for k in range(3):
        one = controller.simulate_batch(ref, robot, ctl, controller.FullDynamicsPlant(robot, robot,
                                                                                       rolling_resistance=rr[k]))
        assert batch.max_position_error[k] == pytest.approx(one.max_position_error[0], rel=1e-12, abs=1e-15)
    assert batch.max_position_error[2] != batch.max_position_error[0]


def test_tasks_reject_bad_trials(plan):
    with pytest.raises(ValueError, match="trials"):
        build_tasks(plan, 0, UncertaintySpec(), 0)


def _default_sigint():
    # Ctrl-C acts in the child even when the tests were started with SIGINT ignored (a job
    # started with & by a script)
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def run(*args, **kw):
    return subprocess.Popen([sys.executable, str(ROOT / "cli.py"), *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=_default_sigint, **kw)


@pytest.fixture(scope="module")
def outdir(tmp_path_factory, plan):
    out = tmp_path_factory.mktemp("plan")
    planner.write_plan(plan, out / "plan.npz")
    return out


def test_cli_evaluate_writes_its_files(outdir):
    p = run("evaluate", outdir, "--trials", "5", "--workers", "2")
    out, err = p.communicate(timeout=600)
    assert p.returncode == 0, err
    assert "accepted candidates:" in out and "rejected candidates:" in out
    summary = json.loads((outdir / "evaluation.json").read_text())
    assert summary["trials_per_candidate"] == 5
    header = (outdir / "evaluation.csv").read_text().splitlines()[0]
    assert header.startswith("leg,candidate,family,verdict,max_kappa") and "g1" in header
    assert (outdir / "evaluation.png").stat().st_size > 0


@pytest.mark.parametrize("args", [["--uncertainty", "eta=oops"], ["--trials", "0"], ["--workers", "-2"],
                                  ["--scheduler", "tcp://127.0.0.1:1"]])
def test_cli_evaluate_bad_options(outdir, tmp_path, args):
    p = run("evaluate", outdir, *args, "-o", tmp_path / "o")
    out, err = p.communicate(timeout=120)
    assert p.returncode == 2, err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_cli_evaluate_interrupted_leaves_nothing(outdir, tmp_path):
    target = tmp_path / "o"
    # far more runs than finish before the signal (about 400 runs/s on one core)
    p = run("evaluate", outdir, "--trials", "20000", "--workers", "1", "-o", target)
    assert p.stdout.readline().startswith("evaluating")
    time.sleep(3.0)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 128 + signal.SIGINT               # stopped, not bad input
    assert "interrupted" in err
    assert not target.exists() or not any(target.iterdir())


def test_cli_evaluate_sigterm_ends_every_pool_worker(outdir, tmp_path):
    import os
    target = tmp_path / "o"
    p = run("evaluate", outdir, "--trials", "20000", "--workers", "2", "-o", target, start_new_session=True)
    assert p.stdout.readline().startswith("evaluating")
    time.sleep(3.0)
    p.send_signal(signal.SIGTERM)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 128 + signal.SIGTERM, err
    end = time.monotonic() + 15
    while time.monotonic() < end:
        try:
            os.killpg(p.pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        raise AssertionError("a pool worker outlived the evaluation")
    assert not target.exists() or not any(target.iterdir())
