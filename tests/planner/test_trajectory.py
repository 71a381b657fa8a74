"""A timed trajectory for the controller that chooses its steering pair
(fieldplan.planner.Trajectory): its kappa is one function of time, whatever instants it is
sampled at, its pairs are those the law itself chooses when it runs the closed loop along it,
and its largest kappa is that of sampling it a hundred times finer."""

import numpy as np
import pytest

from fieldplan import controller as C
from fieldplan import planner
from fieldplan.planner.smoothing import smooth
from fieldplan.planner.timed_score import timed_score
from fieldplan.planner.uncertainty import UncertaintySpec

ROBOT = C.RobotParams.default()
BEST = C.ControllerSpec(steering_pair="best")
CFG = planner.PlanConfig(controller=BEST)


@pytest.fixture(scope="module")
def crab():
    """Heading fixed at 0 while the motion turns from forward to sideways and back (a crab
    along a quarter circle and on): the best-conditioned pair changes on the way."""
    a = np.linspace(0.0, np.pi / 2, 60)
    arc = np.column_stack([6.0 * np.sin(a), 6.0 * (1 - np.cos(a)), 0 * a])
    on = np.column_stack([np.full(30, 6.0), np.linspace(6.2, 12.0, 30), np.zeros(30)])
    path = smooth(np.concatenate([np.column_stack([np.linspace(-4, -0.2, 20), np.zeros(20), np.zeros(20)]),
                                  arc, on]), ROBOT, 1e-3)
    res = planner.time_path(path, ROBOT, CFG)
    assert res.success
    return res.trajectory


def test_the_pair_changes_along_the_crab(crab):
    pairs = crab.pairs_at(np.arange(0.0, crab.duration_s, C.CONTROL_PERIOD_S))
    assert len(set(pairs.tolist())) >= 2


def test_kappa_at_an_instant_is_the_same_however_the_trajectory_is_sampled(crab):
    """The pair in force at t is chosen on the control instants from the start, not along the
    instants asked: t alone, t among a coarse grid, t among a fine one give the same kappa."""
    rng = np.random.default_rng(3)
    t = np.sort(rng.uniform(0.0, crab.duration_s, 40))
    alone = np.array([crab.sample(np.array([x]))["kappa"][0] for x in t])
    coarse = crab.sample(np.sort(np.concatenate([t, np.linspace(0, crab.duration_s, 7)])))
    fine = crab.sample(np.sort(np.concatenate([t, np.arange(0, crab.duration_s, 0.0013)])))
    for smp in (coarse, fine):
        at = np.searchsorted(smp["t"], t)
        np.testing.assert_array_equal(smp["kappa"][at], alone)


def test_the_pairs_are_those_the_law_chooses_in_the_closed_loop(crab):
    """The nominal robot tracking the trajectory from its start: at each control step the law
    chooses its pair at the measured state; where the robot is engaged that is the pair the
    trajectory says is in force (the tracking error is millimetres, so only near-ties may
    differ)."""
    spec = UncertaintySpec.parse("eta=0,steer=0")
    plant = spec.plant(ROBOT, spec.draw(np.random.default_rng(0), 1))
    res = C.simulate(crab, ROBOT, C.FeedbackLinearizingController(ROBOT, BEST), plant)
    assert res.status == "tracked" and res.max_position_error < 0.01
    engaged = np.abs(res.speed) > BEST.engagement_speed_m_s
    assert engaged.sum() > 500 and len(set(res.pair[engaged].tolist())) >= 2
    assert np.mean(res.pair[engaged] == crab.pairs_at(res.t[engaged])) > 0.99


def test_the_largest_kappa_is_that_of_sampling_a_hundred_times_finer(crab):
    """Every 0.1 ms, and 10 ns before every control instant (where the pair may be left)."""
    left = np.arange(1, int(crab.duration_s / C.CONTROL_PERIOD_S) + 1) * C.CONTROL_PERIOD_S - 1e-8
    t = np.concatenate([np.arange(0.0, crab.duration_s, 1e-4), left])
    smp = crab.sample(t)
    k = np.where(smp["v"] > BEST.engagement_speed_m_s, smp["kappa"], -np.inf)
    ts = timed_score(crab, BEST)
    assert ts.max_kappa >= k.max() * (1 - 1e-9) and ts.max_kappa / k.max() - 1 < 1e-3


def test_a_fixed_pair_is_in_force_everywhere(crab):
    for pair in [(1, 4), (2, 3)]:
        tr = planner.Trajectory(crab.path, crab.grid, crab.sd, ROBOT, C.ControllerSpec(steering_pair=pair))
        assert set(tr.pairs_at(np.linspace(0, tr.duration_s, 50)).tolist()) == {C.STEERING_PAIRS.index(pair)}
