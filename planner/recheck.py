"""The clearance re-check of a smoothed path on a fine grid, without evaluating every grid pose.

A smoothed path must keep every clearance at each pose of its grids of s (fieldplan.planner.path.sampled_runs,
a fifth of the planner's step: each straight run's, checked once for the paths of a leg that share it,
and the part's between). A clear pose's slack (fieldplan.fields.footprint.pose_slack: how far
its wheels and body discs may move and stay clear) covers the grid poses after it as long as
the motion of its wheels and discs is bounded by less: along a piece of the spline, whose
derivatives are bounded by its coefficients, a point at distance l from the reference point
moves at most (|(x', y')|_max + l |theta'|_max) ds. Only the first grid pose beyond the cover
is evaluated (by the spline's own sums, so the same poses to the bit) and checked: the verdict
of checking each grid pose, at a fraction of the cost (most poses of a straight run along a gap
are covered).
"""

from __future__ import annotations

import math

import numpy as np

from fieldplan.fields import footprint
from fieldplan.fields.footprint import footprint_arm, pose_slack
from fieldplan.jit import kernel, kernel_inline, key_by_sources

from . import spline
from .path import sampled_runs
from .spline import piece_value


@kernel_inline
def _rate(c, x, piece, arm):
    """A bound of how fast (m of motion per m of s) any wheel or disc moves along ``piece``
    of the spline c (K, n, 3) over x: sqrt(bx^2 + by^2) + arm b_theta, with b the bound
    sum_k k |a_k| h^(k-1) of a component's derivative on the piece (a_k its coefficient of
    (s - x_i)^k, h the piece's length)."""
    k = c.shape[0]
    h = x[piece + 1] - x[piece]
    bx, by, bt = 0.0, 0.0, 0.0
    z = 1.0
    for m in range(1, k):
        bx += m * abs(c[k - 1 - m, piece, 0]) * z
        by += m * abs(c[k - 1 - m, piece, 1]) * z
        bt += m * abs(c[k - 1 - m, piece, 2]) * z
        z *= h
    return math.sqrt(bx * bx + by * by) + arm * bt


@kernel
def clear_on_grid(c, x, s, wheel_xy, disc_offsets, table, segs, sdf, prm, wheel_margin, body_margin):
    """Whether the spline c (K, n, 3) over x (n + 1,) is clear (fieldplan.fields.footprint.pose_slack
    not negative) at every s of the increasing grid s (N,) within [x[0], x[n]], each pose
    covered by an earlier one's slack or evaluated and checked."""
    n = x.shape[0] - 1
    arm = footprint_arm(wheel_xy, disc_offsets)
    piece, i = 0, 0
    while i < s.shape[0]:
        v = s[i]
        if not (x[0] <= v <= x[n]):
            return False                                  # off the spline (or nan): not checked
        while piece < n - 1 and v >= x[piece + 1]:        # its piece: half-open, the last closed
            piece += 1
        h = v - x[piece]
        slack = pose_slack(piece_value(c, piece, h, 0), piece_value(c, piece, h, 1), piece_value(c, piece, h, 2),
                           wheel_xy, disc_offsets, table, segs, sdf, prm, wheel_margin, body_margin)
        if not (slack >= 0.0):
            return False
        # walk the slack along the pieces: the next grid pose it does not cover is checked
        cur, p, j = v, piece, i + 1
        rate = _rate(c, x, p, arm)
        while j < s.shape[0]:
            target = s[j]
            while True:
                end = x[p + 1] if p < n - 1 else math.inf
                upto = min(end, target)
                slack -= rate * (upto - cur)
                cur = upto
                if upto == target or not (slack >= 0.0):
                    break
                p += 1
                rate = _rate(c, x, p, arm)
            if not (slack >= 0.0):
                break
            j += 1
        i = j
    return True


def clear_along(path, clearance, step, runs=None) -> bool:
    """Whether a smoothed path is clear at every pose of its grids
    (fieldplan.planner.path.sampled_runs: each straight run's, and the part's between): the
    verdict of ``clearance.all_clear`` of those poses, found without evaluating the poses a
    clear pose's slack covers (:func:`clear_on_grid`).

    Parameters
    ----------
    path : fieldplan.planner.path.SmoothPath
        The path (one piece).
    clearance : fieldplan.fields.clearance.Clearance
        The footprint queries of the robot on the field.
    step : float
        The grids' step, m of s.
    runs : dict, optional
        The verdicts of straight runs checked so far (filled in): give one dict to the paths of
        a leg, which share their rails, and a run is checked once for all of them.

    Returns
    -------
    bool

    Examples
    --------
    >>> import numpy as np
    >>> from fieldplan import fields, planner
    >>> from fieldplan.controller import RobotParams
    >>> from fieldplan.planner.path import fine_grid
    >>> from fieldplan.planner.smoothing import smooth
    >>> field, robot = fields.load_field(fields.example_path("small")), RobotParams.default()
    >>> a = planner.waypoint_pose(field.waypoints[0])                # 2 m along its gap
    >>> p = smooth(a + np.linspace(0.0, 2.0, 41)[:, None] * [math.cos(a[2]), math.sin(a[2]), 0.0], robot, 1e-5)
    >>> cl = field.clearance(robot)
    >>> clear_along(p, cl, 0.01), cl.all_clear(p(fine_grid(p.length_m, 0.01), 0))
    (True, True)
    """
    runs = {} if runs is None else runs
    sp = path.spline
    c = sp.c.reshape(sp.c.shape[:2] + (-1,))
    lines, between = sampled_runs(path, step)
    for key, j, _, h in lines:                          # each run on its own grid: its line from 0
        if (key, step) not in runs:
            runs[key, step] = bool(clear_on_grid(np.ascontiguousarray(c[:, j:j + 1]), np.array([0.0, h[-1]]), h,
                                                 *clearance.inputs))
        if not runs[key, step]:
            return False
    return not len(between) or bool(clear_on_grid(c, sp.x, between, *clearance.inputs))


key_by_sources(globals(), (footprint, spline))
