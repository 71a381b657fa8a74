"""What the controller measures under realistic sensing: wheel odometry from the rolling
constraints, the GNSS fusion's delay compensation and its noise against the complementary
filter's closed-form variance, and the spec's checks."""

import math

import numpy as np
import pytest

from fieldplan import controller as C

R0 = C.RobotParams.default()


def wheels_of(twist):
    """Each wheel's angle and spin for a rolling body twist, from the geometry written out."""
    xy = R0.wheel_xy
    vx = twist[0] - twist[2] * xy[:, 1]
    vy = twist[1] + twist[2] * xy[:, 0]
    beta = np.arctan2(vy, vx)
    return beta, np.hypot(vx, vy) / R0.wheel_radius_m


def test_odometry_recovers_a_rolling_twist():
    rng = np.random.default_rng(1)
    for tw in rng.normal(size=(50, 3)) * [0.6, 0.3, 0.4]:
        beta, spin = wheels_of(tw)
        np.testing.assert_allclose(C.sensing.odometry_twist(beta, spin, R0), tw, atol=1e-12)
        # a wheel folded to the other way round, spinning backwards, is the same wheel
        b2, s2 = beta.copy(), spin.copy()
        b2[0] -= math.pi
        s2[0] *= -1
        np.testing.assert_allclose(C.sensing.odometry_twist(b2, s2, R0), tw, atol=1e-12)


def test_odometry_leaves_out_a_wheel_that_spins_in_the_air():
    """One wheel spinning three times too fast (no ground under it): the twist of the other
    three, exactly."""
    tw = np.array([0.7, 0.1, 0.2])
    beta, spin = wheels_of(tw)
    for k in range(4):
        s = spin.copy()
        s[k] *= 3.0
        np.testing.assert_allclose(C.sensing.odometry_twist(beta, s, R0), tw, atol=1e-12)


def test_odometry_leaves_out_two_wheels_that_slip():
    """Two wheels off (one spinning in the air, one skidding at a third of its speed, as a rigid
    frame on bumps can leave two light wheels): the twist the other two roll with, exactly
    (two wheels' rolling constraints fix the three unknowns)."""
    tw = np.array([0.7, 0.1, 0.2])
    beta, spin = wheels_of(tw)
    for j, k in ((0, 1), (0, 2), (1, 3), (2, 3)):
        s = spin.copy()
        s[j] *= 3.0
        s[k] /= 3.0
        np.testing.assert_allclose(C.sensing.odometry_twist(beta, s, R0), tw, atol=1e-12)


def drive_straight(spec, seconds=20.0, v=0.8, dt=0.02):
    """A robot on a straight line at v: the estimator's pose error at each step."""
    est = C.Estimator(spec, R0, [0.0, 0.0, 0.3])
    beta, spin = wheels_of(np.array([v, 0.0, 0.0]))
    errs = []
    for k in range(int(seconds / dt) + 1):
        t = k * dt
        truth = np.array([v * t * math.cos(0.3), v * t * math.sin(0.3), 0.3])
        x = est.update(t, truth, beta, spin, np.zeros(4), dt if k else 0.0)
        errs.append(x[:3] - truth)
    return np.array(errs)


def test_a_late_fix_is_compensated_by_the_odometry_since_it_was_taken():
    """No noise, 0.1 s late fixes at 10 Hz: the estimate stays on the robot (without the
    compensation each fix would pull it 0.08 m back)."""
    e = drive_straight(C.SensingSpec(rate_hz=10.0, delay_s=0.1, control_hz=50.0))
    assert np.abs(e).max() < 1e-9


def test_the_fused_position_noise_is_the_complementary_filters():
    """e_{n+1} = (1 - k) e_n + k w_n with w ~ N(0, s^2) has the stationary variance
    k s^2 / (2 - k) (a first-order filter; k = FIX_GAIN), for fixes every step."""
    s = 0.02
    e = drive_straight(C.SensingSpec(gnss_m=s, rate_hz=50.0, control_hz=50.0, seed=4), seconds=200.0)
    k = C.sensing.FIX_GAIN
    want = s * math.sqrt(k / (2 - k))
    got = e[500:, :2].std()
    assert got == pytest.approx(want, rel=0.1)


@pytest.mark.parametrize("text, match", [("gnss=0.02", "needs fixes"), ("rate=60,control=50", "at most the control"),
                                         ("gps=1", "words"), ("rate=ten", "number"), ("delay=5,rate=10", "delay")])
def test_a_bad_sensing_spec_names_what_is_wrong(text, match):
    with pytest.raises(C.SensingError, match=match):
        C.SensingSpec.parse(text)


def test_under_sensing_the_loop_tracks_the_true_robot():
    """The record and the errors are the robot's own, not the estimate's: under noisy late
    fixes the small errors are of the size the noise and the filter give, and a run with
    ideal sensing at the same rate tracks closer."""
    ref = C.CurveReference(speed_m_s=0.8, min_radius_m=2.0, straight_m=4.0)
    ctl = C.FeedbackLinearizingController(R0)
    spec = C.SensingSpec.parse("gnss=0.02,heading=0.3,rate=20,delay=0.08,control=50")
    noisy = C.simulate(ref, R0, ctl, C.UncertainPlant(R0), dt_control_s=spec.dt_control_s, sensing=spec)
    ideal = C.simulate(ref, R0, ctl, C.UncertainPlant(R0), dt_control_s=spec.dt_control_s)
    assert noisy.status == ideal.status == "tracked"
    assert ideal.max_position_error < 1e-3 < noisy.max_position_error < 0.05
