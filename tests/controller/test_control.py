"""The tracking law, plants, simulation and the robustness certificate."""

import numpy as np
import pytest

from fieldplan import FieldplanError
from fieldplan import controller as C
import fieldplan.controller.closed_loop as closed_loop_module
from fieldplan.controller import RobotParams, robustness
from fieldplan.controller.control import LOW_SPEED, SINGULAR, TRACKING
from fieldplan.controller.closed_loop import initial_state
from fieldplan.controller.references import CurveReference

R0 = RobotParams.default()
CTL = C.FeedbackLinearizingController(R0)


def paper(*rows):
    """Chart-free states of rows (x, y, theta, eta, beta1, beta2) in the paper's chart."""
    r = np.atleast_2d(np.asarray(rows, dtype=float).reshape(-1, 6))
    out = C.state_from_steering(r[:, :3], r[:, 3], r[:, 4], r[:, 5], R0)
    return out if np.ndim(rows[0]) > 1 or len(rows) > 1 else out[0]


def test_law_linearizes_the_nominal_model():
    """With the nominal model the commanded input gives xi_ddot = xi_ref_ddot + Kd e_dot + Kp e."""
    rng = np.random.default_rng(0)
    state = np.column_stack([rng.uniform(-1, 1, (20, 3)), rng.uniform(-1.5, -0.5, 20),
                             rng.uniform(-0.8, 0.8, (20, 2))])
    ref = (np.array([0.1, -0.2, 0.3]), np.array([0.5, 0.2, 0.1]), np.array([0.05, -0.1, 0.2]))
    cmd = C.FeedbackLinearizingController(R0, C.ControllerSpec(engagement_speed_m_s=0.0)).step(0.0, paper(state), ref)
    assert np.all(cmd.status == TRACKING)
    th, eta, b1, b2 = state[:, 2], state[:, 3], state[:, 4], state[:, 5]
    delta = C.decoupling_matrix(th, b1, b2, eta, R0)
    u = np.column_stack([cmd.nu, cmd.zeta])
    xi_ddot = np.einsum("nij,nj->ni", delta, u) - C.drift(th, b1, b2, eta, R0)
    xi_dot = np.einsum("nij,nj->ni", delta[:, :, :1], np.ones((20, 1))) * eta[:, None]
    e = ref[0] - state[:, :3]
    e[:, 2] = (e[:, 2] + np.pi) % (2 * np.pi) - np.pi
    expected = ref[2] + 4.0 * (ref[1] - xi_dot) + 4.0 * e
    np.testing.assert_allclose(xi_ddot, expected, atol=1e-9)
    # the four steering rates agree with finite differences of the wheel angles
    h = 1e-7
    wa0 = C.wheel_angles(b1, b2, R0)
    wa1 = C.wheel_angles(b1 + h * cmd.zeta[:, 0], b2 + h * cmd.zeta[:, 1], R0)
    dwa = (wa1 - wa0 + np.pi / 2) % np.pi - np.pi / 2            # across the fold at 90 deg
    np.testing.assert_allclose(cmd.steering_rates, dwa / h, rtol=1e-5, atol=1e-4)


def test_heading_error_is_wrapped():
    state = paper([0.0, 0.0, np.pi - 0.05, -1.0, 0.0, 0.0])
    ref = (np.array([0.0, 0.0, -np.pi + 0.05]), np.zeros(3) + [0.8, 0, 0], np.zeros(3))
    a = CTL.step(0.0, state, ref)
    b = CTL.step(0.0, state, (np.array([0.0, 0.0, np.pi + 0.05]), ref[1], ref[2]))
    np.testing.assert_allclose(a.nu, b.nu)
    np.testing.assert_allclose(a.zeta, b.zeta)


def test_singular_and_low_speed_are_reported_not_nan():
    ref = (np.zeros(3), np.array([1.0, 0, 0]), np.zeros(3))
    crab = CTL.step(0.0, paper([0, 0, 0, -1.0, np.pi / 2, 0.3]), ref)      # ICR on wheel 2
    assert crab.status == SINGULAR and np.isfinite(crab.nu) and np.all(np.isfinite(crab.zeta))
    rest = CTL.step(0.0, paper([0, 0, 0, 0.0, 0.0, 0.0]), ref)
    assert rest.status == LOW_SPEED and rest.nu < 0          # accelerates forward (eta < 0)
    # a reference at rest that accelerates sideways-left: the wheels turn towards +90 degrees
    side = CTL.step(0.0, paper([0, 0, 0, 0.0, 0.0, 0.0]), (np.zeros(3), np.zeros(3), np.array([0, 0.5, 0])))
    assert side.status == LOW_SPEED and np.all(side.zeta > 0)


def test_nominal_tracking_and_determinism():
    ref = CurveReference(min_radius_m=1.0)
    a = C.simulate(ref, R0, CTL, C.UncertainPlant(R0))
    b = C.simulate(ref, R0, CTL, C.UncertainPlant(R0))
    assert a.status == "tracked" and a.max_position_error < 0.01
    np.testing.assert_array_equal(a.pose, b.pose)
    # a perturbed start is pulled back to the reference
    x0 = initial_state(ref, R0) + np.r_[0.1, -0.1, 0.05, np.zeros(8)]
    c = C.simulate(ref, R0, CTL, C.UncertainPlant(R0), x0=x0)
    assert c.status == "tracked" and np.hypot(*c.error[-1, :2]) < 1e-3


def test_batch_equals_loop():
    ref = CurveReference(min_radius_m=0.8, straight_m=2.0)
    g = np.array([[1.0, 1.0, 1.0], [1.1, 0.98, 0.98], [0.9, 1.02, 0.99]])
    batch = C.simulate_batch(ref, R0, CTL, C.UncertainPlant(R0, delta_g=g, steering_lag_s=0.05))
    for i in range(3):
        one = C.simulate(ref, R0, CTL, C.UncertainPlant(R0, delta_g=g[i], steering_lag_s=0.05))
        assert one.max_position_error == pytest.approx(batch.max_position_error[i], abs=1e-9)
        assert one.rms_position_error == pytest.approx(batch.rms_position_error[i], abs=1e-9)
        assert one.status == batch.status[i]


def test_divergence_is_detected_and_frozen():
    ref = CurveReference(min_radius_m=1.0, straight_m=3.0)
    res = C.simulate(ref, R0, CTL, C.UncertainPlant(R0, delta_g=(0.05, 1, 1)), x0=None,
                     divergence_threshold_m=0.05)
    assert res.status in ("diverged", "tracked")
    x0 = paper([2.0, 0.0, 0.0, -0.8, 0.0, 0.0])                     # 2 m off the reference
    res = C.simulate(ref, R0, CTL, C.UncertainPlant(R0), x0=x0)
    assert res.status == "diverged" and "t = 0.00" in res.message


def test_full_dynamics_plant_tracks_with_mismatch():
    ref = CurveReference(min_radius_m=1.5, straight_m=3.0)
    true = R0.replace(frame_mass_kg=170.0, frame_inertia_kgm2=45.0)
    res = C.simulate(ref, R0, CTL, C.FullDynamicsPlant(R0, true, rolling_resistance=0.02))
    assert res.status == "tracked" and res.max_position_error < 0.1


def test_inner_loop_shrinks_the_eta_uncertainty():
    p = C.UncertainPlant(R0, delta_g=(1.1, 0.98, 0.98), eta_loop_gain=4.0)
    assert p.effective_g1 == pytest.approx(1.1 * 5 / 5.4)
    # derivation: nu_a = nu + k (nu - g1 nu_a)  =>  eta_dot = g1 nu_a
    k, g1, nu = 4.0, 1.1, 1.0
    nu_a = (1 + k) * nu / (1 + k * g1)
    assert g1 * nu_a == pytest.approx(p.effective_g1 * nu)


def test_hinf_gain_is_the_peak_of_the_state_space_transfer_matrix():
    """gamma against sigma_max(K (jw I - (A - BK))^{-1} B) of the matrices of (15), swept over
    frequency (a dense grid, then a fine one around its peak), for equal and per-axis gains;
    and the paper's case: kp = kd = 4 peaks at |T|^2 = 4/3, a certified limit of 14.4."""
    def swept(kp, kd):
        acl, b, k = robustness.closed_loop_matrices(kp, kd)
        def peak(ws):
            return max(np.linalg.svd(k @ np.linalg.solve(1j * w * np.eye(6) - acl, b), compute_uv=False)[0]
                       for w in ws)
        ws = np.logspace(-3, 3, 3000)
        w0 = ws[int(np.argmax([peak([w]) for w in ws]))]
        return peak(np.linspace(w0 * 0.99, w0 * 1.01, 2001))
    for p_, d_ in [(4.0, 4.0), (1.0, 3.0), (9.0, 2.0), (0.01, 50.0), ((4, 4, 9), (4, 4, 2))]:
        assert C.loop_gain_hinf(p_, d_) == pytest.approx(swept(p_, d_), rel=1e-8)
    assert C.loop_gain_hinf(4, 4) ** 2 == pytest.approx(4 / 3, rel=1e-14)
    assert C.certified_kappa_limit(4, 4, 0.06) == pytest.approx(14.4, abs=0.05)
    with pytest.raises(FieldplanError, match="positive gains"):
        C.loop_gain_hinf(0.0, 4.0)


def test_inequality_20_holds():
    rng = np.random.default_rng(8)
    b1, b2 = rng.uniform(-1.5, 1.5, (2, 500))
    eta = rng.uniform(-2, 2, 500)
    bound, actual = C.perturbation_bound(b1, b2, eta, (1.1, 0.98, 0.98), R0)
    assert np.all(actual <= bound * (1 + 1e-9))
    # the scalar part is not amplified: Delta_g = 1.05 I gives ||P - I|| = 0.05 exactly
    _, scalar = C.perturbation_bound(b1, b2, eta, (1.05, 1.05, 1.05), R0)
    np.testing.assert_allclose(scalar, 0.05, rtol=1e-6)
    assert C.nonscalar_uncertainty((1.1, 0.98, 0.98)) == pytest.approx(0.06)


@pytest.mark.parametrize("kwargs,match", [
    (dict(dt_control_s=0.0), "dt_control_s"), (dict(dt_control_s=-1.0), "dt_control_s"),
    (dict(duration_s=float("nan")), "duration_s"), (dict(x0=np.zeros(5)), "x0"),
    (dict(x0=np.zeros(11)), "twist direction"),
])
def test_bad_simulation_arguments(kwargs, match):
    ref = CurveReference(min_radius_m=1.0, straight_m=1.0)
    with pytest.raises(C.SimulationError, match=match):
        C.simulate(ref, R0, CTL, C.UncertainPlant(R0), **kwargs)


def test_nan_in_reference_is_named():
    class Bad(C.Reference):
        duration_s = 1.0

        def xi_at(self, t):
            n = np.size(t)
            return np.zeros((n, 3)), np.tile([1.0, np.nan, 0.0], (n, 1)), np.zeros((n, 3))

    with pytest.raises(C.SimulationError, match="xi_dot: expected finite"):
        C.simulate(Bad(), R0, CTL, C.UncertainPlant(R0))


def test_bad_gains_and_plant():
    with pytest.raises(C.ControllerError, match="kp"):
        C.FeedbackLinearizingController(R0, C.ControllerSpec(kp=(1, 2)))
    with pytest.raises(C.ControllerError, match="kd"):
        C.FeedbackLinearizingController(R0, C.ControllerSpec(kd=-1.0))
    with pytest.raises(C.PlantError, match="delta_g"):
        C.UncertainPlant(R0, delta_g=(1, 1))


def test_paper_manoeuvre_facts_that_hold():
    """The sharp curve of Figures 2-4 (ICR 5 cm from the line through wheels 1 and 2): the
    nominal model tracks within 5 cm, the 2 % case tracks, and the curve widened to 1.2 m tracks
    under the 10 % case with kappa below the certified limit. (That the 10 % case loses
    stability, the paper's Figure 3, is not reproduced: see the README.)"""
    sharp = CurveReference(min_radius_m=0.55)
    wide = CurveReference(min_radius_m=1.2)
    nominal = C.simulate(sharp, R0, CTL, C.UncertainPlant(R0, saturate=False))
    assert nominal.status == "tracked" and nominal.max_position_error < 0.05
    assert nominal.max_kappa > 50 * C.certified_kappa_limit()
    two = C.simulate(sharp, R0, CTL, C.UncertainPlant(R0, delta_g=(1.02, 0.98, 0.98), saturate=False))
    assert two.status == "tracked"
    widened = C.simulate(wide, R0, CTL, C.UncertainPlant(R0, delta_g=(1.1, 0.98, 0.98)))
    assert widened.status == "tracked" and widened.max_kappa < C.certified_kappa_limit()


def test_grouped_references_equal_separate_runs():
    refs = [CurveReference(min_radius_m=0.8, straight_m=2.0), CurveReference(min_radius_m=1.5, straight_m=3.0)]
    g = np.array([[1.0, 1.0, 1.0], [1.1, 0.98, 0.98], [0.9, 1.02, 0.99], [1.05, 1.0, 1.01]])
    groups = np.array([0, 1, 1, 0])
    both = C.simulate_batch(refs, R0, CTL, C.UncertainPlant(R0, delta_g=g), groups=groups)
    for k, ref in enumerate(refs):
        sel = groups == k
        alone = C.simulate_batch(ref, R0, CTL, C.UncertainPlant(R0, delta_g=g[sel]))
        np.testing.assert_array_equal(both.max_position_error[sel], alone.max_position_error)
        np.testing.assert_allclose(both.rms_position_error[sel], alone.rms_position_error, rtol=1e-12)
        assert list(both.status[sel]) == list(alone.status)


def spin_angles(robot):
    """Wheel angles of a turn on the spot: each wheel normal to its radius from the centre."""
    xy = robot.wheel_xy
    return np.pi / 2 - np.mod(np.pi / 2 - np.arctan2(xy[:, 0], -xy[:, 1]), np.pi)


def test_at_rest_the_wheels_turn_to_a_spinning_reference_or_the_given_angles():
    straight = paper([[0.0, 0.0, 0.3, 0.0, 0.0, 0.0]])
    target = spin_angles(R0)[:2]
    # a reference turning on the spot: no translation, but not at rest
    spin = (np.array([0.0, 0.0, 0.3]), np.array([0.0, 0.0, 0.8]), np.zeros(3))
    cmd = CTL.step(0.0, straight, spin)
    assert cmd.status[0] == LOW_SPEED
    np.testing.assert_allclose(cmd.zeta[0], CTL.spec.steer_gain * target, rtol=1e-9)
    # at rest the sample's wheel angles say where to steer; nan means none given
    rest = (np.array([0.0, 0.0, 0.3]), np.zeros(3), np.zeros(3))
    hint = np.array([0.4, -0.2, np.nan, np.nan])
    cmd = CTL.step(0.0, straight, rest + (hint,))
    np.testing.assert_allclose(cmd.zeta[0], CTL.spec.steer_gain * hint[:2], rtol=1e-9)
    assert np.array_equal(CTL.step(0.0, straight, rest + (np.full(4, np.nan),)).zeta, CTL.step(0.0, straight, rest).zeta)
    with pytest.raises(C.ControllerError, match="wheel angles"):
        CTL.step(0.0, straight, rest + (np.zeros(3),))


class CallOnly(C.Reference):
    """The same reference sampled one time after another (its ``__call__``), not all at once."""

    def __init__(self, ref):
        self.ref = ref

    @property
    def duration_s(self):
        return self.ref.duration_s

    def xi_at(self, t):
        rows = [self.ref(ti) for ti in np.atleast_1d(t)]
        return tuple(np.stack([r[j] for r in rows]) for j in range(3))


def test_vectorized_reference_sampling_and_chunks_change_nothing(monkeypatch):
    """xi_at gives the same numbers as calling the reference at each time, and the batch gives
    the same runs whatever the chunk of reference samples and of compiled steps."""
    S = closed_loop_module
    refs = [CurveReference(min_radius_m=0.8, straight_m=2.0), CurveReference(min_radius_m=0.52, straight_m=4.0)]
    # xi_at's derivatives are the central differences of its values
    t, h = np.linspace(0.5, refs[1].duration_s - 0.5, 57), 1e-5
    xi, xid, xidd = refs[1].xi_at(t)
    np.testing.assert_allclose((refs[1].xi_at(t + h)[0] - refs[1].xi_at(t - h)[0]) / (2 * h), xid, atol=1e-5)
    np.testing.assert_allclose((refs[1].xi_at(t + h)[1] - refs[1].xi_at(t - h)[1]) / (2 * h), xidd, atol=1e-4)
    g = np.array([[1.0, 1.0, 1.0], [1.1, 0.98, 0.98], [0.6, 1.2, 0.8], [1.05, 1.0, 1.01]])
    groups = np.array([0, 1, 1, 0])
    plain = C.simulate_batch([CallOnly(r) for r in refs], R0, CTL, C.UncertainPlant(R0, delta_g=g, saturate=False),
                             groups=groups, divergence_threshold_m=0.3)
    monkeypatch.setattr(S, "_CHUNK", 37)
    monkeypatch.setattr(S, "RUN_STEPS_PER_CALL", 50)
    dropped = C.simulate_batch(refs, R0, CTL, C.UncertainPlant(R0, delta_g=g, saturate=False), groups=groups,
                               divergence_threshold_m=0.3)
    assert "diverged" in list(plain.status) and "tracked" in list(plain.status)
    assert list(plain.status) == list(dropped.status)
    np.testing.assert_allclose(dropped.max_position_error, plain.max_position_error, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(dropped.rms_position_error, plain.rms_position_error, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(dropped.diverged_at, plain.diverged_at, equal_nan=True)
    np.testing.assert_allclose(dropped.clipped_fraction, plain.clipped_fraction)


def test_a_state_is_its_twist_whatever_the_length_of_its_direction():
    """x0 = (speed, direction) and (speed / 2, 2 direction) are one motion: the same run; a
    zero direction is no motion at all and is refused by the law too."""
    ref = CurveReference(min_radius_m=1.0, straight_m=1.0)
    x0 = initial_state(ref, R0)
    x1 = x0.copy()
    x1[3] /= 2.0
    x1[4:7] *= 2.0
    a = C.simulate(ref, R0, CTL, C.UncertainPlant(R0), x0=x0)
    b = C.simulate(ref, R0, CTL, C.UncertainPlant(R0), x0=x1)
    np.testing.assert_allclose(a.pose, b.pose, rtol=0, atol=1e-12)
    with pytest.raises(C.ControllerError, match="twist direction"):
        CTL.step(0.0, np.zeros(11), (np.zeros(3), np.zeros(3), np.zeros(3)))
