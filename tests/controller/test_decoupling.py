"""delta, alpha and kappa against numpy, finite differences of a simulated motion, and the
values listed in docs/model.md, section 5."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from fieldplan import controller as C
from fieldplan.controller import RobotParams

from .strategies import angle_arrays, robots

R0 = RobotParams.default()


@given(robots(), angle_arrays(40), angle_arrays(40),
       st.lists(st.floats(-5, 5).filter(lambda x: abs(x) > 1e-9), min_size=40, max_size=40))
def test_kappa_matches_numpy_cond(robot, b1, b2, eta):
    eta = np.array(eta)
    ours = C.kappa(b1, b2, eta, robot)
    ref = np.linalg.cond(C.decoupling_matrix(np.zeros_like(b1), b1, b2, eta, robot))
    small = ref <= 1e6
    np.testing.assert_allclose(ours[small], ref[small], rtol=1e-6)
    assert np.all(ours[~small] >= 1e6)


def test_kappa_on_hard_cases():
    rng = np.random.default_rng(11)
    n = 20000
    # near the singular set: wheels 1/2 near 90 degrees, tiny and huge speeds
    b1 = np.concatenate([rng.uniform(-1.57, 1.57, n), np.pi / 2 - 10 ** rng.uniform(-9, -1, n)])
    b2 = np.concatenate([rng.uniform(-1.57, 1.57, n), rng.uniform(-1.57, 1.57, n)])
    eta = np.concatenate([10 ** rng.uniform(-7, 1, n), rng.uniform(-3, 3, n)])
    ours = C.kappa(b1, b2, eta, R0)
    ref = np.linalg.cond(C.decoupling_matrix(0 * b1, b1, b2, eta, R0))
    small = ref <= 1e6
    assert small.sum() > 1000 and (~small).sum() > 1000
    np.testing.assert_allclose(ours[small], ref[small], rtol=1e-6)
    assert np.all(ours[~small] >= 1e6)


def test_kappa_singular_inputs_give_inf_not_nan():
    k = C.kappa([0.2, 0.2, np.pi / 2, 0.3, np.pi / 2], [0.1, 0.1, 0.4, -np.pi / 2, np.pi / 2],
                [0.0, -0.0, 1.0, 1.0, 1.0], R0)
    assert k[0] == k[1] == np.inf                       # eta = 0 exactly
    # float(pi/2) is not exactly 90 degrees: cos is 6e-17, kappa of order 1e16, as numpy says
    assert np.all(k[2:] > 1e15) and not np.isnan(k).any()


def test_kappa_is_independent_of_theta():
    rng = np.random.default_rng(2)
    b1, b2 = rng.uniform(-1.5, 1.5, (2, 50))
    eta = rng.uniform(-2, 2, 50)
    conds = [np.linalg.cond(C.decoupling_matrix(th, b1, b2, eta, R0)) for th in (0.0, 1.0, -2.5)]
    np.testing.assert_allclose(conds[1], conds[0], rtol=1e-9)
    np.testing.assert_allclose(conds[2], conds[0], rtol=1e-9)


def test_kappa_grows_like_one_over_eta():
    b1, b2 = -0.3, 0.2
    eta = np.array([1e-3, 1e-4, 1e-5, 1e-6])
    k = C.kappa(np.full(4, b1), np.full(4, b2), eta, R0)
    prod = k * eta
    np.testing.assert_allclose(prod, prod[-1], rtol=1e-2)     # kappa eta -> constant
    assert k[-1] > 1e5


@pytest.mark.parametrize("radius,expected,tol", [(5.0, 2.3, 0.05), (1.0, 3.9, 0.05),
                                                 (0.6, 300.0, 5.0)])
def test_published_values_heading_along_path(radius, expected, tol):
    # docs/model.md, section 5: L = 1.2, W = 1.0, 1 m/s, heading along the path
    s = C.steering_from_twist([1.0, 0.0, 1.0 / radius], R0)
    k = C.kappa(s.beta[0], s.beta[1], s.eta, R0)
    assert k == pytest.approx(expected, abs=tol)


def test_published_values_crab():
    a = np.radians(80.0)
    s = C.steering_from_twist([np.cos(a), np.sin(a), 0.0], R0)
    assert C.kappa(s.beta[0], s.beta[1], s.eta, R0) == pytest.approx(230.0, abs=5.0)
    s = C.steering_from_twist([0.0, 1.0, 0.0], R0)
    assert C.kappa(s.beta[0], s.beta[1], s.eta, R0) == np.inf


def test_kappa_blind_to_icr_on_wheel_3():
    # ICR on the front-right wheel: pure rotation about (L/2, -W/2)
    c = R0.wheel_xy[2]
    w = 1.0
    s = C.steering_from_twist([w * c[1], -w * c[0], w], R0)
    k = C.kappa(s.beta[0], s.beta[1], s.eta, R0)
    assert k == pytest.approx(2.6, abs=0.1)
    assert C.icr_wheel_distance(s.beta[0], s.beta[1], R0) == pytest.approx(0.0, abs=1e-9)


def test_xi_ddot_equals_delta_nu_minus_alpha_along_a_simulated_motion():
    """Integrate xi_dot = R^T Sigma eta with smooth beta(t), eta(t); compare the second
    derivative by finite differences with delta [eta_dot, zeta] - alpha."""
    b1 = lambda t: 0.4 * np.sin(0.7 * t) + 0.1
    b2 = lambda t: -0.3 * np.cos(0.5 * t)
    eta = lambda t: -0.8 + 0.3 * np.sin(1.3 * t)
    db1 = lambda t: 0.28 * np.cos(0.7 * t)
    db2 = lambda t: 0.15 * np.sin(0.5 * t)
    deta = lambda t: 0.39 * np.cos(1.3 * t)

    def xi_dot(t, xi):
        sig = C.sigma(b1(t), b2(t), R0)
        c, s = np.cos(xi[2]), np.sin(xi[2])
        rt = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        return rt @ sig * eta(t)

    ts = np.linspace(0.5, 4.0, 8)
    h = 1e-4
    grid = np.sort(np.concatenate([ts - h, ts, ts + h]))
    sol = solve_ivp(xi_dot, (0.0, 4.5), [1.0, -2.0, 0.3], t_eval=grid, rtol=1e-12, atol=1e-12)
    xi = sol.y.T.reshape(len(ts), 3, 3)
    fd = (xi[:, 2] - 2 * xi[:, 1] + xi[:, 0]) / h ** 2
    theta = xi[:, 1, 2]
    delta = C.decoupling_matrix(theta, b1(ts), b2(ts), eta(ts), R0)
    u = np.stack([deta(ts), db1(ts), db2(ts)], -1)
    model = np.einsum("nij,nj->ni", delta, u) - C.drift(theta, b1(ts), b2(ts), eta(ts), R0)
    np.testing.assert_allclose(model, fd, atol=2e-5)
