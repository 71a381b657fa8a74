"""Shortest Dubins paths in closed form (Shkel and Lumelsky's six words), compiled (numba).

A Dubins path of turning radius r joins two poses driving forward with arcs of radius r (L
left, R right) and a straight S: the shortest of LSL, RSR, LSR, RSL, RLR and LRL. This is
the same construction as OMPL's DubinsStateSpace (the words, their tolerances, its
interpolation along a path), without an OMPL space per query or a Python call per state:
:func:`dubins_poses` samples a path, and :func:`motion_clear` is OMPL's discrete motion check
of an edge on a Dubins space (its states, its order, its count) in one compiled call.
"""

from __future__ import annotations

import math

import numpy as np

from fieldplan.fields import footprint
from fieldplan.fields.clearance import MOTION_QUEUE_ROWS
from fieldplan.fields.footprint import pose_clear
from fieldplan.jit import kernel, kernel_alloc, key_by_sources

_TWO_PI = 2.0 * math.pi
_EPS = 1e-6           # a goal within this (in radii) of the start, same heading: no motion
_ZERO = -1e-7         # a word is feasible where its square root's argument is above this

#: The words, each three segment kinds: +1 a left arc, -1 a right arc, 0 a straight.
WORDS = {"LSL": (1, 0, 1), "RSR": (-1, 0, -1), "RSL": (-1, 0, 1), "LSR": (1, 0, -1),
         "RLR": (-1, 1, -1), "LRL": (1, -1, 1)}
_NAMES = tuple(WORDS)
_KINDS = np.array(list(WORDS.values()), dtype=np.int64)


@kernel
def _mod2pi(a):
    return a % _TWO_PI


@kernel
def _shortest(x0, y0, th0, x1, y1, th1, radius):
    """The shortest word between two poses: its index in :data:`WORDS` and its three
    segment lengths in radii (the normalised problem: distance d in radii, start and goal
    headings alpha, beta relative to the line between them)."""
    dx, dy = x1 - x0, y1 - y0
    d = math.hypot(dx, dy) / radius
    th = math.atan2(dy, dx)
    alpha, beta = _mod2pi(th0 - th), _mod2pi(th1 - th)
    if d < _EPS and abs(alpha - beta) < _EPS:
        return 0, 0.0, 0.0, 0.0
    ca, sa, cb, sb = math.cos(alpha), math.sin(alpha), math.cos(beta), math.sin(beta)
    best, bt, bp, bq = -1, 0.0, 0.0, 0.0
    for w in range(6):
        ok = False
        t = p = q = 0.0
        if w == 0:                                              # LSL
            tmp = 2.0 + d * d - 2.0 * (ca * cb + sa * sb - d * (sa - sb))
            if tmp >= _ZERO:
                theta = math.atan2(cb - ca, d + sa - sb)
                t, p, q, ok = _mod2pi(-alpha + theta), math.sqrt(max(tmp, 0.0)), _mod2pi(beta - theta), True
        elif w == 1:                                            # RSR
            tmp = 2.0 + d * d - 2.0 * (ca * cb + sa * sb - d * (sb - sa))
            if tmp >= _ZERO:
                theta = math.atan2(ca - cb, d - sa + sb)
                t, p, q, ok = _mod2pi(alpha - theta), math.sqrt(max(tmp, 0.0)), _mod2pi(-beta + theta), True
        elif w == 2:                                            # RSL
            tmp = d * d - 2.0 + 2.0 * (ca * cb + sa * sb - d * (sa + sb))
            if tmp >= _ZERO:
                p = math.sqrt(max(tmp, 0.0))
                theta = math.atan2(ca + cb, d - sa - sb) - math.atan2(2.0, p)
                t, q, ok = _mod2pi(alpha - theta), _mod2pi(beta - theta), True
        elif w == 3:                                            # LSR
            tmp = -2.0 + d * d + 2.0 * (ca * cb + sa * sb + d * (sa + sb))
            if tmp >= _ZERO:
                p = math.sqrt(max(tmp, 0.0))
                theta = math.atan2(-ca - cb, d + sa + sb) - math.atan2(-2.0, p)
                t, q, ok = _mod2pi(-alpha + theta), _mod2pi(-_mod2pi(beta) + theta), True
        elif w == 4:                                            # RLR
            tmp = 0.125 * (6.0 - d * d + 2.0 * (ca * cb + sa * sb + d * (sa - sb)))
            if abs(tmp) < 1.0:
                p = _TWO_PI - math.acos(tmp)
                theta = math.atan2(ca - cb, d - sa + sb)
                t = _mod2pi(alpha - theta + 0.5 * p)
                q, ok = _mod2pi(alpha - beta - t + p), True
        else:                                                   # LRL
            tmp = 0.125 * (6.0 - d * d + 2.0 * (ca * cb + sa * sb - d * (sa - sb)))
            if abs(tmp) < 1.0:
                p = _TWO_PI - math.acos(tmp)
                theta = math.atan2(-ca + cb, d + sa - sb)
                t = _mod2pi(-alpha + theta + 0.5 * p)
                q, ok = _mod2pi(beta - alpha - t + p), True
        if ok and (best < 0 or t + p + q < bt + bp + bq):
            best, bt, bp, bq = w, t, p, q
    return best, bt, bp, bq


@kernel
def _along(x0, y0, th0, word, t, p, q, radius, seg):
    """The pose ``seg`` radii along the word from (x0, y0, th0), as OMPL's DubinsStateSpace
    interpolates (in radii from the origin, then scaled); the heading continues from th0."""
    x, y, phi = 0.0, 0.0, th0
    lengths = (t, p, q)
    for i in range(3):
        if not seg > 0.0:
            break
        v = min(seg, lengths[i])
        seg -= v
        kind = _KINDS[word, i]
        if kind == 1:
            x, y, phi = x + math.sin(phi + v) - math.sin(phi), y - math.cos(phi + v) + math.cos(phi), phi + v
        elif kind == -1:
            x, y, phi = x - math.sin(phi - v) + math.sin(phi), y + math.cos(phi - v) - math.cos(phi), phi - v
        else:
            x, y = x + v * math.cos(phi), y + v * math.sin(phi)
    return x * radius + x0, y * radius + y0, phi


@kernel
def _sample(x0, y0, th0, word, t, p, q, radius, s, out):
    for j in range(s.shape[0]):
        out[j, 0], out[j, 1], out[j, 2] = _along(x0, y0, th0, word, t, p, q, radius, s[j] / radius)


def dubins_word(radius, start, goal):
    """The shortest Dubins path between poses ``start`` and ``goal`` (x, y, heading; m, rad).

    Parameters
    ----------
    radius : float
        Turning radius, m.
    start, goal : array_like, shape (3,)
        Poses.

    Returns
    -------
    word : str
        One of :data:`WORDS` ('LSL' with zero lengths when the goal is the start).
    lengths : tuple of 3 floats
        Length of each segment in m.
    """
    w, t, p, q = _shortest(float(start[0]), float(start[1]), float(start[2]),
                           float(goal[0]), float(goal[1]), float(goal[2]), float(radius))
    return _NAMES[w], (radius * t, radius * p, radius * q)


def dubins_length(radius, start, goal) -> float:
    """Length in m of the shortest Dubins path (see :func:`dubins_word`).

    Parameters
    ----------
    radius : float
        Turning radius, m.
    start, goal : array_like, shape (3,)
        Poses (x, y, heading; m, rad).

    Returns
    -------
    float
        The length, m.
    """
    return float(sum(dubins_word(radius, start, goal)[1]))


def dubins_poses(radius, start, goal, step_m):
    """The shortest Dubins path sampled at most ``step_m`` apart, both ends included.

    Parameters
    ----------
    radius : float
        Turning radius, m.
    start, goal : array_like, shape (3,)
        Poses (x, y, heading; m, rad).
    step_m : float
        Largest distance between samples along the path, m.

    Returns
    -------
    numpy.ndarray, shape (K, 3)
        Poses; the heading is continuous (not wrapped) from the start's.
    """
    x0, y0, th0 = float(start[0]), float(start[1]), float(start[2])
    w, t, p, q = _shortest(x0, y0, th0, float(goal[0]), float(goal[1]), float(goal[2]), float(radius))
    total = radius * (t + p + q)
    s = np.linspace(0.0, total, max(2, int(math.ceil(total / step_m)) + 1))
    out = np.empty((len(s), 3))
    _sample(x0, y0, th0, w, t, p, q, float(radius), s, out)
    return out


@kernel_alloc
def motion_clear(p0, p1, prm, wheel_xy, disc_offsets, table, segs, sdf, fprm, wheel_margin, body_margin):
    """OMPL's discrete motion check of the edge from pose ``p0`` to ``p1`` (3,) on a Dubins
    space, in one call: the end state first, then the states at j / n of the shortest path,
    n = ceil(length / longest valid segment), midpoints first (the ranges' middles, breadth
    first), each heading wrapped to [-pi, pi) as OMPL's SO(2) bounds do; a state is clear by
    fieldplan.fields.footprint.pose_clear at its heading plus ``offset``.

    ``prm`` = (radius m, longest valid segment m, heading offset rad); the rest are the
    field's footprint inputs (``Field.bind``).

    Returns
    -------
    int
        The number of states checked, negative when one was not clear (the last checked).
    """
    w, t, p, q = _shortest(p0[0], p0[1], p0[2], p1[0], p1[1], p1[2], prm[0])
    nd = max(1, int(math.ceil(prm[0] * (t + p + q) / prm[1])))
    return motion_clear_into(p0, p1, prm, np.empty(nd, np.int64), np.empty(nd, np.int64), wheel_xy,
                             disc_offsets, table, segs, sdf, fprm, wheel_margin, body_margin)


@kernel
def motion_clear_into(p0, p1, prm, lo, hi, wheel_xy, disc_offsets, table, segs, sdf, fprm, wheel_margin,
                      body_margin):
    """:func:`motion_clear` with its queue of ranges given, lo and hi (Q,) int64: 0 (nothing
    checked) where the edge's n states do not fit in it."""
    radius, step, offset = prm[0], prm[1], prm[2]
    w, t, p, q = _shortest(p0[0], p0[1], p0[2], p1[0], p1[1], p1[2], radius)
    nd = int(math.ceil(radius * (t + p + q) / step))
    if nd > lo.shape[0]:
        return 0
    if not pose_clear(p1[0], p1[1], p1[2] + offset, wheel_xy, disc_offsets, table, segs, sdf, fprm,
                      wheel_margin, body_margin):
        return -1
    checks = 1
    if nd < 2:
        return checks
    lo[0], hi[0] = 1, nd - 1
    head, tail = 0, 1
    total = t + p + q
    while head < tail:
        a, b = lo[head], hi[head]
        mid = (a + b) // 2
        x, y, th = _along(p0[0], p0[1], p0[2], w, t, p, q, radius, (mid / nd) * total)
        th = np.fmod(th, _TWO_PI)
        if th < -math.pi:
            th += _TWO_PI
        elif th >= math.pi:
            th -= _TWO_PI
        checks += 1
        if not pose_clear(x, y, th + offset, wheel_xy, disc_offsets, table, segs, sdf, fprm,
                          wheel_margin, body_margin):
            return -checks
        head += 1
        if a < mid:
            lo[tail], hi[tail] = a, mid - 1
            tail += 1
        if b > mid:
            lo[tail], hi[tail] = mid + 1, b
            tail += 1
    return checks



def motion_checker(clearance, rows: int = MOTION_QUEUE_ROWS):
    """:func:`motion_clear` bound to a field's clearance, with a queue of its own of ``rows``
    ranges (a longer edge is checked by :func:`motion_clear`, which makes its own).

    Parameters
    ----------
    clearance : fieldplan.fields.Clearance
        The field's footprint query for the robot (``Field.clearance``).
    rows : int, optional
        Ranges the queue holds.

    Returns
    -------
    callable
        ``check(p0, p1, prm) -> int``, as :func:`motion_clear`.
    """
    lo, hi = np.empty(rows, np.int64), np.empty(rows, np.int64)
    inputs = clearance.inputs

    def check(p0, p1, prm):
        n = motion_clear_into(p0, p1, prm, lo, hi, *inputs)
        return n if n != 0 else motion_clear(p0, p1, prm, *inputs)
    return check

key_by_sources(globals(), (footprint,))
