"""Plant models for closed-loop simulation, vectorized over M runs.

State (M, 8): x, y, theta, eta, beta1, beta2, and the actual steering rates of wheels 1, 2 (used
by a plant with a steering-servo lag; otherwise they equal the applied rates). Each plant turns a
:class:`Command` into the inputs it holds over one control period (``inputs``; actuator limits
applied here) and gives the state derivative (``derivative``).

Actuator limits (on by default, ``saturate=False`` reproduces the paper's unlimited case):
the steering-rate command of all four wheels is scaled down together until the fastest wheel
is at ``max_steering_rate_rad_s`` (wheels 3, 4 follow wheels 1, 2 through (1)-(2), so the rates
cannot be clipped one by one), and the total drive force is capped at what four wheels at
``max_drive_torque_nm`` deliver.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from fieldplan import FieldplanError
from .control import Command
from .dynamics import drive_terms
from .kinematics import sigma_raw
from .params import RobotParams

STATE_SIZE = 8


class PlantError(FieldplanError):
    """Bad plant parameters."""


def _per_run(name, value, width=None):
    a = np.asarray(value, dtype=float)
    if width is not None and a.shape[-1:] != (width,):
        raise PlantError(f"{name}: expected shape ({width},) or (M, {width}), got {a.shape}")
    if width is None and a.ndim > 1:
        raise PlantError(f"{name}: expected a number or shape (M,), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise PlantError(f"{name}: expected finite values")
    return a


def steering_scale(rates: np.ndarray, robot: RobotParams) -> np.ndarray:
    """Factor (M,) in (0, 1] that brings the fastest of the four wheel rates to the limit."""
    peak = np.abs(rates).max(axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(peak > robot.max_steering_rate_rad_s,
                        robot.max_steering_rate_rad_s / peak, 1.0)


def kinematic_derivative(state, zeta_actual, robot):
    """xi_dot = R^T Sigma eta and beta_dot = zeta for states (M, 8); returns (M, 3), (M, 2)."""
    th, eta, b1, b2 = state[:, 2], state[:, 3], state[:, 4], state[:, 5]
    sig = np.stack(sigma_raw(b1, b2, robot)[0], -1)
    c, s = np.cos(th), np.sin(th)
    vx, vy = sig[:, 0] * eta, sig[:, 1] * eta
    return np.stack([c * vx - s * vy, s * vx + c * vy, sig[:, 2] * eta], -1), zeta_actual


@dataclass(frozen=True)
class UncertainPlant:
    """The uncertain model (18): eta_dot = Delta_f eta + (1 + Delta_g1) nu,
    beta_dot = (I + Delta_g2) zeta, with Delta_g = diag(g1, g2, g3) given as the multipliers
    (g1, g2, g3) (the paper's "diag{1.1, 0.98, 0.98}").

    delta_g: (3,) or (M, 3); delta_f: scalar or (M,) in 1/s. servo_time_constant_s > 0 adds a
    first-order lag between the commanded and actual steering rates (plant (b)).
    eta_loop_gain k >= 0 is the paper's first mitigation, a local acceleration (torque) feedback
    loop on eta: nu_applied = nu + k (nu - eta_dot), which turns the multiplier g1 into
    g1 (1 + k) / (1 + k g1).
    """

    robot: RobotParams
    delta_g: tuple | np.ndarray = (1.0, 1.0, 1.0)
    delta_f: float | np.ndarray = 0.0
    servo_time_constant_s: float | np.ndarray = 0.0
    eta_loop_gain: float = 0.0
    saturate: bool = True

    def __post_init__(self):
        g = _per_run("delta_g", self.delta_g, 3)
        if np.any(g <= 0):
            raise PlantError(f"delta_g: expected positive multipliers, got {self.delta_g!r}")
        object.__setattr__(self, "delta_g", g)
        object.__setattr__(self, "delta_f", _per_run("delta_f", self.delta_f))
        tau = _per_run("servo_time_constant_s", self.servo_time_constant_s)
        if np.any(tau < 0):
            raise PlantError("servo_time_constant_s: expected a non-negative time constant in s")
        object.__setattr__(self, "servo_time_constant_s", tau)
        if not (np.isfinite(self.eta_loop_gain) and self.eta_loop_gain >= 0):
            raise PlantError(f"eta_loop_gain: expected a non-negative gain, got {self.eta_loop_gain!r}")

    @property
    def runs(self) -> int:
        """Number of runs the parameters describe (1 if all are scalars)."""
        sizes = [self.delta_g.shape[0] if self.delta_g.ndim == 2 else 1,
                 np.size(self.delta_f), np.size(self.servo_time_constant_s)]
        return max(sizes)

    def select(self, rows) -> "UncertainPlant":
        """The plant of the runs ``rows`` (index array into the M runs)."""
        g, f, tau = self.delta_g, self.delta_f, self.servo_time_constant_s
        return replace(self, delta_g=g[rows] if g.ndim == 2 else g, delta_f=f[rows] if f.ndim else f,
                       servo_time_constant_s=tau[rows] if tau.ndim else tau)

    @property
    def effective_g1(self) -> np.ndarray:
        g1 = self.delta_g[..., 0]
        k = self.eta_loop_gain
        return g1 * (1.0 + k) / (1.0 + k * g1)

    def inputs(self, state, cmd: Command):
        """(nu, zeta) held over one control period, after the actuator limits."""
        nu, zeta = cmd.nu, cmd.zeta
        if self.saturate:
            zeta = zeta * steering_scale(cmd.steering_rates, self.robot)[:, None]
            nu = _torque_limited_nu(cmd, nu, zeta, self.robot)
        return nu, zeta

    def derivative(self, state, inputs):
        nu, zeta = inputs
        g = self.delta_g
        zeta_cmd = zeta * (g[..., 1:] if g.ndim == 2 else g[1:])
        tau = self.servo_time_constant_s
        lag = np.broadcast_to(tau, state.shape[:1]) > 0
        zeta_act = np.where(lag[:, None], state[:, 6:8], zeta_cmd)
        xi_dot, beta_dot = kinematic_derivative(state, zeta_act, self.robot)
        eta_dot = self.delta_f * state[:, 3] + self.effective_g1 * nu
        with np.errstate(divide="ignore", invalid="ignore"):
            servo = np.where(lag[:, None], (zeta_cmd - state[:, 6:8]) /
                             np.where(lag, np.broadcast_to(tau, lag.shape), 1.0)[:, None], 0.0)
        return np.concatenate([xi_dot, eta_dot[:, None], beta_dot, servo], axis=-1)


def _torque_limited_nu(cmd: Command, nu, zeta, robot: RobotParams):
    """nu reduced so the computed torque (13) stays within the per-wheel drive limit (uses the
    command's h1, Phi1 and drive gains, evaluated at the same state)."""
    coriolis = np.einsum("mi,mi->m", cmd.phi1, zeta) * cmd.eta
    cap = robot.max_drive_torque_nm * np.abs(cmd.drive_gain).sum(-1)
    total = np.clip(cmd.h1 * nu + coriolis, -cap, cap)
    return (total - coriolis) / cmd.h1


@dataclass(frozen=True)
class FullDynamicsPlant:
    """Plant (c): the dynamics (10) driven by the commanded wheel torques, with true
    parameters that differ from the controller's nominal ones.

    true_robot: the robot as it is (mass, inertia...); rolling_resistance (scalar or (M,) per
    run): coefficient c_rr, a force c_rr m g / 4 per wheel against its rolling (smoothed sign,
    1 cm/s). mass_scale (scalar or (M,)) multiplies all masses and inertias of true_robot per
    run. Steering rates
    follow the command exactly (servo), within the rate limit when ``saturate``.
    """

    robot: RobotParams
    true_robot: RobotParams
    rolling_resistance: float | np.ndarray = 0.0
    saturate: bool = True
    mass_scale: float | np.ndarray = 1.0

    def __post_init__(self):
        rr = _per_run("rolling_resistance", self.rolling_resistance)
        if not np.all((rr >= 0) & (rr < 1)):
            raise PlantError(f"rolling_resistance: expected coefficients in [0, 1), got "
                             f"{self.rolling_resistance!r}")
        ms = _per_run("mass_scale", self.mass_scale)
        if np.any(ms <= 0):
            raise PlantError("mass_scale: expected positive factors")
        if ms.ndim and rr.ndim and ms.shape != rr.shape:
            raise PlantError(f"mass_scale {ms.shape} and rolling_resistance {rr.shape}: expected one "
                             "value per run for both")
        object.__setattr__(self, "mass_scale", ms)
        object.__setattr__(self, "rolling_resistance", rr)

    @property
    def runs(self) -> int:
        return int(max(np.size(self.mass_scale), np.size(self.rolling_resistance)))

    def select(self, rows) -> "FullDynamicsPlant":
        """The plant of the runs ``rows`` (index array into the M runs)."""
        ms, rr = self.mass_scale, self.rolling_resistance
        return replace(self, mass_scale=ms[rows] if ms.ndim else ms,
                       rolling_resistance=rr[rows] if rr.ndim else rr)

    def inputs(self, state, cmd: Command):
        tau, zeta = cmd.wheel_torques, cmd.zeta
        if self.saturate:
            zeta = zeta * steering_scale(cmd.steering_rates, self.robot)[:, None]
            lim = self.robot.max_drive_torque_nm
            tau = np.clip(tau, -lim, lim)
        return tau, zeta

    def derivative(self, state, inputs):
        tau, zeta = inputs
        true = self.true_robot
        b1, b2, eta = state[:, 4], state[:, 5], state[:, 3]
        d = drive_terms(b1, b2, true)
        scale = np.broadcast_to(self.mass_scale, b1.shape)
        gen = np.einsum("mi,mi->m", d.gain, tau)
        if np.any(self.rolling_resistance > 0):
            roll = d.j1sig                               # wheel speed per unit eta (m)
            force = np.broadcast_to(self.rolling_resistance, b1.shape) * true.total_mass_kg * 9.81 / 4.0 * scale
            v_wheel = roll * eta[:, None]
            gen = gen - force * np.sum(np.tanh(v_wheel / 0.01) * roll, axis=-1)
        eta_dot = (gen - np.einsum("mi,mi->m", d.phi1, zeta) * eta * scale) / (d.h1 * scale)
        xi_dot, beta_dot = kinematic_derivative(state, zeta, true)
        return np.concatenate([xi_dot, eta_dot[:, None], beta_dot, np.zeros_like(zeta)], axis=-1)
