"""Piecewise polynomials in the power basis, as the smoothed paths keep them: coefficients
c (K, n, ...), highest power first, over breakpoints x (n + 1,) (the layout of
scipy.interpolate.PPoly), evaluated by one compiled loop.

:class:`Spline` gives the numbers scipy.interpolate.PPoly gives, to the last bit (the same
sums in the same order: tested against it), with its half-open pieces (the last one closed)
and its extrapolation from the end pieces beyond [x[0], x[n]]; nan where s is nan. It spares
the commands that plan and read plans scipy.interpolate's import (with scipy.optimize's,
about 0.2 s) and the per-call cost of a general interpolator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from fieldplan.errors import FieldplanError
from fieldplan.jit import NO_RUNTIME


@njit(cache=True, **NO_RUNTIME)
def _evaluate(c, x, s, out):
    """out[i, j] = the polynomial of s[i]'s piece, component j (c (K, n, d), x (n + 1,), s (N,),
    out (N, d)): scipy.interpolate.PPoly's sum, term by term from the constant up, with
    (s - x_i)^k as the running product (:func:`piece_value`). The piece is found by binary search from the last one
    (sorted points cost a step or two)."""
    k, n, d = c.shape
    a, b = x[0], x[n]
    piece = 0
    for i in range(s.shape[0]):
        v = s[i]
        if not (a <= v <= b):
            if v < a:
                piece = 0
            elif v > b:
                piece = n - 1
            else:                                        # nan
                for j in range(d):
                    out[i, j] = math.nan
                continue
        elif v == b:
            piece = n - 1
        else:
            lo, hi = (piece, n - 1) if v >= x[piece] else (0, piece)
            if v < x[lo + 1]:
                hi = lo
            while lo < hi:
                mid = (lo + hi) // 2
                if v < x[mid]:
                    hi = mid
                elif v >= x[mid + 1]:
                    lo = mid + 1
                else:
                    lo = mid
                    break
            piece = lo
        h = v - x[piece]
        for j in range(d):
            out[i, j] = piece_value(c, piece, h, j)


@njit(cache=True, inline="always")
def piece_value(c, piece, h, j):
    """Component j of the polynomial of ``piece`` at h = s - x[piece] (c (K, n, d)):
    scipy.interpolate.PPoly's sum, term by term from the constant up, with h^k as the running
    product (what :class:`Spline` evaluates)."""
    k = c.shape[0]
    res, z = 0.0, 1.0
    for m in range(k):
        res = res + c[k - 1 - m, piece, j] * z
        if m < k - 1:
            z *= h
    return res


@dataclass(frozen=True, eq=False)
class Spline:
    """A piecewise polynomial: ``spline(s)`` for s of shape S gives S + c.shape[2:] (a value,
    or values of d components, at each s).

    Parameters
    ----------
    c : numpy.ndarray, shape (K, n) or (K, n, d)
        The pieces' coefficients, highest power first, in powers of s - x[i].
    x : numpy.ndarray, shape (n + 1,)
        Breakpoints, increasing.

    Examples
    --------
    >>> sp = Spline(np.array([[1.0], [0.0], [2.0]]), np.array([0.0, 1.0]))          # 2 + s^2
    >>> sp(np.array([0.0, 0.5, 2.0])).tolist(), float(sp.derivative(1)(0.5))
    ([2.0, 2.25, 6.0], 1.0)
    """

    c: np.ndarray
    x: np.ndarray

    def __post_init__(self):
        c = np.ascontiguousarray(self.c, dtype=float)
        x = np.ascontiguousarray(self.x, dtype=float)
        if c.ndim < 2 or c.shape[0] < 1 or x.ndim != 1 or c.shape[1] + 1 != len(x) or len(x) < 2:
            raise FieldplanError(f"spline: expected coefficients (K, n, ...) over n + 1 breakpoints, "
                                 f"got {c.shape} over {x.shape}")
        if not np.all(np.diff(x) > 0):
            raise FieldplanError("spline: the breakpoints must increase")
        object.__setattr__(self, "c", c)
        object.__setattr__(self, "x", x)

    def __call__(self, s):
        s = np.asarray(s, dtype=float)
        values = self.c.shape[2:]
        out = np.empty((s.size, math.prod(values)))
        _evaluate(self.c.reshape(self.c.shape[:2] + (-1,)), self.x, np.ascontiguousarray(s.ravel()), out)
        return out.reshape(s.shape + values)

    def derivative(self, nu: int = 1) -> Spline:
        """The derivative of order ``nu`` (its pieces' coefficients times the falling
        factorials, as scipy.interpolate.PPoly.derivative makes them).

        >>> Spline(np.array([[1.0], [0.0], [2.0]]), np.array([0.0, 1.0])).derivative(2).c.tolist()
        [[2.0]]
        """
        k = self.c.shape[0]
        if nu >= k:
            return Spline(np.zeros((1,) + self.c.shape[1:]), self.x)
        powers = np.arange(k - nu, 0, -1)
        factor = np.ones(len(powers))
        for i in range(nu):
            factor *= powers + i
        return Spline(self.c[:k - nu] * factor.reshape((-1,) + (1,) * (self.c.ndim - 1)), self.x)
