"""The whole closed loop of :func:`fieldplan.controller.simulate_batch` compiled: per run, the
law's command held over each control period while the plant is integrated by RK4
(:func:`run_chunk`), without temporaries, and the time series it records.
"""

from __future__ import annotations

import math

import numpy as np

from fieldplan import angles
from fieldplan.jit import key_by_sources

from . import equations as eq
from . import kappa_kernels, kernel_base, law_kernels, layouts, plant_kernels
from .kernel_base import CHART_SIZE, CMD_SIZE, jit, jit_alloc, jit_inline
from .law_kernels import command
from .layouts import LOW_SPEED, SINGULAR, Cmd, Rec
from .plant_kernels import inputs, rk4

@jit_alloc
def run_chunk(k0, k1, dt, substeps, threshold, table_xi, table_xd, table_xdd, table_steer,
              groups, last_step, state, pairs, kind, plant_params, saturate, rp_ctl, rp_limits,
              rp_plant, cp, alive, max_err, sq_err, max_kap, n_live, singular, diverged_at,
              clip_count, rec, pending):
    """Control steps k0 <= k < k1 for every run (the loop of simulate_batch).

    At each step the law's command (:func:`command`) is held while the plant is integrated over
    the period by ``substeps`` RK4 steps (:func:`rk4`). table_*: (G, k1 - k0, .) reference
    samples of the chunk; groups (M,) reference per run; last_step (M,) int; state (M,
    State.SIZE) updated in place, as are the pairs of the last commands (M,) int (-1: none) and
    the accumulators (M,) / (M, 3); plant_params (M, PlantPack.SIZE); robots packed: the
    controller's, the one whose limits the plant applies, the one the plant integrates. rec
    (M, K, Rec.SIZE): the time series of every run (one row per control step, see _record), or
    (0, 0, Rec.SIZE) for none; pending (M,) bool: a run whose state went non-finite at the end
    of the previous chunk still owes the row of its frozen state. Each run's steps are
    :func:`run_steps`, with the scratch arrays made here.
    Returns the number of runs still moving (or owing a row) after the chunk.
    """
    m, n = state.shape[0], state.shape[1]
    cmd = np.empty(CMD_SIZE)
    mat, vec = np.empty((3, 3)), np.empty(10)
    u = np.empty(8)
    x = np.empty(n)
    xt = np.empty(n)
    y = np.empty(CHART_SIZE)
    kd = np.empty((4, CHART_SIZE))
    moving_after = 0
    for r in range(m):
        moving_after += run_steps(r, k0, k1, dt, substeps, threshold, table_xi, table_xd, table_xdd, table_steer,
                                  groups, last_step, state, pairs, kind, plant_params, saturate, rp_ctl,
                                  rp_limits, rp_plant, cp, alive, max_err, sq_err, max_kap, n_live, singular,
                                  diverged_at, clip_count, rec, pending, cmd, mat, vec, u, x, xt, y, kd)
    return moving_after


@jit
def run_steps(r, k0, k1, dt, substeps, threshold, table_xi, table_xd, table_xdd, table_steer, groups,
              last_step, state, pairs, kind, plant_params, saturate, rp_ctl, rp_limits, rp_plant, cp, alive,
              max_err, sq_err, max_kap, n_live, singular, diverged_at, clip_count, rec, pending, cmd, mat,
              vec, u, x, xt, y, kd):
    """Control steps k0 <= k < k1 of run r (:func:`run_chunk`'s arguments, then its scratch
    arrays). Returns 1 where the run is still moving (or owes a row) after the chunk, else 0."""
    n = state.shape[1]
    h = dt / substeps
    recording = rec.shape[0] > 0
    gi = groups[r]
    if pending[r]:
        pending[r] = False
        command(state[r], table_xi[gi, 0], table_xd[gi, 0], table_xdd[gi, 0], table_steer[gi, 0],
                 pairs[r], rp_ctl, cp, mat, vec, cmd)
        record(rec[r], k0, state[r], table_xi[gi, 0], cmd)
    if not alive[r]:
        return 0
    pp = plant_params[r]
    for j in range(n):
        x[j] = state[r, j]
    for k in range(k0, k1):
        if k > last_step[r] or not alive[r]:
            break
        i = k - k0
        t = k * dt
        command(x, table_xi[gi, i], table_xd[gi, i], table_xdd[gi, i], table_steer[gi, i],
                 pairs[r], rp_ctl, cp, mat, vec, cmd)
        pairs[r] = int(cmd[Cmd.PAIR])
        if not account(r, k, t, x, table_xi[gi, i], cmd, threshold, last_step[r], alive, max_err, sq_err,
                       max_kap, n_live, singular, diverged_at, clip_count, rec):
            break
        advance(kind, x, cmd, rp_limits, saturate, pp, rp_plant, h, substeps, u, xt, kd, y)
        finite = True
        for j in range(n):
            if not math.isfinite(xt[j]):
                finite = False
        if not finite:
            diverged_at[r] = t + dt
            alive[r] = False
            if recording:
                # the frozen state is recorded once more, at the next step
                if i + 1 < k1 - k0:
                    command(x, table_xi[gi, i + 1], table_xd[gi, i + 1], table_xdd[gi, i + 1],
                             table_steer[gi, i + 1], pairs[r], rp_ctl, cp, mat, vec, cmd)
                    record(rec[r], k + 1, x, table_xi[gi, i + 1], cmd)
                else:
                    pending[r] = True
                    for j in range(n):
                        state[r, j] = x[j]
                    return 1
            break
        for j in range(n):
            x[j] = xt[j]
    for j in range(n):
        state[r, j] = x[j]
    return 1 if alive[r] and k1 <= last_step[r] else 0


@jit_inline
def account(r, k, t, x, xr, cmd, threshold, last, alive, max_err, sq_err, max_kap, n_live, singular,
            diverged_at, clip_count, rec):
    """One control step of run r into its summaries and record (:func:`run_chunk`'s, and the
    physics plant's loop, fieldplan.controller.mujoco_plant): the record row k (rec (M, K, Rec.SIZE), or
    (0, 0, Rec.SIZE) for none), then the error against the threshold (diverged: False), the
    error sums, kappa while engaged, singular and clipped counts. Returns whether the run goes on
    (not diverged and k < last)."""
    if rec.shape[0] > 0:
        record(rec[r], k, x, xr, cmd)
    pos = eq.norm2(xr[0] - x[0], xr[1] - x[1])
    if not (pos <= threshold):
        diverged_at[r] = t
        alive[r] = False
        return False
    n_live[r] += 1.0
    max_err[r] = max(max_err[r], pos)
    sq_err[r] += pos * pos
    if cmd[Cmd.STATUS] != LOW_SPEED:
        kv = cmd[Cmd.KAPPA]
        max_kap[r] = kv if (math.isnan(kv) or kv > max_kap[r]) else max_kap[r]
    if cmd[Cmd.STATUS] == SINGULAR:
        singular[r] = True
    for j in range(3):
        clip_count[r, j] += cmd[Cmd.CLIPPED + j]
    return k < last


@jit
def advance(kind, x, cmd, rp_limits, saturate, pp, rp_plant, h, substeps, u, xt, kd, y):
    """The plant over one control period under the command cmd (Cmd.SIZE,) held: its inputs
    after the actuator limits (:func:`inputs`), then ``substeps`` RK4 steps of length h
    (:func:`rk4`) from x (State.SIZE,) into xt; u (8,), kd (4, Chart.SIZE), y scratch."""
    inputs(kind, cmd, rp_limits, saturate, u)
    for j in range(x.shape[0]):
        xt[j] = x[j]
    for _ in range(substeps):
        rk4(kind, xt, u, pp, rp_plant, h, kd, y)


@jit_alloc
def plant_step(kind, x, cmd, rp_limits, saturate, pp, rp_plant, dt, substeps, out):
    """:func:`advance` for one state from Python: x (State.SIZE,) under cmd held for dt (s) in
    ``substeps`` RK4 steps, into out (State.SIZE,); the closed loop of simulate takes the same
    step."""
    u = np.empty(8)
    y = np.empty(CHART_SIZE)
    kd = np.empty((4, CHART_SIZE))
    advance(kind, x, cmd, rp_limits, saturate, pp, rp_plant, dt / substeps, substeps, u, out, kd, y)


@jit
def record(rec, k, x, xr, cmd):
    """Step k of a run's time series: rec[k] laid out as fieldplan.controller.layouts.Rec."""
    for j in range(7):
        rec[k, Rec.STATE + j] = x[j]
    for j in range(3):
        rec[k, Rec.REF + j] = xr[j]
    rec[k, Rec.KAPPA] = cmd[Cmd.KAPPA]
    rec[k, Rec.NU], rec[k, Rec.ZETA], rec[k, Rec.ZETA + 1] = cmd[Cmd.NU], cmd[Cmd.ZETA], cmd[Cmd.ZETA + 1]
    for j in range(4):
        rec[k, Rec.RATES + j] = cmd[Cmd.RATES + j]
        rec[k, Rec.TORQUES + j] = cmd[Cmd.TORQUES + j]
    for j in range(3):
        rec[k, Rec.CLIPPED + j] = cmd[Cmd.CLIPPED + j]
    rec[k, Rec.STATUS] = cmd[Cmd.STATUS]
    rec[k, Rec.PAIR] = cmd[Cmd.PAIR]
    rec[k, Rec.ETA] = cmd[Cmd.ETA]



key_by_sources(globals(), (eq, layouts, angles, kernel_base, kappa_kernels, law_kernels, plant_kernels))
