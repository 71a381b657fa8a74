"""The compiled law, plants and closed loop (fieldplan.controller.kernels) against array oracles that
assemble the same equations another way (tests/controller/array_reference.py), against the
law's defining property, and against exact solutions."""

import math

import numpy as np
import pytest

from fieldplan import controller as C
import fieldplan.controller.closed_loop as closed_loop_module
from fieldplan.controller import RobotParams
from fieldplan.controller import kappa_kernels as K
from fieldplan.controller.control import pack_controller
from fieldplan.controller.dynamics import pack_robot
from fieldplan.controller.layouts import TRACKING, RobotPack
from fieldplan.controller.references import CurveReference
from fieldplan import angles

from . import array_reference as A

R0 = RobotParams.default()
CTL = C.FeedbackLinearizingController(R0)


def random_states(rng, n):
    """Chart-free states (n, 11) and reference samples around them: moving, slow, at rest, near
    90-degree wheels (ill-conditioned) and exactly singular, drawn in the paper's chart."""
    st = np.column_stack([rng.normal(0, 1, n), rng.normal(0, 1, n), rng.uniform(-7, 7, n),
                          rng.normal(0, 1.0, n), rng.uniform(-1.6, 1.6, n), rng.uniform(-1.6, 1.6, n)])
    st[: n // 8, 3] *= 0.05                                    # slow: below the engagement speed
    st[n // 8: n // 4, 4] = np.pi / 2                          # wheel 1 at 90 degrees: singular
    xi = st[:, :3] + rng.normal(0, 0.05, (n, 3))
    xid = rng.normal(0, 0.8, (n, 3))
    xidd = rng.normal(0, 0.5, (n, 3))
    xid[n // 4: n // 3] = 0.0                                  # reference at rest
    xid[n // 3: 3 * n // 8, :2] = 0.0                          # a turn on the spot
    steer = np.full((n, 4), np.nan)
    rows = range(n // 4, n // 3, 2)
    steer[n // 4: n // 3: 2] = C.wheel_angles(*rng.uniform(-1.5, 1.5, (2, len(rows))), R0)
    return C.state_from_steering(st[:, :3], st[:, 3], st[:, 4], st[:, 5], R0), (xi, xid, xidd, steer)


def test_compiled_law_equals_the_array_law():
    st, sample = random_states(np.random.default_rng(3), 400)
    got = CTL.step(0.0, st, sample)
    ref = A.law(CTL, st, *sample)
    np.testing.assert_array_equal(got.status, ref["status"])
    assert {0, 1, 2} <= set(ref["status"].tolist())               # tracking, singular, low speed all met
    fin = np.isfinite(ref["kappa"])
    # kappa is known to eps * kappa: at float(pi/2) (cos 6e-17) it is of order 1e16 either way
    moderate = ref["kappa"] < 1e10
    np.testing.assert_allclose(got.kappa[moderate], ref["kappa"][moderate], rtol=1e-9)
    assert np.all(got.kappa[fin & ~moderate] > 1e12)
    assert np.all(np.isinf(got.kappa[~fin]))
    # the solve loses digits in proportion to kappa, as any solver does
    scale = 1e-12 * np.maximum(1.0, np.where(fin, ref["kappa"], 1.0))[:, None]
    # where the paper's chart has no Sigma (the ICR at wheel 1 or 2 or on their line), the other
    # wheels' rates are not defined in it: such states are compared by status and kappa only
    eta, beta = C.paper_chart(st, R0)
    chart = np.linalg.norm(C.sigma(beta[:, 0], beta[:, 1], R0), axis=-1) > 1e-6
    assert chart.sum() > 300
    for name in ("nu", "zeta", "steering_rates", "wheel_torques", "wheel_speeds", "h1", "phi1", "drive_gain"):
        g, w = np.atleast_1d(getattr(got, name)), np.atleast_1d(ref[name])
        g, w = g.reshape(len(st), -1)[chart], w.reshape(len(st), -1)[chart]
        np.testing.assert_array_less(np.abs(g - w), scale[chart] * (1.0 + np.abs(w)), err_msg=name)
    # a limit flag is the reference's where the values are known to 1e-9 (kappa moderate); where
    # kappa is of order 1e16 a value near its limit may fall either side of it, and the flag
    # must then be that of the law's own value
    for name in ("steering_rate_clipped", "torque_clipped", "wheel_speed_clipped"):
        np.testing.assert_array_equal(getattr(got, name)[moderate], ref[name][moderate], err_msg=name)
    limits = {"torque_clipped": (got.wheel_torques, R0.max_drive_torque_nm),
              "wheel_speed_clipped": (got.wheel_speeds, R0.max_wheel_speed_rad_s)}
    for name, (value, limit) in limits.items():
        own = np.abs(np.asarray(value).reshape(len(st), -1)).max(axis=1) > limit
        np.testing.assert_array_equal(got_flag := np.asarray(getattr(got, name)), own, err_msg=name)
        assert got_flag.sum() > 0 or name == "wheel_speed_clipped"


def test_law_gives_the_linear_error_dynamics():
    """Where the law tracks, delta(chi) [nu, zeta] - alpha(chi) (15) is the commanded
    xi_ddot = xi_ref_ddot + Kd e_dot + Kp e: the feedback linearization itself."""
    st, (xi, xid, xidd, steer) = random_states(np.random.default_rng(8), 400)
    cmd = CTL.step(0.0, st, (xi, xid, xidd))
    ok = cmd.status == TRACKING
    assert ok.sum() > 100
    eta, beta = C.paper_chart(st[ok], R0)
    th, b1, b2 = st[ok, 2], beta[:, 0], beta[:, 1]
    delta = C.decoupling_matrix(th, b1, b2, eta, R0)
    u = np.column_stack([cmd.nu[ok], cmd.zeta[ok]])
    xi_ddot = np.einsum("mij,mj->mi", delta, u) - C.drift(th, b1, b2, eta, R0)
    vel = delta[:, :, 0] * eta[:, None]
    e = xi[ok] - st[ok, :3]
    e[:, 2] = (e[:, 2] + np.pi) % (2 * np.pi) - np.pi
    want = xidd[ok] + np.array(CTL.spec.kd) * (xid[ok] - vel) + np.array(CTL.spec.kp) * e
    kap = cmd.kappa[ok][:, None]
    np.testing.assert_array_less(np.abs(xi_ddot - want), 1e-11 * kap * (1 + np.abs(want)))


def test_packs_follow_their_named_layouts():
    rp, cp = pack_robot(R0), pack_controller(CTL)
    assert rp.shape == (RobotPack.SIZE,) and rp[RobotPack.H] == 0.5 * R0.wheelbase_m
    assert rp[RobotPack.G] == 0.5 * R0.track_m and rp[RobotPack.RATE] == R0.max_steering_rate_rad_s
    np.testing.assert_array_equal(rp[RobotPack.XY:RobotPack.XY + 8].reshape(4, 2), R0.wheel_xy)
    np.testing.assert_array_equal(rp[RobotPack.M:RobotPack.M + 9].reshape(3, 3), C.inertia_matrix(R0))
    np.testing.assert_array_equal(cp[:6], list(CTL.spec.kp) + list(CTL.spec.kd))


def test_compiled_kappa_matches_an_svd():
    rng = np.random.default_rng(5)
    b1, b2, eta = rng.uniform(-1.57, 1.57, 300), rng.uniform(-1.57, 1.57, 300), rng.normal(0, 2, 300)
    rp = pack_robot(R0)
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
        steering_lag_s=rng.uniform(0.02, 0.08, m), eta_loop_gain=2.0),
    "full dynamics": lambda m, rng: C.FullDynamicsPlant(
        R0, R0.replace(frame_mass_kg=1.2 * R0.frame_mass_kg), rolling_resistance=0.05,
        mass_scale=rng.uniform(0.9, 1.1, m)),
}


def draw_g(m, rng, eta=0.1, steer=0.02):
    return np.column_stack([rng.uniform(1 - eta, 1 + eta, m), rng.uniform(1 - steer, 1 + steer, (m, 2))])


def assert_same_runs(a, b):
    """a: the oracle's dict, b: a BatchResult."""
    assert list(a["status"]) == list(b.status)
    ok = a["status"] == "tracked"
    np.testing.assert_allclose(b.max_position_error[ok], a["max_position_error"][ok], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(b.rms_position_error[ok], a["rms_position_error"][ok], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(b.max_kappa[ok], a["max_kappa"][ok], rtol=1e-9)
    np.testing.assert_allclose(b.clipped_fraction[ok], a["clipped_fraction"][ok], atol=1e-12)


@pytest.mark.parametrize("name", list(PLANTS))
def test_compiled_loop_equals_the_array_loop(name):
    refs = [CurveReference(min_radius_m=0.8, straight_m=2.0), CurveReference(min_radius_m=1.5, straight_m=1.0)]
    m = 10
    plant = PLANTS[name](m, np.random.default_rng(11))
    groups = np.arange(m) % 2
    a = A.simulate_batch(refs, R0, CTL, plant, groups)
    b = C.simulate_batch(refs, R0, CTL, plant, groups=groups)
    assert np.all(a["status"] == "tracked")
    assert_same_runs(a, b)
    if name == "saturated":
        assert np.any(a["clipped_fraction"] > 0)                  # the limits were exercised


def test_compiled_loop_diverges_where_the_arrays_do():
    ref = CurveReference(min_radius_m=0.52, straight_m=2.0)
    g = np.array([[1.0, 1.0, 1.0], [1.1, 0.98, 0.98], [0.6, 1.2, 0.8], [1.05, 1.0, 1.01]])
    plant = C.UncertainPlant(R0, delta_g=g, saturate=False)
    a = A.simulate_batch([ref], R0, CTL, plant, np.zeros(4, int), divergence_threshold_m=0.3)
    b = C.simulate_batch(ref, R0, CTL, plant, divergence_threshold_m=0.3)
    assert "diverged" in list(a["status"]) and "tracked" in list(a["status"])
    assert_same_runs(a, b)
    np.testing.assert_allclose(b.diverged_at, a["diverged_at"], equal_nan=True)
    # a run that starts 2 m off diverges at once
    x0 = C.state_from_twist([2.0, 0.0, 0.0], [0.8 * R0.wheelbase_m, 0.0, 0.0], R0)
    c = C.simulate_batch(ref, R0, CTL, C.UncertainPlant(R0), x0=x0)
    assert c.status[0] == "diverged" and c.diverged_at[0] == 0.0


def test_plant_and_runs_are_checked():
    ref = CurveReference(min_radius_m=1.0)
    with pytest.raises(C.SimulationError, match="parameters for 4 runs"):
        C.simulate_batch(ref, R0, CTL, C.UncertainPlant(R0, delta_g=np.ones((4, 3))), runs=3)
    with pytest.raises(C.SimulationError, match="UncertainPlant, a FullDynamicsPlant or a MujocoPlant"):
        C.simulate_batch(ref, R0, CTL, object())
    with pytest.raises(C.PlantError, match="state"):
        C.UncertainPlant(R0).derivative(np.zeros((3, 8)), np.zeros((3, 8)))


SERIES = ("pose", "error", "eta", "kappa", "nu", "zeta", "steering_rates", "wheel_torques")


@pytest.mark.parametrize("case", ["tracked", "diverged", "lag blow-up", "full dynamics"])
def test_compiled_time_series_equal_the_array_loop(case, monkeypatch):
    ref = CurveReference(min_radius_m=0.8, straight_m=2.0)
    plant, kw = C.UncertainPlant(R0, delta_g=(1.1, 0.98, 0.98)), {}
    if case == "diverged":
        plant, kw = C.UncertainPlant(R0, delta_g=(0.6, 1.2, 0.8), saturate=False), dict(divergence_threshold_m=0.05)
    elif case == "lag blow-up":                    # a servo 100x faster than the control period
        plant = C.UncertainPlant(R0, steering_lag_s=1e-4, saturate=False)
    elif case == "full dynamics":
        plant = C.FullDynamicsPlant(R0, R0.replace(frame_mass_kg=180.0), rolling_resistance=0.03)
    a = A.simulate_batch([ref], R0, CTL, plant, np.zeros(1, int), **kw)
    b = C.simulate(ref, R0, CTL, plant, **kw)
    assert a["status"][0] == b.status
    assert b.status == ("tracked" if case in ("tracked", "full dynamics") else "diverged")
    sa = {k: v[0] for k, v in a["series"].items()}
    assert len(sa["pose"]) == len(b.t)
    np.testing.assert_allclose(b.t, np.arange(len(b.t)) * 0.01, atol=1e-12)
    if case == "lag blow-up":
        # the state goes non-finite after step n - 1: its frozen state is recorded once more at
        # step n, also when that step starts a new chunk of reference samples
        n = len(b.t) - 1
        assert 0 < n < 100 and b.message == f"diverged at t = {b.t[-1]:.2f} s" and np.isfinite(b.pose).all()
        monkeypatch.setattr(closed_loop_module, "_CHUNK", n)
        c = C.simulate(ref, R0, CTL, plant)
        assert (c.status, c.message, len(c.t)) == (b.status, b.message, len(b.t))
    else:                                          # a blow-up differs in rounding only
        np.testing.assert_array_equal(b.command_status, sa["command_status"])
        for name in SERIES:
            np.testing.assert_allclose(getattr(b, name), sa[name], rtol=1e-7, atol=1e-9, err_msg=name)
        np.testing.assert_array_equal(b.clipped, sa["clipped"])


def test_time_series_of_several_runs_and_references():
    """record=True keeps every run's series, also with several references: each run's rows are
    the oracle's up to its end and nan after it."""
    refs = [CurveReference(min_radius_m=0.8, straight_m=2.0), CurveReference(min_radius_m=0.52, straight_m=1.0)]
    g = np.array([[1.0, 1.0, 1.0], [1.1, 0.98, 0.98], [0.6, 1.2, 0.8]])
    plant = C.UncertainPlant(R0, delta_g=g, saturate=False)
    groups = np.array([0, 1, 1])
    a = A.simulate_batch(refs, R0, CTL, plant, groups, divergence_threshold_m=0.3)
    b = C.simulate_batch(refs, R0, CTL, plant, groups=groups, divergence_threshold_m=0.3, record=True)
    assert_same_runs(a, b)
    ends = np.round(np.array([r.duration_s for r in refs]) / 0.01).astype(int)[groups] + 1
    for r in range(3):
        n = ends[r] if b.status[r] == "tracked" else int(round(b.diverged_at[r] / 0.01)) + 1
        rows = b.series["command_status"][r]
        assert np.all(rows[:n] >= 0) and np.all(rows[n:] == -1)
        np.testing.assert_allclose(b.series["pose"][r, :n], a["series"]["pose"][r, :n], rtol=1e-7, atol=1e-9)
        assert np.all(np.isnan(b.series["pose"][r, n:]))


@pytest.mark.parametrize("name", list(PLANTS))
def test_plant_inputs_derivative_and_step_equal_the_arrays(name):
    rng = np.random.default_rng(4)
    m = 50
    plant = PLANTS[name](m, rng)
    st, (xi, xid, xidd, steer) = random_states(rng, m)
    st[:, 7:11] = rng.normal(0, 0.3, (m, 4))
    beta = C.paper_chart(st, R0)[1]
    ok = np.isfinite(CTL.step(0.0, st, (xi, xid, xidd)).kappa) & (np.abs(beta[:, :2]) < 1.4).all(1)
    st, xi, xid, xidd = st[ok], xi[ok], xid[ok], xidd[ok]
    plant = plant.select(np.flatnonzero(ok)) if plant.runs > 1 else plant
    cmd = CTL.step(0.0, st, (xi, xid, xidd))
    u = plant.inputs(st, cmd)
    held = A.inputs(plant, {k: getattr(cmd, k) for k in cmd.__dataclass_fields__})
    kind_u = u[:, 0] if isinstance(plant, C.UncertainPlant) else u[:, 3:7]
    np.testing.assert_allclose(kind_u, held[0], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(u[:, 1:3], held[1], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(plant.chart(st, u), A.chart(st, R0), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(plant.derivative(st, u), A.derivative(plant, A.chart(st, R0), held), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(plant.step(st, u, 0.01, substeps=2),
                               A.rk4(plant, A.rk4(plant, st, held, 0.005), held, 0.005), rtol=1e-9, atol=1e-9)


def test_rk4_converges_at_fourth_order_to_the_exact_motion():
    """A straight run with eta_dot = Delta_f eta (nu = 0, wheels fixed): eta(t) = eta0 exp(f t)
    and x(t) = x0 - L eta0 (exp(f t) - 1) / f; the speed is L |eta| (Sigma = (-L, 0, 0)).
    Classical RK4 multiplies it by the Taylor polynomial 1 + z + z^2/2 + z^3/6 + z^4/24
    (z = f h) each step, and halving the step divides the error by 2^4."""
    f, eta0, t = -0.7, -0.5, 2.0
    plant = C.UncertainPlant(R0, delta_f=f)
    x0 = C.state_from_steering([[0.0, 0.0, 0.0]], eta0, 0.0, 0.0, R0)
    s0, v0 = x0[0, 3], x0[0, 3] * x0[0, 4]
    assert v0 == pytest.approx(-R0.wheelbase_m * eta0)
    exact_x = v0 * (math.exp(f * t) - 1.0) / f
    exact_s = s0 * math.exp(f * t)
    errors = []
    for n in (10, 20, 40, 80):
        x = plant.step(x0, np.zeros((1, 8)), t, substeps=n)[0]
        z = f * t / n
        assert x[3] == pytest.approx(s0 * (1 + z + z ** 2 / 2 + z ** 3 / 6 + z ** 4 / 24) ** n, rel=1e-13)
        errors.append(abs(x[0] - exact_x) + abs(x[3] - exact_s))
        assert x[1] == 0.0 and x[2] == 0.0
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    np.testing.assert_allclose(ratios, 16.0, rtol=0.08)


def test_compiled_angle_wraps_are_numpy_s():
    """The kernels compile fieldplan.angles' own functions; numba's remainder must be numpy's,
    at the ends of the ranges and at the signed zeros too."""
    from numba import njit
    pi = math.pi
    xs = np.array([0.0, -0.0, pi, -pi, pi / 2, -pi / 2, 3 * pi, -3 * pi, 1e-300, -1e-300, 7.5, -7.5,
                   2 * pi, -2 * pi, 1e6 + 0.3, -1e6 - 0.3, np.nextafter(pi, 4), np.nextafter(-pi, -4)])
    for fn in (angles.wrap_mpi_pi, angles.wrap_mpi_pi_upper, angles.wrap_mpi2_pi2_upper):
        compiled = njit(fn)
        got = np.array([compiled(x) for x in xs])
        want = fn(xs)
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(np.signbit(got), np.signbit(want))


def test_cos_third_acos_is_its_chebyshev_interpolant():
    """The coefficients are the degree-18 Chebyshev interpolant of cos(2 acos(y) / 3) on [0, 1]
    (re-derived here with numpy), and the kernel gives cos(acos(a) / 3) on [-1, 1]."""
    want = np.polynomial.chebyshev.chebinterpolate(lambda u: np.cos(2 / 3 * np.arccos((u + 1) / 2)), 18)
    np.testing.assert_allclose(K._COS_THIRD_ACOS, want, rtol=0, atol=1e-15)
    a = np.concatenate([np.linspace(-1, 1, 2001), [-1.0, 1.0, -1 + 1e-12, 1 - 1e-12]])
    got = np.array([K._cos_third_acos(x) for x in a])
    np.testing.assert_allclose(got, np.cos(np.arccos(a) / 3), rtol=0, atol=5e-15)


def test_cos_sin_mod_pi_is_cos_sin_up_to_a_common_sign():
    b = np.concatenate([np.linspace(-20, 20, 4001), [0.0, np.pi / 2, -np.pi / 2, np.pi, 1e3 + 0.1]])
    got = np.array([K._cos_sin_mod_pi(x) for x in b])
    sign = np.where(np.abs(np.cos(b)) > 0.5, np.sign(got[:, 0] * np.cos(b)), np.sign(got[:, 1] * np.sin(b)))
    tol = 4e-16 * (1 + np.abs(b))
    assert np.all(np.abs(got[:, 0] * sign - np.cos(b)) <= tol)
    assert np.all(np.abs(got[:, 1] * sign - np.sin(b)) <= tol)
    np.testing.assert_allclose(np.hypot(got[:, 0], got[:, 1]), 1.0, rtol=0, atol=4e-16)


def test_cos_sin_taylor_is_cos_and_sin_to_an_ulp():
    """Both polynomials against the library's cos and sin (correctly rounded to within an ulp):
    the long one on |h| <= pi/4, the short one on |h| <= 1/32, where its dropped terms are
    below 1e-19 of the values; the short one would be off beyond its range."""
    from fieldplan.controller import equations as eq
    from fieldplan.controller.kernel_base import cos_sin_taylor
    for short, top in ((False, np.pi / 4), (True, eq.SHORT_TAYLOR)):
        h = np.concatenate([np.linspace(-top, top, 20001), [0.0, -0.0, 1e-300, 5e-324, top, -top]])
        for got in (np.column_stack(eq.cos_sin_taylor(h, short)),           # the formula on arrays
                    np.array([cos_sin_taylor(x, short) for x in h])):       # compiled, for scalars
            assert np.all(np.abs(got[:, 0] - np.cos(h)) <= 2.3e-16)
            assert np.all(np.abs(got[:, 1] - np.sin(h)) <= 2 * np.spacing(np.abs(np.sin(h))))
            assert np.all(np.signbit(got[:, 1]) == np.signbit(h))
    c, s = eq.cos_sin_taylor(np.array([0.3]), True)
    assert abs(s[0] - np.sin(0.3)) > 1e-11              # the short one is only good where it says


def test_the_plants_turn_is_a_rotation_by_the_turn():
    """A turn of (cos, sin) of a by t is (cos, sin) of a + t: small turns (the polynomials), up
    to pi/4 and beyond (the library), and a nan turn gives nan."""
    from fieldplan.controller.plant_kernels import turned
    rng = np.random.default_rng(3)
    a = rng.uniform(-np.pi, np.pi, 3000)
    t = np.concatenate([rng.uniform(-0.03, 0.03, 1000), rng.uniform(-0.8, 0.8, 1000), rng.uniform(-9, 9, 1000)])
    got = np.array([turned(math.cos(x), math.sin(x), y) for x, y in zip(a, t)])
    np.testing.assert_allclose(got[:, 0], np.cos(a + t), rtol=0, atol=1e-15)
    np.testing.assert_allclose(got[:, 1], np.sin(a + t), rtol=0, atol=1e-15)
    assert np.isnan(turned(1.0, 0.0, math.nan)).all()


def test_kappa_of_the_loop_and_of_the_api_agree():
    """fieldplan.controller.kappa (the sample loop, with fused multiply-adds) and the law's kappa (the
    closed loop's) are the one kernel: equal to rounding."""
    st, sample = random_states(np.random.default_rng(12), 300)
    law = CTL.step(0.0, st, sample).kappa
    eta, beta = C.paper_chart(st, R0)
    api = C.kappa(beta[:, 0], beta[:, 1], eta, R0)
    fin = np.isfinite(api) & np.isfinite(law)
    # a state made singular is singular in both, up to the rounding of its wheel angles
    assert np.all(np.isinf(api) <= (law > 1e14)) and np.all(np.isinf(law) <= (api > 1e14))
    # equal to eps * kappa (at float(pi/2) the cosine itself is known to an ulp only)
    assert np.all(np.abs(law[fin] - api[fin]) <= 1e-13 * api[fin] * np.maximum(1.0, api[fin]))


def test_the_paper_chart_conversions_equal_the_arrays():
    """fieldplan.controller.paper_chart and state_from_steering (the kernels' conversions) against the
    oracle's, written in numpy: also at a crab, whose Sigma(pi/2, pi/2) is zero."""
    st, _ = random_states(np.random.default_rng(21), 200)
    eta, beta = C.paper_chart(st, R0)
    want_eta, want_beta = A.paper_coordinates(st, R0)
    np.testing.assert_allclose(beta, want_beta, rtol=0, atol=1e-12)
    # eta is defined where Sigma(beta_1, beta_2) is: not where wheel 1 or 2 sits on the ICR
    # (velocity zero to rounding), whose angle, and with it Sigma, is then free
    u, (x, yw) = st[:, 4:7], R0.wheel_xy[:2].T
    speed_12 = np.hypot(u[:, :1] - u[:, 2:3] * yw, u[:, 1:2] + u[:, 2:3] * x).min(axis=1)
    fin = (np.abs(want_eta) < 1e6) & (speed_12 > 1e-9)
    assert fin.sum() > 150
    np.testing.assert_allclose(eta[fin], want_eta[fin], rtol=1e-9, atol=1e-12)
    y = np.column_stack([st[:, :3], want_eta, want_beta[:, :2], np.zeros((200, 2))])
    y[0, 3:6] = [0.7, np.pi / 2, np.pi / 2]
    got = C.state_from_steering(y[:, :3], y[:, 3], y[:, 4], y[:, 5], R0)
    np.testing.assert_allclose(got, A.state_of(y, R0), rtol=1e-12, atol=1e-12)
    assert got[0, 3] == 0.0 and np.allclose(got[0, 4:7], [0.0, 1.0, 0.0], atol=1e-15)
