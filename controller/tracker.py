"""The tracking controller as a robot runs it: :class:`Tracker` gives, for the time and the
state the robot measures, the four drive torques, the four steering rates, the wheel angles it
expects, a status and the tracking errors.

It is the law of Section 2 that simulate runs (:func:`fieldplan.controller.law_kernels.command`,
compiled, called once per control step on the same reference samples), so a loop of
``Tracker.command`` on a plant gives what :func:`fieldplan.controller.simulate` gives. Per call it
runs compiled code on arrays it keeps (the reference is sampled at every control step when the
tracker is made), allocating nothing.

Statuses (:class:`TrackStatus`): the law's own (TRACKING: engaged; LOW_SPEED: below the
engagement speed, at a stop or a dwell, the wheels steered to the angles the reference gives;
SINGULAR: kappa beyond the controller's limit, no inverse), DONE after the reference's end (the
law holds the end pose) and ABORT when the position or heading error passes its bound: then,
and on every later call until :meth:`Tracker.reset`, the commands stop the robot within its
limits (each wheel braked against its spin by at most the torque limit, steering held), and
mission software re-plans.
"""

from __future__ import annotations

import math

import numpy as np

from fieldplan.checks import Range, number

from .closed_loop import SimulationError, reference_tables
from .control import FeedbackLinearizingController, pack_controller
from .dynamics import pack_robot
from .layouts import Cmd, Out
from .params import RobotParams
from .spec import CONTROL_PERIOD_S, ControllerSpec
from .tracker_kernels import ABORTED_MEMO, PAIR_MEMO, control_step


#: Control steps of reference samples computed at once when a tracker is made (it keeps them
#: all: 104 bytes a step, 37 MB an hour at 100 Hz, so that no call samples the reference).
CHUNK = 1000
#: The bounds of the errors beyond which the tracker aborts (m, rad), stated once.
ABORT_POSITION_M = 0.5
ABORT_HEADING_RAD = 0.5
class Tracker:
    """The feedback-linearizing tracking controller along one reference, for a robot's control
    loop.

    Parameters
    ----------
    reference : Reference
        What to track: a leg's trajectory, or a whole survey with its dwells
        (fieldplan.planner.survey_trajectory).
    robot : RobotParams
        The robot (its nominal parameters are the law's).
    controller : ControllerSpec or FeedbackLinearizingController, optional
        The controller the plan is for (default ``ControllerSpec()``).
    dt_control_s : float, optional
        The control period, s (default CONTROL_PERIOD_S, 0.01): command(t) uses the reference at the control step
        nearest t, as simulate does.
    abort_position_m, abort_heading_rad : float, optional
        The error bounds beyond which the tracker aborts (defaults ABORT_POSITION_M,
        ABORT_HEADING_RAD).

    Examples
    --------
    >>> from fieldplan import controller as C
    >>> robot = C.RobotParams.default()
    >>> ref = C.CurveReference(speed_m_s=0.8, min_radius_m=2.0, straight_m=4.0)
    >>> tr = C.Tracker(ref, robot)
    >>> out = tr.command(5.0, C.initial_state(ref, robot))      # far from where it should be at 5 s
    >>> C.TrackStatus(int(out[C.Out.STATUS])).name, bool(out[C.Out.POSITION_ERROR] > 0.5)
    ('ABORT', True)
    """

    def __init__(self, reference, robot: RobotParams, controller=None, dt_control_s: float = CONTROL_PERIOD_S,
                 abort_position_m: float = ABORT_POSITION_M, abort_heading_rad: float = ABORT_HEADING_RAD):
        ctl = controller if isinstance(controller, FeedbackLinearizingController) else \
            (controller or ControllerSpec()).controller(robot)
        self.reference, self.robot, self.controller = reference, robot, ctl
        self.dt_control_s = number("dt_control_s", dt_control_s, Range(0.0, 1.0, lo_open=True, unit="s"),
                                   error=SimulationError)
        self.abort_position_m = number("abort_position_m", abort_position_m, Range(0.0, lo_open=True, unit="m"),
                                       error=SimulationError)
        self.abort_heading_rad = number("abort_heading_rad", abort_heading_rad,
                                        Range(0.0, math.pi, lo_open=True, unit="rad"), error=SimulationError)
        self.duration_s = float(reference.duration_s)
        self.last_step = int(round(self.duration_s / self.dt_control_s))
        self._rp, self._cp = pack_robot(robot), pack_controller(ctl)
        self._mat, self._vec = np.empty((3, 3)), np.empty(10)
        self._memo = np.array([-1, 0], dtype=np.int64)
        self._unknown = np.full(4, np.nan)
        self.raw = np.full(Cmd.SIZE, np.nan)          # the law's own command of the last call
        self.out = np.full(Out.SIZE, np.nan)
        n = self.last_step + 2                        # every control step, and one past the end
        parts = [reference_tables([reference], np.array([self.duration_s]), k, self.dt_control_s, min(CHUNK, n - k))
                 for k in range(0, n, CHUNK)]
        self._tables = tuple(np.ascontiguousarray(np.concatenate([p[j] for p in parts], axis=1)) for j in range(4))
        self.reset()

    def reset(self) -> None:
        """Forget the last steering pair and an abort (after re-planning, say)."""
        self._memo[PAIR_MEMO], self._memo[ABORTED_MEMO] = -1, 0

    @property
    def aborted(self) -> bool:
        """Whether the tracker has aborted (it brakes on every call until :meth:`reset`)."""
        return bool(self._memo[ABORTED_MEMO])

    @property
    def kernel_args(self) -> tuple:
        """What fieldplan.controller.tracker_kernels.control_step takes after the step and
        before the state: (last_step, the four reference tables), then after the state and the
        wheel angles (the memory, robot and controller packs, the abort bounds, scratch, the
        law's command and the output): for a compiled loop that runs this tracker itself, the
        arrays its :meth:`command` uses."""
        return ((self.last_step, *self._tables),
                (self._memo, self._rp, self._cp, self.abort_position_m, self.abort_heading_rad, self._mat,
                 self._vec, self.raw, self.out))

    def reference_pose(self, t_s: float) -> np.ndarray:
        """The reference's pose at the control step nearest t_s (the one :meth:`command` tracks).

        Parameters
        ----------
        t_s : float
            Time on the reference's clock, s.

        Returns
        -------
        numpy.ndarray, shape (3,)
            x, y (m), theta (rad): a view of the tracker's table.
        """
        k = min(max(int(round(t_s / self.dt_control_s)), 0), self.last_step + 1)
        return self._tables[0][0, k]

    def command(self, t_s: float, state, wheel_angles=None) -> np.ndarray:
        """The command for the state measured at time t_s.

        Parameters
        ----------
        t_s : float
            Time on the reference's clock, s.
        state : numpy.ndarray, shape (>= 7,)
            The chart-free state (fieldplan.controller.layouts.State: x, y, theta, speed, the
            twist's direction), float64.
        wheel_angles : array_like, shape (4,), optional
            The measured steering angles, rad: a wheel steered half a turn from the angle the
            law gives it (its velocity's, in (-pi/2, pi/2]) gets its torque turned round, so
            that it drives the robot the law's way. Default: the wheels at the law's angles.

        Returns
        -------
        numpy.ndarray, shape (Out.SIZE,)
            Laid out as :class:`Out` (the tracker's own array, overwritten by the next call).
        """
        k = min(max(int(round(t_s / self.dt_control_s)), 0), self.last_step + 1)
        wheels = self._unknown if wheel_angles is None else np.asarray(wheel_angles, dtype=float)
        control_step(k, self.last_step, *self._tables, state, wheels, self._memo, self._rp, self._cp,
                     self.abort_position_m, self.abort_heading_rad, self._mat, self._vec, self.raw, self.out)
        return self.out
