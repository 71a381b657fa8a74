"""Running a planned survey on a robot: :class:`SurveyRunner` is what a robot's control node
calls at its control rate. It drives the planned legs in order through one
:class:`fieldplan.controller.Tracker` (the law the plan's kappa bound is for, with the dwells at
the waypoints), and when the tracker aborts (an error past its bound) it brakes the robot to rest
and waits for :meth:`SurveyRunner.replan`, which plans from where the robot stopped to the goal
of the leg it was on (:class:`fieldplan.planner.Replanner`) and drives on with the rest of the
survey. What happened is kept as data (:attr:`SurveyRunner.events`).

A node calls :meth:`SurveyRunner.step` every control period (it never blocks) and, when the state
is ``RunState.REPLAN``, :meth:`SurveyRunner.replan` (it plans: tenths of a second, the robot at
rest) in a thread of its own; the two may run at once.
"""

from __future__ import annotations

import enum
import threading
import time
from dataclasses import dataclass

import numpy as np

from fieldplan.controller import CONTROL_PERIOD_S, Out, Tracker, TrackStatus, paper_chart
from fieldplan.controller.layouts import State
from fieldplan.controller.tracker import ABORT_HEADING_RAD, ABORT_POSITION_M

from .replan import Replanner
from .results import LegPlan, PlanError
from .trajectory import Dwell, TimedSequence, dwell_time_s, end_wheel_angles, legs_sequence

#: Below this speed (m/s, the root mean square speed of the wheel centres) a stopping robot is at rest.
REST_SPEED_M_S = 0.01
#: Re-plans of one survey before the runner gives up (state FAILED).
MAX_REPLANS = 3

_STATUS, _ABORT, _DONE = int(Out.STATUS), float(TrackStatus.ABORT), float(TrackStatus.DONE)


class RunState(enum.StrEnum):
    """Where a run is."""

    DRIVING = "driving"        # tracking the plan: legs, dwells
    STOPPING = "stopping"      # the tracker aborted: braking to rest
    REPLAN = "replan"          # at rest after an abort, waiting for replan()
    DONE = "done"              # the survey's end reached (the end pose held)
    FAILED = "failed"          # a re-plan failed or too many aborts: braked, holding still


@dataclass(frozen=True)
class RunEvent:
    """Something that happened in a run.

    Parameters
    ----------
    t_s : float
        When, on the clock of the calls to step, s.
    leg : int
        The leg it happened on (its index among the plan's planned legs).
    state : RunState
        The run's state from then on.
    what : str
        In words, with the numbers.
    """

    t_s: float
    leg: int
    state: RunState
    what: str


class SurveyRunner:
    """A planned survey driven leg after leg, re-planned from rest after an abort.

    Parameters
    ----------
    plan : SurveyPlan
        The plan (legs without a trajectory are left out).
    dt_control_s : float, optional
        The control period, s (default CONTROL_PERIOD_S, 0.01).
    abort_position_m, abort_heading_rad : float, optional
        The tracker's error bounds (fieldplan.controller.Tracker's defaults).
    max_replans : int, optional
        Re-plans before giving up (default MAX_REPLANS).
    replanner : Replanner, optional
        The planner of the re-plans (default: made from the plan's field, robot and settings
        on the first re-plan).

    Raises
    ------
    PlanError
        If the plan has no planned leg.

    Examples
    --------
    >>> from fieldplan import fields, planner
    >>> from fieldplan.controller import RobotParams, initial_state
    >>> plan = planner.plan_survey(fields.load_field(fields.example_path("small")), RobotParams.default(),
    ...                            planner.PlanConfig(time_budget_s=10), workers=1)
    >>> run = planner.SurveyRunner(plan)
    >>> out = run.step(0.0, initial_state(plan.legs[0].trajectory, plan.robot))
    >>> str(run.state), run.leg, out.shape
    ('driving', 0, (16,))
    """

    def __init__(self, plan, *, dt_control_s: float = CONTROL_PERIOD_S, abort_position_m: float = ABORT_POSITION_M,
                 abort_heading_rad: float = ABORT_HEADING_RAD, max_replans: int = MAX_REPLANS,
                 replanner: Replanner | None = None):
        self.plan, self.robot, self.config = plan, plan.robot, plan.config
        self.legs = [leg for leg in plan.legs if leg.trajectory is not None]
        if not self.legs:
            raise PlanError("the plan has no planned leg to drive")
        dwell = {w.id: w.dwell_s for w in plan.field.waypoints}
        self.dwells_s = [dwell.get(leg.to_id, 0.0) for leg in self.legs]
        self.dt_control_s, self.max_replans = dt_control_s, int(max_replans)
        self.abort_position_m, self.abort_heading_rad = abort_position_m, abort_heading_rad
        self.replanner = replanner
        self.events: list[RunEvent] = []
        self.replans = 0
        self._lock = threading.Lock()
        self._t = self._now = 0.0
        self._install(0, self.legs[0].trajectory, None)

    def _install(self, k, first, resteer):
        """Drive legs k, k + 1, ... from now on, leg k along ``first``; with ``resteer`` (the
        robot's pose and wheel angles) the wheels are first turned, the pose held, to the
        angles ``first`` starts with."""
        seq = legs_sequence([first] + [leg.trajectory for leg in self.legs[k + 1:]], self.dwells_s[k:-1])
        parts, starts = seq.parts, list(seq.starts[0::2][:len(self.legs) - k])
        if resteer is not None:
            pose, beta = resteer
            b1 = end_wheel_angles(first.path, self.robot, 0.0)
            hold = Dwell(pose, beta, b1, dwell_time_s(beta, b1, self.robot), self.robot)
            parts = [hold] + parts
            seq = TimedSequence(parts, np.concatenate([[0.0], seq.part_offsets]))
            starts = [0.0] + [t + hold.duration_s for t in starts[1:]]
        tracker = Tracker(seq, self.robot, self.config.controller, self.dt_control_s,
                          self.abort_position_m, self.abort_heading_rad)
        with self._lock:
            self._tracker, self._first, self._starts, self._clock0 = tracker, k, np.asarray(starts), None
            self._t = 0.0
            self.reference = seq
            self.state = RunState.DRIVING

    @property
    def tracker(self) -> Tracker:
        """The tracker driving now (its ``raw`` is the law's full command, what a simulated plant takes)."""
        return self._tracker

    @property
    def leg(self) -> int:
        """The leg the robot is on or last drove (an index among the plan's planned legs)."""
        return self._first + int(np.searchsorted(self._starts, self._t, side="right")) - 1

    def _event(self, state, what):
        self.state = state
        self.events.append(RunEvent(float(self._now), self.leg, state, what))

    def step(self, t_s: float, state, wheel_angles=None) -> np.ndarray:
        """The command for the state measured at t_s; never blocks.

        Parameters
        ----------
        t_s : float
            The node's clock, s (any origin: the first call after the start or a re-plan
            starts the reference's clock).
        state : numpy.ndarray, shape (>= 7,)
            The measured chart-free state (fieldplan.controller.measured_state).
        wheel_angles : array_like, shape (4,), optional
            The measured steering angles, rad (fieldplan.controller.Tracker.command: a wheel
            steered half a turn from the law's angle gets its torque turned round).

        Returns
        -------
        numpy.ndarray, shape (Out.SIZE,)
            The tracker's command (fieldplan.controller.Out): drive torques, steering rates,
            expected wheel angles, status, errors. After an abort, the braking command.
        """
        with self._lock:
            if self._clock0 is None:
                self._clock0 = t_s
            self._now, self._t = t_s, t_s - self._clock0
            out = self._tracker.command(self._t, state, wheel_angles)
            status = out[_STATUS]
            if self.state is RunState.DRIVING:
                if status == _ABORT:
                    self._event(RunState.STOPPING,
                                f"aborted: position error {out[Out.POSITION_ERROR]:.2f} m, heading error "
                                f"{np.degrees(out[Out.HEADING_ERROR]):.1f} deg (bounds {self.abort_position_m:g} m, "
                                f"{np.degrees(self.abort_heading_rad):.1f} deg); braking")
                elif status == _DONE:
                    self._event(RunState.DONE, "the survey's end reached")
            if self.state is RunState.STOPPING and abs(state[State.SPEED]) < REST_SPEED_M_S:
                self._event(RunState.REPLAN if self.replans < self.max_replans else RunState.FAILED,
                            f"at rest at x {state[0]:.2f} m, y {state[1]:.2f} m" +
                            ("" if self.replans < self.max_replans else f"; {self.replans} re-plans made, giving up"))
            return out

    def replan(self, state) -> LegPlan:
        """Plan from the robot, at rest after an abort, to the goal of the leg it was on, and
        drive on with the rest of the survey (the wheels turned first to the new path's start).

        Parameters
        ----------
        state : numpy.ndarray, shape (>= 7,)
            The measured chart-free state.

        Returns
        -------
        LegPlan
            The new leg (failed with why: the run is then FAILED).

        Raises
        ------
        PlanError
            If the run is not waiting for a plan (its state is not REPLAN).
        """
        if self.state is not RunState.REPLAN:
            raise PlanError(f"replan: the run is {self.state}, not waiting for a plan")
        t0 = time.perf_counter()
        if self.replanner is None:
            self.replanner = Replanner(self.plan.field, self.robot, self.config)
        k = self.leg
        leg = self.legs[k]
        state = np.asarray(state, dtype=float)
        self.replans += 1
        new = self.replanner.plan_from(state[:3], 0.0, leg.goal, along=leg.trajectory, to_id=leg.to_id)
        if new.trajectory is None:
            with self._lock:
                self._event(RunState.FAILED, f"re-plan failed: {new.reason}")
            return new
        beta = paper_chart(state, self.robot)[1].reshape(4)
        self._install(k, new.trajectory, (state[:3].copy(), beta))
        with self._lock:
            self.events.append(RunEvent(float(self._now), k, RunState.DRIVING,
                                        f"re-planned to {leg.to_id} in {time.perf_counter() - t0:.2f} s "
                                        f"({new.chosen.family}, {new.trajectory.duration_s:.1f} s)"))
        return new
