"""Closed-loop simulation: the controller at a fixed rate, the plant integrated in between.

The controller samples the state every ``dt_control`` seconds and its command is held (zero
order) while the plant is integrated over the period with classical fourth-order Runge-Kutta
(``substeps`` steps per period). Everything is vectorized over M runs that share one
reference; :func:`simulate` is :func:`simulate_batch` with one run, so both give the same numbers.

A reference is any object with ``duration`` (s) and ``__call__(t) -> (xi, xi_dot, xi_ddot)``,
each (3,). It may also have ``xi_at(t)`` giving the same for times t (N,) as (N, 3) arrays (used
instead of one call per control step) and ``steer_at(t)`` -> (N, 2), the wheel 1, 2 angles to
steer to while it is at rest (nan where it has none), which the controller needs at a stop
between two motions.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

from fieldplan import FieldplanError
from fieldplan.angles import wrap_mpi_pi_upper
from .control import LOW_SPEED, SINGULAR, FeedbackLinearizingController
from .kinematics import steering_from_twist, wheel_angles
from .decoupling import rotation_transpose
from .layouts import Rec
from .params import RobotParams
from .plants import STATE_SIZE, FullDynamicsPlant, UncertainPlant

class RunStatus(enum.StrEnum):
    """How a closed-loop run ended (equal to, and written as, its value)."""

    TRACKED = "tracked"            # within the divergence threshold to the end
    DIVERGED = "diverged"          # the position error passed the threshold (or the state blew up)
    SINGULAR = "singular"          # the controller met a singular delta while tracking


TRACKED, DIVERGED, SINGULAR_RUN = RunStatus.TRACKED, RunStatus.DIVERGED, RunStatus.SINGULAR
NUMPY, COMPILED = "numpy", "compiled"
ENGINES = ("auto", NUMPY, COMPILED)


class SimulationError(FieldplanError):
    """Bad simulation arguments or reference."""


@dataclass(frozen=True)
class SimResult:
    """One closed-loop run.

    t (K,) s; pose (K, 3), reference (K, 3), error (K, 3) (reference - pose, heading wrapped);
    beta (K, 4); eta (K,); kappa (K,); nu (K,); zeta (K, 2); steering_rates (K, 4);
    wheel_torques (K, 4); clipped (K, 3) bool (steering rate, torque, wheel speed);
    command_status (K,) int. max/rms position error in m; status: 'tracked', 'diverged'
    (position error beyond the threshold or a non-finite state) or 'singular' (delta singular
    while engaged); message says when and why.
    """

    t: np.ndarray
    pose: np.ndarray
    reference: np.ndarray
    error: np.ndarray
    beta: np.ndarray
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
    """M runs: per-run summaries (M,) and, when recorded, the series (M, K, ...)."""

    max_position_error: np.ndarray
    rms_position_error: np.ndarray
    max_kappa: np.ndarray
    status: np.ndarray               # (M,) str
    diverged_at: np.ndarray          # (M,) s, nan where the run did not diverge
    clipped_fraction: np.ndarray     # (M, 3) share of control steps with a limit hit
    series: dict = field(default_factory=dict)


def _check_reference(reference, duration):
    if not callable(reference) or not hasattr(reference, "duration"):
        raise SimulationError("reference: expected a callable with a 'duration' attribute, "
                              f"got {type(reference).__name__}")
    d = float(reference.duration if duration is None else duration)
    if not (np.isfinite(d) and d > 0):
        raise SimulationError(f"duration: expected a positive number of seconds, got {d!r}")
    return d


def _sample(reference, t):
    try:
        out = reference(t)
        xi, xid, xidd = (np.asarray(a, dtype=float) for a in out)
    except (TypeError, ValueError) as exc:
        raise SimulationError(f"reference({t:g}): expected (xi, xi_dot, xi_ddot), {exc}") from None
    for name, a in (("xi", xi), ("xi_dot", xid), ("xi_ddot", xidd)):
        if a.shape != (3,):
            raise SimulationError(f"reference({t:g}) {name}: expected shape (3,), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise SimulationError(f"reference({t:g}) {name}: expected finite values, got {a}")
    return xi, xid, xidd


def _samples(reference, t):
    """(xi, xi_dot, xi_ddot) at times t (N,), each (N, 3), checked, and the wheel 1, 2 angles
    to steer to at rest (N, 2) (the reference's ``steer_at``; nan where it has none): the
    reference's ``xi_at`` when it has one (all times at once), else one call per time."""
    steer_at = getattr(reference, "steer_at", None)
    steer = np.full((len(t), 2), np.nan) if steer_at is None else np.asarray(steer_at(t), dtype=float)
    if steer.shape != (len(t), 2):
        raise SimulationError(f"reference.steer_at: expected shape ({len(t)}, 2), got {steer.shape}")
    many = getattr(reference, "xi_at", None)
    if many is None:
        rows = [_sample(reference, float(ti)) for ti in t]
        return tuple(np.stack([r[j] for r in rows]) for j in range(3)) + (steer,)
    try:
        out = tuple(np.asarray(a, dtype=float) for a in many(t))
    except (TypeError, ValueError) as exc:
        raise SimulationError(f"reference.xi_at: expected (xi, xi_dot, xi_ddot), {exc}") from None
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
    """The state (8,) on the reference at t = 0, moving with it (wheels set, eta matched)."""
    xi, xid, _ = _sample(reference, 0.0)
    tw = rotation_transpose(np.array([xi[2]]))[0].T @ xid
    s = steering_from_twist(tw, robot)
    return np.array([xi[0], xi[1], xi[2], s.eta, s.beta[0], s.beta[1], 0.0, 0.0])


def simulate(reference, robot: RobotParams, controller: FeedbackLinearizingController, plant,
             dt_control: float = 0.01, duration: float | None = None, x0=None,
             divergence_threshold_m: float = 1.0, substeps: int = 1, engine: str = "auto") -> SimResult:
    """Run one closed loop; returns a :class:`SimResult` with the full time series (engine:
    as for :func:`simulate_batch`)."""
    res = simulate_batch(reference, robot, controller, plant, runs=1, dt_control=dt_control,
                         duration=duration, x0=x0, divergence_threshold_m=divergence_threshold_m,
                         substeps=substeps, record=True, engine=engine)
    s = {k: v[0] for k, v in res.series.items()}
    status = str(res.status[0])
    if status == DIVERGED:
        msg = f"diverged at t = {res.diverged_at[0]:.2f} s"
    elif status == SINGULAR_RUN:
        msg = "delta(chi) was singular while the controller was engaged"
    else:
        msg = f"tracked, max position error {res.max_position_error[0]:.3g} m"
    return SimResult(t=s["t"], pose=s["pose"], reference=s["reference"], error=s["error"],
                     beta=s["beta"], eta=s["eta"], kappa=s["kappa"], nu=s["nu"], zeta=s["zeta"],
                     steering_rates=s["steering_rates"], wheel_torques=s["wheel_torques"],
                     clipped=s["clipped"], command_status=s["command_status"],
                     max_position_error=float(res.max_position_error[0]),
                     rms_position_error=float(res.rms_position_error[0]),
                     max_kappa=float(res.max_kappa[0]), status=status, message=msg)


def simulate_batch(reference, robot: RobotParams, controller: FeedbackLinearizingController,
                   plant, runs: int | None = None, dt_control: float = 0.01,
                   duration: float | None = None, x0=None, divergence_threshold_m: float = 1.0,
                   substeps: int = 1, record: bool = False, groups=None,
                   engine: str = "auto") -> BatchResult:
    """M closed loops at once, one per set of plant parameters (plant arrays of length M).

    reference: one reference for all runs, or a sequence of G references with ``groups`` (M,)
    giving each run's (then each run ends at its own reference's duration; the numbers are the
    same as running the groups apart). x0: (8,) or (M, 8) initial states (default: on the
    reference, moving with it). A run that diverges is frozen at its last finite state.
    record=True keeps the time series (memory M x K x 30 floats; one reference only).
    engine: 'numpy' runs the loop in array operations across runs; 'compiled' runs the same
    arithmetic compiled per run (controller._compiled, several times faster; UncertainPlant
    and FullDynamicsPlant, time series for one run only); 'auto' (default) takes 'compiled'
    where it applies.
    The two agree to rounding (tested to 1e-9 on tracked runs).
    """
    m = int(runs if runs is not None else getattr(plant, "runs", 1))
    if getattr(plant, "runs", 1) not in (1, m):
        raise SimulationError(f"plant: parameters for {plant.runs} runs, expected 1 or runs = {m}")
    if isinstance(reference, (list, tuple)):
        if not reference:
            raise SimulationError("reference: expected at least one reference")
        if record:
            raise SimulationError("record: time series are kept for one reference only")
        refs = list(reference)
        durs = np.array([_check_reference(r, None) for r in refs])
        g = np.asarray(groups)
        if g.shape != (m,) or not np.issubdtype(g.dtype, np.integer) or g.min() < 0 or g.max() >= len(refs):
            raise SimulationError(f"groups: expected {m} reference indices in [0, {len(refs) - 1}]")
    else:
        refs = [reference]
        durs = np.array([_check_reference(reference, duration)])
        g = np.zeros(m, dtype=int)
    if not (isinstance(dt_control, (int, float)) and np.isfinite(dt_control) and dt_control > 0):
        raise SimulationError(f"dt_control: expected a positive number of seconds, got {dt_control!r}")
    if not (isinstance(substeps, int) and substeps >= 1):
        raise SimulationError(f"substeps: expected a positive integer, got {substeps!r}")
    if x0 is None:
        starts = [initial_state(r, robot) for r in refs]
        state = np.stack([starts[k] for k in g])
    else:
        x = np.asarray(x0, dtype=float)
        if x.shape not in ((STATE_SIZE,), (m, STATE_SIZE), (6,), (m, 6)) or not np.all(np.isfinite(x)):
            raise SimulationError(f"x0: expected finite shape (8,) or ({m}, 8), got {x.shape}")
        if x.shape[-1] == 6:
            x = np.concatenate([x, np.zeros(x.shape[:-1] + (2,))], -1)
        state = np.tile(x, (m, 1)) if x.ndim == 1 else x.copy()
    steps_run = np.round(durs / dt_control).astype(int)[g]       # last control step of each run
    if engine not in ENGINES:
        raise SimulationError(f"engine: expected one of {', '.join(ENGINES)}, got {engine!r}")
    compiled = type(plant) in (UncertainPlant, FullDynamicsPlant) and (not record or m == 1)
    if engine == COMPILED and not compiled:
        raise SimulationError("engine: 'compiled' runs UncertainPlant and FullDynamicsPlant, "
                              "with time series for one run; use 'numpy' for this plant or for "
                              "the time series of several runs")
    args = (refs, durs, g, state, steps_run, robot, controller, plant, dt_control, substeps,
            divergence_threshold_m, record)
    if compiled and engine != NUMPY:
        full, series = _loop_compiled(*args)
    else:
        full, series = _loop_arrays(*args)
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


def _tables(refs, durs, k, dt_control, chunk=None):
    """Reference samples of control steps k .. k + chunk - 1 (default _CHUNK), each (G, chunk, .)."""
    times = np.arange(k, k + (_CHUNK if chunk is None else chunk)) * dt_control
    tables = [_samples(r, np.minimum(times, d)) for r, d in zip(refs, durs)]
    return tuple(np.stack([tb[j] for tb in tables]) for j in range(4))


def _loop_compiled(refs, durs, g, state, steps_run, robot, controller, plant, dt_control,
                   substeps, threshold, record):
    """The closed loop of controller._compiled, one chunk of reference samples at a time;
    with ``record`` (one run) also its time series."""
    from . import _compiled as kern
    m = len(g)
    pp = np.zeros((m, 6))
    if isinstance(plant, UncertainPlant):
        kind, limits, integrated = kern.UNCERTAIN, plant.robot, plant.robot
        pp[:, :3] = np.broadcast_to(plant.delta_g, (m, 3))
        pp[:, 3] = np.broadcast_to(plant.delta_f, (m,))
        pp[:, 4] = np.broadcast_to(plant.servo_time_constant_s, (m,))
        pp[:, 5] = np.broadcast_to(plant.effective_g1, (m,))
    else:
        kind, limits, integrated = kern.FULL_DYNAMICS, plant.robot, plant.true_robot
        pp[:, 0] = np.broadcast_to(plant.mass_scale, (m,))
        pp[:, 1] = np.broadcast_to(plant.rolling_resistance, (m,)) * integrated.total_mass_kg * 9.81 / 4.0
    acc = _accumulators(m)
    state = np.ascontiguousarray(state, dtype=float)
    packs = (kern.pack_robot(robot), kern.pack_robot(limits), kern.pack_robot(integrated),
             kern.pack_controller(controller))
    groups, last = np.ascontiguousarray(g, dtype=np.int64), steps_run.astype(np.int64)
    k_end = int(last.max()) + 1                      # control steps of the longest run
    rec = np.full((k_end + 1 if record else 0, Rec.SIZE), np.nan)
    pending = np.zeros(m, bool)
    chunk = int(max(1, min(_CHUNK, RUN_STEPS_PER_CALL // max(m, 1))))
    for k in range(0, k_end, chunk):
        table = tuple(np.ascontiguousarray(a) for a in _tables(refs, durs, k, dt_control, chunk))
        moving = kern.run_chunk(k, min(k + chunk, k_end), float(dt_control),
                                substeps, float(threshold), *table, groups, last, state, kind,
                                pp, bool(plant.saturate), *packs, acc["alive"], acc["max_err"],
                                acc["sq_err"], acc["max_kap"], acc["n_live"], acc["singular"],
                                acc["diverged_at"], acc["clip_count"], rec, pending)
        if moving == 0:
            break
    return acc, (_series(rec, dt_control, robot) if record else {})


def _series(rec, dt_control, robot):
    """The time series of one run from the compiled loop's rows (as _record keeps them)."""
    rec = rec[~np.isnan(rec[:, Rec.STATUS])]
    pose, ref = rec[:, Rec.STATE:Rec.STATE + 3], rec[:, Rec.REF:Rec.REF + 3]
    err = ref - pose
    err[:, 2] = wrap_mpi_pi_upper(err[:, 2])
    out = {"t": np.arange(len(rec)) * dt_control, "pose": pose, "reference": ref, "error": err,
           "beta": wheel_angles(rec[:, Rec.STATE + 4], rec[:, Rec.STATE + 5], robot),
           "eta": rec[:, Rec.STATE + 3], "kappa": rec[:, Rec.KAPPA], "nu": rec[:, Rec.NU],
           "zeta": rec[:, Rec.ZETA:Rec.ZETA + 2], "steering_rates": rec[:, Rec.RATES:Rec.RATES + 4],
           "wheel_torques": rec[:, Rec.TORQUES:Rec.TORQUES + 4],
           "clipped": rec[:, Rec.CLIPPED:Rec.CLIPPED + 3] > 0.5,
           "command_status": rec[:, Rec.STATUS].astype(int)}
    return {key: v[None] for key, v in out.items()}


def _loop_arrays(refs, durs, g, state, steps_run, robot, controller, plant, dt_control,
                 substeps, divergence_threshold_m, record):
    """The closed loop in array operations across runs (the reference implementation)."""
    m = len(g)
    h = dt_control / substeps
    # Per-run accumulators: the full (M,) arrays, and the same for the runs still simulated
    # (``rows``): every _CHUNK steps, runs that ended or diverged are dropped from the batch.
    full = _accumulators(m)
    acc = {key: v.copy() for key, v in full.items()}
    rows, sim_plant, gr, sr = np.arange(m), plant, g, steps_run
    compact = not record and hasattr(plant, "select")
    series = {k: [] for k in ("t", "pose", "reference", "error", "beta", "eta", "kappa", "nu",
                              "zeta", "steering_rates", "wheel_torques", "clipped",
                              "command_status")} if record else {}
    for k in range(int(steps_run.max()) + 1):
        t = k * dt_control
        if k % _CHUNK == 0:
            if compact and k > 0:
                keep = acc["alive"] & (k <= sr)
                if not keep.all():
                    for key, v in acc.items():
                        full[key][rows] = v
                    acc = {key: v[keep] for key, v in acc.items()}
                    rows, state, gr, sr = rows[keep], state[keep], gr[keep], sr[keep]
                    sim_plant = plant.select(rows)
            table = _tables(refs, durs, k, dt_control)
        i = k % _CHUNK
        ref = tuple(a[0, i] for a in table) if len(refs) == 1 else tuple(a[gr, i] for a in table)
        active = k <= sr
        alive = acc["alive"]
        cmd = controller.step(t, state[:, :6], ref)
        err = np.asarray(ref[0]) - state[:, :3]
        err[:, 2] = wrap_mpi_pi_upper(err[:, 2])
        pos_err = np.hypot(err[:, 0], err[:, 1])
        bad = alive & active & ~(pos_err <= divergence_threshold_m)
        acc["diverged_at"][bad] = t
        alive &= ~bad
        live = alive & active
        acc["n_live"] += live
        np.copyto(acc["max_err"], np.maximum(acc["max_err"], pos_err), where=live)
        np.add(acc["sq_err"], pos_err ** 2, out=acc["sq_err"], where=live)
        np.copyto(acc["max_kap"], np.maximum(acc["max_kap"], cmd.kappa), where=live & (cmd.status != LOW_SPEED))
        acc["singular"] |= live & (cmd.status == SINGULAR)
        clipped = np.stack([cmd.steering_rate_clipped, cmd.torque_clipped,
                            cmd.wheel_speed_clipped], -1)
        acc["clip_count"] += clipped & live[:, None]
        if record:
            _record(series, t, state, ref, err, cmd, clipped, robot)
        moving = alive & (k < sr)
        if not moving.any():
            break
        u = sim_plant.inputs(state, cmd)
        new = state.copy()
        with np.errstate(over="ignore", invalid="ignore"):   # a blow-up is caught just below
            for _ in range(substeps):
                new = _rk4(sim_plant, new, u, h)
        nonfinite = moving & ~np.all(np.isfinite(new), axis=-1)
        acc["diverged_at"][nonfinite] = t + dt_control
        alive &= ~nonfinite
        state = np.where((moving & ~nonfinite)[:, None], new, state)
    for key, v in acc.items():
        full[key][rows] = v
    if record:
        series = {key: np.stack(v, axis=1) for key, v in series.items()}
    return full, series


def _record(series, t, state, ref, err, cmd, clipped, robot):
    m = state.shape[0]
    series["t"].append(np.full(m, t))
    series["pose"].append(state[:, :3].copy())
    series["reference"].append(np.tile(ref[0], (m, 1)))
    series["error"].append(err)
    series["beta"].append(wheel_angles(state[:, 4], state[:, 5], robot))
    series["eta"].append(state[:, 3].copy())
    series["kappa"].append(cmd.kappa)
    series["nu"].append(cmd.nu)
    series["zeta"].append(cmd.zeta)
    series["steering_rates"].append(cmd.steering_rates)
    series["wheel_torques"].append(cmd.wheel_torques)
    series["clipped"].append(clipped)
    series["command_status"].append(cmd.status)


def _rk4(plant, x, u, h):
    k1 = plant.derivative(x, u)
    k2 = plant.derivative(x + 0.5 * h * k1, u)
    k3 = plant.derivative(x + 0.5 * h * k2, u)
    k4 = plant.derivative(x + h * k3, u)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
