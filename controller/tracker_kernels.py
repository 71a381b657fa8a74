"""The tracking runtime's compiled step (fieldplan.controller.Tracker): the law at a control
step, the errors, the wheel angles the reference expects, the stop on an abort, and the memory
of the last steering pair; shared by :meth:`fieldplan.controller.Tracker.command` and the
physics plant's compiled control period (fieldplan.controller.physics_kernels.period).
"""

from __future__ import annotations

import math

from fieldplan import angles
from fieldplan.jit import key_by_sources

from . import equations as eq
from . import kappa_kernels, kernel_base, law_kernels, layouts
from .kernel_base import cos_sin, field_to_body, jit_entry, wheel_angle, wheel_velocity, wrap
from .layouts import Cmd, Out, RobotPack as RP, State, TrackStatus
from .law_kernels import command

#: The statuses of the tracker's own, as the floats of Out.STATUS.
_DONE, _ABORT = float(TrackStatus.DONE), float(TrackStatus.ABORT)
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
    pos = eq.norm2(xr[0] - x[0], xr[1] - x[1])
    head = wrap(xr[2] - x[2])
    for k in range(4):
        out[Out.TORQUES + k] = cmd[Cmd.TORQUES + k]
        out[Out.RATES + k] = cmd[Cmd.RATES + k]
    out[Out.STATUS] = cmd[Cmd.STATUS] if not done else _DONE
    out[Out.POSITION_ERROR] = pos
    out[Out.HEADING_ERROR] = head
    out[Out.KAPPA] = cmd[Cmd.KAPPA]
    # the wheel angles the reference expects: along its velocity (its acceleration at rest), or
    # the angles it gives to steer to
    c, s = cos_sin(xr[2])
    moving = eq.norm2(xdr[0], xdr[1]) > 1e-6 or abs(xdr[2]) > 1e-6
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
    out[Out.STATUS] = _ABORT


#: The memory of a tracker between calls (int64 (2,)): the last steering pair, aborted (0 or 1).
PAIR_MEMO, ABORTED_MEMO = 0, 1


@jit_entry
def control_step(i, last_step, table_xi, table_xd, table_xdd, table_steer, x, wheels, memo, rp, cp, abort_m,
                 abort_rad, mat, vec, cmd, out):
    """:meth:`fieldplan.controller.Tracker.command` at control step i (0 .. last_step + 1: past
    the end the law holds the end pose, status DONE) for the state x and the measured steering
    angles wheels (4,) (nan where not known): :func:`track` from the pair in memo (int64 (2,):
    PAIR_MEMO, ABORTED_MEMO); once aborted, every later step brakes (:func:`brake`) until memo
    is reset; otherwise memo keeps the pair the law used. The torques of out are then for the
    wheels as they are steered (:func:`turn_round`); cmd stays the law's."""
    track(i, table_xi, table_xd, table_xdd, table_steer, x, memo[PAIR_MEMO], rp, cp, abort_m, abort_rad,
          i > last_step, mat, vec, cmd, out)
    if memo[ABORTED_MEMO]:
        brake(cmd, rp, out)
    elif out[Out.STATUS] == _ABORT:
        memo[ABORTED_MEMO] = 1
    else:
        memo[PAIR_MEMO] = int(cmd[Cmd.PAIR])
    turn_round(x, wheels, rp, out)


@jit_entry
def turn_round(x, wheels, rp, out):
    """Each drive torque of out (Out.TORQUES) turned round where its wheel is steered half a
    turn from the angle the law gives it: the law's wheel i rolls along its velocity under x's
    direction at the angle in (-pi/2, pi/2] ((1)-(2)), and a wheel at that angle + pi rolls the
    same way spinning backwards. wheels (4,): the measured steering angles, rad (nan: taken as
    the law's)."""
    d0, d1, d2 = x[State.DIRECTION], x[State.DIRECTION + 1], x[State.DIRECTION + 2]
    for k in range(4):
        vx, vy = wheel_velocity(d0, d1, d2, rp[RP.XY + 2 * k], rp[RP.XY + 2 * k + 1])
        if math.isfinite(wheels[k]) and vx * vx + vy * vy > 1e-18 and \
                math.cos(wheels[k] - wheel_angle(vx, vy)) < 0.0:
            out[Out.TORQUES + k] = -out[Out.TORQUES + k]


key_by_sources(globals(), (eq, layouts, angles, kernel_base, kappa_kernels, law_kernels))
