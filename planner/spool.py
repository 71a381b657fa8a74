"""Objects kept on disk: a survey's candidates other than the chosen ones, out of memory.

A survey keeps every candidate of every leg (the outputs show the rejected ones, ``evaluate``
runs them all), and a candidate's smoothed path is a spline with a piece every 5 cm: about
8 MB in memory on a 1.8 km leg with its two derivatives, and its outline every 0.25 m another
0.1 MB. The survey keeps in memory the scores and reasons of its candidates, and on disk the
candidates it did not choose whole, their outlines, and the chosen paths' splines (read back
when used, the last few kept in memory: :meth:`Spool.shared`), in a spool: one temporary
file of this process, unlinked as it is made (no other process can open it, and it goes when
the process does), appended to and read at positions (``os.pwrite`` and
``os.pread``: a forked worker that inherits it moves no shared file position). What is kept is
pickled: the file is the process's own, never one a user gives (a plan file is data only, see
:mod:`fieldplan.planner.plan_file`).
"""

from __future__ import annotations

import os
import pickle
import tempfile
import threading

from fieldplan.errors import FieldplanError


class SpoolError(FieldplanError):
    """The temporary folder cannot hold what is kept on disk (full, or not writable)."""


class Spool:
    """An append-only temporary file of objects.

    Examples
    --------
    >>> spool = Spool()
    >>> kept = spool.keep({"a": [1, 2, 3]})
    >>> kept.load()
    {'a': [1, 2, 3]}
    >>> spool.size_bytes > 0
    True
    """

    #: Objects read back by :meth:`shared` kept in memory, the last used (a leg's pieces: its
    #: outputs and its closed loop read them over and over, one leg after the other).
    SHARED = 8

    def __init__(self):
        self._shared, self._lock = {}, threading.Lock()
        try:
            self._file = tempfile.TemporaryFile(prefix="fieldplan-")
        except OSError as exc:
            raise SpoolError(f"cannot make a temporary file in {tempfile.gettempdir()!r} to keep the "
                             f"candidates on disk: {exc.strerror or exc}") from None
        self.size_bytes = 0

    def keep(self, obj) -> "Kept":
        """Append ``obj`` to the file; its handle.

        Raises
        ------
        SpoolError
            If the file cannot take it (the disk full).
        """
        return self._append(pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL))

    def adopt(self, handle):
        """A handle of this spool for a kept object: a :class:`Carried` one (kept by a worker
        process's :class:`Carrier`) appended as its bytes are, neither unpickled nor pickled
        again; any other handle as it is.

        Raises
        ------
        SpoolError
            If the file cannot take it (the disk full).

        Examples
        --------
        >>> spool = Spool()
        >>> kept = spool.adopt(Carrier().keep({"a": 1}))
        >>> type(kept).__name__, kept.load()
        ('Kept', {'a': 1})
        """
        return self._append(handle._data) if isinstance(handle, Carried) else handle

    def _append(self, data: bytes) -> "Kept":
        at, view = self.size_bytes, memoryview(data)
        try:
            while view:
                n = os.pwrite(self._file.fileno(), view, at + len(data) - len(view))
                view = view[n:]
        except OSError as exc:
            raise SpoolError(f"cannot keep the candidates on disk in {tempfile.gettempdir()!r}: "
                             f"{exc.strerror or exc}") from None
        self.size_bytes += len(data)
        return Kept(self, at, len(data))

    def shared(self, at: int, size: int, make=None):
        """The object at ``at`` (or ``make`` of it), the same one while it is among the last
        :attr:`SHARED` read this way: for read-only use.

        Examples
        --------
        >>> spool = Spool()
        >>> kept = spool.keep([1.0, 2.0])
        >>> kept.shared() is kept.shared(), kept.shared() == kept.load()
        (True, True)
        """
        key = (at, make)
        with self._lock:                            # a robot's loop and a replan may share it
            obj = self._shared.pop(key, None)
        if obj is None:
            obj = pickle.loads(self.read(at, size))
            obj = make(obj) if make is not None else obj
        with self._lock:
            self._shared[key] = obj                 # the last used last
            while len(self._shared) > self.SHARED:
                del self._shared[next(iter(self._shared))]
        return obj

    def read(self, at: int, size: int) -> bytes:
        """The ``size`` bytes at ``at``."""
        out = bytearray()
        while len(out) < size:
            chunk = os.pread(self._file.fileno(), size - len(out), at + len(out))
            if not chunk:
                raise SpoolError(f"the spool file ends at {at + len(out)} of {at + size} bytes")
            out += chunk
        return bytes(out)


class Kept:
    """An object in a :class:`Spool`: ``load()`` gives it back (a new copy each call).

    Pickled (to another process), it carries its bytes: the other process has no spool.
    """

    __slots__ = ("_spool", "_at", "_size")

    def __init__(self, spool: Spool, at: int, size: int):
        self._spool, self._at, self._size = spool, at, size

    def load(self):
        return pickle.loads(self._spool.read(self._at, self._size))

    def shared(self, make=None):
        """The object (or ``make`` of it) for read-only use: :meth:`Spool.shared`."""
        return self._spool.shared(self._at, self._size, make)

    def __reduce__(self):
        return (Carried, (self._spool.read(self._at, self._size),))


class Carried:
    """A kept object travelling with its bytes (a :class:`Kept` pickled, or kept by a
    :class:`Carrier`)."""

    __slots__ = ("_data", "_shared")

    def __init__(self, data: bytes):
        self._data, self._shared = data, {}

    def __reduce__(self):
        return (Carried, (self._data,))

    def load(self):
        return pickle.loads(self._data)

    def shared(self, make=None):
        if make not in self._shared:
            obj = self.load()
            self._shared[make] = make(obj) if make is not None else obj
        return self._shared[make]


class Carrier:
    """Where a worker process keeps what its caller is to keep in its :class:`Spool`: each
    object as its pickled bytes (:class:`Carried`), which go to the caller with the worker's
    result and into the caller's spool as they are (:meth:`Spool.adopt`). The pickling is then
    the worker's work, done once, not the caller's (which would unpickle the objects it is
    sent and pickle them again for its spool).

    Examples
    --------
    >>> carried = Carrier().keep([1.0, 2.0])
    >>> import pickle
    >>> pickle.loads(pickle.dumps(carried)).load()
    [1.0, 2.0]
    """

    def keep(self, obj) -> Carried:
        """``obj`` as its pickled bytes."""
        return Carried(pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL))

    def adopt(self, handle):
        """The handle as it is (what a :class:`Spool` would take in, a worker keeps as it is)."""
        return handle
