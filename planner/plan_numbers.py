"""How a plan file stores the numbers of its paths and timings (fieldplan.planner.plan_file).

The numbers (a spline's coefficients c (4, n, d) and breakpoints x (n + 1,), a timing's grid
and squared speeds) are stored packed since version 2: as little-endian 64-bit words along
their smooth axis (c's pieces, the others' only axis), each word but the first XOR the one
before it, in 8 byte planes (byte j of every word together): a uint8 array (8, ...) of the
array's shape with that axis last (:func:`packed`). Neighbouring numbers share their sign,
exponent and leading digits, so the planes of high bytes are mostly zeros and deflate faster
and smaller (Foulum's plan file 72 MB against 100, written in 0.6 of the time); unpacking is
one cumulative XOR, exact (:func:`unpacked`). Since version 3 a smoothing spline's pieces are
kept as the spline makes them (:func:`spline_parts`): its second derivatives over 2 (c[1]) and
values (c[3]) at every knot but the last, and its last piece whole; the other coefficients are
rebuilt from them by the spline's own formula (fieldplan.planner.smoothing.cubic_pieces,
:func:`rebuilt`), which the writer checks gives every bit of them (a spline it does not rebuild
exactly, such as one moved by an offset, is stored whole): half the numbers to deflate
(Foulum's plan file 44.5 MB against 71.5, written in 0.68 of the time).
"""

from __future__ import annotations

import numpy as np

from .smoothing import cubic_pieces

#: The parts a spline's coefficients are stored as, each with the axis its numbers are packed
#: along: whole ("c"), or by the parts :func:`rebuilt` takes.
PART_AXES = {"c": 1, "c1": 0, "c3": 0, "last": 0}


def packed(a, axis: int) -> np.ndarray:
    """A float array packed as the plan file stores the paths' numbers (the module's docstring).

    Parameters
    ----------
    a : array_like of float
        The numbers.
    axis : int
        The axis along which they change smoothly.

    Returns
    -------
    numpy.ndarray of uint8, shape (8,) + the shape of ``a`` with ``axis`` last
        Byte plane j holds byte j (little-endian) of every word, each word the XOR of the number
        and the one before it along ``axis`` (the first as it is).

    Examples
    --------
    >>> packed([1.0, 1.0, -1.0], 0)[:, :].T.tolist()        # 1.0 is 0x3ff0000000000000
    [[0, 0, 0, 0, 0, 0, 240, 63], [0, 0, 0, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, 0, 0, 128]]
    >>> unpacked(packed([[0.5, -0.0], [np.inf, 1e-310]], 1), 1).tolist()
    [[0.5, -0.0], [inf, 1e-310]]
    """
    words = np.moveaxis(np.asarray(a, dtype="<f8"), axis, -1).view("<u8")
    d = words.copy()
    d[..., 1:] ^= words[..., :-1]
    return np.ascontiguousarray(np.moveaxis(d[..., None].view(np.uint8), -1, 0))


def unpacked(b, axis: int) -> np.ndarray:
    """The float array of :func:`packed`'s bytes ``b`` (the same numbers, bit for bit: nan's
    payloads and the sign of zero included).

    Raises
    ------
    ValueError
        If ``b`` is not a uint8 array of 8 planes.
    """
    b = np.asarray(b)
    if b.dtype != np.uint8 or b.ndim < 2 or b.shape[0] != 8 or not 0 <= axis < b.ndim - 1:
        raise ValueError(f"packed numbers: expected 8 byte planes of uint8, got {b.dtype} {b.shape}")
    words = np.ascontiguousarray(np.moveaxis(b, 0, -1)).view("<u8")[..., 0]
    return np.ascontiguousarray(np.moveaxis(np.bitwise_xor.accumulate(words, axis=-1).view("<f8"), -1, axis),
                                dtype=float)


def spline_parts(sp) -> dict:
    """A spline's coefficients as a plan file stores them, packed: as the spline makes them
    (c[1] and c[3] of every piece, the last piece whole) where :func:`rebuilt` gives all of them
    back bit for bit, else whole.

    Parameters
    ----------
    sp : fieldplan.planner.spline.Spline
        The spline.

    Returns
    -------
    dict
        Part name ("c", or "c1", "c3" and "last") -> its numbers :func:`packed` along
        ``PART_AXES[name]``.

    Examples
    --------
    >>> from fieldplan.planner.smoothing import smoothing_spline
    >>> x = np.linspace(0.0, 3.0, 7)
    >>> sorted(spline_parts(smoothing_spline(x, np.column_stack([x, x, x]), np.ones(7), 0.1)))
    ['c1', 'c3', 'last']
    """
    c = sp.c
    if c.ndim == 3 and c.shape[1] >= 2:
        again = rebuilt(c[1], c[3], c[:, -1], sp.x)
        if np.array_equal(again.view(np.uint64), np.ascontiguousarray(c).view(np.uint64)):
            return {"c1": packed(c[1], 0), "c3": packed(c[3], 0), "last": packed(c[:, -1], 0)}
    return {"c": packed(c, 1)}


def coefficients(parts: dict, x) -> np.ndarray:
    """A spline's coefficients (4, n, d) from the parts :func:`spline_parts` stores, unpacked
    (name -> numbers), and its knots x (n + 1,).

    Examples
    --------
    >>> from fieldplan.planner.smoothing import smoothing_spline
    >>> x = np.linspace(0.0, 3.0, 7)
    >>> sp = smoothing_spline(x, np.column_stack([x, np.sin(x), x * x]), np.ones(7), 0.1)
    >>> parts = {k: unpacked(v, PART_AXES[k]) for k, v in spline_parts(sp).items()}
    >>> bool(np.array_equal(coefficients(parts, sp.x), sp.c))
    True
    """
    if "c" in parts:
        return parts["c"]
    return rebuilt(parts["c1"], parts["c3"], parts["last"], x)


def rebuilt(c1, c3, last, x) -> np.ndarray:
    """A cubic spline's coefficients (4, n, d) from its pieces' c[1] (n, d) and c[3] (n, d),
    its last piece's coefficients (4, d) and its knots x (n + 1,): each piece but the last as
    :func:`fieldplan.planner.smoothing.cubic_pieces` makes it from the values c[3] and the second
    derivatives 2 c[1] at its two knots.

    Examples
    --------
    >>> from fieldplan.planner.smoothing import smoothing_spline
    >>> x = np.linspace(0.0, 3.0, 7)
    >>> sp = smoothing_spline(x, np.column_stack([x, np.sin(x), x * x]), np.ones(7), 0.1)
    >>> bool(np.array_equal(rebuilt(sp.c[1], sp.c[3], sp.c[:, -1], sp.x), sp.c))
    True
    """
    n = c3.shape[0]
    c = np.empty((4, n) + c3.shape[1:])
    cubic_pieces(np.ascontiguousarray(x[:n], dtype=float), np.ascontiguousarray(c3, dtype=float),
                 np.ascontiguousarray(2.0 * c1, dtype=float), c[:, :n - 1])
    c[:, n - 1] = last
    return c
