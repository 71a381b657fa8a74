"""A helper process: forked early, it gets ready for one kind of work on the other core while
the caller does something else, then runs the calls it is given beside the caller.

A plan's pictures are its use (the plan command): the helper imports matplotlib and draws a
first small figure (fonts loaded, caches filled) while the caller reads the field, completes it
and plans; then it draws the map and the kappa picture, each in a lane of its own (a process
forked of the helper once it is ready, so warm alike), while the caller writes the other
outputs. Each call's function and arguments go to the helper pickled (so give it light data:
arrays, not a whole plan), its result or its exception comes back the same way.

:func:`start` forks the helper where forking is safe (Linux, no other thread running in the
caller, as :mod:`fieldplan.pool`), else returns None and the caller does the work itself. The
helper ends with its caller however that ends: :meth:`Helper.close` (a ``with`` block) kills and
reaps it and removes its folder; Ctrl-C is the caller's to handle (the helper ignores it);
SIGTERM and SIGHUP end it; a caller killed hard ends it through the kernel
(:func:`fieldplan.lifetime.guard`).
"""

from __future__ import annotations

import os
import pickle
import shutil
import signal
import sys
import tempfile
import threading
import time
from typing import Callable

from .lifetime import PARENT_DEATH_SIGNAL, die_with_parent, guard, parent_alive
from .pool import WORKER_SIGNALS, fork


class HelperError(RuntimeError):
    """The helper process ended before it returned a call's result; ``details`` holds its
    error output."""

    def __init__(self, message: str, details: str = ""):
        super().__init__(message)
        self.details = details


def start(prepare: Callable[[], object] | None = None, lanes: int = 1) -> "Helper | None":
    """A :class:`Helper` forked now that runs ``prepare()`` first (imports, warm caches) and
    then serves its calls in ``lanes`` processes (:class:`Helper`), or
    None where forking is not safe (not Linux, or another thread is running: it might hold a
    lock the fork would copy held) or not possible (no temporary folder, pipe or process to be
    had): the caller then does the work itself.

    Examples
    --------
    >>> helper = start()
    >>> helper is None or helper.submit(abs, -2).result() == 2
    True
    >>> if helper is not None:
    ...     helper.close()
    """
    if not sys.platform.startswith("linux") or threading.active_count() != 1:
        return None
    try:
        return Helper(prepare, lanes)
    except OSError:                                 # no temporary folder, pipe or process to be had
        return None


class Call:
    """A call given to a :class:`Helper`; :meth:`result` waits for it."""

    def __init__(self, helper: "Helper", index: int):
        self._helper, self._index = helper, index

    def result(self):
        """The call's return value (waiting for it), or its exception raised here."""
        return self._helper._result(self._index)


class Helper:
    """A forked helper process (:func:`start`). Its calls go to its lanes in turn (call k to
    lane k mod ``lanes``) and each lane runs its calls one at a time in the order given: with
    one lane, every call after the one before; with two, two calls at a time.

    Parameters
    ----------
    prepare : callable, optional
        Run in the helper before any call (what the calls will need imported or warmed).
    lanes : int, optional
        Processes that run the calls (default 1): the helper itself and, forked of it once
        ``prepare()`` has run (its imports and caches shared), ``lanes - 1`` more, which end
        with it.

    Examples
    --------
    >>> import os
    >>> with Helper() as helper:
    ...     helper.submit(os.getpid).result() != os.getpid()
    True
    >>> with Helper(lanes=2) as helper:
    ...     len({helper.submit(os.getpid).result(), helper.submit(os.getpid).result()})
    2
    """

    def __init__(self, prepare: Callable[[], object] | None = None, lanes: int = 1):
        if int(lanes) < 1:
            raise ValueError(f"a helper needs at least 1 lane, got {lanes}")
        self.folder = tempfile.mkdtemp(prefix="fieldplan-helper-")
        self.lanes = int(lanes)
        self._sent = 0
        self._done = [0] * self.lanes               # calls of each lane returned
        self._results = {}                          # call -> (returned, its value or exception)
        self._unsent = None                         # (the first call not given to it, why)
        parent = os.getpid()
        ends = []                                   # the pipes' ends opened so far
        try:
            for _ in range(self.lanes):             # per lane: jobs (read, write), done (read, write)
                ends += os.pipe()
                ends += os.pipe()
            pipes = [ends[4 * i:4 * i + 4] for i in range(self.lanes)]

            def child():
                for jobs_r, jobs_w, done_r, done_w in pipes:
                    os.close(jobs_w)
                    os.close(done_r)
                _serve(prepare, [(p[0], p[3]) for p in pipes], self.folder, parent)
            self.pid = fork(child)
        except OSError:                             # no pipes or no process left: nothing stays behind
            for fd in ends:
                os.close(fd)
            shutil.rmtree(self.folder, ignore_errors=True)
            raise
        for jobs_r, jobs_w, done_r, done_w in pipes:
            os.close(jobs_r)
            os.close(done_w)
        self._jobs = [p[1] for p in pipes]
        self._finished = [p[2] for p in pipes]

    def submit(self, fn: Callable, *args) -> Call:
        """Give the helper ``fn(*args)`` (both pickled: ``fn`` a module's function); returns
        at once. A call that cannot be given (the helper gone or closed, its folder not
        writable) and every call after it raise :class:`HelperError` when their result is
        asked for."""
        k = self._sent
        self._sent += 1
        if self._unsent is None:
            if self._jobs is None:
                self._unsent = (k, "it was closed")
                return Call(self, k)
            path = os.path.join(self.folder, f"call{k}.pkl")
            try:
                with open(path + ".part", "wb") as fh:
                    pickle.dump((fn, args), fh, protocol=pickle.HIGHEST_PROTOCOL)
                os.replace(path + ".part", path)
                os.write(self._jobs[k % self.lanes], b"c")
            except OSError as exc:                  # a full disk, or the helper gone (a broken pipe)
                self._unsent = (k, exc.strerror or str(exc))
        return Call(self, k)

    def _result(self, k: int):
        if self._unsent is not None and k >= self._unsent[0]:
            raise HelperError(f"the helper process could not be given call {k}: {self._unsent[1]}", self._errors())
        if k not in self._results:
            lane = k % self.lanes
            while self._done[lane] <= k // self.lanes:
                if self._finished is None or not os.read(self._finished[lane], 1):
                    raise HelperError(f"the helper process ended before its call {k} returned: "
                                      f"{self._failure(lane)}", self._errors())
                self._done[lane] += 1
            path = os.path.join(self.folder, f"result{k}.pkl")
            with open(path, "rb") as fh:
                self._results[k] = pickle.load(fh)
            os.unlink(path)
        ok, value = self._results[k]
        if not ok:
            raise value
        return value

    def _errors(self) -> str:
        try:
            with open(os.path.join(self.folder, "stderr.txt"), "rb") as fh:
                return fh.read().decode(errors="replace")
        except OSError:
            return ""

    def _failure(self, lane: int = 0) -> str:
        lines = self._errors().strip().splitlines()
        if lines:
            return lines[-1]
        if self.pid is None:
            return "it was closed"
        if lane > 0:                                # the helper's child, not the caller's to reap
            return f"its lane {lane} ended"
        _, status = os.waitpid(self.pid, 0)
        self.pid = None
        return f"exit {os.waitstatus_to_exitcode(status)}"

    def close(self) -> None:
        """End the helper now (whatever it is doing) and remove its folder: told to
        (:data:`END_SIGNAL`), it kills and reaps its other lanes and exits; one that has not
        within :data:`END_WAIT_S` is killed."""
        if self._jobs is not None:
            for fd in self._jobs + self._finished:
                os.close(fd)
            self._jobs = self._finished = None
        if self.pid is not None:
            try:
                os.kill(self.pid, END_SIGNAL)
            except ProcessLookupError:
                pass
            deadline = time.monotonic() + END_WAIT_S
            while os.waitpid(self.pid, os.WNOHANG) == (0, 0):
                if time.monotonic() > deadline:     # held in compiled code: killed
                    os.kill(self.pid, signal.SIGKILL)
                    os.waitpid(self.pid, 0)
                    break
                time.sleep(0.001)
            self.pid = None
        shutil.rmtree(self.folder, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


#: What :meth:`Helper.close` sends the helper: it kills and reaps its other lanes and exits.
END_SIGNAL = signal.SIGUSR1
#: How long (s) :meth:`Helper.close` waits for the helper to end so before it kills it (its
#: lanes then ended by the kernel, reaped by whoever adopts them).
END_WAIT_S = 2.0


def _serve(prepare, lanes: list, folder: str, parent: int) -> None:
    """The helper's body: guarded, ``prepare()``, its other lanes forked (each killed by the
    kernel if this process dies first, else killed and reaped by it as it ends, however it
    ends), then each lane's calls served (:func:`_calls`) until the caller closes its pipe.
    ``lanes`` holds each lane's (jobs, done) pipe ends, lane 0 this process's."""
    fd = os.open(os.path.join(folder, "stderr.txt"), os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    os.dup2(fd, 2)
    os.close(fd)
    sys.stderr = open(2, "w", buffering=1, closefd=False)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    guard(parent, folder)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, WORKER_SIGNALS)
    if prepare is not None:
        prepare()
    me = os.getpid()
    pids = []

    def end_lanes():                                # killed and reaped: nothing left to be adopted
        for pid in list(pids):
            os.kill(pid, signal.SIGKILL)
        for pid in list(pids):
            try:
                os.waitpid(pid, 0)
            except ChildProcessError:               # reaped by a signal's handler meanwhile
                pass
        pids.clear()

    def then(handler):
        def on_signal(signum, frame):
            end_lanes()
            handler(signum, frame)
        return on_signal
    for signum in (signal.SIGTERM, signal.SIGHUP, PARENT_DEATH_SIGNAL):   # guard's, the lanes ended first
        signal.signal(signum, then(signal.getsignal(signum)))
    signal.signal(END_SIGNAL, then(lambda signum, frame: os._exit(0)))
    held = (END_SIGNAL, PARENT_DEATH_SIGNAL)         # while a lane is forked: its handlers are ours
    for i in range(1, len(lanes)):

        def lane(i=i):
            for j, ends in enumerate(lanes):
                if j != i:
                    for e in ends:
                        os.close(e)
            for signum in (signal.SIGTERM, signal.SIGHUP, PARENT_DEATH_SIGNAL, END_SIGNAL):
                signal.signal(signum, signal.SIG_DFL)   # nothing of its own to clean up
            die_with_parent(signal.SIGKILL)         # ended by the kernel if the helper dies first
            if parent_alive(me):
                signal.pthread_sigmask(signal.SIG_UNBLOCK, WORKER_SIGNALS + held)
                _calls(*lanes[i], folder, i, len(lanes))
                while True:                         # its caller gone: killed by the helper
                    signal.pause()
        signal.pthread_sigmask(signal.SIG_BLOCK, held)     # a lane forked is a lane named
        try:
            pids.append(fork(lane))
        except OSError:                             # no process to be had: its calls fail, named
            print(f"OSError: the helper could not fork its lane {i}", file=sys.stderr)
        finally:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, held)
        for e in lanes[i]:
            os.close(e)
    _calls(*lanes[0], folder, 0, len(lanes))
    _caller_left(parent, folder)
    end_lanes()


def _calls(jobs: int, done: int, folder: str, first: int, step: int) -> None:
    """Serve a lane's calls (call ``first``, ``first + step``, ...): each announced on
    ``jobs`` run and its result written whole, announced on ``done``, until ``jobs`` closes."""
    k = first
    try:
        while os.read(jobs, 1):
            with open(os.path.join(folder, f"call{k}.pkl"), "rb") as fh:
                fn, args = pickle.load(fh)
            try:
                out = (True, fn(*args))
            except Exception as exc:                # noqa: BLE001 (raised again in the caller)
                out = (False, exc)
            tmp = os.path.join(folder, f".result{k}.tmp")
            with open(tmp, "wb") as fh:
                try:
                    pickle.dump(out, fh, protocol=pickle.HIGHEST_PROTOCOL)
                except Exception:                   # noqa: BLE001 (an exception that does not pickle)
                    fh.seek(0)
                    fh.truncate()
                    pickle.dump((False, RuntimeError(f"{type(out[1]).__name__}: {out[1]}")), fh)
            os.replace(tmp, os.path.join(folder, f"result{k}.pkl"))
            os.write(done, b"d")
            k += step
    except BrokenPipeError:                         # the caller's end of ``done`` closed
        pass


#: How long (s) a helper whose caller's pipe closed waits to be killed by the caller or to see
#: it gone.
CALLER_GONE_WAIT_S = 10.0


def _caller_left(parent: int, folder: str) -> None:
    """The caller's end of a pipe closed: by :meth:`Helper.close`, which then kills this
    process and removes the folder itself, or with the caller, killed hard, whose files close
    before the kernel reparents this process and sends it the parent-death signal (whose
    handler removes the folder, :func:`fieldplan.lifetime.guard`). Wait for either; a caller
    seen gone meanwhile leaves the folder to this process to remove."""
    deadline = time.monotonic() + CALLER_GONE_WAIT_S
    while time.monotonic() < deadline:
        if not parent_alive(parent):
            shutil.rmtree(folder, ignore_errors=True)
            return
        time.sleep(0.01)
