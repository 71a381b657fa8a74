"""Dynamics (10)-(13): the torque distribution against a linear program, power balance."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from scipy.optimize import linprog

from fieldplan import controller as C
from fieldplan.controller import RobotParams

from .strategies import robots

R0 = RobotParams.default()


def test_inertia_matrix_parallel_axis():
    m = C.inertia_matrix(R0)
    assert m[0, 0] == R0.frame_mass_kg + 4 * R0.wheel_mass_kg
    assert m[2, 2] == pytest.approx(R0.frame_inertia_kgm2 + 4 * R0.wheel_mass_kg * (0.6 ** 2 + 0.5 ** 2))


@given(robots(), st.floats(-1.5, 1.5), st.floats(-1.5, 1.5), st.floats(-100, 100))
def test_torque_distribution_is_the_lp_optimum(robot, b1, b2, total):
    a = C.drive_gain(b1, b2, robot)
    tau = C.torque_distribution(b1, b2, total, robot)
    assert a @ tau == pytest.approx(total, abs=1e-9 * (1 + abs(total)))
    # min t  s.t.  a . tau = 1, -t <= tau_i <= t  (variables tau_1..4, t); the optimum for
    # any total is |total| times this one (the problem is symmetric and homogeneous), and a
    # unit total keeps the solver's absolute tolerances out of tiny totals
    c = np.r_[np.zeros(4), 1.0]
    a_ub = np.block([[np.eye(4), -np.ones((4, 1))], [-np.eye(4), -np.ones((4, 1))]])
    res = linprog(c, A_ub=a_ub, b_ub=np.zeros(8), A_eq=np.r_[a, 0.0][None], b_eq=[1.0],
                  bounds=[(None, None)] * 5, method="highs")
    assert res.status == 0
    assert np.abs(tau).max() == pytest.approx(abs(total) * res.x[4], rel=1e-7, abs=1e-12)


def test_computed_torque_linearizes():
    rng = np.random.default_rng(4)
    b1, b2 = rng.uniform(-1.2, 1.2, (2, 30))
    eta, nu = rng.uniform(-2, 2, (2, 30))
    zeta = rng.uniform(-1, 1, (30, 2))
    tau = C.computed_torque(b1, b2, eta, nu, zeta, R0)
    np.testing.assert_allclose(C.eta_acceleration(b1, b2, eta, zeta, tau, R0), nu, atol=1e-9)


def kinetic_energy(b1, b2, eta, robot):
    """T of (6) from the body twist and the wheel spin rates, without h1."""
    v = C.sigma(b1, b2, robot) * eta
    phi_dot = C.wheel_speeds(b1, b2, eta, robot)
    m = C.inertia_matrix(robot)
    return 0.5 * np.einsum("i,ij,j->", v, m, v) + 0.5 * robot.wheel_inertia_kgm2 * phi_dot @ phi_dot


@pytest.mark.parametrize("robot", [R0, R0.replace(mu_s=3.0, mu_c=-2.0, wheel_inertia_kgm2=2.0)])
def test_power_balance(robot):
    """Drive (10) with arbitrary torques and steering rates: dT/dt = tau . phi_dot."""
    tau_f = lambda t: np.array([20 * np.sin(t), -10.0, 15 * np.cos(2 * t), 5.0])
    zeta_f = lambda t: np.array([0.3 * np.cos(t), -0.2 * np.sin(0.7 * t)])

    def rhs(t, x):
        b1, b2, eta = x
        z = zeta_f(t)
        ed = C.eta_acceleration(b1, b2, eta, z, tau_f(t), robot)
        return [z[0], z[1], ed]

    sol = solve_ivp(rhs, (0, 3), [0.1, -0.2, -0.5], dense_output=True, rtol=1e-11, atol=1e-12)
    for t in (0.5, 1.3, 2.7):
        h = 1e-5
        e1 = kinetic_energy(*sol.sol(t + h), robot)
        e0 = kinetic_energy(*sol.sol(t - h), robot)
        b1, b2, eta = sol.sol(t)
        power = tau_f(t) @ C.wheel_speeds(b1, b2, eta, robot)
        assert (e1 - e0) / (2 * h) == pytest.approx(power, rel=1e-5, abs=1e-6)
        # and h1 is twice the kinetic energy per eta^2
        assert C.h1(b1, b2, robot) * eta ** 2 / 2 == pytest.approx(kinetic_energy(b1, b2, eta, robot))
