"""Tables of fixed-decimal numbers as text, compiled: the cells Python's ``format(v, ".Nf")``
writes (and ``str(int(v))``, and a word for a whole number), byte for byte, in under 0.1 us
a cell instead of a third of a microsecond (a survey's trajectory.csv has millions of cells).

A cell's digits are those of the integer nearest ``v * 10**N``. Python rounds the exact binary
value of ``v`` to N decimals, ties to even; the product is rounded once more in floating point,
by at most half a unit in its last place (``10**N`` itself is exact for N <= 22), so the nearest
integer is the same unless the product lies within a unit in its last place of a half: those
few cells (exact ties among them, 0.125 to two decimals) and those too large for the integers
are the caller's to write (:func:`nearest_scaled` says which; :func:`table_text` takes their
texts as they are).
"""

from __future__ import annotations

import numpy as np

from .errors import FieldplanError
from .jit import kernel

#: The kinds of a column: fixed decimals, a whole number, a word for a whole number.
FIXED, WHOLE, LABEL = 0, 1, 2
#: What a cell is: empty, digits of its integer, a text of the pool given (its integer the
#: text's place in the pool).
EMPTY, DIGITS, POOLED = 0, 1, 2
#: Largest |v * 10**N| whose nearest integer float64 holds exactly (2**52).
LARGEST_SCALED = 2.0 ** 52


def nearest_scaled(values, decimals: int):
    """``round(v * 10**decimals)`` of each value, and where it is the digits of Python's
    ``format(v, f".{decimals}f")`` (the text without its decimal point) for certain: finite,
    below :data:`LARGEST_SCALED` and not within a unit in the last place of a half.

    Parameters
    ----------
    values : array_like, shape (N,)
        The numbers.
    decimals : int
        Decimals, 0 to 22 (10**decimals exact).

    Returns
    -------
    ints : numpy.ndarray of int64, shape (N,)
        The nearest integers (0 where not ``certain``).
    certain : numpy.ndarray of bool, shape (N,)

    Examples
    --------
    >>> ints, certain = nearest_scaled([0.126, 0.125, 2.675, -1.5, float("nan")], 2)
    >>> ints.tolist(), certain.tolist()     # 0.125 a tie, 2.675 times 100 267.49999999999997
    ([13, 0, 0, -150, 0], [True, False, False, True, False])
    >>> [format(v, ".2f") for v in (0.126, 0.125, 2.675)]
    ['0.13', '0.12', '2.67']
    """
    a = np.asarray(values, dtype=float)
    with np.errstate(invalid="ignore", over="ignore"):
        q = a * 10.0 ** int(decimals)
        certain = np.isfinite(q) & (np.abs(q) < LARGEST_SCALED)
        q = np.where(certain, q, 0.0)
        certain &= np.abs(np.abs(q - np.trunc(q)) - 0.5) > 2.0 * np.spacing(np.abs(q))
    return np.where(certain, np.rint(q), 0.0).astype(np.int64), certain


def table_text(ints, cells, kinds, decimals, words=(), pool=()) -> str:
    """The lines of a table, its cells separated by commas: a DIGITS cell the digits of its
    integer (with a decimal point before the last ``decimals`` of a FIXED column, no sign for
    zero), or a LABEL column's word of its code; a POOLED cell the text ``pool[int]``; an
    EMPTY cell nothing.

    Parameters
    ----------
    ints : array_like of int, shape (R, C)
        A FIXED column's :func:`nearest_scaled`, a WHOLE column's numbers, a LABEL column's
        codes; a POOLED cell's place in ``pool``.
    cells : array_like of int, shape (R, C)
        EMPTY, DIGITS or POOLED of each cell.
    kinds : sequence of int, length C
        FIXED, WHOLE or LABEL of each column.
    decimals : sequence of int, length C
        Each FIXED column's decimals (others: ignored).
    words : sequence of (int, str), optional
        The LABEL columns' codes and their (ASCII) words; a code not among them is empty.
    pool : sequence of str, optional
        The texts of POOLED cells (ASCII).

    Returns
    -------
    str
        One line per row, each ending with a newline ('' for no rows).

    Raises
    ------
    FieldplanError
        If ``ints`` and ``cells`` are not (rows, columns) arrays of one shape, a kind a column.

    Examples
    --------
    >>> print(table_text([[100, 3, 1], [-5, 0, -1]], [[DIGITS] * 3, [DIGITS, POOLED, EMPTY]],
    ...                  [FIXED, WHOLE, LABEL], [3, 0, 0], [(1, "forward"), (-1, "reverse")],
    ...                  ["12345678901234567890"]), end="")
    0.100,3,forward
    -0.005,12345678901234567890,
    """
    ints = np.ascontiguousarray(ints, dtype=np.int64)
    cells = np.ascontiguousarray(cells, dtype=np.int8)
    if ints.ndim != 2 or ints.shape != cells.shape or ints.shape[1] != len(kinds):
        raise FieldplanError("table_text: ints and cells must be (rows, columns) arrays, one kind a column")
    kinds = np.asarray(kinds, dtype=np.int64)
    decimals = np.asarray(decimals, dtype=np.int64)
    rows, cols = ints.shape
    if rows == 0:
        return ""
    codes = np.array([c for c, _ in words], dtype=np.int64)
    texts = [w.encode("ascii") for _, w in words] + [t.encode("ascii") for t in pool]
    starts = np.cumsum([0] + [len(t) for t in texts]).astype(np.int64)
    chars = np.frombuffer(b"".join(texts), dtype=np.uint8) if texts else np.zeros(0, np.uint8)
    width = 0
    for j in range(cols):                           # the widest cell of each column and its separator
        digits = cells[:, j] == DIGITS
        biggest = int(np.abs(ints[digits, j]).max()) if digits.any() else 0
        width += max(len(str(biggest)) + 2, int(decimals[j]) + 3, max((len(w) for w in texts[:len(words)]),
                                                                     default=0)) + 1
    room = rows * width + int(starts[-1] - starts[len(words)])       # and the pooled texts
    out = np.empty(room, dtype=np.uint8)
    used = _write_table(ints, cells, kinds, decimals, codes, chars, starts, len(words), out,
                        np.empty(24, np.uint8))
    return out[:used].tobytes().decode("ascii")


@kernel
def _write_table(ints, cells, kinds, decimals, codes, chars, starts, n_words, out, scratch):
    """:func:`table_text` into ``out`` (uint8, room for every cell); returns the bytes written.
    ``chars[starts[k]:starts[k + 1]]`` is word k, then pooled text k - n_words."""
    rows, cols = ints.shape
    pos = 0
    for r in range(rows):
        for c in range(cols):
            if c > 0:
                out[pos] = 44                                    # ','
                pos += 1
            state = cells[r, c]
            v = ints[r, c]
            if state == POOLED or (state == DIGITS and kinds[c] == LABEL):
                k = n_words + v
                if state == DIGITS:
                    k = -1
                    for i in range(codes.shape[0]):
                        if codes[i] == v:
                            k = i
                            break
                if k >= 0:
                    for i in range(starts[k], starts[k + 1]):
                        out[pos] = chars[i]
                        pos += 1
                continue
            if state != DIGITS:
                continue
            d = decimals[c] if kinds[c] == FIXED else 0
            m = -v if v < 0 else v
            n = 0
            while m > 0 or n <= d:                               # a digit before the point at least
                scratch[n] = 48 + m % 10
                m //= 10
                n += 1
            if v < 0:
                out[pos] = 45                                    # '-'
                pos += 1
            for i in range(n - 1, -1, -1):                       # most significant first
                out[pos] = scratch[i]
                pos += 1
                if i == d and d > 0:
                    out[pos] = 46                                # '.' after the units' digit
                    pos += 1
        out[pos] = 10                                            # '\n'
        pos += 1
    return pos
