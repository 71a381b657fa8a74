"""The plants compiled (docs/model.md, section 9): the inputs a command holds over a control
period (:func:`inputs`, the actuator limits applied), the chart of the command's steering pair
(:func:`to_chart`, :func:`from_chart`), the plants' derivative in it (:func:`derivative`) and
classical RK4 (:func:`rk4`); each also over arrays.
"""

from __future__ import annotations

import math

import numpy as np

from fieldplan import angles
from fieldplan.jit import key_by_sources

from . import equations as eq
from . import kernel_base, layouts
from .kernel_base import (CHART_SIZE, PAIR_WHEELS, UNCERTAIN, body_to_field, chart, cos_sin, cos_sin_taylor,
                          dot3, drive_terms, jit, jit_alloc, jit_entry, jit_inline, pair_sigma_terms, twist_dot,
                          wheel_rate)
from .layouts import Cmd, PlantPack as PP, RobotPack as RP

@jit
def inputs(kind, cmd, rp, sat, u):
    """The plant inputs held over a control period, after the actuator limits of rp (the robot
    whose limits the plant applies): u (8,) = (nu, zeta_i, zeta_j, tau1..tau4, pair), in the
    chart of the command's steering pair; the uncertain plant reads nu and zeta, the full
    dynamics the torques and zeta.

    The steering rates of all four wheels are scaled down together until the fastest is at the
    rate limit (the other two wheels follow the pair through (1)-(2), so they cannot be clipped
    one by one); the uncertain plant caps the total drive force at four wheels at the torque
    limit (nu reduced so that (13) stays within it), the full dynamics clips each wheel's torque.
    """
    z1, z2 = cmd[Cmd.ZETA], cmd[Cmd.ZETA + 1]
    if sat:
        peak = cmd[Cmd.PEAK_RATE]
        lim = rp[RP.RATE]
        if peak > lim:
            k = lim / peak
            z1 *= k
            z2 *= k
    u[1], u[2] = z1, z2
    u[7] = cmd[Cmd.PAIR]
    if kind == UNCERTAIN:
        nu = cmd[Cmd.NU]
        eta = cmd[Cmd.ETA]
        if sat:
            cor = (cmd[Cmd.PHI1] * z1 + cmd[Cmd.PHI2] * z2) * eta
            cap = rp[RP.TORQUE] * (abs(cmd[Cmd.GAIN]) + abs(cmd[Cmd.GAIN + 1]) + abs(cmd[Cmd.GAIN + 2])
                                   + abs(cmd[Cmd.GAIN + 3]))
            total = min(max(cmd[Cmd.H1] * nu + cor, -cap), cap)
            nu = (total - cor) / cmd[Cmd.H1]
        u[0] = nu
        for i in range(4):
            u[3 + i] = 0.0
    else:
        u[0] = 0.0
        lim = rp[RP.TORQUE]
        for i in range(4):
            tau = cmd[Cmd.TORQUES + i]
            u[3 + i] = min(max(tau, -lim), lim) if sat else tau


@jit_inline
def to_chart(x, pair, rp, y):
    """The chart coordinates y (Chart.SIZE,) of the chart-free state x in the pair's chart:
    pose, eta = speed / sigma, the pair's wheel angles (folded) and actual rates. Returns
    whether the chart is regular there (sigma != 0); where it is not, eta is 0."""
    regular, ci, si, cj, sj = _chart_but_angles(x, pair, rp, y)
    y[4], y[5] = math.atan2(si, ci), math.atan2(sj, cj)
    return regular


@jit_inline
def _chart_but_angles(x, pair, rp, y):
    """:func:`to_chart` but the wheel angles y[4:6], left as they are; returns whether the chart
    is regular and the cos, sin of the pair's two wheel angles (ci, si, cj, sj)."""
    ci, si, cj, sj, _, _, _, sigma = chart(x[4], x[5], x[6], pair, rp)
    regular = sigma * sigma > eq.SIGMA_SINGULAR_TOL2
    y[0], y[1], y[2] = x[0], x[1], x[2]
    y[3] = x[3] / sigma if regular else 0.0
    y[6], y[7] = x[7 + PAIR_WHEELS[pair, 0]], x[7 + PAIR_WHEELS[pair, 1]]
    return regular, ci, si, cj, sj


@jit_inline
def from_chart(y, pair, rp, x):
    """The chart-free state x of chart coordinates y: direction Sigma_p / |Sigma_p|, speed
    |Sigma_p| eta (where Sigma_p vanishes, the pair's wheels both across their line: the
    translation along wheel i, at rest), and the four wheels' rates, the others' following
    the pair's through Sigma_p_dot = N_i rate_i + N_j rate_j (0 for a wheel on the ICR)."""
    ci, si = cos_sin(y[4])
    cj, sj = cos_sin(y[5])
    from_chart_cs(y, ci, si, cj, sj, pair, rp, x)


@jit_inline
def from_chart_cs(y, ci, si, cj, sj, pair, rp, x):
    """:func:`from_chart` with the pair's wheel angles given by their cos and sin (ci, si),
    (cj, sj) instead of y[4:6]."""
    wi, wj = PAIR_WHEELS[pair, 0], PAIR_WHEELS[pair, 1]
    xi, yi = rp[RP.XY + 2 * wi], rp[RP.XY + 2 * wi + 1]
    xj, yj = rp[RP.XY + 2 * wj], rp[RP.XY + 2 * wj + 1]
    sig, ni, nj = pair_sigma_terms(ci, si, xi, yi, cj, sj, xj, yj)
    n = math.sqrt(twist_dot(sig, sig, rp[RP.RHO2]))
    x[0], x[1], x[2] = y[0], y[1], y[2]
    if n * n > eq.SIGMA_SINGULAR_TOL2:
        x[3] = n * y[3]
        x[4], x[5], x[6] = sig[0] / n, sig[1] / n, sig[2] / n
    else:
        x[3] = 0.0
        x[4], x[5], x[6] = ci, si, 0.0
    for k in range(4):
        rate = wheel_rate(k, wi, wj, y[6], y[7], sig, ni, nj, rp)
        x[7 + k] = rate if math.isfinite(rate) else 0.0


@jit
def derivative(kind, y, u, pp, rp, out):
    """d y / dt (Chart.SIZE,) of a plant in the chart of the steering pair u[7], at chart
    coordinates y with the inputs u (8,) held (:func:`inputs`): the paper's plants, written
    for any pair (docs/model.md, section 9).

    Uncertain plant (18): xi_dot = R^T Sigma_p eta, eta_dot = Delta_f eta + g1_eff nu, the
    pair's wheels at (g2, g3) zeta, through a first-order servo lag when its time constant is
    > 0 (the actual rates y[6:8] follow the commanded). Full dynamics: eta_dot of (10) with the
    torques, on the true robot rp, all masses scaled and rolling resistance against each
    wheel's rolling (smoothed sign, 1 cm/s). pp (PlantPack.SIZE,) laid out as
    fieldplan.controller.layouts.PlantPack.
    """
    ci, si = cos_sin(y[4])
    cj, sj = cos_sin(y[5])
    c, s = cos_sin(y[2])
    derivative_cs(kind, y, ci, si, cj, sj, c, s, u, pp, rp, out)


@jit_inline
def derivative_cs(kind, y, ci, si, cj, sj, c, s, u, pp, rp, out):
    """:func:`derivative` with the pair's wheel angles and the heading given by their cos and
    sin (ci, si), (cj, sj), (c, s) instead of y[4:6] and y[2]."""
    d = _rates(kind, y[3], y[6], y[7], ci, si, cj, sj, c, s, u, pp, rp)
    for j in range(8):
        out[j] = d[j]


@jit_inline
def _rates(kind, eta, rate_i, rate_j, ci, si, cj, sj, c, s, u, pp, rp):
    """:func:`derivative_cs` as an 8-tuple, from the chart coordinates it reads (eta and the
    pair's actual steering rates) and the cos and sin of the angles."""
    pair = int(u[7])
    wi, wj = PAIR_WHEELS[pair, 0], PAIR_WHEELS[pair, 1]
    sig, ni, nj = pair_sigma_terms(ci, si, rp[RP.XY + 2 * wi], rp[RP.XY + 2 * wi + 1],
                                    cj, sj, rp[RP.XY + 2 * wj], rp[RP.XY + 2 * wj + 1])
    d0, d1 = body_to_field(c, s, sig[0] * eta, sig[1] * eta)
    d2 = sig[2] * eta
    if kind == UNCERTAIN:
        zc1, zc2 = u[1] * pp[PP.G2], u[2] * pp[PP.G3]
        tau = pp[PP.SERVO_TAU]
        d3 = pp[PP.DELTA_F] * eta + pp[PP.G1_EFFECTIVE] * u[0]
        if tau > 0.0:
            return d0, d1, d2, d3, rate_i, rate_j, (zc1 - rate_i) / tau, (zc2 - rate_j) / tau
        return d0, d1, d2, d3, zc1, zc2, 0.0, 0.0
    j1sig, ms, h1 = drive_terms(sig, rp)
    r = rp[RP.R]
    scale, force = pp[PP.MASS_SCALE], pp[PP.ROLL_FORCE]
    gen = j1sig[0] / r * u[3] + j1sig[1] / r * u[4] + j1sig[2] / r * u[5] + j1sig[3] / r * u[6]
    if force > 0.0:
        roll = 0.0
        for i in range(4):
            roll += math.tanh(j1sig[i] * eta / 0.01) * j1sig[i]
        gen -= force * scale * roll
    phi_1, phi_2 = dot3(ms, ni), dot3(ms, nj)
    d3 = (gen - (phi_1 * u[1] + phi_2 * u[2]) * eta * scale) / (h1 * scale)
    return d0, d1, d2, d3, u[1], u[2], 0.0, 0.0


@jit_inline
def _stage(y, a, k):
    """y + a k of two 8-tuples."""
    return (y[0] + a * k[0], y[1] + a * k[1], y[2] + a * k[2], y[3] + a * k[3],
            y[4] + a * k[4], y[5] + a * k[5], y[6] + a * k[6], y[7] + a * k[7])


@jit_inline
def _stage_rates(kind, y, a, k, ci, si, cj, sj, c, s, u, pp, rp):
    """The rates (:func:`_rates`) at the stage y + a k of RK4 (8-tuples), its wheel angles and
    heading the step's start turned by the stage's increments (:func:`turned`)."""
    acc = _stage(y, a, k)
    ai, aj = turned(ci, si, acc[4]), turned(cj, sj, acc[5])
    ca, sa = turned(c, s, a * k[2])
    return _rates(kind, acc[3], acc[6], acc[7], ai[0], ai[1], aj[0], aj[1], ca, sa, u, pp, rp)


@jit
def rk4(kind, x, u, pp, rp, h, kd, y):
    """One classical fourth-order Runge-Kutta step of length h of the plant with the inputs u
    held, in the chart of their steering pair: x (State.SIZE,) is taken into the chart
    (:func:`to_chart`), advanced there (:func:`derivative`) and brought back
    (:func:`from_chart`), in place. The pair's wheel angles are integrated as turns from their
    angles at x, whose cos and sin the chart gives (no angle is formed), and each stage's
    heading is the heading at x turned (:func:`turned`: the stages' turns are small, so one
    library call a step, for the heading at x). Where the chart is
    singular at x (the pair's command cannot act) the body keeps its twist, the speed drifting
    by Delta_f. kd (4, Chart.SIZE), y (Chart.SIZE,) scratch."""
    pair = int(u[7])
    regular, ci, si, cj, sj = _chart_but_angles(x, pair, rp, y)
    if not regular:
        f = pp[PP.DELTA_F] if kind == UNCERTAIN else 0.0
        for stage in range(4):
            a = 0.0 if stage == 0 else (h if stage == 3 else 0.5 * h)
            th = x[2] + (a * kd[stage - 1, 2] if stage else 0.0)
            sp = x[3] + (a * kd[stage - 1, 3] if stage else 0.0)
            c, s = cos_sin(th)
            kd[stage, 0], kd[stage, 1] = body_to_field(c, s, sp * x[4], sp * x[5])
            kd[stage, 2], kd[stage, 3] = sp * x[6], f * sp
        for j in range(4):
            x[j] = x[j] + (h / 6.0) * (kd[0, j] + 2.0 * kd[1, j] + 2.0 * kd[2, j] + kd[3, j])
        return
    # the stages in locals (8-tuples), not in the scratch arrays: nothing is stored and read back
    y0 = (y[0], y[1], y[2], y[3], 0.0, 0.0, y[6], y[7])   # the wheel angles counted from their angles at x
    c, s = cos_sin(y0[2])
    k0 = _rates(kind, y0[3], y0[6], y0[7], ci, si, cj, sj, c, s, u, pp, rp)
    k1 = _stage_rates(kind, y0, 0.5 * h, k0, ci, si, cj, sj, c, s, u, pp, rp)
    k2 = _stage_rates(kind, y0, 0.5 * h, k1, ci, si, cj, sj, c, s, u, pp, rp)
    k3 = _stage_rates(kind, y0, h, k2, ci, si, cj, sj, c, s, u, pp, rp)
    h6 = h / 6.0
    for j in range(8):
        y[j] = y0[j] + h6 * (k0[j] + 2.0 * k1[j] + 2.0 * k2[j] + k3[j])
    if not (kind == UNCERTAIN and pp[PP.SERVO_TAU] > 0.0):
        # without a servo lag the wheels turn at the applied rates
        g2, g3 = (pp[PP.G2], pp[PP.G3]) if kind == UNCERTAIN else (1.0, 1.0)
        y[6], y[7] = u[1] * g2, u[2] * g3
    ai, aj = turned(ci, si, y[4]), turned(cj, sj, y[5])
    from_chart_cs(y, ai[0], ai[1], aj[0], aj[1], pair, rp, x)


@jit_inline
def turned(c, s, turn):
    """(cos, sin) of an angle whose (cos, sin) is (c, s), turned by ``turn`` (rad): a turn of
    at most :data:`fieldplan.controller.equations.SHORT_TAYLOR` (any within a step at rates
    below 3 rad/s) by its short Taylor polynomials (:func:`fieldplan.controller.equations.
    cos_sin_taylor`), a larger one by :func:`fieldplan.controller.equations.cos_sin` (one
    branch of each inlined eleven times a step: the kernels stay quick to compile)."""
    if abs(turn) <= eq.SHORT_TAYLOR:
        ct, st = cos_sin_taylor(turn, True)
    else:
        ct, st = cos_sin(turn)
    return c * ct - s * st, s * ct + c * st


@jit_entry
def plant_inputs(kind, cmd, rp, sat, out):
    """:func:`inputs` of commands cmd (M, Cmd.SIZE) into out (M, 8)."""
    for i in range(cmd.shape[0]):
        inputs(kind, cmd[i], rp, sat, out[i])


@jit_entry
def plant_charts(x, u, rp, out):
    """The chart coordinates (:func:`to_chart`) of states x (M, State.SIZE) in the charts of
    the inputs' pairs u[:, 7], into out (M, Chart.SIZE)."""
    for i in range(x.shape[0]):
        to_chart(x[i], int(u[i, 7]), rp, out[i])


@jit_entry
def chart_states(y, pairs, rp, out):
    """The chart-free states (:func:`from_chart`) of chart coordinates y (M, Chart.SIZE) in the
    charts of pairs (M,) int, into out (M, State.SIZE)."""
    for i in range(y.shape[0]):
        from_chart(y[i], pairs[i], rp, out[i])


@jit_alloc
def plant_derivatives(kind, x, u, pp, rp, out):
    """:func:`derivative` at the states x (M, State.SIZE), taken into the charts of the inputs
    u (M, 8), with plant packs pp (M, .), into out (M, Chart.SIZE)."""
    derivative_rows(kind, x, u, pp, rp, out, np.empty(CHART_SIZE))


@jit
def derivative_rows(kind, x, u, pp, rp, out, y):
    """:func:`plant_derivatives` with its scratch y (Chart.SIZE,)."""
    for i in range(x.shape[0]):
        to_chart(x[i], int(u[i, 7]), rp, y)
        derivative(kind, y, u[i], pp[i], rp, out[i])


@jit_alloc
def plant_steps(kind, x, u, pp, rp, h, substeps, out):
    """x (M, State.SIZE) advanced by ``substeps`` RK4 steps of length h each (:func:`rk4`)
    into out."""
    step_rows(kind, x, u, pp, rp, h, substeps, out, np.empty((4, CHART_SIZE)), np.empty(CHART_SIZE))


@jit
def step_rows(kind, x, u, pp, rp, h, substeps, out, kd, y):
    """:func:`plant_steps` with its scratch kd (4, Chart.SIZE), y (Chart.SIZE,)."""
    n = x.shape[1]
    for i in range(x.shape[0]):
        for j in range(n):
            out[i, j] = x[i, j]
        for _ in range(substeps):
            rk4(kind, out[i], u[i], pp[i], rp, h, kd, y)



key_by_sources(globals(), (eq, layouts, angles, kernel_base))
