"""The compiled steps of the physics plant between MuJoCo's arrays and the chart-free state
(fieldplan.controller.mujoco_plant): the measured state of :func:`fieldplan.controller.measured_state`
from the free joint's pose and velocity and the steering joints, the set-points that slave the
two wheels outside the law's steering pair to the pair's angles through (1)-(2), and a whole
control period of the robot's loop in one call (:func:`period`: measure, the tracker, the
accounting, the controls; the physics steps between two calls).
"""

from __future__ import annotations

import math

from fieldplan import angles
from fieldplan.jit import key_by_sources

from . import equations as eq
from . import kappa_kernels, kernel_base, layouts, law_kernels, loop_kernels, plant_kernels, tracker_kernels
from .kernel_base import cos_sin, fold, jit_entry, pair_sigma_terms, twist_dot, wheel_angle, wheel_velocity, wrap
from .layouts import Cmd, RobotPack as RP, State
from .loop_kernels import account
from .tracker_kernels import control_step

#: Below this twist norm (m/s) a measured robot is at rest (fieldplan.controller.states.REST_SPEED_M_S).
REST = 1e-3


@jit_entry
def measure(qpos, qvel, steer_q, steer_v, yaw_prev, rp, out):
    """The chart-free state (State.SIZE,) into out of a MuJoCo robot: qpos, qvel of the model
    (the free joint first), the steering joints' qpos and qvel addresses (4,) int; the heading
    continued from yaw_prev (rad) and returned. Moving, the direction is the body twist's; at
    rest, the one wheels 1 and 2 are set for (Sigma of the paper's pair, the sideways
    translation at its crab singularity), as fieldplan.controller.measured_state gives it."""
    q0, q1, q2, q3 = qpos[3], qpos[4], qpos[5], qpos[6]
    yaw = math.atan2(2.0 * (q1 * q2 + q0 * q3), 1.0 - 2.0 * (q2 * q2 + q3 * q3))
    yaw = yaw_prev + wrap(yaw - yaw_prev)
    # the body's angular velocity (qvel[3:6], body frame) about the world's vertical
    wz = (2.0 * (q1 * q3 - q0 * q2)) * qvel[3] + (2.0 * (q2 * q3 + q0 * q1)) * qvel[4] + \
        (1.0 - 2.0 * (q1 * q1 + q2 * q2)) * qvel[5]
    c, s = cos_sin(yaw)
    chart_free(qpos[0], qpos[1], yaw, c * qvel[0] + s * qvel[1], -s * qvel[0] + c * qvel[1], wz,
               qpos[steer_q[0]], qpos[steer_q[1]], qvel[steer_v[0]], qvel[steer_v[1]], qvel[steer_v[2]],
               qvel[steer_v[3]], rp, out)
    return yaw


@jit_entry
def chart_free(x, y, theta, vx, vy, omega, beta1, beta2, r1, r2, r3, r4, rp, out):
    """The chart-free state (State.SIZE,) into out of a measured pose, body twist, the angles of
    wheels 1 and 2 and the four steering rates, by the rules of
    fieldplan.controller.measured_state: moving, the direction is the twist's; at rest, the one
    wheels 1 and 2 are set for (Sigma of the paper's pair; the sideways translation at its crab
    singularity)."""
    out[State.X], out[State.Y], out[State.THETA] = x, y, theta
    tw = (vx, vy, omega)
    n = math.sqrt(twist_dot(tw, tw, rp[RP.RHO2]))
    if n > REST:
        out[State.SPEED] = n
        for j in range(3):
            out[State.DIRECTION + j] = tw[j] / n
    else:
        c1, s1 = cos_sin(beta1)
        c2, s2 = cos_sin(beta2)
        sig = pair_sigma_terms(c1, s1, rp[RP.XY], rp[RP.XY + 1], c2, s2, rp[RP.XY + 2], rp[RP.XY + 3])[0]
        if eq.dot3(sig, sig) <= eq.SIGMA_SINGULAR_TOL2:
            sig = (0.0, 1.0, 0.0)
        m = math.sqrt(twist_dot(sig, sig, rp[RP.RHO2]))
        out[State.SPEED] = 0.0
        for j in range(3):
            out[State.DIRECTION + j] = sig[j] / m
    out[State.WHEEL_RATES], out[State.WHEEL_RATES + 1] = r1, r2
    out[State.WHEEL_RATES + 2], out[State.WHEEL_RATES + 3] = r3, r4


@jit_entry
def slave_wheels(qpos, steer_q, a, b, rp, act):
    """The set-points act (4,) of the two wheels other than a, b (0-based): the angles that let
    them roll with wheels a, b at their measured angles (the twist Sigma of the pair (a, b),
    (1)-(2)), each the nearest to its wheel's angle modulo pi. Unchanged where the pair's
    angles fix no motion."""
    ca, sa = cos_sin(qpos[steer_q[a]])
    cb, sb = cos_sin(qpos[steer_q[b]])
    sig = pair_sigma_terms(ca, sa, rp[RP.XY + 2 * a], rp[RP.XY + 2 * a + 1],
                           cb, sb, rp[RP.XY + 2 * b], rp[RP.XY + 2 * b + 1])[0]
    if eq.dot3(sig, sig) <= eq.SIGMA_SINGULAR_TOL2:
        return
    for k in range(4):
        if k != a and k != b:
            vx, vy = wheel_velocity(sig[0], sig[1], sig[2], rp[RP.XY + 2 * k], rp[RP.XY + 2 * k + 1])
            beta = qpos[steer_q[k]]
            act[k] = beta + fold(wheel_angle(vx, vy) - beta)


@jit_entry
def controls(out, qpos, steer_q, a, b, rp, saturate, act, ctrl):
    """MuJoCo's controls (8,) from a tracker's command out (fieldplan.controller.Out): the
    steering rates, scaled down together to the rate limit with ``saturate`` (as the other plants
    scale them), then the drive torques; with a pair (a, b >= 0, 0-based wheels) the other two
    wheels' servo set-points in act slaved to it (:func:`slave_wheels`)."""
    peak = 0.0
    for k in range(4):
        peak = max(peak, abs(out[4 + k]))
    f = rp[RP.RATE] / peak if (saturate and peak > rp[RP.RATE]) else 1.0
    for k in range(4):
        ctrl[k] = out[4 + k] * f
        ctrl[4 + k] = out[k]
    if a >= 0:
        slave_wheels(qpos, steer_q, a, b, rp, act)


@jit_entry
def period(k, t, last_step, table_xi, table_xd, table_xdd, table_steer, memo, rp, cp, abort_m, abort_rad, mat, vec,
           cmd, out, r, threshold, last, alive, max_err, sq_err, max_kap, n_live, singular, diverged_at, clip_count,
           rec, qpos, qvel, steer_q, steer_v, yaw, rp_run, state, wheels, pairs, saturate, act, ctrl):
    """Control step k (time t, s) of run r of the robot's loop under ideal sensing, in one call:
    the measured state into state (:func:`measure`; yaw (1,) the heading continued) and the
    steering angles into wheels (4,), the tracker's command for them
    (fieldplan.controller.tracker_kernels.control_step with the tracker's arrays, last_step ..
    out), the step accounted as the compiled loop does
    (fieldplan.controller.loop_kernels.account, against the reference pose of the step the
    tracker used), then MuJoCo's controls for the command (:func:`controls`, the law's pair from
    pairs (6, 2), 0-based). Returns whether the physics is to be stepped and the loop go on:
    False once a measured state is not finite (diverged at t) or the run ends."""
    yaw[0] = measure(qpos, qvel, steer_q, steer_v, yaw[0], rp_run, state)
    if not math.isfinite(state[0] + state[1] + state[2] + state[3] + state[4] + state[5] + state[6]):
        diverged_at[r], alive[r] = t, False
        return False
    for j in range(4):
        wheels[j] = qpos[steer_q[j]]
    i = min(max(k, 0), last_step + 1)
    control_step(i, last_step, table_xi, table_xd, table_xdd, table_steer, state, wheels, memo, rp, cp, abort_m,
                 abort_rad, mat, vec, cmd, out)
    if not account(r, k, t, state, table_xi[0, i], cmd, threshold, last, alive, max_err, sq_err, max_kap, n_live,
                   singular, diverged_at, clip_count, rec):
        return False
    p = int(cmd[Cmd.PAIR])
    controls(out, qpos, steer_q, pairs[p, 0], pairs[p, 1], rp_run, saturate, act, ctrl)
    return True


key_by_sources(globals(), (eq, layouts, angles, kernel_base, kappa_kernels, law_kernels, loop_kernels,
                           plant_kernels, tracker_kernels))
