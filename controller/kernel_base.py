"""What the compiled kernels of the closed loop share (docs/model.md, section 8): how they
are compiled, the model's formulas of :mod:`fieldplan.controller.equations` compiled for
scalars, the steering pairs' wheels, the chart of a pair at a twist direction, the steering
rate of any wheel in a chart, and a 3x3 solve.

The kernels are scalar functions compiled with numba and inlined into the loops over arrays
that the public API calls: kappa (:mod:`.kappa_kernels`), the law (:mod:`.law_kernels`), the
plants and RK4 (:mod:`.plant_kernels`) and the whole closed loop (:mod:`.loop_kernels`). Packed
parameters, states, commands and records are float64 arrays laid out as
:mod:`fieldplan.controller.layouts` names them. Compiled on first use and cached on disk, keyed
also by the sources they compile in (:func:`fieldplan.jit.key_by_sources`).
"""

from __future__ import annotations


import numpy as np

from fieldplan import angles
from fieldplan.jit import kernel, kernel_alloc, kernel_inline, key_by_sources

from . import equations as eq
from . import layouts
from .layouts import STEERING_PAIRS, Chart, Cmd, PlantKind, RobotPack as RP

CMD_SIZE = int(Cmd.SIZE)
CHART_SIZE = int(Chart.SIZE)
UNCERTAIN, FULL_DYNAMICS = int(PlantKind.UNCERTAIN), int(PlantKind.FULL_DYNAMICS)

# fieldplan.jit's decorators (no fused multiply-adds: docs/model.md, section 8). Helpers and
# entries run without numba's reference counts (they write into the arrays they are given);
# an entry that allocates its scratch arrays (jit_alloc) hands them to a helper that does the
# work; the small helpers are inlined into their callers.
jit = jit_entry = kernel
jit_alloc = kernel_alloc
jit_inline = kernel_inline

fold = jit(angles.wrap_mpi2_pi2_upper)
wrap = jit(angles.wrap_mpi_pi_upper)
cos_sin = jit_inline(eq.cos_sin)
cos_sin_taylor = jit_inline(eq.cos_sin_taylor)
wheel_velocity = jit(eq.wheel_velocity)
body_to_field = jit(eq.body_to_field)
field_to_body = jit(eq.field_to_body)
wheel_angle = jit(eq.wheel_angle)
steering_rate = jit(eq.steering_rate)
drive_terms = jit(eq.drive_terms)
dot3 = jit(eq.dot3)
distribute = jit(eq.distribute)
drift_terms = jit(eq.drift_terms)
eta_of_twist = jit(eq.eta_of_twist)
decoupling_columns = jit(eq.decoupling_columns)
cross3 = jit(eq.cross3)
pair_sigma_terms = jit(eq.pair_sigma_terms)
twist_dot = jit(eq.twist_dot)
wheel_direction = jit(eq.wheel_direction)
wheel_axis = jit(eq.wheel_axis)

#: The wheels (0-based) of each steering pair of fieldplan.controller.layouts.STEERING_PAIRS.
PAIR_WHEELS = np.array(STEERING_PAIRS, dtype=np.int64) - 1
N_PAIRS = len(STEERING_PAIRS)


@jit
def solve3(m, b, out):
    """m (3, 3) x = b by Gaussian elimination with partial pivoting (LAPACK's getrf/getrs);
    m and b are overwritten."""
    for k in range(3):
        p = k
        for i in range(k + 1, 3):
            if abs(m[i, k]) > abs(m[p, k]):
                p = i
        if p != k:
            for j in range(3):
                m[k, j], m[p, j] = m[p, j], m[k, j]
            b[k], b[p] = b[p], b[k]
        for i in range(k + 1, 3):
            f = m[i, k] / m[k, k]
            for j in range(k + 1, 3):
                m[i, j] -= f * m[k, j]
            b[i] -= f * b[k]
    for i in range(2, -1, -1):
        s = b[i]
        for j in range(i + 1, 3):
            s -= m[i, j] * out[j]
        out[i] = s / m[i, i]



@jit_inline
def chart(u0, u1, u2, pair, rp):
    """The steering pair's chart at the twist direction (u0, u1, u2) (docs/model.md, section 9).

    Each of the pair's wheels rolls along its velocity (folded, no angle formed). Returns
    (ci, si, cj, sj, sig, ni, nj, sigma): cos, sin of the two wheels' angles, Sigma_p, N_i, N_j
    of :func:`fieldplan.controller.equations.pair_sigma_terms`, and sigma with Sigma_p = sigma * u (the
    chart's eta is speed / sigma; sigma = 0 where the chart is singular: the ICR on the line
    through its two wheels).
    """
    i, j = PAIR_WHEELS[pair, 0], PAIR_WHEELS[pair, 1]
    ci, si = wheel_axis_at(u0, u1, u2, i, rp)
    cj, sj = wheel_axis_at(u0, u1, u2, j, rp)
    return chart_of_axes(u0, u1, u2, ci, si, cj, sj, pair, rp)


@jit_inline
def wheel_axis_at(u0, u1, u2, k, rp):
    """(cos, sin) of wheel k's axis, folded, for the twist direction (u0, u1, u2): along its
    velocity ((1, 0) on the ICR)."""
    vx, vy = wheel_velocity(u0, u1, u2, rp[RP.XY + 2 * k], rp[RP.XY + 2 * k + 1])
    dx, dy = wheel_direction(vx, vy)
    return wheel_axis(dx, dy)


@jit_inline
def chart_of_axes(u0, u1, u2, ci, si, cj, sj, pair, rp):
    """:func:`chart` with the pair's wheel axes (ci, si), (cj, sj) given (:func:`wheel_axis_at`)."""
    i, j = PAIR_WHEELS[pair, 0], PAIR_WHEELS[pair, 1]
    sig, ni, nj = pair_sigma_terms(ci, si, rp[RP.XY + 2 * i], rp[RP.XY + 2 * i + 1],
                                    cj, sj, rp[RP.XY + 2 * j], rp[RP.XY + 2 * j + 1])
    rho2 = rp[RP.RHO2]
    sigma = twist_dot((u0, u1, u2), sig, rho2) / twist_dot((u0, u1, u2), (u0, u1, u2), rho2)
    return ci, si, cj, sj, sig, ni, nj, sigma



@jit_inline
def wheel_rate(k, wi, wj, ri, rj, sig, ni, nj, rp):
    """The steering rate of wheel k while the pair's wheels wi, wj turn at ri, rj: theirs, or
    for the other two that of the wheel's velocity P_k Sigma_p as Sigma_p moves by
    N_i ri + N_j rj (+-inf for a wheel on a moving ICR)."""
    if k == wi:
        return ri
    if k == wj:
        return rj
    x, y = rp[RP.XY + 2 * k], rp[RP.XY + 2 * k + 1]
    vx, vy = wheel_velocity(sig[0], sig[1], sig[2], x, y)
    dvx, dvy = wheel_velocity(ni[0] * ri + nj[0] * rj, ni[1] * ri + nj[1] * rj, ni[2] * ri + nj[2] * rj, x, y)
    return steering_rate(vx, vy, dvx, dvy)



key_by_sources(globals(), (eq, layouts, angles))
