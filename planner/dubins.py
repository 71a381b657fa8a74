"""Shortest Dubins paths in closed form (Shkel and Lumelsky's six words), sampled in numpy.

A Dubins path of turning radius r joins two poses driving forward with arcs of radius r (L
left, R right) and a straight S: the shortest of LSL, RSR, LSR, RSL, RLR and LRL. This is
the same construction as OMPL's DubinsStateSpace (the words and their tolerances), without an
OMPL space per query or a Python loop over the states of the interpolated path.
"""

from __future__ import annotations

import math

import numpy as np

_TWO_PI = 2.0 * math.pi
_EPS = 1e-6           # a goal within this (in radii) of the start, same heading: no motion
_ZERO = -1e-7         # a word is feasible where its square root's argument is above this

#: The words, each three segment kinds: +1 a left arc, -1 a right arc, 0 a straight.
WORDS = {"LSL": (1, 0, 1), "RSR": (-1, 0, -1), "RSL": (-1, 0, 1), "LSR": (1, 0, -1),
         "RLR": (-1, 1, -1), "LRL": (1, -1, 1)}


def _mod2pi(a):
    return a % _TWO_PI


def _words(d, alpha, beta):
    """(t, p, q) of each feasible word for the normalised problem (distance d in radii, start
    and goal headings alpha, beta relative to the line between them)."""
    ca, sa, cb, sb = math.cos(alpha), math.sin(alpha), math.cos(beta), math.sin(beta)
    out = {}
    tmp = 2.0 + d * d - 2.0 * (ca * cb + sa * sb - d * (sa - sb))
    if tmp >= _ZERO:
        theta = math.atan2(cb - ca, d + sa - sb)
        out["LSL"] = (_mod2pi(-alpha + theta), math.sqrt(max(tmp, 0.0)), _mod2pi(beta - theta))
    tmp = 2.0 + d * d - 2.0 * (ca * cb + sa * sb - d * (sb - sa))
    if tmp >= _ZERO:
        theta = math.atan2(ca - cb, d - sa + sb)
        out["RSR"] = (_mod2pi(alpha - theta), math.sqrt(max(tmp, 0.0)), _mod2pi(-beta + theta))
    tmp = d * d - 2.0 + 2.0 * (ca * cb + sa * sb - d * (sa + sb))
    if tmp >= _ZERO:
        p = math.sqrt(max(tmp, 0.0))
        theta = math.atan2(ca + cb, d - sa - sb) - math.atan2(2.0, p)
        out["RSL"] = (_mod2pi(alpha - theta), p, _mod2pi(beta - theta))
    tmp = -2.0 + d * d + 2.0 * (ca * cb + sa * sb + d * (sa + sb))
    if tmp >= _ZERO:
        p = math.sqrt(max(tmp, 0.0))
        theta = math.atan2(-ca - cb, d + sa + sb) - math.atan2(-2.0, p)
        out["LSR"] = (_mod2pi(-alpha + theta), p, _mod2pi(-_mod2pi(beta) + theta))
    tmp = 0.125 * (6.0 - d * d + 2.0 * (ca * cb + sa * sb + d * (sa - sb)))
    if abs(tmp) < 1.0:
        p = _TWO_PI - math.acos(tmp)
        theta = math.atan2(ca - cb, d - sa + sb)
        t = _mod2pi(alpha - theta + 0.5 * p)
        out["RLR"] = (t, p, _mod2pi(alpha - beta - t + p))
    tmp = 0.125 * (6.0 - d * d + 2.0 * (ca * cb + sa * sb - d * (sa - sb)))
    if abs(tmp) < 1.0:
        p = _TWO_PI - math.acos(tmp)
        theta = math.atan2(-ca + cb, d + sa - sb)
        t = _mod2pi(-alpha + theta + 0.5 * p)
        out["LRL"] = (t, p, _mod2pi(beta - alpha - t + p))
    return out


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
    dx, dy = goal[0] - start[0], goal[1] - start[1]
    d = math.hypot(dx, dy) / radius
    th = math.atan2(dy, dx)
    alpha, beta = _mod2pi(start[2] - th), _mod2pi(goal[2] - th)
    if d < _EPS and abs(alpha - beta) < _EPS:
        return "LSL", (0.0, 0.0, 0.0)
    words = _words(d, alpha, beta)
    name = min(words, key=lambda w: sum(words[w]))
    return name, tuple(radius * v for v in words[name])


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
    word, lengths = dubins_word(radius, start, goal)
    total = sum(lengths)
    n = max(2, int(math.ceil(total / step_m)) + 1)
    s = np.linspace(0.0, total, n)
    x, y, th = (np.full(n, float(v)) for v in start)
    s0 = 0.0
    px, py, pth = float(start[0]), float(start[1]), float(start[2])
    for kind, length in zip(WORDS[word], lengths):
        u = np.clip(s - s0, 0.0, length)
        seg = (s > s0) | (s0 == 0.0)
        if kind == 0:
            xs, ys, ths = px + u * math.cos(pth), py + u * math.sin(pth), np.full(n, pth)
        else:
            ths = pth + kind * u / radius
            xs = px + kind * radius * (np.sin(ths) - math.sin(pth))
            ys = py - kind * radius * (np.cos(ths) - math.cos(pth))
        x, y, th = np.where(seg, xs, x), np.where(seg, ys, y), np.where(seg, ths, th)
        px, py, pth = float(xs[-1]), float(ys[-1]), float(ths[-1])
        s0 += length
    return np.column_stack([x, y, th])
