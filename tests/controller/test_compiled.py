"""The compiled closed loop against the array path it re-implements."""


import numpy as np
import pytest

import controller as C
from controller.layouts import Cmd, RobotPack
import controller.closed_loop as closed_loop_module
from controller import RobotParams
from controller import _compiled as K
from controller.references import CurveReference

R0 = RobotParams.default()
CTL = C.FeedbackLinearizingController(R0)


def random_states(rng, n):
    """States (n, 6) and reference samples around them: moving, slow, at rest, near 90-degree
    wheels (ill-conditioned) and exactly singular."""
    st = np.column_stack([rng.normal(0, 1, n), rng.normal(0, 1, n), rng.uniform(-7, 7, n),
                          rng.normal(0, 1.0, n), rng.uniform(-1.6, 1.6, n), rng.uniform(-1.6, 1.6, n)])
    st[: n // 8, 3] *= 0.05                                    # slow: below the engagement speed
    st[n // 8: n // 4, 4] = np.pi / 2                          # wheel 1 at 90 degrees: singular
    xi = st[:, :3] + rng.normal(0, 0.05, (n, 3))
    xid = rng.normal(0, 0.8, (n, 3))
    xidd = rng.normal(0, 0.5, (n, 3))
    xid[n // 4: n // 3] = 0.0                                  # reference at rest
    xid[n // 3: 3 * n // 8, :2] = 0.0                          # a turn on the spot
    steer = np.full((n, 2), np.nan)
    steer[n // 4: n // 3: 2] = rng.uniform(-1.5, 1.5, (len(range(n // 4, n // 3, 2)), 2))
    return st, (xi, xid, xidd, steer)


def compiled_commands(st, sample):
    rp, cp = K.pack_robot(R0), K.pack_controller(CTL)
    w, mat, out = np.empty(K.W_SIZE), np.empty((3, 3)), np.empty((len(st), Cmd.SIZE))
    x = np.zeros(8)
    for i in range(len(st)):
        x[:6] = st[i]
        K._command(x, *(a[i].copy() for a in sample), rp, cp, w, mat, out[i])
    return out


def test_compiled_law_equals_the_controller_step():
    st, sample = random_states(np.random.default_rng(3), 400)
    ref = CTL.step(0.0, st, sample)
    out = compiled_commands(st, sample)
    np.testing.assert_array_equal(out[:, Cmd.STATUS], ref.status)
    assert {0, 1, 2} <= set(ref.status.tolist())               # tracking, singular, low speed all met
    fin = np.isfinite(ref.kappa)
    np.testing.assert_allclose(out[fin, Cmd.KAPPA], ref.kappa[fin], rtol=1e-9)
    assert np.all(np.isinf(out[~fin, Cmd.KAPPA]))
    # the solve loses digits in proportion to kappa, as any solver does
    scale = 1e-12 * np.maximum(1.0, np.where(fin, ref.kappa, 1.0))[:, None]
    for got, want in ((out[:, Cmd.NU:Cmd.NU + 1], ref.nu[:, None]), (out[:, Cmd.ZETA:Cmd.ZETA + 2], ref.zeta),
                      (out[:, Cmd.RATES:Cmd.RATES + 4], ref.steering_rates),
                      (out[:, Cmd.TORQUES:Cmd.TORQUES + 4], ref.wheel_torques)):
        np.testing.assert_array_less(np.abs(got - want), scale * (1.0 + np.abs(want)))
    for k, flag in enumerate((ref.steering_rate_clipped, ref.torque_clipped, ref.wheel_speed_clipped)):
        np.testing.assert_array_equal(out[:, Cmd.CLIPPED + k].astype(bool), flag)


def test_packs_follow_their_named_layouts():
    rp, cp = K.pack_robot(R0), K.pack_controller(CTL)
    assert rp.shape == (RobotPack.SIZE,) and rp[RobotPack.H] == 0.5 * R0.wheelbase_m
    assert rp[RobotPack.G] == 0.5 * R0.track_m and rp[RobotPack.RATE] == R0.max_steering_rate_rad_s
    np.testing.assert_array_equal(rp[RobotPack.XY:RobotPack.XY + 8].reshape(4, 2), R0.wheel_xy)
    np.testing.assert_array_equal(rp[RobotPack.M:RobotPack.M + 9].reshape(3, 3), C.inertia_matrix(R0))
    np.testing.assert_array_equal(cp[:6], list(CTL.kp) + list(CTL.kd))


def test_compiled_kappa_matches_an_svd():
    rng = np.random.default_rng(5)
    b1, b2, eta = rng.uniform(-1.57, 1.57, 300), rng.uniform(-1.57, 1.57, 300), rng.normal(0, 2, 300)
    rp = K.pack_robot(R0)
    got = np.array([K._kappa(np.cos(a), np.sin(a), np.cos(b), np.sin(b), e, rp) for a, b, e in zip(b1, b2, eta)])
    s = np.linalg.svd(C.decoupling_matrix(np.zeros(300), b1, b2, eta, R0), compute_uv=False)
    np.testing.assert_allclose(got, s[:, 0] / s[:, 2], rtol=1e-7)
    assert K._kappa(1.0, 0.0, 1.0, 0.0, 0.0, rp) == np.inf                 # eta = 0
    assert K._kappa(0.0, 1.0, 1.0, 0.0, -1.0, rp) == np.inf                # wheel 1 at 90 degrees


PLANTS = {
    "saturated": lambda m, rng: C.UncertainPlant(R0, delta_g=draw_g(m, rng)),
    "unlimited": lambda m, rng: C.UncertainPlant(R0, delta_g=draw_g(m, rng), saturate=False),
    "lag, drift, inner loop": lambda m, rng: C.UncertainPlant(
        R0, delta_g=draw_g(m, rng), delta_f=rng.uniform(-0.3, 0.3, m),
        servo_time_constant_s=rng.uniform(0.02, 0.08, m), eta_loop_gain=2.0),
    "full dynamics": lambda m, rng: C.FullDynamicsPlant(
        R0, R0.replace(frame_mass_kg=1.2 * R0.frame_mass_kg), rolling_resistance=0.05,
        mass_scale=rng.uniform(0.9, 1.1, m)),
}


def draw_g(m, rng, eta=0.1, steer=0.02):
    return np.column_stack([rng.uniform(1 - eta, 1 + eta, m), rng.uniform(1 - steer, 1 + steer, (m, 2))])


def assert_same_runs(a, b):
    assert list(a.status) == list(b.status)
    ok = a.status == "tracked"
    np.testing.assert_allclose(b.max_position_error[ok], a.max_position_error[ok], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(b.rms_position_error[ok], a.rms_position_error[ok], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(b.max_kappa[ok], a.max_kappa[ok], rtol=1e-9)
    np.testing.assert_allclose(b.clipped_fraction[ok], a.clipped_fraction[ok], atol=1e-12)


@pytest.mark.parametrize("name", list(PLANTS))
def test_compiled_loop_equals_the_array_loop(name):
    refs = [CurveReference(min_radius_m=0.8, straight_m=2.0), CurveReference(min_radius_m=1.5, straight_m=1.0)]
    m = 10
    plant = PLANTS[name](m, np.random.default_rng(11))
    groups = np.arange(m) % 2
    a = C.simulate_batch(refs, R0, CTL, plant, groups=groups, engine="numpy")
    b = C.simulate_batch(refs, R0, CTL, plant, groups=groups, engine="compiled")
    assert np.all(a.status == "tracked")
    assert_same_runs(a, b)
    if name == "saturated":
        assert np.any(a.clipped_fraction > 0)                  # the limits were exercised


def test_compiled_loop_diverges_where_the_arrays_do():
    ref = CurveReference(min_radius_m=0.52, straight_m=2.0)
    g = np.array([[1.0, 1.0, 1.0], [1.1, 0.98, 0.98], [0.6, 1.2, 0.8], [1.05, 1.0, 1.01]])
    plant = C.UncertainPlant(R0, delta_g=g, saturate=False)
    a = C.simulate_batch(ref, R0, CTL, plant, engine="numpy", divergence_threshold_m=0.3)
    b = C.simulate_batch(ref, R0, CTL, plant, engine="compiled", divergence_threshold_m=0.3)
    assert "diverged" in list(a.status) and "tracked" in list(a.status)
    assert_same_runs(a, b)
    np.testing.assert_allclose(b.diverged_at, a.diverged_at, equal_nan=True)
    # a run that starts 2 m off diverges at once, in both
    x0 = np.array([2.0, 0.0, 0.0, -0.8, 0.0, 0.0, 0.0, 0.0])
    c = C.simulate_batch(ref, R0, CTL, C.UncertainPlant(R0), x0=x0, engine="compiled")
    assert c.status[0] == "diverged" and c.diverged_at[0] == 0.0


def test_engine_and_runs_are_checked():
    ref = CurveReference(min_radius_m=1.0)
    with pytest.raises(C.SimulationError, match="parameters for 4 runs"):
        C.simulate_batch(ref, R0, CTL, C.UncertainPlant(R0, delta_g=np.ones((4, 3))), runs=3)
    with pytest.raises(C.SimulationError, match="engine"):
        C.simulate_batch(ref, R0, CTL, C.UncertainPlant(R0), engine="fast")
    with pytest.raises(C.SimulationError, match="compiled"):
        C.simulate_batch(ref, R0, CTL, C.UncertainPlant(R0, delta_g=np.ones((2, 3))), engine="compiled", record=True)


@pytest.mark.parametrize("case", ["tracked", "diverged", "lag blow-up", "full dynamics"])
def test_compiled_time_series_equal_the_array_loop(case, monkeypatch):
    ref = CurveReference(min_radius_m=0.8, straight_m=2.0)
    plant, kw = C.UncertainPlant(R0, delta_g=(1.1, 0.98, 0.98)), {}
    if case == "diverged":
        plant, kw = C.UncertainPlant(R0, delta_g=(0.6, 1.2, 0.8), saturate=False), dict(divergence_threshold_m=0.05)
    elif case == "lag blow-up":                    # a servo 100x faster than the control period
        plant = C.UncertainPlant(R0, servo_time_constant_s=1e-4, saturate=False)
    elif case == "full dynamics":
        plant = C.FullDynamicsPlant(R0, R0.replace(frame_mass_kg=180.0), rolling_resistance=0.03)
    a = C.simulate(ref, R0, CTL, plant, engine="numpy", **kw)
    b = C.simulate(ref, R0, CTL, plant, engine="compiled", **kw)
    assert (a.status, a.message) == (b.status, b.message)
    assert a.status == ("tracked" if case in ("tracked", "full dynamics") else "diverged")
    assert len(a.t) == len(b.t) and np.array_equal(a.t, b.t)
    if case == "lag blow-up":
        # the state goes non-finite after step 47: the arrays record its frozen state once more
        # at step 48, also when that step starts a new chunk of reference samples
        assert a.t[-1] == pytest.approx(0.48) and np.isfinite(a.pose).all()
        monkeypatch.setattr(closed_loop_module, "_CHUNK", 48)
        c = C.simulate(ref, R0, CTL, plant, engine="compiled")
        assert (c.status, c.message, len(c.t)) == (a.status, a.message, len(a.t))
    else:                                          # a blow-up differs in rounding only
        np.testing.assert_array_equal(a.command_status, b.command_status)
        for name in ("pose", "error", "beta", "eta", "kappa", "nu", "zeta", "steering_rates", "wheel_torques"):
            np.testing.assert_allclose(getattr(b, name), getattr(a, name), rtol=1e-7, atol=1e-9, err_msg=name)
        np.testing.assert_array_equal(a.clipped, b.clipped)
