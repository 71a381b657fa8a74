"""Closed-loop simulation: the controller at a fixed rate, the plant integrated in between.

The controller samples the state every ``dt_control_s`` seconds and its command is held (zero
order) while the plant is integrated over the period with classical fourth-order Runge-Kutta
(``substeps`` steps per period). The loop runs compiled, one run after the other
(fieldplan.controller.loop_kernels.run_chunk), with the same law, plants and integrator that
:meth:`FeedbackLinearizingController.step` and the plants' ``derivative`` and ``step`` give
over arrays; :func:`simulate` is :func:`simulate_batch` with one run, so both give the same
numbers.

A reference is a :class:`fieldplan.controller.references.Reference`: its ``xi_at(t)`` gives the
pose and its derivatives for all the control steps of a chunk at once, and ``steer_at(t)`` the
four wheel angles to steer to while it is at rest, which the controller needs at a stop between
two motions.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

from fieldplan import FieldplanError
from fieldplan.angles import wrap_mpi_pi_upper
from .control import FeedbackLinearizingController, pack_controller
from .motion import path_motion
from .mujoco_plant import MujocoPlant
from .robot_loop import robot_loop
from .sensing import SensingSpec
from .dynamics import pack_robot
from .kinematics import steering_from_twist
from .layouts import Rec
from .params import RobotParams
from .plants import FullDynamicsPlant, UncertainPlant
from .references import Reference
from .spec import CONTROL_PERIOD_S
from .states import STATE_SIZE, state_from_twist, twist_norm

class RunStatus(enum.StrEnum):
    """How a closed-loop run ended (equal to, and written as, its value)."""

    TRACKED = "tracked"            # within the divergence threshold to the end
    DIVERGED = "diverged"          # the position error passed the threshold (or the state blew up)
    SINGULAR = "singular"          # the controller met a singular delta while tracking


TRACKED, DIVERGED, SINGULAR_RUN = RunStatus.TRACKED, RunStatus.DIVERGED, RunStatus.SINGULAR


class SimulationError(FieldplanError):
    """Bad simulation arguments or reference."""


@dataclass(frozen=True)
class SimResult:
    """One closed-loop run with its time series (K control steps).

    Parameters
    ----------
    t : numpy.ndarray, shape (K,)
        Time, s.
    pose, reference, error : numpy.ndarray, shape (K, 3)
        Robot pose, reference pose and reference - pose (heading wrapped to (-pi, pi]); m, m, rad.
    beta : numpy.ndarray, shape (K, 4)
        Steering angles, rad.
    speed : numpy.ndarray, shape (K,)
        The robot's speed (root mean square of its wheel centres'), m/s.
    pair : numpy.ndarray of int, shape (K,)
        The steering pair the law used (index into fieldplan.controller.STEERING_PAIRS).
    eta, kappa, nu : numpy.ndarray, shape (K,)
        Mobility input, kappa(delta) and the commanded eta acceleration, in that pair's chart.
    zeta : numpy.ndarray, shape (K, 2)
        Commanded steering rates of the pair's wheels, rad/s.
    steering_rates, wheel_torques : numpy.ndarray, shape (K, 4)
        Commanded rates of all wheels (rad/s) and torques (N m).
    clipped : numpy.ndarray of bool, shape (K, 3)
        Steering-rate, torque, wheel-speed limit exceeded by the command.
    command_status : numpy.ndarray of int, shape (K,)
        The law's status at each step.
    max_position_error, rms_position_error : float
        Over the run while tracked, m.
    max_kappa : float
        Largest kappa while engaged.
    status : str
        A RunStatus: 'tracked', 'diverged' (position error beyond the threshold or a non-finite
        state) or 'singular' (delta singular while engaged).
    message : str
        When and why, for people.
    """

    t: np.ndarray
    pose: np.ndarray
    reference: np.ndarray
    error: np.ndarray
    beta: np.ndarray
    speed: np.ndarray
    pair: np.ndarray
    eta: np.ndarray
    kappa: np.ndarray
    nu: np.ndarray
    zeta: np.ndarray
    steering_rates: np.ndarray
    wheel_torques: np.ndarray
    clipped: np.ndarray
    command_status: np.ndarray
    max_position_error: float
    rms_position_error: float
    max_kappa: float
    status: str
    message: str

    @property
    def success(self) -> bool:
        return self.status == TRACKED


@dataclass(frozen=True)
class BatchResult:
    """M runs: per-run summaries and, when recorded, the time series.

    Parameters
    ----------
    max_position_error, rms_position_error, max_kappa : numpy.ndarray, shape (M,)
        As in :class:`SimResult`, per run.
    status : numpy.ndarray of str, shape (M,)
        RunStatus values.
    diverged_at : numpy.ndarray, shape (M,)
        Time of divergence in s, nan where the run did not diverge.
    clipped_fraction : numpy.ndarray, shape (M, 3)
        Share of control steps with a limit hit (steering rate, torque, wheel speed).
    series : dict of numpy.ndarray, optional
        With ``record=True``: the fields of :class:`SimResult` as (M, K, ...) arrays; rows after
        a run's end are nan, its command_status -1 there.
    """

    max_position_error: np.ndarray
    rms_position_error: np.ndarray
    max_kappa: np.ndarray
    status: np.ndarray               # (M,) str
    diverged_at: np.ndarray          # (M,) s, nan where the run did not diverge
    clipped_fraction: np.ndarray     # (M, 3) share of control steps with a limit hit
    series: dict = field(default_factory=dict)


def _check_reference(reference, duration_s):
    if not isinstance(reference, Reference):
        raise SimulationError("reference: expected a fieldplan.controller.references.Reference "
                              f"(duration_s and xi_at), got {type(reference).__name__}")
    d = float(reference.duration_s if duration_s is None else duration_s)
    if not (np.isfinite(d) and d > 0):
        raise SimulationError(f"duration_s: expected a positive number of seconds, got {d!r}")
    return d


def _samples(reference, t):
    """(xi, xi_dot, xi_ddot) at times t (N,), each (N, 3), checked, and the four wheel angles
    to steer to at rest (N, 4) (the reference's ``steer_at``; nan where it has none)."""
    steer = np.asarray(reference.steer_at(t), dtype=float)
    if steer.shape != (len(t), 4):
        raise SimulationError(f"reference.steer_at: expected shape ({len(t)}, 4), got {steer.shape}")
    try:
        out = tuple(np.asarray(a, dtype=float) for a in reference.xi_at(t))
    except (TypeError, ValueError) as exc:
        raise SimulationError(f"reference.xi_at: expected (xi, xi_dot, xi_ddot), {exc}") from None
    if len(out) != 3:
        raise SimulationError(f"reference.xi_at: expected (xi, xi_dot, xi_ddot), got {len(out)} arrays")
    for name, a in zip(("xi", "xi_dot", "xi_ddot"), out):
        if a.shape != (len(t), 3):
            raise SimulationError(f"reference.xi_at {name}: expected shape ({len(t)}, 3), got {a.shape}")
        bad = ~np.all(np.isfinite(a), axis=1)
        if bad.any():
            i = int(np.argmax(bad))
            raise SimulationError(f"reference({t[i]:g}) {name}: expected finite values, got {a[i]}")
    return out + (steer,)


#: Control steps of reference samples computed at once.
_CHUNK = 1000
#: Run-steps (runs x control steps) of one call of the compiled loop, about a second: a long
#: batch returns to Python that often, so that Ctrl-C and SIGTERM stop it promptly (a chunk
#: boundary changes no result).
RUN_STEPS_PER_CALL = 2_000_000


def initial_state(reference, robot: RobotParams) -> np.ndarray:
    """The state on the reference at t = 0, moving with it; at rest, with the wheels set for the
    way the reference starts to move (its acceleration): where simulate starts a run.

    Parameters
    ----------
    reference : Reference
        The reference.
    robot : RobotParams
        The robot.

    Returns
    -------
    numpy.ndarray, shape (State.SIZE,)
        The chart-free state (fieldplan.controller.layouts.State).
    """
    xi, xid, xidd, _ = _samples(reference, np.zeros(1))
    m = path_motion(xi, xid, xidd, robot)
    xi, tw, start = xi[0], m.twist[0], m.twist_rate[0]
    return state_from_twist(xi, tw, robot, at_rest=start if np.any(start != 0) else None)


def simulate(reference, robot: RobotParams, controller: FeedbackLinearizingController, plant,
             dt_control_s: float = CONTROL_PERIOD_S, duration_s: float | None = None, x0=None,
             divergence_threshold_m: float = 1.0, substeps: int = 1, sensing=None) -> SimResult:
    """Run one closed loop and keep its time series.

    Parameters
    ----------
    reference : Reference
        What to track (:class:`fieldplan.controller.references.Reference`).
    robot : RobotParams
        The robot (initial state).
    controller : FeedbackLinearizingController
        The law.
    plant : UncertainPlant, FullDynamicsPlant or MujocoPlant
        The plant of one run (the physics plant runs the robot's loop: the tracker, then the
        physics over each control period).
    dt_control_s : float, optional
        Control period, s (default CONTROL_PERIOD_S, 0.01).
    duration_s : float, optional
        Time to simulate, s (default the reference's).
    x0 : array_like, shape (10,) or (7,), optional
        Initial chart-free state (default on the reference, moving with it).
    divergence_threshold_m : float, optional
        Position error at which the run counts as diverged, m (default 1).
    substeps : int, optional
        RK4 steps per control period (default 1).
    sensing : SensingSpec, optional
        What the controller measures (default the plant's own state); give ``dt_control_s``
        its control period.

    Returns
    -------
    SimResult
        The run.

    Raises
    ------
    SimulationError
        If an argument or the reference is bad.

    Examples
    --------
    The paper's case, Delta_g = diag(1.1, 0.98, 0.98), on a 2 m curve at 0.8 m/s:

    >>> from fieldplan import controller as C
    >>> robot = C.RobotParams.default()
    >>> ref = C.CurveReference(speed_m_s=0.8, min_radius_m=2.0, straight_m=4.0)
    >>> res = C.simulate(ref, robot, C.FeedbackLinearizingController(robot),
    ...                  C.UncertainPlant(robot, delta_g=(1.1, 0.98, 0.98)))
    >>> res.status, bool(res.max_position_error < 0.01), float(res.t[-1])
    ('tracked', True, 10.0)
    """
    res = simulate_batch(reference, robot, controller, plant, runs=1, dt_control_s=dt_control_s,
                         duration_s=duration_s, x0=x0, divergence_threshold_m=divergence_threshold_m,
                         substeps=substeps, record=True, sensing=sensing)
    s = {k: v[0] for k, v in res.series.items()}
    status = str(res.status[0])
    if status == DIVERGED:
        msg = f"diverged at t = {res.diverged_at[0]:.2f} s"
    elif status == SINGULAR_RUN:
        msg = "delta(chi) was singular while the controller was engaged"
    else:
        msg = f"tracked, max position error {res.max_position_error[0]:.3g} m"
    return SimResult(t=s["t"], pose=s["pose"], reference=s["reference"], error=s["error"],
                     beta=s["beta"], speed=s["speed"], pair=s["pair"],
                     eta=s["eta"], kappa=s["kappa"], nu=s["nu"], zeta=s["zeta"],
                     steering_rates=s["steering_rates"], wheel_torques=s["wheel_torques"],
                     clipped=s["clipped"], command_status=s["command_status"],
                     max_position_error=float(res.max_position_error[0]),
                     rms_position_error=float(res.rms_position_error[0]),
                     max_kappa=float(res.max_kappa[0]), status=status, message=msg)


def simulate_batch(reference, robot: RobotParams, controller: FeedbackLinearizingController,
                   plant, runs: int | None = None, dt_control_s: float = CONTROL_PERIOD_S,
                   duration_s: float | None = None, x0=None, divergence_threshold_m: float = 1.0,
                   substeps: int = 1, record: bool = False, groups=None, sensing=None) -> BatchResult:
    """M closed loops at once, one per set of plant parameters (plant arrays of length M).

    Each run is the compiled loop (fieldplan.controller.loop_kernels.run_chunk): the law's command held over the
    control period while the plant is integrated by RK4. A run that diverges is frozen at its last
    finite state.

    Parameters
    ----------
    reference : Reference or sequence of Reference
        One reference for all runs, or G references with ``groups`` (then each run ends at its
        own reference's duration; the numbers are the same as running the groups apart).
    robot : RobotParams
        The robot (initial states).
    controller : FeedbackLinearizingController
        The law.
    plant : UncertainPlant, FullDynamicsPlant or MujocoPlant
        Parameters for 1 or M runs.
    runs : int, optional
        M (default the plant's number of runs).
    dt_control_s : float, optional
        Control period, s (default CONTROL_PERIOD_S, 0.01).
    duration_s : float, optional
        Time to simulate, s (one reference; default its duration).
    x0 : array_like, shape (10,) or (M, 10), optional
        Initial chart-free states, or their first 7 columns (default on the reference, moving
        with it).
    divergence_threshold_m : float, optional
        Position error at which a run counts as diverged, m (default 1).
    substeps : int, optional
        RK4 steps per control period (default 1).
    record : bool, optional
        Keep every run's time series (memory M x K x 25 floats; default False).
    groups : array_like of int, shape (M,), optional
        Each run's reference index, with a sequence of references.
    sensing : SensingSpec, optional
        What the controller measures (default the plant's own state): GNSS fixes fused with
        wheel odometry (fieldplan.controller.sensing.Estimator), each run's noise seeded by its
        index; the record and the errors are the true robot's. Give ``dt_control_s`` its
        control period.

    Returns
    -------
    BatchResult
        Per-run summaries, and the series with ``record``.

    Raises
    ------
    SimulationError
        If an argument, a reference or the plant is bad.

    Examples
    --------
    >>> from fieldplan import controller as C
    >>> robot = C.RobotParams.default()
    >>> ref = C.CurveReference(speed_m_s=0.8, min_radius_m=2.0, straight_m=4.0)
    >>> plant = C.UncertainPlant(robot, delta_g=[(1.1, 0.98, 0.98), (0.9, 1.02, 1.02)])
    >>> res = C.simulate_batch(ref, robot, C.FeedbackLinearizingController(robot), plant)
    >>> list(res.status), bool((res.max_position_error < 0.01).all())
    (['tracked', 'tracked'], True)
    """
    m = int(runs if runs is not None else getattr(plant, "runs", 1))
    if getattr(plant, "runs", 1) not in (1, m):
        raise SimulationError(f"plant: parameters for {plant.runs} runs, expected 1 or runs = {m}")
    if isinstance(reference, (list, tuple)):
        if not reference:
            raise SimulationError("reference: expected at least one reference")
        refs = list(reference)
        durs = np.array([_check_reference(r, None) for r in refs])
        g = np.asarray(groups)
        if g.shape != (m,) or not np.issubdtype(g.dtype, np.integer) or g.min() < 0 or g.max() >= len(refs):
            raise SimulationError(f"groups: expected {m} reference indices in [0, {len(refs) - 1}]")
    else:
        refs = [reference]
        durs = np.array([_check_reference(reference, duration_s)])
        g = np.zeros(m, dtype=int)
    if not (isinstance(dt_control_s, (int, float)) and np.isfinite(dt_control_s) and dt_control_s > 0):
        raise SimulationError(f"dt_control_s: expected a positive number of seconds, got {dt_control_s!r}")
    if not (isinstance(substeps, int) and substeps >= 1):
        raise SimulationError(f"substeps: expected a positive integer, got {substeps!r}")
    if x0 is None:
        starts = [initial_state(r, robot) for r in refs]
        state = np.stack([starts[k] for k in g])
    else:
        x = np.asarray(x0, dtype=float)
        if x.shape not in ((STATE_SIZE,), (m, STATE_SIZE), (7,), (m, 7)) or not np.all(np.isfinite(x)):
            raise SimulationError(f"x0: expected finite shape ({STATE_SIZE},) or ({m}, {STATE_SIZE}), "
                                  f"got {x.shape}")
        if x.shape[-1] == 7:
            x = np.concatenate([x, np.zeros(x.shape[:-1] + (STATE_SIZE - 7,))], -1)
        state = np.tile(x, (m, 1)) if x.ndim == 1 else x.copy()
        # the direction to unit length, the speed the other way (the same twist)
        norm = twist_norm(state[:, 4:7], robot)
        if np.any(norm == 0):
            raise SimulationError("x0: its twist direction (columns 5-7) is zero; "
                                  "fieldplan.controller.state_from_twist makes a state")
        state[:, 3] *= norm
        state[:, 4:7] /= norm[:, None]
    steps_run = np.round(durs / dt_control_s).astype(int)[g]       # last control step of each run
    if not isinstance(plant, (UncertainPlant, FullDynamicsPlant, MujocoPlant)):
        raise SimulationError(f"plant: expected an UncertainPlant, a FullDynamicsPlant or a MujocoPlant, got "
                              f"{type(plant).__name__}")
    if sensing is not None and not isinstance(sensing, SensingSpec):
        raise SimulationError(f"sensing: expected a SensingSpec, got {type(sensing).__name__}")
    if isinstance(plant, MujocoPlant) or (sensing is not None and not sensing.ideal):
        full = _accumulators(m)
        rec = np.full((m, int(steps_run.max()) + 2, Rec.SIZE) if record else (0, 0, Rec.SIZE), np.nan)
        robot_loop(refs, durs, g, state, steps_run, robot, controller, plant, dt_control_s,
                   divergence_threshold_m, full, rec, sensing, substeps)
        series = _series(rec, dt_control_s, robot) if record else {}
    else:
        full, series = _loop(refs, durs, g, state, steps_run, robot, controller, plant, dt_control_s,
                             substeps, divergence_threshold_m, record)
    max_err, sq_err, max_kap, n_live = full["max_err"], full["sq_err"], full["max_kap"], full["n_live"]
    diverged_at, singular, clip_count = full["diverged_at"], full["singular"], full["clip_count"]
    status = np.where(~np.isnan(diverged_at), DIVERGED,
                      np.where(singular, SINGULAR_RUN, TRACKED)).astype(object)
    n = np.maximum(n_live, 1)          # RMS and shares over the samples while the run was tracked
    return BatchResult(max_position_error=max_err, rms_position_error=np.sqrt(sq_err / n),
                       max_kappa=max_kap, status=status, diverged_at=diverged_at,
                       clipped_fraction=clip_count / n[:, None], series=series)


def _accumulators(m):
    """Per-run summaries while simulating: alive, max / squared error, max kappa, samples
    while tracked, singular, divergence time, clipped-step counts."""
    return {"alive": np.ones(m, bool), "max_err": np.zeros(m), "sq_err": np.zeros(m),
            "max_kap": np.zeros(m), "n_live": np.zeros(m), "singular": np.zeros(m, bool),
            "diverged_at": np.full(m, np.nan), "clip_count": np.zeros((m, 3))}


def reference_tables(refs, durs, k, dt_control_s, chunk=None):
    """Reference samples of control steps k .. k + chunk - 1 (default _CHUNK) of G references
    with durations durs (s), each array (G, chunk, .): xi, xi_dot, xi_ddot (3) and the wheel
    angles to steer to at rest (4), at min(step * dt_control_s, duration); past a reference's
    end its end pose held at rest (xi_dot and xi_ddot zero: the end's own acceleration, the
    deceleration into it, would hold the robot xi_ddot / kp off the pose)."""
    times = np.arange(k, k + (_CHUNK if chunk is None else chunk)) * dt_control_s
    tables = []
    for r, d in zip(refs, durs):
        xi, xd, xdd, steer = _samples(r, np.minimum(times, d))
        past = (times > d)[:, None]
        tables.append((xi, np.where(past, 0.0, xd), np.where(past, 0.0, xdd), steer))
    return tuple(np.stack([tb[j] for tb in tables]) for j in range(4))


def _loop(refs, durs, g, state, steps_run, robot, controller, plant, dt_control_s, substeps,
          threshold, record):
    """The compiled closed loop (fieldplan.controller.loop_kernels.run_chunk), one chunk of reference samples
    at a time; with ``record`` also every run's time series."""
    from . import loop_kernels
    m = len(g)
    acc = _accumulators(m)
    state = np.ascontiguousarray(state, dtype=float)
    packs = (pack_robot(robot), pack_robot(plant.robot), pack_robot(plant.integrated_robot),
             pack_controller(controller))
    groups, last = np.ascontiguousarray(g, dtype=np.int64), steps_run.astype(np.int64)
    k_end = int(last.max()) + 1                      # control steps of the longest run
    rec = np.full((m, k_end + 1, Rec.SIZE) if record else (0, 0, Rec.SIZE), np.nan)
    pending = np.zeros(m, bool)
    pairs = np.full(m, -1, dtype=np.int64)
    chunk = int(max(1, min(_CHUNK, RUN_STEPS_PER_CALL // max(m, 1))))
    for k in range(0, k_end, chunk):
        table = tuple(np.ascontiguousarray(a) for a in reference_tables(refs, durs, k, dt_control_s, chunk))
        moving = loop_kernels.run_chunk(k, min(k + chunk, k_end), float(dt_control_s), substeps,
                                   float(threshold), *table, groups, last, state, pairs, int(plant.kind),
                                   plant.packed(m), bool(plant.saturate), *packs, acc["alive"],
                                   acc["max_err"], acc["sq_err"], acc["max_kap"], acc["n_live"],
                                   acc["singular"], acc["diverged_at"], acc["clip_count"], rec, pending)
        if moving == 0:
            break
    return acc, (_series(rec, dt_control_s, robot) if record else {})


def _series(rec, dt_control_s, robot):
    """The time series (M, K, ...) of the runs from the compiled loop's rows (M, K', Rec.SIZE)
    (as loop_kernels._record keeps them): K is the longest run's number of rows; the rows after a
    shorter run's end are nan, its command_status there -1."""
    kept = ~np.isnan(rec[:, :, Rec.STATUS])
    rec = rec[:, :int(kept.sum(axis=1).max())]
    pose, ref = rec[..., Rec.STATE:Rec.STATE + 3], rec[..., Rec.REF:Rec.REF + 3]
    err = ref - pose
    err[..., 2] = wrap_mpi_pi_upper(err[..., 2])
    status = rec[..., Rec.STATUS]
    rows = ~np.isnan(status)
    beta = np.full(rec.shape[:2] + (4,), np.nan)
    beta[rows] = steering_from_twist(rec[..., Rec.STATE + 4:Rec.STATE + 7][rows], robot).beta
    pair = np.where(rows, rec[..., Rec.PAIR], -1).astype(int)
    return {"t": np.broadcast_to(np.arange(rec.shape[1]) * dt_control_s, rec.shape[:2]).copy(),
            "pose": pose, "reference": ref, "error": err, "beta": beta,
            "speed": rec[..., Rec.STATE + 3], "pair": pair,
            "eta": rec[..., Rec.ETA], "kappa": rec[..., Rec.KAPPA], "nu": rec[..., Rec.NU],
            "zeta": rec[..., Rec.ZETA:Rec.ZETA + 2], "steering_rates": rec[..., Rec.RATES:Rec.RATES + 4],
            "wheel_torques": rec[..., Rec.TORQUES:Rec.TORQUES + 4],
            "clipped": rec[..., Rec.CLIPPED:Rec.CLIPPED + 3] > 0.5,
            "command_status": np.where(np.isnan(status), -1, status).astype(int)}
