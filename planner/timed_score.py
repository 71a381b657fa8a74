"""The verdict on the timed trajectory, the one the controller will follow: the largest kappa
of the controller the plan is for wherever the speed is above its engagement speed, and how
much of the way the robot drives backwards.

A path is scored at the cruise speed (:mod:`fieldplan.planner.scoring`), but its trajectory
starts and stops at rest and slows where TOPPRA must, and kappa grows like 1/speed: the
largest kappa the law meets is at a moment the speed crosses the engagement speed (the law
inverts delta above it), or where the trajectory slows in a curve. Both are found here to the
microsecond: the trajectory is sampled every ``grid_s``, each crossing of the engagement
speed is narrowed to its instant and each local maximum of kappa between samples is refined,
by zooming in :data:`ZOOM_ROUNDS` times on :data:`ZOOM_POINTS` points (all in one vectorized
sample per round). The supremum over the engaged moments is the value at a crossing itself
(kappa is continuous in the twist). For a controller that chooses its steering pair, kappa
falls where it takes a better one (fieldplan.planner.Trajectory.pairs_at): each such switch is
sampled :data:`SWITCH_LEFT_S` before it, where the pair it leaves is at its worst.

TOPPRA's profile is time-optimal: the speed at each point of the path is the largest any
timing within the robot's limits can reach there, so no timing keeps the speed up where this
one slows, and a trajectory whose kappa breaks the limit is rejected (with where).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

#: Sampling step of the trajectory before refinement, s (the leg planner samples at the step
#: of the cruise-speed score instead: ``score_step_m / cruise_speed_m_s``).
GRID_S = 0.02
#: Points per zoom round and rounds: each round narrows an interval ZOOM_POINTS - 1 times.
ZOOM_POINTS = 33
ZOOM_ROUNDS = 3
#: Local maxima of kappa between samples that are refined (the largest ones).
REFINED_MAXIMA = 4
#: How far before a switch of the steering pair its left limit is sampled, s.
SWITCH_LEFT_S = 1e-9
#: Driving counts as reverse where the velocity's component along the body x axis is below
#: -BACKWARDS times the speed (a sideways crab, at zero, is not reverse).
BACKWARDS = 1e-3


@dataclass(frozen=True)
class TimedScore:
    """What the controller meets along a timed trajectory.

    Parameters
    ----------
    max_kappa : float or None
        Largest kappa(delta) of the controller wherever the speed is above its engagement
        speed (the supremum: at a crossing of that speed it is the value at the crossing);
        None when the speed never exceeds it (the law never inverts delta).
    t_s, s_m : float or None
        When (s from the trajectory's start) and where along the path (m) it is.
    xy : tuple of 2 floats or None
        Where, local metres.
    speed_m_s : float or None
        The speed there, m/s.
    distance_m : float
        Distance driven, m (the integral of the speed).
    reverse_m : float
        Of it, driven with the body's x axis pointing away from the motion (the velocity's
        component along the body x axis negative), m.
    reverse_from : tuple of (t_s, s_m, (x, y)) or None
        The first moment the robot drives in reverse faster than the engagement speed (None
        if it never does).
    """

    max_kappa: float | None
    t_s: float | None
    s_m: float | None
    xy: tuple | None
    speed_m_s: float | None
    distance_m: float = 0.0
    reverse_m: float = 0.0
    reverse_from: tuple | None = None

    @property
    def reverse_share(self) -> float:
        """reverse_m / distance_m (0 for no distance)."""
        return self.reverse_m / self.distance_m if self.distance_m > 0 else 0.0

    def within(self, kappa_limit: float) -> bool:
        """Whether the largest kappa met is at most ``kappa_limit`` (a trajectory never above
        the engagement speed is)."""
        return self.max_kappa is None or self.max_kappa <= kappa_limit

    def as_dict(self) -> dict:
        """Plain values (``xy_m`` a list)."""
        d = dataclasses.asdict(self)
        d["xy_m"] = list(d.pop("xy")) if self.xy is not None else None
        r = d.pop("reverse_from")
        d["reverse_from"] = None if r is None else {"t_s": r[0], "s_m": r[1], "xy_m": list(r[2])}
        d["reverse_share"] = self.reverse_share
        return d


#: Slower than this the robot is at rest (no direction of travel), m/s.
AT_REST_M_S = 1e-3


def travel_direction(twist, speed) -> np.ndarray:
    """Which way the robot drives: +1 forward (the velocity's component along the body x
    axis is at least -BACKWARDS times the speed: a sideways crab counts as forward), -1 in
    reverse, 0 at rest (slower than AT_REST_M_S).

    Parameters
    ----------
    twist : array_like, shape (N, 3)
        Body-frame velocity (vx, vy, omega), m/s and rad/s.
    speed : array_like, shape (N,)
        Speed, m/s.

    Returns
    -------
    numpy.ndarray, shape (N,)
        +1, -1 or 0.

    Examples
    --------
    >>> travel_direction([[0.8, 0, 0], [-0.8, 0, 0], [0, 0.5, 0], [0, 0, 0.3]], [0.8, 0.8, 0.5, 0])
    array([ 1., -1.,  1.,  0.])
    """
    twist, speed = np.atleast_2d(np.asarray(twist, dtype=float)), np.asarray(speed, dtype=float)
    return np.where(speed < AT_REST_M_S, 0.0, np.where(twist[:, 0] < -BACKWARDS * speed, -1.0, 1.0))


def _engaged_kappa(smp, v_engage):
    """kappa where the speed is above v_engage, -inf elsewhere; NaN counts as inf."""
    k = np.where(np.isnan(smp["kappa"]), np.inf, smp["kappa"])
    return np.where(smp["v"] > v_engage, k, -np.inf)


def _zoom_grid(lo, hi):
    """(M, ZOOM_POINTS) times spanning each [lo, hi]."""
    f = np.linspace(0.0, 1.0, ZOOM_POINTS)
    return lo[:, None] + (hi - lo)[:, None] * f


def _crossings(traj, t, engaged, v_engage):
    """Times (M,) just on the engaged side of each crossing of the engagement speed between
    consecutive samples."""
    i = np.flatnonzero(engaged[1:] != engaged[:-1])
    if i.size == 0:
        return np.zeros(0)
    lo, hi = t[i], t[i + 1]
    rising = ~engaged[i]                          # engaged at the right end
    for _ in range(ZOOM_ROUNDS):
        grid = _zoom_grid(lo, hi)
        v = traj.sample(grid.ravel())["v"].reshape(grid.shape)
        e = v > v_engage
        change = e[:, 1:] != e[:, :1]             # differs from the left end
        j = np.where(change.any(axis=1), np.argmax(change, axis=1), ZOOM_POINTS - 2)
        rows = np.arange(len(lo))
        lo, hi = grid[rows, j], grid[rows, j + 1]
    return np.where(rising, hi, lo)


def _maxima(traj, t, k, v_engage):
    """Times (M,) of the largest local maxima of the sampled engaged kappa, refined."""
    inner = np.flatnonzero((k[1:-1] >= k[:-2]) & (k[1:-1] >= k[2:]) & np.isfinite(k[1:-1])) + 1
    if inner.size == 0:
        return np.zeros(0)
    inner = inner[np.argsort(-k[inner], kind="stable")[:REFINED_MAXIMA]]
    lo, hi = t[inner - 1], t[inner + 1]
    best = t[inner]
    for _ in range(ZOOM_ROUNDS):
        grid = _zoom_grid(lo, hi)
        kk = _engaged_kappa(traj.sample(grid.ravel()), v_engage).reshape(grid.shape)
        j = np.argmax(kk, axis=1)
        rows = np.arange(len(lo))
        best = grid[rows, j]
        step = (hi - lo) / (ZOOM_POINTS - 1)
        lo, hi = np.maximum(best - step, lo), np.minimum(best + step, hi)
    return best


def timed_score(traj, spec, grid_s: float = GRID_S) -> TimedScore:
    """The largest kappa the controller meets on a timed trajectory, and the share driven in
    reverse.

    Parameters
    ----------
    traj : TimedPath
        The trajectory (its ``sample`` gives kappa of the controller it is for).
    spec : ControllerSpec
        The controller (its engagement speed).
    grid_s : float, optional
        Sampling step before refinement, s (default GRID_S).

    Returns
    -------
    TimedScore

    Examples
    --------
    Three straight metres from rest to rest: the largest kappa is where the speed crosses the
    engagement speed, the kappa of driving straight at that speed.

    >>> import numpy as np
    >>> from fieldplan.controller import RobotParams
    >>> from fieldplan.planner import PlanConfig, time_path
    >>> from fieldplan.planner.smoothing import smooth
    >>> robot, cfg = RobotParams.default(), PlanConfig()
    >>> x = np.linspace(0.0, 3.0, 31)
    >>> path = smooth(np.column_stack([x, 0 * x, 0 * x]), robot, 1e-3)
    >>> ts = timed_score(time_path(path, robot, cfg).trajectory, cfg.controller)
    >>> straight = float(cfg.controller.kappa([[cfg.controller.engagement_speed_m_s, 0, 0]], robot)[0])
    >>> abs(ts.max_kappa / straight - 1) < 1e-4, round(ts.speed_m_s, 4), ts.reverse_m
    (True, 0.2, 0.0)
    """
    v_engage = spec.engagement_speed_m_s
    n = max(3, int(np.ceil(traj.duration_s / grid_s)) + 1)
    t = np.linspace(0.0, traj.duration_s, n)
    smp = traj.sample(t)
    k = _engaged_kappa(smp, v_engage)
    engaged = k > -np.inf
    dt = np.diff(t)
    speed = smp["v"]
    backwards = travel_direction(smp["twist"], speed) < 0
    distance = float((0.5 * (speed[1:] + speed[:-1]) * dt).sum())
    reverse = float((0.5 * (speed[1:] * backwards[1:] + speed[:-1] * backwards[:-1]) * dt).sum())
    at_speed = np.flatnonzero(backwards & engaged)
    rev = None
    if at_speed.size:
        j = int(at_speed[0])
        rev = (float(t[j]), float(smp["s"][j]), (float(smp["pose"][j, 0]), float(smp["pose"][j, 1])))
    if not engaged.any():
        return TimedScore(None, None, None, None, None, distance, reverse, rev)
    # kappa falls where the controller takes a better pair: its largest may be just before
    switches = traj.pair_switches() - SWITCH_LEFT_S
    extra = np.concatenate([_crossings(traj, t, engaged, v_engage), _maxima(traj, t, k, v_engage),
                            switches[switches > 0.0]])
    if extra.size:
        more = traj.sample(extra)
        t = np.concatenate([t, extra])
        smp = {key: np.concatenate([smp[key], more[key]]) for key in ("s", "pose", "v", "kappa")}
        k = np.concatenate([k, _engaged_kappa(more, v_engage)])    # crossings: on the engaged side
    i = int(np.argmax(k))
    return TimedScore(max_kappa=float(k[i]), t_s=float(t[i]), s_m=float(smp["s"][i]),
                      xy=(float(smp["pose"][i, 0]), float(smp["pose"][i, 1])),
                      speed_m_s=float(smp["v"][i]), distance_m=distance, reverse_m=reverse, reverse_from=rev)
