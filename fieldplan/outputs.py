"""Files out, written once: whole or not at all (:func:`atomic_write` a file,
:func:`write_files` several, their contents made while the largest is written
(:class:`Deferred`), :func:`new_folder` a folder), JSON whose numbers are finite or null (:func:`finite_or_none`,
:func:`dumps_json`), and CSV tables with a format per column (:class:`Column`,
:func:`csv_text`).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import shutil
import sys
import tempfile
import threading
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .errors import FieldplanError


#: The interpreter's switch interval (s) while :func:`write_files` writes its largest file in a
#: thread beside the others (restored after): the thread waits this long at most for the
#: interpreter after each array it compressed (Foulum's plan: 3.7 s to write all outputs, 4.3 s at
#: the default 5 ms).
WRITER_SWITCH_S = 2e-4


class OutputError(FieldplanError):
    """A file cannot be written where it was asked for; the message says why."""


def atomic_write(path, data) -> None:
    """Write text or bytes to a file through a temporary file in the same folder and a rename.

    An interrupted write leaves the old file or none, never half a file; the file gets the
    permissions the umask gives a new file.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    data : str, bytes or callable
        What to write (text as UTF-8), or ``data(fh)`` writing it into the open binary file
        (for what is too large to hold in memory whole).

    Raises
    ------
    OutputError
        If the folder does not exist or cannot be written.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> folder = tempfile.mkdtemp()
    >>> atomic_write(pathlib.Path(folder, "a.txt"), "one line\\n")
    >>> pathlib.Path(folder, "a.txt").read_text()
    'one line\\n'
    """
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    try:
        fd, tmp = tempfile.mkstemp(prefix=".tmp-", dir=folder)
    except OSError as exc:
        raise OutputError(f"cannot write {path!r}: {exc.strerror or exc}") from None
    try:
        with os.fdopen(fd, "wb") as fh:
            if callable(data):
                data(fh)
            else:
                fh.write(data.encode("utf-8") if isinstance(data, str) else data)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(exc, OSError):
            raise OutputError(f"cannot write {path!r}: {exc.strerror or exc}") from None
        raise


class _Stopped(Exception):
    """A file written beside others was stopped because another failed."""


class _StoppableFile:
    """A binary file whose writes fail once ``stop`` is set (the rest is the file's own)."""

    def __init__(self, fh, stop: threading.Event):
        self._fh, self._stop = fh, stop

    def write(self, data):
        if self._stop.is_set():
            raise _Stopped()
        return self._fh.write(data)

    def __getattr__(self, name):
        return getattr(self._fh, name)


@dataclass(frozen=True)
class Deferred:
    """A file's content made when :func:`write_files` begins: ``make()`` returns the text or
    bytes. All of a call's deferred contents are made, in order, while its largest file is
    being written beside them, and before any other file is written.

    Examples
    --------
    >>> Deferred(lambda: "one\\n").make()
    'one\\n'
    """

    make: Callable[[], str | bytes]


def _made(data):
    return data.make() if isinstance(data, Deferred) else data


def write_files(folder, files: dict) -> None:
    """Write files into a folder, each with :func:`atomic_write`, in the order given; the first
    one given as a writer ``data(fh)`` (the largest: a plan file) is written in a thread beside
    the others, since compressing it releases the interpreter (zlib): the :class:`Deferred`
    contents are made meanwhile (pictures drawn, pages formatted), then the others written.
    No file but that one is written before every content is made. When any making or write
    fails, or the caller is interrupted, the thread's file stops at its next write and is not
    left behind; the error is raised once both are done.

    Parameters
    ----------
    folder : str or os.PathLike
        An existing folder.
    files : dict
        File name -> what :func:`atomic_write` takes, or a :class:`Deferred` making it.

    Raises
    ------
    OutputError
        If a file cannot be written.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> folder = tempfile.mkdtemp()
    >>> write_files(folder, {"big.bin": lambda fh: fh.write(b"0" * 10), "small.txt": Deferred(lambda: "one\\n")})
    >>> sorted(p.name for p in pathlib.Path(folder).iterdir()), pathlib.Path(folder, "small.txt").read_text()
    (['big.bin', 'small.txt'], 'one\\n')
    """
    names = list(files)
    first = next((n for n in names if callable(files[n])), None)
    if first is None:
        made = {name: _made(files[name]) for name in names}
        for name in names:
            atomic_write(os.path.join(folder, name), made[name])
        return
    stop, done, failed = threading.Event(), threading.Event(), []

    def background():
        try:
            atomic_write(os.path.join(folder, first), lambda fh: files[first](_StoppableFile(fh, stop)))
        except BaseException as exc:                # noqa: B902 (re-raised in the caller)
            failed.append(exc)
        finally:
            done.set()

    # The caller waits on ``done``, not Thread.join: a signal's exception raised inside join
    # can mark the thread finished while it still runs (CPython issue 90882), and the process
    # would then end with the thread's temporary file left behind.
    worker = threading.Thread(target=background, name=f"write {first}", daemon=True)
    # the writer takes the interpreter back after each array it compressed: at the default
    # switch interval (5 ms) it would wait that long each time while the contents are made
    switch = sys.getswitchinterval()
    sys.setswitchinterval(min(switch, WRITER_SWITCH_S))
    worker.start()
    try:
        made = {}
        for name in names:
            if failed:                              # the plan file failed: make and write no more
                break
            if name != first:
                made[name] = _made(files[name])
        for name in names:
            if failed:
                break
            if name != first:
                atomic_write(os.path.join(folder, name), made[name])
        done.wait()
    except BaseException:
        stop.set()
        _wait_through_signals(done)                 # the writer stops at its next write
        raise
    finally:
        sys.setswitchinterval(switch)
    if failed and not isinstance(failed[0], _Stopped):
        raise failed[0]


def _wait_through_signals(event: threading.Event) -> None:
    """Wait for ``event``; a further signal's exception meanwhile (a second Ctrl-C) does not cut
    the wait short, which lasts until the writer's next write."""
    while True:
        try:
            event.wait()
            return
        except BaseException:                       # noqa: BLE001, S112 (the first one is raised by the caller)
            continue


@contextlib.contextmanager
def new_folder(path, replace: bool = False):
    """A folder written whole or not at all: the caller makes and fills a folder at the path
    yielded (in a temporary folder beside ``path``), which becomes ``path`` when the block ends
    without an error; otherwise it is removed and ``path`` is as it was.

    Parameters
    ----------
    path : str or os.PathLike
        The folder to make.
    replace : bool, optional
        Replace a folder already there (kept until the new one is in place); without it an
        existing ``path`` is an error.

    Yields
    ------
    str
        Where to make the folder (it does not exist yet).

    Raises
    ------
    OutputError
        If ``path`` exists (without ``replace``) or its parent folder cannot be written.
    """
    path = os.fspath(path)
    if os.path.exists(path) and not replace:
        raise OutputError(f"{path!r} exists; it is written into a new folder")
    parent = os.path.dirname(os.path.abspath(path))
    try:
        tmp = tempfile.mkdtemp(prefix=".tmp-", dir=parent)
    except OSError as exc:
        raise OutputError(f"cannot write {path!r}: {exc.strerror or exc}") from None
    try:
        os.mkdir(os.path.join(tmp, "new"))
        inner = os.path.join(tmp, "new", os.path.basename(os.path.abspath(path)))   # files named after it
        yield inner
        if not os.path.isdir(inner):
            raise OutputError(f"{path!r}: nothing was written")
        if os.path.exists(path):
            os.replace(path, os.path.join(tmp, "old"))
        os.replace(inner, path)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def sha256_of(path) -> str:
    """The SHA-256 of a file, or of a folder's files (their paths relative to it and contents,
    in sorted order): what identifies an input in a plan's provenance.

    Parameters
    ----------
    path : str or os.PathLike
        A file or a folder.

    Returns
    -------
    str
        The hex digest.
    """
    import hashlib
    path = os.fspath(path)
    digest = hashlib.sha256()
    if os.path.isdir(path):
        for root, dirs, files in os.walk(path):
            dirs.sort()
            for name in sorted(files):
                full = os.path.join(root, name)
                digest.update(os.path.relpath(full, path).encode() + b"\0")
                with open(full, "rb") as fh:
                    digest.update(fh.read())
    else:
        with open(path, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                digest.update(block)
    return digest.hexdigest()


def finite_or_none(v):
    """A number for JSON: ``float(v)`` when finite, else None (JSON has no inf or nan).

    Parameters
    ----------
    v : float, int or None
        The value.

    Returns
    -------
    float or None

    Examples
    --------
    >>> finite_or_none(2), finite_or_none(float("inf")), finite_or_none(None)
    (2.0, None, None)
    """
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def dumps_json(obj, indent: int | None = None) -> str:
    """JSON text of plain values; a non-finite number is an error (use :func:`finite_or_none`).

    Parameters
    ----------
    obj : object
        Plain values (dict, list, str, numbers, bool, None).
    indent : int, optional
        Indentation (default: one line).

    Returns
    -------
    str
    """
    return json.dumps(obj, indent=indent, allow_nan=False)


@dataclass(frozen=True)
class Column:
    """One column of a CSV table: its header and how its values are written.

    Parameters
    ----------
    name : str
        The header, with its unit (``t_s``, ``x_m``).
    fmt : str, optional
        A format spec for finite numbers (default ``.6g``); ``d`` writes whole numbers, ``s``
        text as it is. A non-finite number is written as an empty cell, and a negative number
        that rounds to zero as zero.
    labels : dict, optional
        Words for whole numbers ({1: "forward", -1: "reverse"}): the cell is the word.
    """

    name: str
    fmt: str = ".6g"
    labels: dict | None = None

    def cell(self, v) -> str:
        """The text of one value.

        Parameters
        ----------
        v : float, int or str
            The value.

        Returns
        -------
        str
        """
        return self.cells([v])[0]

    def cells(self, values) -> list:
        """The texts of many values, each written as the class says (a column of a table at once).

        Parameters
        ----------
        values : array_like, shape (N,)
            The values.

        Returns
        -------
        list of str

        Examples
        --------
        >>> Column("v_m_s", ".3f").cells([1.23456, -0.0001, float("nan")])
        ['1.235', '0.000', '']
        """
        if self.fmt == "s":
            return [str(v) for v in values]
        a = np.asarray(values, dtype=float)
        finite = np.isfinite(a)
        if self.labels is not None:
            return [self.labels[int(v)] if f else "" for v, f in zip(a.tolist(), finite.tolist())]
        if self.fmt == "d":
            return [str(int(v)) if f else "" for v, f in zip(a.tolist(), finite.tolist())]
        fmt = self.fmt
        out = [format(v, fmt) if f else "" for v, f in zip(a.tolist(), finite.tolist())]
        for i in np.flatnonzero(finite & (a <= 0.0) & (a > -1.0)).tolist():        # no "-0.000"
            text = out[i]
            if text.startswith("-") and not text.strip("-0."):
                out[i] = text[1:]
        return out


#: A table of at least this many cells (a 2-D array) is written by the compiled writer
#: (:mod:`fieldplan.decimals`, the same text); a smaller one cell by cell here (the writer's
#: first load in a process costs about what this many cells take here).
COMPILED_CELLS = 20_000


def _compiled_text(columns, rows: np.ndarray):
    """The lines of ``rows`` by :func:`fieldplan.decimals.table_text`, or None where a column
    is not fixed decimals (up to 15), whole numbers or words (one set of words for all): the
    cells whose digits the writer cannot be sure of (:func:`fieldplan.decimals.nearest_scaled`)
    and whole numbers beyond its integers are written by :meth:`Column.cells`, and given to it
    as text."""
    from .decimals import DIGITS, EMPTY, FIXED, LABEL, POOLED, WHOLE, nearest_scaled, table_text
    kinds, decimals, labels = [], [], None
    for c in columns:
        fixed = re.fullmatch(r"\.(\d{1,2})f", c.fmt)
        if c.labels is not None:
            if labels is not None and c.labels != labels:
                return None
            labels = c.labels
            kinds.append(LABEL)
        elif c.fmt == "d":
            kinds.append(WHOLE)
        elif fixed and int(fixed.group(1)) <= 15:
            kinds.append(FIXED)
        else:
            return None
        decimals.append(int(fixed.group(1)) if kinds[-1] == FIXED else 0)
    a = np.asarray(rows, dtype=float)
    finite = np.isfinite(a)
    ints = np.zeros(a.shape, dtype=np.int64)
    cells = np.where(finite, DIGITS, EMPTY).astype(np.int8)
    pool = []
    for j, (c, kind, d) in enumerate(zip(columns, kinds, decimals)):
        col = a[:, j]
        if kind == FIXED:
            ints[:, j], sure = nearest_scaled(col, d)
        else:
            sure = finite[:, j] & (np.abs(np.where(finite[:, j], col, 0.0)) < 2.0 ** 62)
            ints[sure, j] = np.trunc(col[sure]).astype(np.int64)        # int(v), as the cells here
            if kind == LABEL and not np.isin(ints[sure, j], list(labels)).all():
                return None                                     # a code without a word: said here
        rest = np.flatnonzero(finite[:, j] & ~sure)
        if len(rest):
            ints[rest, j] = np.arange(len(pool), len(pool) + len(rest))
            cells[rest, j] = POOLED
            pool += c.cells(col[rest])
    words = [(int(k), str(w)) for k, w in labels.items()] if labels else []
    if not all(t.isascii() for t in [w for _, w in words] + pool):
        return None
    return table_text(ints, cells, kinds, decimals, words, pool)


def csv_text(columns, rows, header: bool = True) -> str:
    """A CSV table: a header of the columns' names, then one line per row.

    Parameters
    ----------
    columns : sequence of Column
        The columns.
    rows : iterable of sequences
        The rows, each one value per column (a 2-D array works).
    header : bool, optional
        Begin with the header (default); without it, the lines of the rows only (a part of a
        table written in parts; '' for no rows).

    Returns
    -------
    str
        The text, ending with a newline.

    Examples
    --------
    >>> print(csv_text([Column("t_s", ".3f"), Column("leg", "d"), Column("kappa")],
    ...                [[0.1, 0, 2.5], [0.2, 0, float("nan")]]), end="")
    t_s,leg,kappa
    0.100,0,2.5
    0.200,0,
    """
    lines = [",".join(c.name for c in columns)] if header else []
    if isinstance(rows, np.ndarray) and rows.ndim == 2 and rows.shape[1] == len(columns):
        if rows.size >= COMPILED_CELLS:
            text = _compiled_text(columns, rows)
            if text is not None:
                return "".join(line + "\n" for line in lines) + text
        values = [rows[:, j] for j in range(len(columns))]           # a column at a time
    else:
        values = list(zip(*rows))
    if values:
        lines.extend(map(",".join, zip(*(c.cells(v) for c, v in zip(columns, values)))))
    return "\n".join(lines) + "\n" if lines else ""
