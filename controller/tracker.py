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

import enum
import math

import numpy as np

from fieldplan import angles
from fieldplan.checks import Range, number
from fieldplan.jit import key_by_sources

from . import equations as eq
from . import kappa_kernels, kernel_base, law_kernels, layouts
from .closed_loop import SimulationError, reference_tables
from .control import FeedbackLinearizingController, pack_controller
from .dynamics import pack_robot
from .kernel_base import cos_sin, field_to_body, jit_entry, wheel_angle, wheel_velocity, wrap
from .layouts import LOW_SPEED, SINGULAR, TRACKING, Cmd, RobotPack as RP
from .law_kernels import command
from .params import RobotParams
from .spec import ControllerSpec


class TrackStatus(enum.IntEnum):
    """What a command is (the law's statuses first, as fieldplan.controller.layouts gives them)."""

    TRACKING = TRACKING
    SINGULAR = SINGULAR
    LOW_SPEED = LOW_SPEED
    DONE = 3
    ABORT = 4


class Out(enum.IntEnum):
    """float64 (16,) of :meth:`Tracker.command`."""

    TORQUES = 0            # 4 slots: drive torques of wheels 1-4, N m
    RATES = 4              # 4 slots: steering rates, rad/s
    WHEELS = 8             # 4 slots: the wheel angles the reference expects, rad
    STATUS = 12            # a TrackStatus
    POSITION_ERROR = 13    # |xi_ref - xi| in x, y, m
    HEADING_ERROR = 14     # theta_ref - theta in (-pi, pi], rad
    KAPPA = 15             # the law's kappa (inf at rest)
    SIZE = 16


#: Plain ints of the slots read per call (numpy compares an IntEnum slowly, ~18 us).
_STATUS, _ABORT, _PAIR = int(Out.STATUS), int(TrackStatus.ABORT), int(Cmd.PAIR)
#: Control steps of reference samples computed at once when a tracker is made (it keeps them
#: all: 104 bytes a step, 37 MB an hour at 100 Hz, so that no call samples the reference).
CHUNK = 1000
#: The bounds of the errors beyond which the tracker aborts (m, rad), stated once.
ABORT_POSITION_M = 0.5
ABORT_HEADING_RAD = 0.5
#: Spin rate (rad/s) below which the braking torque falls off linearly (no chatter at rest).
BRAKE_SPIN_RAD_S = 0.5


@jit_entry
def track(i, table_xi, table_xd, table_xdd, table_steer, x, previous, rp, cp, abort_m, abort_rad, done,
          mat, vec, cmd, out):
    """One command: the law (:func:`command`) at reference sample i of the tables (1, K, .)
    for the state x (>= 7,), then the errors, the expected wheel angles and the status into out
    (Out.SIZE,); past either error bound the braking command (status ABORT). cmd (Cmd.SIZE,)
    holds the law's command, mat (3, 3) and vec (10,) are scratch."""
    xr, xdr, xddr, steer = table_xi[0, i], table_xd[0, i], table_xdd[0, i], table_steer[0, i]
    command(x, xr, xdr, xddr, steer, previous, rp, cp, mat, vec, cmd)
    pos = math.hypot(xr[0] - x[0], xr[1] - x[1])
    head = wrap(xr[2] - x[2])
    for k in range(4):
        out[Out.TORQUES + k] = cmd[Cmd.TORQUES + k]
        out[Out.RATES + k] = cmd[Cmd.RATES + k]
    out[Out.STATUS] = cmd[Cmd.STATUS] if not done else 3.0
    out[Out.POSITION_ERROR] = pos
    out[Out.HEADING_ERROR] = head
    out[Out.KAPPA] = cmd[Cmd.KAPPA]
    # the wheel angles the reference expects: along its velocity (its acceleration at rest), or
    # the angles it gives to steer to
    c, s = cos_sin(xr[2])
    moving = math.hypot(xdr[0], xdr[1]) > 1e-6 or abs(xdr[2]) > 1e-6
    q0, q1, q2 = (xdr[0], xdr[1], xdr[2]) if moving else (xddr[0], xddr[1], xddr[2])
    tw0, tw1 = field_to_body(c, s, q0, q1)
    for k in range(4):
        if math.isfinite(steer[k]):
            out[Out.WHEELS + k] = steer[k]
        elif tw0 != 0.0 or tw1 != 0.0 or q2 != 0.0:
            vx, vy = wheel_velocity(tw0, tw1, q2, rp[RP.XY + 2 * k], rp[RP.XY + 2 * k + 1])
            out[Out.WHEELS + k] = wheel_angle(vx, vy)
        else:
            out[Out.WHEELS + k] = math.nan
    if not (pos <= abort_m and abs(head) <= abort_rad):
        brake(cmd, rp, out)


@jit_entry
def brake(cmd, rp, out):
    """The stop: each wheel's torque against its spin (cmd's drive gains times eta), at most the
    torque limit, falling off linearly below BRAKE_SPIN_RAD_S; steering rates zero; status ABORT.
    The command cmd becomes the same stop (its torques, zero steering, and the eta acceleration
    nu those torques give through (13): sum of gain_i tau_i over h1), so a plant driven by cmd
    brakes as the robot does."""
    force = 0.0
    for k in range(4):
        spin = cmd[Cmd.GAIN + k] * cmd[Cmd.ETA]
        f = max(-1.0, min(1.0, spin / BRAKE_SPIN_RAD_S)) if math.isfinite(spin) else 0.0
        tau = -rp[RP.TORQUE] * f
        out[Out.TORQUES + k] = cmd[Cmd.TORQUES + k] = tau
        out[Out.RATES + k] = cmd[Cmd.RATES + k] = 0.0
        force += cmd[Cmd.GAIN + k] * tau if math.isfinite(cmd[Cmd.GAIN + k]) else 0.0
    h1 = cmd[Cmd.H1]
    cmd[Cmd.NU] = force / h1 if (math.isfinite(h1) and h1 != 0.0) else 0.0
    cmd[Cmd.ZETA] = cmd[Cmd.ZETA + 1] = 0.0
    out[Out.STATUS] = 4.0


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
        The control period, s (default 0.01): command(t) uses the reference at the control step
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

    def __init__(self, reference, robot: RobotParams, controller=None, dt_control_s: float = 0.01,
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
        self.raw = np.full(Cmd.SIZE, np.nan)          # the law's own command of the last call
        self.out = np.full(Out.SIZE, np.nan)
        n = self.last_step + 2                        # every control step, and one past the end
        parts = [reference_tables([reference], np.array([self.duration_s]), k, self.dt_control_s, min(CHUNK, n - k))
                 for k in range(0, n, CHUNK)]
        self._tables = tuple(np.ascontiguousarray(np.concatenate([p[j] for p in parts], axis=1)) for j in range(4))
        self.reset()

    def reset(self) -> None:
        """Forget the last steering pair and an abort (after re-planning, say)."""
        self._pair, self.aborted = -1, False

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

    def command(self, t_s: float, state) -> np.ndarray:
        """The command for the state measured at time t_s.

        Parameters
        ----------
        t_s : float
            Time on the reference's clock, s.
        state : numpy.ndarray, shape (>= 7,)
            The chart-free state (fieldplan.controller.layouts.State: x, y, theta, speed, the
            twist's direction), float64.

        Returns
        -------
        numpy.ndarray, shape (Out.SIZE,)
            Laid out as :class:`Out` (the tracker's own array, overwritten by the next call).
        """
        k = min(max(int(round(t_s / self.dt_control_s)), 0), self.last_step + 1)
        track(k, *self._tables, state, self._pair, self._rp, self._cp, self.abort_position_m,
              self.abort_heading_rad, k > self.last_step, self._mat, self._vec, self.raw, self.out)
        if self.aborted:
            brake(self.raw, self._rp, self.out)
        elif self.out[_STATUS] == _ABORT:
            self.aborted = True
        else:
            self._pair = int(self.raw[_PAIR])
        return self.out


key_by_sources(globals(), (eq, layouts, angles, kernel_base, kappa_kernels, law_kernels))
