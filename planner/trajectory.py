"""Timed paths, what the robot follows: a smooth path at TOPPRA's speeds (:class:`Trajectory`),
a stop at rest while the wheels re-steer (:class:`Dwell`), and pieces timed one after another
with stops between them (:class:`ChainTrajectory`). Each is a
:class:`fieldplan.controller.references.Reference` (fieldplan.controller.simulate tracks it)
and gives everything along it at any time (``sample``: pose, twist, wheel angles and speeds,
the kappa of the controller it is for, the ICR distance).
"""

from __future__ import annotations

import abc

import numpy as np

from fieldplan.controller import (CONTROL_PERIOD_S, ControllerSpec, icr_wheel_distance, kappa_in_pairs,
                                  pair_kappa, resteer_time, wheel_turn)
from fieldplan.controller.motion import body_twist, path_motion
from fieldplan.controller.references import Reference


class TimedPath(Reference):
    """A reference timed along a path s -> (x, y, theta) (s counts rotation): besides the pose
    and its derivatives (:meth:`xi_at`), where along the path it is (:meth:`s_at`) and
    everything the robot does there (:meth:`sample`). What a subclass must provide is named
    here; :class:`Trajectory`, :class:`Dwell` and :class:`ChainTrajectory` are the three.
    """

    @abc.abstractmethod
    def s_at(self, t):
        """Path position, speed and acceleration at times (clamped to [0, duration_s]).

        Parameters
        ----------
        t : array_like, shape (N,)
            Times, s.

        Returns
        -------
        s, s_dot, s_ddot : numpy.ndarray, shape (N,)
            m, m/s, m/s^2.
        """

    @abc.abstractmethod
    def sample(self, t, rates: bool = False) -> dict:
        """Everything at times t.

        Parameters
        ----------
        t : array_like, shape (N,)
            Times, s.
        rates : bool, optional
            Also ``twist_rate`` (N, 3), the body twist's time derivative, and ``beta_rate``
            (N, 4), the wheels' steering rates, rad/s (0 where a wheel sits on the ICR, whose
            angle is then undefined).

        Returns
        -------
        dict
            t, s, pose (N, 3), xi_dot, xi_ddot, twist (vehicle frame), v (m/s), omega, beta
            (N, 4), eta, wheel_speed (N, 4), kappa (of the controller the path is for; inf at
            rest), icr_distance_m (and the rates).
        """

    def pair_switches(self) -> np.ndarray:
        """Where the controller takes another steering pair (kappa may fall there: its largest
        values may be just before); none for a fixed pair or at rest.

        Returns
        -------
        numpy.ndarray, shape (M,)
            Times, s, increasing.
        """
        return np.zeros(0)


class Trajectory(TimedPath):
    """A timed path: piecewise constant path acceleration between grid points (as TOPPRA's
    solution), sampled at any t.

    A :class:`fieldplan.controller.references.Reference`: fieldplan.controller.simulate tracks it.

    Parameters
    ----------
    path : SmoothPath
        The path.
    grid : numpy.ndarray, shape (G,)
        Path positions of the TOPPRA grid, m.
    sd : numpy.ndarray, shape (G,)
        Path speeds at the grid points, m/s.
    robot : RobotParams
        The robot (wheel angles and speeds of :meth:`sample`).
    controller : ControllerSpec
        The controller the trajectory is for: the kappa :meth:`sample` gives is its. One that
        chooses its steering pair ("best") chooses it at the control instants k CONTROL_PERIOD_S
        from the trajectory's start, as its law would tracking it (:meth:`pairs_at`), and
        kappa at any time is in the pair in force then: one function of time, however it is
        sampled.
    """

    def __init__(self, path, grid, sd, robot, controller: ControllerSpec):
        self.path = path
        self._pairs = None                          # the pair schedule, made when first needed
        self.grid = np.asarray(grid, dtype=float)
        self.sd = np.asarray(sd, dtype=float)
        self.robot = robot
        self.controller = controller
        ds = np.diff(self.grid)
        vsum = self.sd[:-1] + self.sd[1:]
        dt = np.where(vsum > 0, 2.0 * ds / np.where(vsum > 0, vsum, 1.0), 0.0)
        self.t_grid = np.concatenate([[0.0], np.cumsum(dt)])
        self.u = np.where(ds > 0, (self.sd[1:] ** 2 - self.sd[:-1] ** 2) / (2.0 * ds), 0.0)

    @property
    def duration_s(self) -> float:
        return float(self.t_grid[-1])

    def speed_at_s(self, s, left: bool = False):
        """Path speed and acceleration at path positions.

        At a grid point s_ddot is the next interval's (its right limit), or the previous one's with
        ``left``.

        Parameters
        ----------
        s : array_like, shape (N,)
            Positions, m.
        left : bool, optional
            Take the left limit at grid points.

        Returns
        -------
        s_dot, s_ddot : numpy.ndarray, shape (N,)
            m/s, m/s^2.
        """
        s = np.asarray(s, dtype=float)
        i = np.clip(np.searchsorted(self.grid, s, side="left" if left else "right") - 1, 0, len(self.u) - 1)
        x = self.sd[i] ** 2 + 2.0 * self.u[i] * (s - self.grid[i])
        return np.sqrt(np.maximum(x, 0.0)), self.u[i]

    def s_at(self, t):
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration_s)
        i = np.clip(np.searchsorted(self.t_grid, t, side="right") - 1, 0, len(self.u) - 1)
        tau = t - self.t_grid[i]
        sd = self.sd[i] + self.u[i] * tau
        s = self.grid[i] + self.sd[i] * tau + 0.5 * self.u[i] * tau * tau
        at_end = t >= self.duration_s
        s = np.where(at_end, self.grid[-1], np.minimum(s, self.grid[-1]))
        sd = np.where(at_end, 0.0, np.maximum(sd, 0.0))
        return s, sd, np.where(at_end, 0.0, self.u[i])

    def xi_at(self, t):
        return self._xi(*self.s_at(t))

    def _xi(self, s, sd, sdd):
        q, dq, ddq = self.path(s, 0), self.path(s, 1), self.path(s, 2)
        return q, dq * sd[:, None], ddq * (sd ** 2)[:, None] + dq * sdd[:, None]

    def pairs_at(self, t) -> np.ndarray:
        """The steering pair in force at times t (clamped to [0, duration_s]): for a controller
        that chooses its pair, the one it chose at the last control instant k CONTROL_PERIOD_S
        at or before t, choosing along the trajectory's twists at those instants with its
        hysteresis (fieldplan.controller.pair_kappa); a fixed pair's index everywhere.

        Parameters
        ----------
        t : array_like, shape (N,)
            Times, s.

        Returns
        -------
        numpy.ndarray of int, shape (N,)
            Indices into fieldplan.controller.STEERING_PAIRS.
        """
        t = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.duration_s)
        if self.controller.pair_mode >= 0:
            return np.full(len(t), self.controller.pair_mode, dtype=np.int64)
        pairs = self._schedule()
        k = np.floor(np.nan_to_num(t, nan=0.0) / CONTROL_PERIOD_S + 1e-9).astype(np.int64)
        return pairs[np.minimum(k, len(pairs) - 1)]

    def _schedule(self) -> np.ndarray:
        """The pairs chosen at the control instants k CONTROL_PERIOD_S (made once)."""
        if self._pairs is None:
            n = int(np.floor(self.duration_s / CONTROL_PERIOD_S + 1e-9)) + 1
            s, sd, _ = self.s_at(np.arange(n) * CONTROL_PERIOD_S)
            # the twists sample() gives there (body_twist: path_motion's, without the rest)
            tw = body_twist(self.path(s, 0), self.path(s, 1) * sd[:, None])
            self._pairs = pair_kappa(tw, self.robot, self.controller)[1]
        return self._pairs

    def pair_switches(self) -> np.ndarray:
        if self.controller.pair_mode >= 0:
            return np.zeros(0)
        return (np.flatnonzero(np.diff(self._schedule())) + 1) * CONTROL_PERIOD_S

    def sample(self, t, rates: bool = False) -> dict:
        s, sd, sdd = self.s_at(t)
        q, xid, xidd = self._xi(s, sd, sdd)
        m = path_motion(q, xid, xidd if rates else None, self.robot)
        tw, st = m.twist, m.steering
        if self.controller.pair_mode < 0:
            kap = kappa_in_pairs(tw, self.robot, self.pairs_at(t))
        else:
            kap = self.controller.kappa(tw, self.robot, steering=st)
        icr = m.icr_distance_m
        out = {"t": np.asarray(t, dtype=float), "s": s, "pose": q, "xi_dot": xid, "xi_ddot": xidd,
               "twist": tw, "v": np.hypot(xid[:, 0], xid[:, 1]), "omega": xid[:, 2],
               "beta": st.beta, "eta": st.eta, "wheel_speed": st.wheel_speed, "kappa": kap,
               "icr_distance_m": icr}
        if rates:
            out["twist_rate"] = m.twist_rate
            out["beta_rate"] = np.where(np.isfinite(m.beta_rate), m.beta_rate, 0.0)
        return out


#: Time (s) kept at each stop beyond the re-steering itself, for the steering loop to settle
#: (the controller's steering gain of 5 1/s takes a residual turn of 0.2 rad to 1 mrad in 1 s).
STEER_SETTLE_S = 1.0


def dwell_time_s(beta_from, beta_to, robot) -> float:
    """The stop at a join (s): the wheels turned from ``beta_from`` to ``beta_to`` (4,) rad at
    the steering-rate limit (fieldplan.controller.resteer_time), plus STEER_SETTLE_S."""
    return resteer_time(beta_from[:2], beta_to[:2], robot) + STEER_SETTLE_S


def end_wheel_angles(path, robot, s) -> np.ndarray:
    """Wheel angles (4,) that move the robot along ``path`` at position s (m): its unit tangent
    as a body twist."""
    s = np.array([float(s)])
    return path_motion(path(s, 0), path(s, 1), None, robot).beta[0]


class Dwell(TimedPath):
    """At rest at ``pose`` for ``duration_s`` while the wheels turn from ``beta_from`` to
    ``beta_to`` at the steering-rate limit, then hold; ``steer_at`` gives the controller the
    four wheel angles to steer to.

    Parameters
    ----------
    pose : array_like, shape (3,)
        x, y (m), theta (rad).
    beta_from, beta_to : array_like, shape (4,)
        The wheel angles before and after, rad.
    duration_s : float
        The stop's length, s.
    robot : RobotParams
        The robot (its steering-rate limit).
    """

    def __init__(self, pose, beta_from, beta_to, duration_s, robot):
        self.pose = np.asarray(pose, dtype=float)
        self.beta_from, self.beta_to = np.asarray(beta_from, float), np.asarray(beta_to, float)
        self._duration_s, self.robot = float(duration_s), robot

    @property
    def duration_s(self) -> float:
        return self._duration_s

    def s_at(self, t):
        n = np.size(t)
        return np.zeros(n), np.zeros(n), np.zeros(n)

    def xi_at(self, t):
        n = np.size(t)
        return np.tile(self.pose, (n, 1)), np.zeros((n, 3)), np.zeros((n, 3))

    def steer_at(self, t):
        return np.tile(self.beta_to, (np.size(t), 1))

    def sample(self, t, rates: bool = False) -> dict:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        n = len(t)
        turn = wheel_turn(self.beta_from, self.beta_to)
        rate = self.robot.max_steering_rate_rad_s
        frac = np.clip(t[:, None] * rate / np.maximum(np.abs(turn), 1e-12), 0, 1)
        beta = wheel_turn(0.0, self.beta_from + frac * turn)
        out = {"t": t, "s": np.zeros(n), "pose": np.tile(self.pose, (n, 1)),
               "xi_dot": np.zeros((n, 3)), "xi_ddot": np.zeros((n, 3)), "twist": np.zeros((n, 3)),
               "v": np.zeros(n), "omega": np.zeros(n), "beta": beta, "eta": np.zeros(n),
               "wheel_speed": np.zeros((n, 4)), "kappa": np.full(n, np.inf),
               "icr_distance_m": icr_wheel_distance(beta[:, 0], beta[:, 1], self.robot)}
        if rates:
            out["twist_rate"] = np.zeros((n, 3))
            out["beta_rate"] = np.where(frac < 1.0, rate * np.sign(turn), 0.0)
        return out


class TimedSequence(TimedPath):
    """Timed parts one after another (s counted along them all): a survey's legs with the dwells
    between them (:func:`survey_trajectory`), or a leg's pieces (:class:`ChainTrajectory`).

    Parameters
    ----------
    parts : sequence of TimedPath
        The parts, in driving order.
    offsets : sequence of float
        Where along the whole each part's s starts, m.
    """

    def __init__(self, parts, offsets):
        self.parts, self.part_offsets = list(parts), np.asarray(offsets, dtype=float)
        self.robot = self.parts[0].robot
        self.starts = np.concatenate([[0.0], np.cumsum([p.duration_s for p in self.parts])])

    @property
    def duration_s(self) -> float:
        return float(self.starts[-1])

    def _piece(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        return t, np.clip(np.searchsorted(self.starts, t, side="right") - 1, 0, len(self.parts) - 1)

    def _gather(self, t, fn, widths):
        t, idx = self._piece(t)
        out = tuple(np.full((len(t),) + w, np.nan) for w in widths)
        for k, part in enumerate(self.parts):
            m = idx == k
            if m.any():
                for o, a in zip(out, fn(k, part, t[m] - self.starts[k])):
                    o[m] = a
        return out

    def s_at(self, t):
        def one(k, part, tl):
            a, b, c = part.s_at(tl)
            return a + self.part_offsets[k], b, c
        return self._gather(t, one, [(), (), ()])

    def xi_at(self, t):
        return self._gather(t, lambda k, part, tl: part.xi_at(tl), [(3,), (3,), (3,)])

    def steer_at(self, t):
        return self._gather(t, lambda k, part, tl: (part.steer_at(tl),), [(4,)])[0]

    def pair_switches(self) -> np.ndarray:
        return np.concatenate([np.zeros(0)] + [p.pair_switches() + t0 for p, t0 in zip(self.parts, self.starts)])

    def sample(self, t, rates: bool = False) -> dict:
        t, idx = self._piece(t)
        parts = []
        for k, part in enumerate(self.parts):
            m = idx == k
            if m.any():
                d = part.sample(t[m] - self.starts[k], rates)
                d["t"] = t[m]
                d["s"] = d["s"] + self.part_offsets[k]
                parts.append((m, d))
        out = {}
        for key in parts[0][1]:
            shape = (len(t),) + np.shape(parts[0][1][key])[1:]
            arr = np.empty(shape)
            for m, d in parts:
                arr[m] = d[key]
            out[key] = arr
        return out


class ChainTrajectory(TimedSequence):
    """Timed pieces of a PiecewisePath one after another (s counted along the whole path). At
    each join the robot is at rest and its wheels must turn from the angles that end one piece
    to those that start the next (a spin on the spot needs them tangent to a circle about the
    centre): a :class:`Dwell` of the re-steering time at the steering-rate limit plus
    STEER_SETTLE_S holds the pose meanwhile (fieldplan.controller.resteer_time), and
    ``steer_at`` tells the controller where to steer.

    Parameters
    ----------
    path : PiecewisePath
        The pieces' path.
    trajs : sequence of Trajectory
        Each piece timed, rest to rest.
    """

    def __init__(self, path, trajs):
        self.path = path
        self.trajs = list(trajs)
        robot = self.trajs[0].robot
        parts, offsets = [self.trajs[0]], [0.0]
        for k in range(1, len(self.trajs)):
            prev, nxt = path.pieces[k - 1], path.pieces[k]
            b0 = end_wheel_angles(prev, robot, prev.length_m)
            b1 = end_wheel_angles(nxt, robot, 0.0)
            dwell_s = dwell_time_s(b0, b1, robot)
            pose = self.trajs[k - 1].xi_at(np.array([self.trajs[k - 1].duration_s]))[0][0]
            parts += [Dwell(pose, b0, b1, dwell_s, robot), self.trajs[k]]
            offsets += [path.offsets[k], path.offsets[k]]
        super().__init__(parts, offsets)


def legs_sequence(trajs, dwells_s) -> TimedSequence:
    """Leg trajectories one after another (s counted along them all), leg k followed by a
    :class:`Dwell` of ``dwells_s[k]`` at its end pose, the wheels turned meanwhile from the
    angles that end leg k to those that start leg k + 1.

    Parameters
    ----------
    trajs : sequence of Trajectory or ChainTrajectory
        The legs in driving order.
    dwells_s : sequence of float
        The dwell after each leg but the last, s (len(trajs) - 1 values).

    Returns
    -------
    TimedSequence

    Raises
    ------
    PlanError
        If there is not one dwell between each two legs.

    Examples
    --------
    >>> from fieldplan import fields, planner
    >>> from fieldplan.controller import RobotParams
    >>> plan = planner.plan_survey(fields.load_field(fields.example_path("small")), RobotParams.default(),
    ...                            planner.PlanConfig(time_budget_s=10), workers=1)
    >>> a, b = (leg.trajectory for leg in plan.legs)
    >>> round(legs_sequence([a, b], [4.0]).duration_s - a.duration_s - b.duration_s, 6)
    4.0
    """
    from .results import PlanError
    trajs = list(trajs)
    if len(dwells_s) != len(trajs) - 1:
        raise PlanError(f"dwells_s: expected {len(trajs) - 1} values (one between each two legs), got {len(dwells_s)}")
    parts, offsets, s0 = [], [], 0.0
    for k, traj in enumerate(trajs):
        parts.append(traj)
        offsets.append(s0)
        s0 += traj.path.length_m
        if k + 1 < len(trajs):
            end = traj.sample(np.array([traj.duration_s]))
            nxt = trajs[k + 1]
            b0 = end_wheel_angles(traj.path, traj.robot, traj.path.length_m)
            b1 = end_wheel_angles(nxt.path, nxt.robot, 0.0)
            parts.append(Dwell(end["pose"][0], b0, b1, float(dwells_s[k]), traj.robot))
            offsets.append(s0)
    return TimedSequence(parts, offsets)


def survey_trajectory(plan) -> TimedSequence:
    """A survey as one timed reference: its planned legs in driving order, each followed by a
    :class:`Dwell` at its end waypoint for the waypoint's dwell (the wheels turned meanwhile to
    the angles the next leg starts with), on the clock of trajectory.csv
    (fieldplan.planner.report.leg_starts). What a robot's tracker follows from the start of the
    survey to its end (fieldplan.controller.Tracker).

    Parameters
    ----------
    plan : SurveyPlan
        The plan (legs without a trajectory are left out).

    Returns
    -------
    TimedSequence

    Raises
    ------
    ValueError
        If no leg is planned (fieldplan.planner.PlanError).
    """
    from .results import PlanError
    dwell = {w.id: w.dwell_s for w in plan.field.waypoints}
    legs = [leg for leg in plan.legs if leg.trajectory is not None]
    if not legs:
        raise PlanError("the plan has no planned leg to follow")
    return legs_sequence([leg.trajectory for leg in legs], [dwell.get(leg.to_id, 0.0) for leg in legs[:-1]])
