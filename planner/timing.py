"""Time-optimal timing of a smooth path with TOPPRA under the robot's limits, into the timed
trajectories of fieldplan.planner.trajectory.

With s_dot the path speed, everything the robot does is linear in s_dot or in (s_ddot, s_dot^2):
- body speed |p'| s_dot <= v_max (the lower of the robot's top speed and the cruise speed),
- wheel spin |phi_i'| s_dot <= max wheel speed, steering |beta_i'| s_dot <= max steering rate,
- body acceleration: each of x_ddot = x' s_ddot + x'' s_dot^2 and y_ddot within a_max / sqrt 2,
- drive torque of (13): total = h1 eta_dot + Phi1 zeta eta = A(s) s_ddot + B(s) s_dot^2 with
  A = h1 eta', B = h1 eta'' + (Phi1 . beta_12') eta' (eta' = eta per unit s_dot), and
  |tau_i| = |total| / sum_j |a_j| <= max drive torque.
The first three are velocity bounds, the last two a second-order constraint: rows
|a u + b s_dot^2| <= 1 at each grid point, solved by TOPPRA's reachability analysis
(:mod:`fieldplan.planner.reachability`, compiled; tested against the ``toppra`` package). Velocity bounds at a grid point take the minimum over the fine grid
between its neighbours, so they hold between grid points too. The result is re-verified on a
grid twenty times finer than the solver's (four times the rows'); start and end are at rest.
Along a straight run (a crop gap's rail, one piece of the spline) the robot's motion per unit
s_dot is the same at every position, bit for bit: it is computed at each interval's ends and
middle only, and the other positions take it (fieldplan.planner.path_kinematics.dense_samples;
the same timing).
:func:`min_duration_s` bounds the duration from below at a small share of the cost (the same
problem relaxed until one backward and one forward pass solve it), for choosing what to time.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np

from fieldplan.jit import kernel_alloc

from .path import PiecewisePath, as_pieces
from .path_kinematics import PathKinematics, dense_samples, path_kinematics
from .reachability import parameterize
from .trajectory import ChainTrajectory, Trajectory, dwell_time_s

#: Solver grid step (m of s) and the largest number of solver grid points.
GRID_STEP_M = 0.2
MAX_GRID = 800
#: Relative tolerance of the re-verification.
VERIFY_RTOL = 1e-3


#: The steering rate bound of the timing is this share of the limit: a wheel's steering rate
#: per unit of path can change sharply between the dense samples where the bound is taken (near
#: the ICR), and was measured 0.65 % over the limit there, sampled every 2 ms.
STEER_RATE_MARGIN = 0.98


def _row_min(a) -> np.ndarray:
    """The least of each row of ``a`` (N, C): ``a.min(axis=1)``, NaN kept the same, by C - 1
    element-wise minima of its columns (numpy's reduction along a short row costs about 15
    times more).

    >>> _row_min(np.array([[3.0, 1.0, 2.0], [0.5, np.nan, 4.0]])).tolist()
    [1.0, nan]
    """
    return functools.reduce(np.minimum, np.asarray(a).T)


def _row_max(a) -> np.ndarray:
    """The largest of each row of ``a`` (N, C): ``a.max(axis=1)``, as :func:`_row_min`.

    >>> _row_max(np.array([[3.0, 1.0, 2.0], [0.5, -1.0, 4.0]])).tolist()
    [3.0, 4.0]
    """
    return functools.reduce(np.maximum, np.asarray(a).T)


def speed_bound_sq(k: PathKinematics, robot, v_max: float) -> np.ndarray:
    """Upper bound (N,) on s_dot^2 from the velocity-type limits."""
    rho = robot.rho_m
    with np.errstate(divide="ignore", over="ignore"):
        b = np.minimum.reduce([
            v_max / np.hypot(k.dq[:, 0], k.dq[:, 1]),
            (v_max / rho) / np.abs(k.dq[:, 2]),
            _row_min(robot.max_wheel_speed_rad_s / k.spin),
            _row_min(STEER_RATE_MARGIN * robot.max_steering_rate_rad_s / np.abs(k.dbeta)),
        ])
    return np.minimum(b, 1e6) ** 2


def limit_rows(k: PathKinematics, a_max: float, scale: float = 1.0):
    """The second-order limits at each sample as rows |a u + b s_dot^2| <= 1 in the path
    acceleration u and s_dot^2: x_ddot and y_ddot within a_max / sqrt 2, the drive torque within
    its cap times ``scale``.

    Returns
    -------
    a, b : numpy.ndarray, shape (N, 3)
        Per sample: the x row, the y row, the torque row (zero where the torque is not limited).
    """
    lim = a_max / math.sqrt(2.0)
    live = np.isfinite(k.torque_cap)
    cap = np.where(live, k.torque_cap * scale, 1.0)
    a = np.column_stack([k.dq[:, 0] / lim, k.dq[:, 1] / lim, np.where(live, k.torque_a / cap, 0.0)])
    b = np.column_stack([k.ddq[:, 0] / lim, k.ddq[:, 1] / lim, np.where(live, k.torque_b / cap, 0.0)])
    return a, b


def constraint_rows(kin_fine: PathKinematics, sub: int, grid: np.ndarray, a_max: float, scale: float):
    """The second-order limits as the rows |a u_i + b s_dot_i^2| <= 1 of TOPPRA's grid point i.

    Rows (x_ddot, y_ddot) / (a_max / sqrt 2) and torque total / cap, each within [-1, 1], for
    every fine sample s in [s_i, s_i+1] (both ends): with TOPPRA's constant path acceleration u_i
    on that interval, s_dot^2(s) = x_i + 2 u_i (s - s_i), so a row a(s) u + b(s) s_dot^2 is
    exactly (a(s) + 2 b(s) (s - s_i)) u_i + b(s) x_i: the limits hold on the fine grid, not
    only at the solver's grid points. Fine sample j = sub i + r, r = 0..sub: both ends of the
    interval, so a row holds on both sides of every grid point, the left limit with this
    interval's u_i and the right one with the next's (the last grid point repeats itself).

    Parameters
    ----------
    kin_fine : PathKinematics
        The path's kinematics every 1 / sub of a grid interval.
    sub : int
        Fine samples per interval.
    grid : numpy.ndarray, shape (G,)
        TOPPRA's grid points.
    a_max : float
        Body acceleration limit, m/s^2.
    scale : float
        Share of the torque cap.

    Returns
    -------
    a, b : numpy.ndarray, shape (G, 3 (sub + 1))
    """
    a_f, b_f = limit_rows(kin_fine, a_max, scale)
    n = len(grid)
    idx = np.minimum(sub * np.arange(n)[:, None] + np.arange(sub + 1)[None, :], len(kin_fine.s) - 1)
    off = kin_fine.s[idx] - grid[:, None]                       # (n, sub + 1)
    a = (a_f[idx] + 2.0 * b_f[idx] * off[..., None]).reshape(n, -1)
    return a, b_f[idx].reshape(n, -1)


@dataclass(frozen=True)
class TimingResult:
    """A timed path or why it could not be timed.

    Parameters
    ----------
    trajectory : Trajectory or None
        The timed path.
    status : str
        "timed" or "failed".
    message : str
        Why, in words.
    """
    trajectory: "Trajectory | None"
    status: str                 # "timed" or "failed"
    message: str

    @property
    def success(self) -> bool:
        return self.trajectory is not None


def time_path(path, robot, config, field=None, start_speed_m_s: float = 0.0) -> TimingResult:
    """Time a path to rest with TOPPRA (from rest, or from the robot's speed) and re-verify it
    on a 5x finer grid.

    A PiecewisePath is timed piece by piece (at rest between pieces) into a ChainTrajectory.

    Parameters
    ----------
    path : SmoothPath or PiecewisePath
        The path.
    robot : RobotParams
        Its limits.
    config : PlanConfig
        Cruise speed and engagement speed.
    field : Field, optional
        For the footprint re-check of the timed path.
    start_speed_m_s : float, optional
        The robot's speed at the start along its body x axis, m/s (negative: in reverse; 0, the
        default: at rest). The path must leave along that motion (TOPPRA's boundary condition
        is the path speed it gives); where the limits just ahead, or the distance to stop,
        allow up to START_SLACK (1 %) less, the trajectory starts at that much less.

    Returns
    -------
    TimingResult
        The trajectory or why it could not be timed.
    """
    sd0 = 0.0
    if start_speed_m_s != 0.0:
        first = path.pieces[0] if isinstance(path, PiecewisePath) else path
        q, dq = first(np.zeros(1), 0)[0], first(np.zeros(1), 1)[0]
        c, s_ = math.cos(q[2]), math.sin(q[2])
        ahead, side = c * dq[0] + s_ * dq[1], -s_ * dq[0] + c * dq[1]
        if not (ahead * start_speed_m_s > 0 and abs(side) <= START_ALIGN * abs(ahead)):
            return TimingResult(None, "failed", f"the path does not leave along the robot's motion "
                                                f"({start_speed_m_s:+.2f} m/s along its axis)")
        sd0 = abs(start_speed_m_s) / abs(ahead)
    if isinstance(path, PiecewisePath):
        trajs = []
        for k, piece in enumerate(path.pieces):
            res = _time_piece(piece, robot, config, sd0 if k == 0 else 0.0)
            if not res.success:
                return TimingResult(None, "failed", f"piece {k + 1} of {len(path.pieces)}: {res.message}")
            trajs.append(res.trajectory)
        chain = ChainTrajectory(path, trajs)
        return TimingResult(chain, "timed", f"timed, {chain.duration_s:.1f} s in {len(trajs)} pieces")
    return _time_piece(path, robot, config, sd0)


#: How far off the robot's motion a path may leave (lateral over forward part of its tangent).
START_ALIGN = 1e-3
#: How much slower than the robot (relative) a trajectory may start, where the limits just ahead
#: or the distance to stop allow a hair less than its speed (the grid's rounding).
START_SLACK = 0.01


def min_duration_s(path, robot, config) -> float:
    """A lower bound (s) on the duration :func:`time_path` gives ``path``, at a small share of
    its cost: the least time to choose which paths are worth timing.

    It solves TOPPRA's problem on TOPPRA's grid with the limits relaxed: the velocity-type
    limits at the grid points only (the solver takes their least over the neighbouring
    intervals, of which these are three samples), the rows of :func:`limit_rows` at both ends
    of each interval only (the solver has them between too), and a row left out at a grid point
    where it would make the reachable speed at the next grid point fall as the speed here rises. Every step of
    the relaxed problem is then monotone, so the greedy pass (backward from rest at the end to
    the largest speeds that can still stop, forward from rest to the largest reachable) bounds
    every profile feasible for it from above at every grid point, TOPPRA's among them (at any
    tightening margin): its duration, with the stops at the joins (:func:`dwell_time_s`) as
    :class:`ChainTrajectory` counts them, is at most the timed one. 1e-6 of it is given away
    for the solver's rounding.

    Parameters
    ----------
    path : SmoothPath or PiecewisePath
        The path.
    robot : RobotParams
        Its limits.
    config : PlanConfig
        The cruise speed.

    Returns
    -------
    float
        Seconds; 0.0 where no bound is found (a velocity limit of zero on the grid).
    """
    v_max = min(robot.max_speed_m_s, config.cruise_speed_m_s)
    total, ends = 0.0, []
    for piece in as_pieces(path):
        grid = solver_grid(piece.length_m)
        k = path_kinematics(piece, grid, robot)
        xf = speed_bound_sq(k, robot, v_max)
        if not np.all(xf[1:-1] > 0.0):
            return 0.0
        # the solver's velocity bound at a grid point is the least over its neighbours' intervals,
        # the neighbouring grid points among them
        cap = np.minimum(xf, np.minimum(np.r_[xf[:1], xf[:-1]], np.r_[xf[1:], xf[-1:]]))
        ds = float(grid[1] - grid[0])
        a0, b0 = limit_rows(k, robot.max_accel_m_s2)
        # the rows at both ends of each interval, in the interval's u and this point's s_dot^2
        # (the next point's s_dot^2 is x + 2 u ds), as the solver has them
        a1 = np.vstack([a0[1:] + 2.0 * ds * b0[1:], a0[-1:]])
        b1 = np.vstack([b0[1:], b0[-1:]])
        a, b = np.hstack([a0, a1]), np.hstack([b0, b1])
        alpha = np.abs(a)
        moving = alpha > 0.0
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            r = np.where(moving, np.sign(a) * b / np.where(moving, alpha, 1.0), 0.0)
            # a row without u is a velocity limit |b| s_dot^2 <= 1
            cap = np.minimum(cap, _row_min(np.where(moving | (b == 0.0), np.inf, 1.0 / np.abs(b))))
        slope = 1.0 - 2.0 * ds * r                   # d s_dot^2(next) / d s_dot^2(here) of a row
        kept = moving & (slope >= 0.0)
        m = np.where(kept, slope, 1.0)
        d = np.where(kept, 2.0 * ds / np.where(moving, alpha, 1.0), np.inf)
        total += _relaxed_duration(np.ascontiguousarray(cap), np.ascontiguousarray(m),
                                   np.ascontiguousarray(d), ds)
        ends.append((k.beta[0], k.beta[-1]))
    for (_, b_end), (b_start, _) in zip(ends[:-1], ends[1:]):
        total += dwell_time_s(b_end, b_start, robot)
    return total * (1.0 - 1e-6)


@kernel_alloc
def _relaxed_duration(cap, m, d, ds):
    """The greedy pass of :func:`min_duration_s` over one piece: s_dot^2 <= cap (G,) at each
    grid point, and for each row k at grid point i the next s_dot^2 within
    [x m[i, k] - d[i, k], x m[i, k] + d[i, k]] of this one x (m >= 0; d = inf: no row); at rest
    at both ends. Returns the duration (s) as :class:`Trajectory` counts it."""
    n = cap.shape[0]
    top = np.empty(n)
    top[n - 1] = 0.0
    for i in range(n - 2, -1, -1):
        x = cap[i]
        for k in range(m.shape[1]):
            if m[i, k] > 0.0:
                x = min(x, (top[i + 1] + d[i, k]) / m[i, k])
        top[i] = max(x, 0.0)
    x, v, t = 0.0, 0.0, 0.0
    for i in range(n - 1):
        nxt = top[i + 1]
        for k in range(m.shape[1]):
            nxt = min(nxt, x * m[i, k] + d[i, k])
        w = math.sqrt(max(nxt, 0.0))
        if v + w > 0.0:
            t += 2.0 * ds / (v + w)
        x, v = nxt, w
    return t


#: Samples per solver interval of the constraint rows, and of the re-verification (finer, so
#: that what varies between the rows' samples is caught: a limit that held on the rows'
#: samples was measured up to 1.7 % over in between; the timing is then tightened). Rows at
#: every re-verification sample spare the re-solves (a third of Foulum's) but cost more than
#: they save: TOPPRA's steps grow with the rows (Foulum's survey: timing 4.0 s against 2.5 s,
#: summed over its legs).
CONSTRAINT_SUB = 5
VERIFY_SUB = 20


def _taken(k: PathKinematics, at, s, q) -> PathKinematics:
    """The kinematics ``k`` at positions s (M,) with poses q (M, 3), each taking the rest of
    its figures from row ``at`` (M,) of ``k``."""
    rest = {f.name: getattr(k, f.name)[at] for f in dataclasses.fields(k) if f.name not in ("s", "q")}
    return PathKinematics(s=s, q=q, **rest)


def solver_grid(length: float) -> np.ndarray:
    """TOPPRA's grid points (G,) over a piece of ``length`` m: every GRID_STEP_M, at least 21,
    at most MAX_GRID + 1, evenly spaced."""
    n_grid = int(min(MAX_GRID, max(20, math.ceil(length / GRID_STEP_M)))) + 1
    return np.linspace(0.0, length, n_grid)


def _time_piece(path, robot, config, sd_start: float = 0.0) -> TimingResult:
    v_max = min(robot.max_speed_m_s, config.cruise_speed_m_s)
    grid = solver_grid(path.length_m)
    n_grid = len(grid)
    dense, kept, source = dense_samples(path, grid, VERIFY_SUB)
    kin_dense = path_kinematics(path, dense[kept], robot)
    fine = slice(None, None, VERIFY_SUB // CONSTRAINT_SUB)
    kin_fine = _taken(kin_dense, source[fine], dense[fine], path(dense[fine], 0))
    xf = speed_bound_sq(kin_dense, robot, v_max)[source]
    # bound at grid point i: min over the dense samples of the two adjacent intervals
    sub = VERIFY_SUB
    pad = np.concatenate([[xf[0]] * sub, xf, [xf[-1]] * sub])
    win = np.lib.stride_tricks.sliding_window_view(pad, 2 * sub + 1)[::sub]
    xmax = win.min(axis=1)[: n_grid]
    if sd_start > 0.0 and sd_start ** 2 > xmax[0] * (1.0 + 1e-9):
        if sd_start ** 2 > xmax[0] * (1.0 + START_SLACK) ** 2:
            return TimingResult(None, "failed", f"the start speed exceeds the robot's limits on this path "
                                                f"(at most {math.sqrt(xmax[0]):.2f} m/s of path there)")
        sd_start = math.sqrt(xmax[0])                    # the limit ahead, a hair below the robot's speed
    for margin in (1.0, 0.99, 0.97, 0.94, 0.9):
        # a residual violation (solver tolerance, or the limits between the rows' samples) is
        # met by tightening every limit a little
        bound = xmax * margin ** 2
        bound[0] = max(bound[0], sd_start ** 2)          # the robot's own start speed (within the limit)
        a, b = constraint_rows(kin_fine, CONSTRAINT_SUB, grid, robot.max_accel_m_s2 * margin, margin)
        sd, k = parameterize(a, b, bound, grid, sd_start, 0.0)
        if sd is None and sd_start > 0.0 and np.isfinite(k[0, 1]):
            # from a speed on the edge of what stops in time, the grid's own rounding can put the
            # robot just outside: start at the largest speed that stops, when it is that close
            top = math.sqrt(max(float(k[0, 1]), 0.0))
            if top < sd_start <= top * (1.0 + START_SLACK):
                sd_start = top * (1.0 - 1e-9)
                sd, k = parameterize(a, b, bound, grid, sd_start, 0.0)
        if sd is None:
            why = ("no speed along the path reaches the end at rest" if np.isnan(k).any() else
                   "the start speed cannot stop in time" if sd_start ** 2 > k[0, 1] else "the forward pass failed")
            return TimingResult(None, "failed", f"TOPPRA could not time the path: {why}")
        traj = Trajectory(path, grid, sd, robot, config.controller)
        worst = verify_limits(traj, robot, v_max, kin_dense)
        if worst <= VERIFY_RTOL:
            return TimingResult(traj, "timed", f"timed, {traj.duration_s:.1f} s")
    return TimingResult(None, "failed", f"limits exceeded by {worst:.1%} after timing (re-verification)")


def verify_limits(traj, robot, v_max, kin_fine=None) -> float:
    """Largest relative excess (0 if none) of any limit on the dense grid (VERIFY_SUB samples
    per solver interval), the accelerations and torques on both sides of each grid point."""
    s_f = kin_fine.s if kin_fine is not None else \
        np.linspace(0, traj.path.length_m, VERIFY_SUB * (len(traj.grid) - 1) + 1)
    k = kin_fine if kin_fine is not None else path_kinematics(traj.path, s_f, robot)
    sd, sdd = traj.speed_at_s(s_f)
    _, sdd_left = traj.speed_at_s(s_f, left=True)
    rho = robot.rho_m
    lim = robot.max_accel_m_s2 / math.sqrt(2)
    excess = [
        np.hypot(k.dq[:, 0], k.dq[:, 1]) * sd / v_max,
        np.abs(k.dq[:, 2]) * rho * sd / v_max,
        _row_max(k.spin * sd[:, None]) / robot.max_wheel_speed_rad_s,
        _row_max(np.nan_to_num(np.abs(k.dbeta) * sd[:, None], posinf=0.0)) / robot.max_steering_rate_rad_s,
    ]
    for u in (sdd, sdd_left):          # both sides of a grid point, where the acceleration jumps
        excess += [np.abs(k.dq[:, 0] * u + k.ddq[:, 0] * sd ** 2) / lim,
                   np.abs(k.dq[:, 1] * u + k.ddq[:, 1] * sd ** 2) / lim,
                   np.abs(k.torque_a * u + k.torque_b * sd ** 2) / k.torque_cap]
    # steering where a wheel passes the ICR at speed: infinite rate, counted as excess
    inf_steer = np.isinf(k.dbeta).any(1) & (sd > 1e-9)
    worst = max(float(np.max(e)) for e in excess) - 1.0
    if inf_steer.any():
        worst = max(worst, 1.0)
    return max(worst, 0.0)


