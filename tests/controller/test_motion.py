"""Motion along a path (fieldplan.controller.motion.path_motion) against finite differences of
its own values and against the rolling constraints it must satisfy; and the controller spec."""

import numpy as np
import pytest

from fieldplan import controller as C
from fieldplan.controller.motion import path_motion

R0 = C.RobotParams.default()


def wavy(s):
    """A path with turning, crabbing and changing speed: q(s), q'(s), q''(s) in closed form."""
    q = np.column_stack([s + 0.3 * np.sin(s), 0.5 * np.sin(0.7 * s), 0.4 * np.cos(0.5 * s) + 0.2 * s])
    dq = np.column_stack([1 + 0.3 * np.cos(s), 0.35 * np.cos(0.7 * s), -0.2 * np.sin(0.5 * s) + 0.2])
    ddq = np.column_stack([-0.3 * np.sin(s), -0.245 * np.sin(0.7 * s), -0.1 * np.cos(0.5 * s)])
    return q, dq, ddq


def test_rates_are_the_derivatives_of_the_values():
    s, h = np.linspace(0.2, 6.0, 300), 1e-6
    m = path_motion(*wavy(s), R0)
    lo, hi = path_motion(*wavy(s - h), R0), path_motion(*wavy(s + h), R0)
    np.testing.assert_allclose(m.twist_rate, (hi.twist - lo.twist) / (2 * h), atol=1e-6)
    db = C.wheel_turn(lo.beta, hi.beta) / (2 * h)
    ok = np.abs(m.beta_rate) < 50                                     # away from a wheel on the ICR
    assert ok.mean() > 0.99
    np.testing.assert_allclose(m.beta_rate[ok], db[ok], atol=1e-4)
    np.testing.assert_allclose(m.eta_rate, (hi.eta - lo.eta) / (2 * h), atol=1e-5)


def test_the_twist_is_rolling_motion_of_every_wheel():
    """Each wheel rolls along its own direction: its velocity (the twist at its centre) has no
    part across the wheel; and v = Sigma eta where the paper's chart is regular (Section 2)."""
    s = np.linspace(0.0, 6.0, 200)
    m = path_motion(*wavy(s), R0)
    v = m.twist
    for k, (x, y) in enumerate(R0.wheel_xy):
        wx, wy = v[:, 0] - v[:, 2] * y, v[:, 1] + v[:, 2] * x
        across = -np.sin(m.beta[:, k]) * wx + np.cos(m.beta[:, k]) * wy
        np.testing.assert_allclose(across, 0.0, atol=1e-12)
    assert m.regular.all()
    np.testing.assert_allclose(m.sigma * m.eta[:, None], v, atol=1e-12)


def test_without_second_derivatives_no_rates_and_a_crab_has_no_eta():
    m = path_motion([[0.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]], None, R0)      # sideways crab, wheels at 90 deg
    assert m.twist_rate is None and m.beta_rate is None
    assert not m.regular[0] and m.eta[0] == 0.0
    np.testing.assert_allclose(np.abs(m.beta[0]), np.pi / 2)


def test_the_spec_builds_its_controller_and_round_trips():
    spec = C.ControllerSpec(kp=(1.0, 2.0, 3.0), steering_pair=(4, 1), pair_hysteresis=1.5)
    assert spec.steering_pair == (4, 1) and spec.pair_mode == C.STEERING_PAIRS.index((1, 4))
    assert C.ControllerSpec.from_dict(spec.as_dict()) == spec
    assert spec.controller(R0).spec is spec
    with pytest.raises(C.ControllerError, match="unknown controller setting"):
        C.ControllerSpec.from_dict({"gain": 1})
    with pytest.raises(C.ControllerError, match="pair_hysteresis"):
        C.ControllerSpec(pair_hysteresis=0.5)
    tw = np.column_stack([np.full(5, 0.8), np.zeros(5), np.linspace(0.0, 0.8, 5)])
    st = C.steering_from_twist(tw, R0)
    np.testing.assert_allclose(C.ControllerSpec().kappa(tw, R0), C.kappa(st.beta[:, 0], st.beta[:, 1], st.eta, R0))


def test_icr_distance_is_the_distance_from_the_instant_centre_to_the_nearest_wheel():
    """The motion's ICR distance against plane geometry: a twist (vx, vy, omega) turns about
    the point (-vy, vx) / omega of the vehicle frame; its distance to the nearest wheel centre.
    A translation has no ICR (inf)."""
    s = np.linspace(0.2, 6.0, 300)
    m = path_motion(*wavy(s), R0)
    vx, vy, w = m.twist.T
    centre = np.column_stack([-vy / w, vx / w])
    want = np.linalg.norm(centre[:, None, :] - R0.wheel_xy[None, :, :], axis=2).min(axis=1)
    np.testing.assert_allclose(m.icr_distance_m, want, rtol=1e-9)
    line = path_motion([[0.0, 0.0, 0.3]], [[1.0, 0.5, 0.0]], None, R0)
    assert line.icr_distance_m[0] == np.inf
