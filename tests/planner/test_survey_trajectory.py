"""The survey as one reference for the robot's tracker: its legs and the dwells between them on
trajectory.csv's clock, tracked by Tracker.command as simulate tracks it, dwells included."""


import numpy as np
import pytest

from fieldplan import controller as C
from fieldplan import planner
from fieldplan.planner import report

from ..controller.test_tracker import PLANTS, R0, drive


@pytest.fixture(scope="module")
def plan(small_plan):
    return small_plan


def test_the_survey_runs_on_the_clock_of_trajectory_csv(plan):
    ref = planner.survey_trajectory(plan)
    table = report.trajectory_table(plan)
    cols = report.COLUMNS
    t = table[:, cols.index("t_s")]
    smp = ref.sample(t)
    np.testing.assert_allclose(smp["pose"][:, 0], table[:, cols.index("x_m")], rtol=0, atol=1e-9)
    np.testing.assert_allclose(smp["pose"][:, 1], table[:, cols.index("y_m")], rtol=0, atol=1e-9)
    dwell = {w.id: w.dwell_s for w in plan.field.waypoints}
    legs = [leg for leg in plan.legs if leg.trajectory is not None]
    expected = sum(leg.trajectory.duration_s for leg in legs) + sum(dwell[leg.to_id] for leg in legs[:-1])
    assert ref.duration_s == pytest.approx(expected, abs=1e-9)
    # in the dwell the robot stands at the waypoint while the wheels turn at most at their rate
    d0 = legs[0].trajectory.duration_s
    hold = ref.sample(np.linspace(d0, d0 + dwell[legs[0].to_id], 50))
    assert np.ptp(hold["pose"], axis=0).max() < 1e-12 and np.all(hold["v"] == 0)
    # (a wheel's direction is an axis: the turn between samples is the smallest one, across the
    # fold at +-pi/2 too)
    turn = np.abs(C.wheel_turn(hold["beta"][:-1], hold["beta"][1:])).max() / (dwell[legs[0].to_id] / 49)
    assert turn <= R0.max_steering_rate_rad_s * (1 + 1e-9)


@pytest.mark.parametrize("name", sorted(PLANTS))
def test_the_tracker_drives_the_survey_with_its_dwells_as_simulate_does(plan, name):
    ref = planner.survey_trajectory(plan)
    ctl = plan.config.controller.controller(R0)
    plant = PLANTS[name]()
    sim = C.simulate(ref, R0, ctl, plant)
    assert sim.status == "tracked"
    xs, outs = drive(C.Tracker(ref, R0, plan.config.controller), plant, C.initial_state(ref, R0), len(sim.t) - 1)
    np.testing.assert_allclose(xs[:, :3], sim.pose, rtol=0, atol=1e-12)
    np.testing.assert_allclose(outs[:, C.Out.TORQUES:C.Out.TORQUES + 4], sim.wheel_torques, rtol=0, atol=1e-12)
    np.testing.assert_allclose(outs[:, C.Out.RATES:C.Out.RATES + 4], sim.steering_rates, rtol=0, atol=1e-12)
    # through the dwell the law is at low speed, steering the wheels to the next leg's angles
    d0 = plan.legs[0].trajectory.duration_s
    k = int(round((d0 + 10.0) / 0.01))
    assert outs[k, C.Out.STATUS] == C.TrackStatus.LOW_SPEED
    np.testing.assert_allclose(outs[k, C.Out.WHEELS:C.Out.WHEELS + 4], ref.parts[1].beta_to, atol=1e-12)
