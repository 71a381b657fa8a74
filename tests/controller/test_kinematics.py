"""Kinematics against the paper's printed formulas, geometry and finite differences."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from fieldplan import controller as C
from fieldplan.controller import ModelInputError, RobotParams

from .strategies import angle_arrays, robots

R0 = RobotParams.default()


def printed_sigma(b1, b2, r):
    """Sigma as printed in Section 2, with l_i and gamma_i."""
    l1, l2 = r.ell[:2]
    g1, g2 = r.gamma[:2]
    return np.stack([
        l1 * np.cos(b2) * np.cos(b1 - g1) - l2 * np.cos(b1) * np.cos(b2 - g2),
        l1 * np.sin(b2) * np.cos(b1 - g1) - l2 * np.sin(b1) * np.cos(b2 - g2),
        np.sin(b1 - b2)], -1)


def printed_n(b1, b2, r):
    l1, l2 = r.ell[:2]
    g1, g2 = r.gamma[:2]
    n1 = np.stack([
        -l1 * np.cos(b2) * np.sin(b1 - g1) + l2 * np.sin(b1) * np.cos(b2 - g2),
        -l1 * np.sin(b2) * np.sin(b1 - g1) - l2 * np.cos(b1) * np.cos(b2 - g2),
        np.cos(b1 - b2)], -1)
    n2 = np.stack([
        -l1 * np.sin(b2) * np.cos(b1 - g1) + l2 * np.cos(b1) * np.sin(b2 - g2),
        l1 * np.cos(b2) * np.cos(b1 - g1) + l2 * np.sin(b1) * np.sin(b2 - g2),
        -np.cos(b1 - b2)], -1)
    return np.stack([n1, n2], -1)


def printed_c1(beta, r):
    """C1(beta) of (4), (N, 4, 3)."""
    l, g = r.ell, r.gamma
    return np.stack([-np.sin(beta), np.cos(beta), l * np.cos(beta - g)], -1)


def paper_beta34(b1, b2, r):
    """Equations (1)-(2) with the arctan as printed (d12 = L, d14 = W)."""
    den = np.cos(b1) * np.cos(b2) + r.track_m / r.wheelbase_m * np.sin(b2 - b1)
    return (np.arctan(np.cos(b1) * np.sin(b2) / den), np.arctan(np.sin(b1) * np.cos(b2) / den))


@given(robots(), angle_arrays(20), angle_arrays(20))
def test_sigma_matches_print_and_lies_in_null_space_of_c1(robot, b1, b2):
    sig = C.sigma(b1, b2, robot)
    np.testing.assert_allclose(sig, printed_sigma(b1, b2, robot), atol=1e-12)
    beta = C.wheel_angles(b1, b2, robot)
    c1 = printed_c1(beta, robot)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", c1, sig), 0.0, atol=1e-11)


@given(robots(), angle_arrays(20), angle_arrays(20))
def test_n_is_the_jacobian_of_sigma(robot, b1, b2):
    n = C.sigma_jacobian(b1, b2, robot)
    np.testing.assert_allclose(n, printed_n(b1, b2, robot), atol=1e-12)
    h = 1e-6
    fd1 = (C.sigma(b1 + h, b2, robot) - C.sigma(b1 - h, b2, robot)) / (2 * h)
    fd2 = (C.sigma(b1, b2 + h, robot) - C.sigma(b1, b2 - h, robot)) / (2 * h)
    np.testing.assert_allclose(n[..., 0], fd1, atol=1e-8)
    np.testing.assert_allclose(n[..., 1], fd2, atol=1e-8)


@given(robots(), angle_arrays(30), angle_arrays(30))
def test_every_wheel_normal_passes_through_the_icr(robot, b1, b2):
    beta = C.wheel_angles(b1, b2, robot)
    c = C.icr(b1, b2, robot)
    # an ICR farther than 1e10 m is a translation to within 1e-10 rad: checked as one below
    finite = np.isfinite(c).all(-1) & (np.abs(c).max(-1) < 1e10)
    u = np.stack([np.cos(beta), np.sin(beta)], -1)                 # (N, 4, 2)
    c = np.where(finite[:, None], c, 0.0)
    rel = c[:, None, :] - robot.wheel_xy[None]                      # wheel -> ICR
    dist = np.linalg.norm(rel, axis=-1)
    # the wheel's rolling direction is perpendicular to the line to the ICR
    cosang = np.einsum("nwk,nwk->nw", u, rel) / np.where(dist > 0, dist, 1.0)
    assert np.all(np.abs(cosang[finite]) < 1e-9)
    # for a translation (ICR at infinity) all wheels are parallel to the motion
    if (~finite).any():
        v = C.sigma(b1, b2, robot)[~finite][:, :2]
        cross = u[~finite][..., 0] * v[:, None, 1] - u[~finite][..., 1] * v[:, None, 0]
        assert np.all(np.abs(cross) < 1e-9)
    assert np.all((beta > -np.pi / 2) & (beta <= np.pi / 2))


@given(robots(), angle_arrays(30), angle_arrays(30))
def test_wheel_angles_agree_with_equations_1_2(robot, b1, b2):
    beta = C.wheel_angles(b1, b2, robot)
    b3, b4 = paper_beta34(b1, b2, robot)
    ok = np.abs(np.cos(beta[:, 2])) > 1e-6     # the printed arctan divides by zero at 90 deg
    np.testing.assert_allclose(beta[ok, 2], b3[ok], atol=1e-9)
    ok = np.abs(np.cos(beta[:, 3])) > 1e-6
    np.testing.assert_allclose(beta[ok, 3], b4[ok], atol=1e-9)


def test_icr_is_the_point_at_rest():
    rng = np.random.default_rng(3)
    b1, b2 = rng.uniform(-1.5, 1.5, (2, 200))
    sig = C.sigma(b1, b2, R0)
    c = C.icr(b1, b2, R0)
    # velocity of body point c for twist Sigma: (vx - w cy, vy + w cx)
    v = np.stack([sig[:, 0] - sig[:, 2] * c[:, 1], sig[:, 1] + sig[:, 2] * c[:, 0]], -1)
    np.testing.assert_allclose(v, 0.0, atol=1e-9)
    d = C.icr_wheel_distance(b1, b2, R0)
    np.testing.assert_allclose(d, np.linalg.norm(c[:, None] - R0.wheel_xy, axis=-1).min(-1), rtol=1e-9)


def test_translation_puts_icr_at_infinity():
    assert np.all(np.isinf(C.icr(0.3, 0.3, R0)))
    assert C.icr_wheel_distance(0.3, 0.3, R0) == np.inf
    # turning about wheel 2: beta1 = 90 deg makes the ICR the centre of wheel 2
    np.testing.assert_allclose(C.icr(np.pi / 2, 0.4, R0), R0.wheel_xy[1], atol=1e-12)
    assert C.icr_wheel_distance(np.pi / 2, 0.4, R0) == pytest.approx(0.0, abs=1e-12)


@given(robots(), st.lists(st.tuples(st.floats(-2, 2), st.floats(-2, 2), st.floats(-3, 3)),
                          min_size=1, max_size=20))
def test_steering_from_twist_round_trip(robot, twists):
    tw = np.array(twists)
    st_ = C.steering_from_twist(tw, robot)
    ok = st_.parametrizable & (np.abs(np.cos(st_.beta[:, :2])).min(-1) > 1e-3)
    sig = C.sigma(st_.beta[:, 0], st_.beta[:, 1], robot)
    np.testing.assert_allclose((sig * st_.eta[:, None])[ok], tw[ok], atol=1e-9)
    # wheels 3, 4 from the twist agree with wheel_angles of beta1, beta2
    wa = C.wheel_angles(st_.beta[:, 0], st_.beta[:, 1], robot)
    d = np.abs(np.sin(wa - st_.beta))        # equal modulo pi
    assert np.all(d[ok] < 1e-7)
    # spin rates: |phi_dot| r is the wheel centre speed
    vx = tw[:, None, 0] - tw[:, None, 2] * robot.wheel_xy[:, 1]
    vy = tw[:, None, 1] + tw[:, None, 2] * robot.wheel_xy[:, 0]
    np.testing.assert_allclose(np.abs(st_.wheel_speed) * robot.wheel_radius_m, np.hypot(vx, vy),
                               atol=1e-12)
    # each wheel rolls at its centre's velocity: its spin times r along its angle, from the
    # twist's angles and from wheel_speeds of the pair's (a wheel across the body, at pi/2,
    # may be taken either way round: the angle and the spin's sign turn together)
    for spin, angle in ((st_.wheel_speed, st_.beta),
                        (C.wheel_speeds(st_.beta[:, 0], st_.beta[:, 1], st_.eta, robot), wa)):
        rim = spin * robot.wheel_radius_m
        np.testing.assert_allclose((rim * np.cos(angle))[ok], vx[ok], atol=1e-8)
        np.testing.assert_allclose((rim * np.sin(angle))[ok], vy[ok], atol=1e-8)


def test_crab_is_not_parametrizable_and_gives_no_nan():
    st_ = C.steering_from_twist([[0.0, 1.0, 0.0], [0.0, 0.0, 0.0]], R0)
    assert st_.parametrizable.tolist() == [False, True]
    assert np.isfinite(st_.eta).all() and np.isfinite(st_.beta).all()
    np.testing.assert_allclose(st_.beta[0], np.pi / 2)


FUNCS = [
    lambda a, b: C.sigma(a, b, R0), lambda a, b: C.sigma_jacobian(a, b, R0),
    lambda a, b: C.wheel_angles(a, b, R0), lambda a, b: C.icr(a, b, R0),
    lambda a, b: C.icr_wheel_distance(a, b, R0), lambda a, b: C.kappa(a, b, 0.7, R0),
    lambda a, b: C.decoupling_matrix(0.3, a, b, -0.5, R0),
    lambda a, b: C.drift(0.3, a, b, -0.5, R0), lambda a, b: C.h1(a, b, R0),
    lambda a, b: C.phi1(a, b, R0), lambda a, b: C.wheel_speeds(a, b, -0.4, R0),
    lambda a, b: C.torque_distribution(a, b, 3.0, R0),
]


@pytest.mark.parametrize("f", FUNCS)
def test_shapes_and_elementwise(f):
    rng = np.random.default_rng(5)
    a, b = rng.uniform(-1.5, 1.5, (2, 7))
    a[3] = b[3]                                  # a translation among them
    full = f(a, b)
    assert full.shape[0] == 7
    for i in range(7):
        np.testing.assert_array_equal(full[i], f(a[i], b[i]))
        np.testing.assert_array_equal(full[i:i + 1], f(a[i:i + 1], b[i:i + 1]))
    empty = f(np.empty(0), np.empty(0))
    assert empty.shape == (0,) + full.shape[1:]


@pytest.mark.parametrize("bad,match", [
    ((np.nan, 0.0), "beta1: expected finite"),
    ((np.zeros((2, 2)), 0.0), r"beta1: expected a scalar or an array of shape \(N,\)"),
    ((np.zeros(3), np.zeros(4)), "one length N"),
    (("x", 0.0), "beta1: expected numbers"),
])
def test_bad_input(bad, match):
    with pytest.raises(ModelInputError, match=match):
        C.sigma(*bad, R0)
    with pytest.raises(ValueError):
        C.kappa(*bad, 1.0, R0)


def test_bad_twist():
    with pytest.raises(ModelInputError, match=r"twist: expected shape \(3,\) or \(N, 3\)"):
        C.steering_from_twist(np.zeros((4, 2)), R0)
    with pytest.raises(ModelInputError, match="twist: expected finite"):
        C.steering_from_twist([np.inf, 0, 0], R0)


def test_resteer_time_of_a_crab_turn_is_the_turn_over_the_rate():
    # beta_1 = beta_2: all four wheels parallel, each turns by the same angle
    t = C.resteer_time([0.1, 0.1], [0.6, 0.6], R0)
    assert t == pytest.approx(0.5 / R0.max_steering_rate_rad_s, rel=1e-9)
    # the smallest turn: 80 deg to -80 deg is 20 deg through 90, not 160
    t = C.resteer_time([np.radians(80)] * 2, [np.radians(-80)] * 2, R0)
    assert t == pytest.approx(np.radians(20) / R0.max_steering_rate_rad_s, rel=1e-9)


def test_resteer_time_is_the_fastest_wheel_integrated_along_the_turn():
    """Straight ahead to a spin on the spot: integrate max_i |beta_i_dot| from the analytic
    rates of all_steering_rates for a unit-speed sweep of (beta_1, beta_2)."""
    xy = R0.wheel_xy
    spin = np.pi / 2 - np.mod(np.pi / 2 - np.arctan2(xy[:, 0], -xy[:, 1]), np.pi)   # wheel i normal to its radius
    a, b = np.zeros(2), spin[:2]
    lam = np.linspace(0, 1, 20001)
    beta = a + lam[:, None] * (b - a)
    rates = C.all_steering_rates(beta[:, 0], beta[:, 1], np.broadcast_to(b - a, beta.shape), R0)
    fastest = np.abs(rates).max(axis=1)
    expected = np.sum(0.5 * (fastest[1:] + fastest[:-1]) * np.diff(lam)) / R0.max_steering_rate_rad_s
    assert C.resteer_time(a, b, R0) == pytest.approx(expected, rel=2e-3)
    assert C.resteer_time(b, a, R0) == pytest.approx(expected, rel=2e-3)
    # slower than turning each wheel alone at the limit: wheels 3, 4 sweep further
    assert expected > np.abs(spin).max() / R0.max_steering_rate_rad_s


def test_wheel_setting_is_the_wheel_angle_and_its_direction():
    """eq.wheel_setting (one arctan2 and a square root, for arrays and compiled) against the
    angle of eq.wheel_angle (arctan2 folded by the wrap), numpy's cos and sin of it, and the
    speed u . v; on the axes, at zero and on random velocities."""
    from numba import njit

    from fieldplan.controller import equations as eq
    rng = np.random.default_rng(3)
    v = np.vstack([rng.normal(size=(500, 2)), [[0.0, 0.0], [1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0],
                                               [-2.0, 1e-300], [-2.0, -1e-300], [3.0, -4.0]]])
    b, c, s, u = eq.wheel_setting(v[:, 0], v[:, 1])
    np.testing.assert_allclose(b, eq.wheel_angle(v[:, 0], v[:, 1]), rtol=0, atol=1e-15)
    assert np.all((b > -np.pi / 2) & (b <= np.pi / 2)) and not np.signbit(b[-6]) and b[-5] == b[-4] == np.pi / 2
    moving = np.hypot(v[:, 0], v[:, 1]) > 0
    np.testing.assert_allclose(c[moving], np.cos(b[moving]), atol=1e-15)
    np.testing.assert_allclose(s[moving], np.sin(b[moving]), atol=1e-15)
    np.testing.assert_allclose(u, np.cos(b) * v[:, 0] + np.sin(b) * v[:, 1], rtol=1e-15, atol=1e-300)
    assert (b[-8], c[-8], s[-8], u[-8]) == (0.0, 1.0, 0.0, 0.0)              # at rest: straight ahead
    assert u[-1] == 5.0 and u[-6] == -1.0 and u[-3] == u[-2] == -2.0             # the signed speed
    compiled_setting = njit(eq.wheel_setting)
    compiled = [compiled_setting(x, y) for x, y in v]
    np.testing.assert_allclose(np.array(compiled), np.column_stack([b, c, s, u]), rtol=1e-15, atol=1e-15)
