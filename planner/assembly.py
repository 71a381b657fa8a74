"""A leg's whole pose path from its parts, and the path's signature, compiled (numba).

A leg's candidates are assembled (rail A, the headland part, rail B driven inwards) and told
apart by their signatures many times a leg, most of them to be dropped as the same as one found
before; each is one pass over the poses here where numpy made a dozen (repeated poses dropped,
headings unwrapped, arc length, resampling), and headings are unwrapped in one pass
(:func:`unwrap`). The arithmetic is numpy's, to the bit (tested):
``numpy.unwrap`` for the headings, ``numpy.cumsum`` of ``numpy.hypot`` steps for the arc length,
``numpy.linspace`` and ``numpy.interp`` for the resampling.
"""

from __future__ import annotations

import math

import numpy as np

from fieldplan.errors import FieldplanError
from fieldplan.jit import kernel, kernel_inline

#: Consecutive poses closer than this in every coordinate (m, rad) are one pose.
REPEATED = 1e-9
#: Poses of a signature: the path at this many equal fractions of its arc length.
SIGNATURE_POSES = 64

def assemble(first, middle, last_reversed) -> np.ndarray:
    """The poses ``first``, ``middle`` and ``last_reversed`` read backwards, one after the other,
    each pose that repeats the one before it (every coordinate within :data:`REPEATED`) dropped,
    the headings unwrapped (:func:`numpy.unwrap`'s arithmetic).

    Parameters
    ----------
    first, middle, last_reversed : array_like, shape (Ka, 3), (Km, 3), (Kb, 3)
        Poses x, y (m), theta (rad); any of them may be empty.

    Returns
    -------
    numpy.ndarray, shape (K, 3)

    Examples
    --------
    >>> a = np.array([[0.0, 0.0, 3.0], [1.0, 0.0, 3.0]])
    >>> m = np.array([[1.0, 0.0, 3.0], [2.0, 0.0, -3.0]])
    >>> assemble(a, m, np.zeros((0, 3))).round(3).tolist()
    [[0.0, 0.0, 3.0], [1.0, 0.0, 3.0], [2.0, 0.0, 3.283]]
    """
    parts = [np.ascontiguousarray(p, dtype=float).reshape(-1, 3) for p in (first, middle, last_reversed)]
    out = np.empty((sum(len(p) for p in parts), 3))
    n = _assemble_into(parts[0], parts[1], parts[2], out)
    return out[:n]


def unwrap(angles) -> np.ndarray:
    """``numpy.unwrap(angles)`` (period 2 pi, rad) in one pass: the same numbers.

    Parameters
    ----------
    angles : array_like, shape (K,)

    Returns
    -------
    numpy.ndarray, shape (K,)
        A new array.

    Examples
    --------
    >>> unwrap([3.0, -3.0, 3.0]).round(3).tolist()
    [3.0, 3.283, 3.0]
    """
    out = np.array(angles, dtype=float).reshape(-1, 1)
    _unwrap_into(out, 0)
    return out[:, 0]


def signature(poses) -> np.ndarray:
    """A pose path resampled at :data:`SIGNATURE_POSES` equal fractions of its arc length
    (:func:`numpy.interp` of each coordinate over the cumulative length of its steps).

    Parameters
    ----------
    poses : array_like, shape (K, 3), K >= 1

    Returns
    -------
    numpy.ndarray, shape (SIGNATURE_POSES, 3)

    Raises
    ------
    FieldplanError
        If ``poses`` is empty.

    Examples
    --------
    >>> t = np.linspace(0.0, 1.0, 5)
    >>> s = signature(np.c_[t * 63, 0 * t, 0 * t])
    >>> s.shape, s[:3, 0].tolist()
    ((64, 3), [0.0, 1.0, 2.0])
    """
    p = np.ascontiguousarray(poses, dtype=float).reshape(-1, 3)
    if not len(p):
        raise FieldplanError("signature: a path of at least one pose expected, got none")
    out = np.empty((SIGNATURE_POSES, 3))
    _signature_into(p, np.empty(len(p)), out)
    return out


@kernel
def _assemble_into(a, m, b, out):
    """:func:`assemble` into ``out`` (at least Ka + Km + Kb rows); returns the poses written."""
    na, nm, nb = a.shape[0], m.shape[0], b.shape[0]
    n = 0
    px = py = pt = 0.0
    for i in range(na + nm + nb):
        if i < na:
            x, y, t = a[i, 0], a[i, 1], a[i, 2]
        elif i < na + nm:
            x, y, t = m[i - na, 0], m[i - na, 1], m[i - na, 2]
        else:
            j = nb - 1 - (i - na - nm)
            x, y, t = b[j, 0], b[j, 1], b[j, 2]
        # a pose is kept when it differs from the one before it in the sequence (kept or not)
        if i == 0 or abs(x - px) > REPEATED or abs(y - py) > REPEATED or abs(t - pt) > REPEATED:
            out[n, 0], out[n, 1], out[n, 2] = x, y, t
            n += 1
        px, py, pt = x, y, t
    _unwrap_column(out, 2, n)
    return n


@kernel_inline
def _unwrap_column(a, c, n):
    """numpy.unwrap (period 2 pi) of a[:n, c] in place: each step's jump of more than pi folded
    into [-pi, pi] (+pi for a jump of +pi), the corrections summed in order."""
    two_pi = 2.0 * math.pi
    correction = 0.0
    prev = a[0, c] if n else 0.0
    for i in range(1, n):
        t = a[i, c]
        dd = t - prev
        prev = t
        ddmod = (dd + math.pi) % two_pi - math.pi
        if ddmod == -math.pi and dd > 0.0:
            ddmod = math.pi
        step = ddmod - dd
        if abs(dd) < math.pi:
            step = 0.0
        correction += step
        a[i, c] = t + correction


@kernel
def _unwrap_into(a, c):
    _unwrap_column(a, c, a.shape[0])


@kernel
def _signature_into(p, d, out):
    """:func:`signature` of ``p`` (K, 3) into ``out`` (S, 3), ``d`` (K,) scratch for the
    cumulative length."""
    k = p.shape[0]
    d[0] = 0.0
    for i in range(1, k):
        d[i] = d[i - 1] + math.hypot(p[i, 0] - p[i - 1, 0], p[i, 1] - p[i - 1, 1])
    length = d[k - 1]
    s = out.shape[0]
    step = length / (s - 1)
    j = 0
    for q in range(s):
        # numpy.linspace(0, length, s): q * step, the last one the length itself (all 0 when
        # the step is 0)
        x = length if q == s - 1 else (q * step if step != 0.0 else q / (s - 1) * length)
        # numpy.interp: the last sample at or below x, its value where x is on it
        while j + 1 < k and d[j + 1] <= x:
            j += 1
        for c in range(3):
            if j == k - 1 or d[j] == x:
                out[q, c] = p[j, c]
                continue
            slope = (p[j + 1, c] - p[j, c]) / (d[j + 1] - d[j])
            v = slope * (x - d[j]) + p[j, c]
            if math.isnan(v):
                v = slope * (x - d[j + 1]) + p[j + 1, c]
                if math.isnan(v) and p[j, c] == p[j + 1, c]:
                    v = p[j, c]
            out[q, c] = v
