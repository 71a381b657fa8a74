"""Plant models for closed-loop simulation, vectorized over M runs.

State (M, 11): the chart-free state of fieldplan.controller.layouts.State (x, y, theta, speed, the twist
direction and the four wheels' actual steering rates, which a plant with a steering-servo lag
integrates; fieldplan.controller.state_from_twist makes one). The inputs are in the chart of the steering
pair the law used (fieldplan.controller.layouts.STEERING_PAIRS, the command's ``pair``): over a control
period the plant integrates in that chart (fieldplan.controller.layouts.Chart: the pose, the chart's eta,
the pair's wheel angles and rates), which for the paper's pair is the paper's plant itself, and
the state leaves the period chart-free again (docs/model.md, section 9). Each plant turns a
:class:`Command` into the inputs it holds over one control period (``inputs``, (M, 8); actuator
limits applied here), gives the state derivative (``derivative``) and advances the state by
classical RK4 with the inputs held (``step``). All three run the compiled kernels of
:mod:`fieldplan.controller.plant_kernels`, the same code as the closed loop of :func:`fieldplan.controller.simulate_batch`;
a plant object only validates and packs its parameters (``packed``).

Actuator limits (on by default, ``saturate=False`` reproduces the paper's unlimited case):
the steering-rate command of all four wheels is scaled down together until the fastest wheel
is at ``max_steering_rate_rad_s`` (the other two wheels follow the pair through (1)-(2), so the
rates cannot be clipped one by one), and the total drive force is capped at what four wheels at
``max_drive_torque_nm`` deliver.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from fieldplan import FieldplanError
from fieldplan.checks import Range, number, numbers
from .control import Command
from .dynamics import pack_robot
from .layouts import Chart, PlantKind, PlantPack as PP
from .params import RobotParams
from .states import STATE_SIZE

CHART_SIZE = int(Chart.SIZE)


class PlantError(FieldplanError):
    """Bad plant parameters."""


_POSITIVE, _NONNEG = Range(0.0, lo_open=True), Range(0.0)


def _states(state):
    x = np.ascontiguousarray(np.atleast_2d(np.asarray(state, dtype=float)))
    if x.ndim != 2 or x.shape[1] != STATE_SIZE:
        raise PlantError(f"state: expected shape ({STATE_SIZE},) or (M, {STATE_SIZE}), got {np.shape(state)}")
    return x


def _rows(state, inputs):
    """States (M, 11) and the inputs (M, 8) held at them, as the kernels read them."""
    x = _states(state)
    return x, np.ascontiguousarray(np.broadcast_to(np.asarray(inputs, dtype=float), (len(x), 8)))


class _CompiledPlant:
    """What both plants share: their kernels (fieldplan.controller.plant_kernels) over M states."""

    kind: PlantKind

    def _packs(self, m):
        pp = self.packed(m)
        return pp, pack_robot(self.integrated_robot)

    def inputs(self, state, cmd: Command) -> np.ndarray:
        """The inputs held over one control period for the commands, after the actuator limits.

        With ``saturate`` the steering rates of all four wheels are scaled down together until the
        fastest is at the limit; the uncertain plant caps the total drive force at four wheels at the
        torque limit, the full dynamics clips each wheel's torque.

        Parameters
        ----------
        state : array_like, shape (M, 11)
            The states the commands were computed at (kept for a uniform plant interface).
        cmd : Command
            The law's commands for the M states.

        Returns
        -------
        numpy.ndarray, shape (M, 8)
            (nu, zeta_i, zeta_j, tau1..tau4, pair): nu for the uncertain plant, the torques (N m)
            for the full dynamics; the rates (rad/s) of the pair's wheels; the pair's index into
            fieldplan.controller.STEERING_PAIRS (0, the paper's, when an input row is made by hand).
        """
        from . import plant_kernels
        pack = np.ascontiguousarray(np.atleast_2d(cmd.packed))
        out = np.empty((pack.shape[0], 8))
        plant_kernels.plant_inputs(int(self.kind), pack, pack_robot(self.robot), bool(self.saturate), out)
        return out

    def chart(self, state, inputs) -> np.ndarray:
        """The coordinates of the states in the chart of the inputs' steering pair, what the
        plant integrates over a control period.

        Parameters
        ----------
        state : array_like, shape (M, 11) or (11,)
            Chart-free states (fieldplan.controller.layouts.State).
        inputs : array_like, shape (M, 8) or (8,)
            As :meth:`inputs` gives them (their last column is the pair).

        Returns
        -------
        numpy.ndarray, shape (M, 8)
            x, y, theta, eta, the pair's wheel angles (rad) and actual rates (rad/s), laid out
            as fieldplan.controller.layouts.Chart; eta is 0 where the chart is singular.

        Raises
        ------
        PlantError
            If the state does not have 11 columns.
        """
        from . import plant_kernels
        x, u = _rows(state, inputs)
        out = np.empty((len(x), CHART_SIZE))
        plant_kernels.plant_charts(x, u, pack_robot(self.integrated_robot), out)
        return out

    def derivative(self, state, inputs) -> np.ndarray:
        """d/dt of the chart coordinates (:meth:`chart`) of the plant with the inputs held.

        Parameters
        ----------
        state : array_like, shape (M, 11) or (11,)
            Chart-free states (fieldplan.controller.layouts.State).
        inputs : array_like, shape (M, 8) or (8,)
            As :meth:`inputs` gives them.

        Returns
        -------
        numpy.ndarray, shape (M, 8)
            The derivative, laid out as fieldplan.controller.layouts.Chart.

        Raises
        ------
        PlantError
            If the state does not have 11 columns.
        """
        from . import plant_kernels
        x, u = _rows(state, inputs)
        out = np.empty((len(x), CHART_SIZE))
        plant_kernels.plant_derivatives(int(self.kind), x, u, *self._packs(len(x)), out)
        return out

    def step(self, state, inputs, dt: float, substeps: int = 1) -> np.ndarray:
        """The states after ``dt`` seconds with the inputs held, by classical RK4.

        The integrator of the closed loop (fieldplan.controller.plant_kernels.rk4), in the chart of the
        inputs' steering pair.

        Parameters
        ----------
        state : array_like, shape (M, 11) or (11,)
            The states now.
        inputs : array_like, shape (M, 8) or (8,)
            As :meth:`inputs` gives them.
        dt : float
            Time to advance, s.
        substeps : int, optional
            RK4 steps of dt / substeps each (default 1).

        Returns
        -------
        numpy.ndarray, shape (M, 11)
            The states after dt.

        Raises
        ------
        PlantError
            If the state does not have 11 columns.
        """
        from . import plant_kernels
        x, u = _rows(state, inputs)
        out = np.empty_like(x)
        plant_kernels.plant_steps(int(self.kind), x, u, *self._packs(len(x)), float(dt) / substeps,
                            int(substeps), out)
        return out


@dataclass(frozen=True)
class UncertainPlant(_CompiledPlant):
    """The uncertain model (18): eta_dot = Delta_f eta + g1 nu, beta_dot = diag(g2, g3) zeta, in
    the chart of the law's steering pair (its two wheels turn at g2, g3 times the command).

    Delta_g = diag(g1, g2, g3) is given as the multipliers (the paper's "diag{1.1, 0.98,
    0.98}"). Any parameter may be one value for all runs or one per run (M runs).

    Parameters
    ----------
    robot : RobotParams
        The robot (kinematics and the actuator limits).
    delta_g : array_like, shape (3,) or (M, 3), optional
        Multipliers (g1, g2, g3) > 0 (default 1, 1, 1).
    delta_f : float or array_like, shape (M,), optional
        Delta_f in 1/s (default 0).
    steering_lag_s : float or array_like, shape (M,), optional
        A first-order lag between the commanded and actual steering rates, s (default 0: none).
    eta_loop_gain : float, optional
        k >= 0, the paper's first mitigation, a local acceleration (torque) feedback loop on eta:
        nu_applied = nu + k (nu - eta_dot), which turns g1 into g1 (1 + k) / (1 + k g1).
    saturate : bool, optional
        Apply the actuator limits (default True; False is the paper's unlimited case).

    Raises
    ------
    PlantError
        If a multiplier is not positive, a time constant negative or a shape wrong.
    """

    robot: RobotParams
    delta_g: tuple | np.ndarray = (1.0, 1.0, 1.0)
    delta_f: float | np.ndarray = 0.0
    steering_lag_s: float | np.ndarray = 0.0
    eta_loop_gain: float = 0.0
    saturate: bool = True

    def __post_init__(self):
        object.__setattr__(self, "delta_g", numbers("delta_g", self.delta_g, _POSITIVE, width=3, error=PlantError))
        object.__setattr__(self, "delta_f", numbers("delta_f", self.delta_f, Range(), error=PlantError))
        object.__setattr__(self, "steering_lag_s", numbers("steering_lag_s", self.steering_lag_s,
                                                           Range(0.0, unit="s"), error=PlantError))
        number("eta_loop_gain", self.eta_loop_gain, _NONNEG, error=PlantError)

    @property
    def runs(self) -> int:
        """Number of runs the parameters describe (1 if all are scalars)."""
        sizes = [self.delta_g.shape[0] if self.delta_g.ndim == 2 else 1,
                 np.size(self.delta_f), np.size(self.steering_lag_s)]
        return max(sizes)

    def select(self, rows) -> "UncertainPlant":
        """The plant of some of the runs.

        Parameters
        ----------
        rows : array_like of int
            Indices into the M runs.

        Returns
        -------
        UncertainPlant
            The plant of those runs.
        """
        g, f, tau = self.delta_g, self.delta_f, self.steering_lag_s
        return replace(self, delta_g=g[rows] if g.ndim == 2 else g, delta_f=f[rows] if f.ndim else f,
                       steering_lag_s=tau[rows] if tau.ndim else tau)

    @property
    def effective_g1(self) -> np.ndarray:
        g1 = self.delta_g[..., 0]
        k = self.eta_loop_gain
        return g1 * (1.0 + k) / (1.0 + k * g1)

    kind = PlantKind.UNCERTAIN

    @property
    def integrated_robot(self) -> RobotParams:
        """The robot whose kinematics the plant integrates."""
        return self.robot

    def packed(self, m: int) -> np.ndarray:
        """The parameters of m runs as the kernels read them.

        Parameters
        ----------
        m : int
            Number of runs.

        Returns
        -------
        numpy.ndarray, shape (m, PlantPack.SIZE)
            Laid out as fieldplan.controller.layouts.PlantPack.
        """
        pp = np.zeros((m, PP.SIZE))
        pp[:, PP.G1:PP.G3 + 1] = np.broadcast_to(self.delta_g, (m, 3))
        pp[:, PP.DELTA_F] = np.broadcast_to(self.delta_f, (m,))
        pp[:, PP.SERVO_TAU] = np.broadcast_to(self.steering_lag_s, (m,))
        pp[:, PP.G1_EFFECTIVE] = np.broadcast_to(self.effective_g1, (m,))
        return pp


@dataclass(frozen=True)
class FullDynamicsPlant(_CompiledPlant):
    """Plant (c): the dynamics (10) driven by the commanded wheel torques, with true parameters that
    differ from the controller's nominal ones.

    Steering rates follow the command exactly (servo), within the rate limit when ``saturate``.

    Parameters
    ----------
    robot : RobotParams
        The nominal robot (its actuator limits apply).
    true_robot : RobotParams
        The robot as it is (mass, inertia...).
    rolling_resistance : float or array_like, shape (M,), optional
        Coefficient c_rr in [0, 1): a force c_rr m g / 4 per wheel against its rolling (smoothed
        sign, 1 cm/s); default 0.
    saturate : bool, optional
        Apply the actuator limits (default True).
    mass_scale : float or array_like, shape (M,), optional
        Factor on all masses and inertias of ``true_robot`` per run (default 1).

    Raises
    ------
    PlantError
        If a coefficient is out of range or the per-run shapes differ.
    """

    robot: RobotParams
    true_robot: RobotParams
    rolling_resistance: float | np.ndarray = 0.0
    saturate: bool = True
    mass_scale: float | np.ndarray = 1.0

    def __post_init__(self):
        rr = numbers("rolling_resistance", self.rolling_resistance, Range(0.0, 1.0, hi_open=True), error=PlantError)
        ms = numbers("mass_scale", self.mass_scale, _POSITIVE, error=PlantError)
        if ms.ndim and rr.ndim and ms.shape != rr.shape:
            raise PlantError(f"mass_scale {ms.shape} and rolling_resistance {rr.shape}: expected one "
                             "value per run for both")
        object.__setattr__(self, "mass_scale", ms)
        object.__setattr__(self, "rolling_resistance", rr)

    @property
    def runs(self) -> int:
        return int(max(np.size(self.mass_scale), np.size(self.rolling_resistance)))

    def select(self, rows) -> "FullDynamicsPlant":
        """The plant of some of the runs.

        Parameters
        ----------
        rows : array_like of int
            Indices into the M runs.

        Returns
        -------
        FullDynamicsPlant
            The plant of those runs.
        """
        ms, rr = self.mass_scale, self.rolling_resistance
        return replace(self, mass_scale=ms[rows] if ms.ndim else ms,
                       rolling_resistance=rr[rows] if rr.ndim else rr)

    kind = PlantKind.FULL_DYNAMICS

    @property
    def integrated_robot(self) -> RobotParams:
        """The robot whose dynamics the plant integrates (the true one)."""
        return self.true_robot

    def packed(self, m: int) -> np.ndarray:
        """The parameters of m runs as the kernels read them: the mass factor and the
        rolling-resistance force c_rr m g / 4 per wheel.

        Parameters
        ----------
        m : int
            Number of runs.

        Returns
        -------
        numpy.ndarray, shape (m, PlantPack.SIZE)
            Laid out as fieldplan.controller.layouts.PlantPack.
        """
        pp = np.zeros((m, PP.SIZE))
        pp[:, PP.MASS_SCALE] = np.broadcast_to(self.mass_scale, (m,))
        pp[:, PP.ROLL_FORCE] = np.broadcast_to(self.rolling_resistance, (m,)) * \
            self.true_robot.total_mass_kg * 9.81 / 4.0
        return pp
