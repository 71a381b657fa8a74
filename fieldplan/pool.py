"""Worker processes that end with the command that started them: the one way fieldplan spreads
work over the cores (a survey's legs, an evaluation's candidates, a farm's fields).

:func:`run` calls ``fn(shared, item)`` for every item in worker processes and yields the
results, in the items' order or as they come. It takes its work as a parameter and imports
none of it. Each worker takes the next item nobody has taken (a claim file created
exclusively in the pool's folder), writes its result whole (a pickle, temporary file and
rename) and goes on; the caller reads the results from the folder.

On Linux, a caller that runs no other thread forks its workers: they start at once with
everything the caller has imported and computed. Elsewhere (another thread might hold a lock
the fork would copy held; other systems fork less safely or not at all) they are fresh
interpreters, guarded from their first moment by :mod:`fieldplan.lifetime`, which read
``(fn, shared, items)`` from a pickle (so ``fn`` must be a module's function).

However the caller ends (the generator closed, an error, Ctrl-C, SIGTERM), the workers and the
folder end with it; a worker whose parent is killed hard ends by itself
(:func:`fieldplan.lifetime.guard`).
"""

from __future__ import annotations

import os
import pickle
import signal
import subprocess
import sys
import tempfile
import threading
import time
import traceback
from typing import Callable

from .lifetime import guard, parent_alive

#: What ends a worker: a forked one has its handlers for these in place before any arrives.
WORKER_SIGNALS = (signal.SIGTERM, signal.SIGHUP, signal.SIGINT)
#: How long (s) the caller waits for the workers to leave once every result is in.
EXIT_WAIT_S = 60.0
#: How often (s) the caller looks for results.
POLL_S = 0.01


class PoolError(RuntimeError):
    """A worker failed (its exception, or its exit); ``details`` holds its whole error output
    (the traceback)."""

    def __init__(self, message: str, details: str = ""):
        super().__init__(message)
        self.details = details


def run(fn, shared, items, workers: int, *, ordered: bool = True, item_limit_s: float | None = None):
    """``fn(shared, item)`` for each item, in up to ``workers`` worker processes.

    Parameters
    ----------
    fn : callable
        A function of a module (a fresh interpreter imports it by name).
    shared : object
        What every call shares (sent to each worker once).
    items : sequence
        The work; each result depends on its item (and ``shared``) only, so the results do not
        depend on the number of workers.
    workers : int
        Processes, at least 1 (never more than items).
    ordered : bool, optional
        Yield the results in the items' order (default), else as they come.
    item_limit_s : float, optional
        Give up (PoolError) when the result the caller waits for has not come this long after
        the wait began (default: no limit).

    Yields
    ------
    index : int
        The item's place in ``items``.
    result : object
        ``fn(shared, items[index])``.

    Raises
    ------
    PoolError
        When a worker fails (its last line of error output in the message, the whole in
        ``details``) or a result does not come in time.

    Examples
    --------
    >>> import math
    >>> [r for _, r in run(math.pow, 2.0, [1.0, 3.0], workers=2)]
    [2.0, 8.0]
    """
    items = list(items)
    if not items:
        return
    with tempfile.TemporaryDirectory(prefix="fieldplan-", ignore_cleanup_errors=True) as tmp:
        procs = []
        try:
            n = max(1, min(int(workers), len(items)))
            errs = [os.path.join(tmp, f"stderr{w}.txt") for w in range(n)]
            fork = sys.platform.startswith("linux") and threading.active_count() == 1
            if not fork:
                src = os.path.join(tmp, "in.pkl")
                with open(src + ".part", "wb") as fh:
                    pickle.dump((fn, shared, items), fh, protocol=pickle.HIGHEST_PROTOCOL)
                os.replace(src + ".part", src)
            for e in errs:                           # one at a time: those started end with us
                procs.append(_ForkedWorker(fn, shared, items, tmp, e) if fork else _FreshWorker(tmp, e))
            pending = list(range(len(items)))
            while pending:
                waiting = pending[:1] if ordered else pending
                deadline = None if item_limit_s is None else time.monotonic() + item_limit_s
                done = None
                while done is None:
                    done = next((i for i in waiting if os.path.exists(_result(tmp, i))), None)
                    if done is not None:
                        break
                    if all(p.exitcode() is not None for p in procs):
                        done = next((i for i in waiting if os.path.exists(_result(tmp, i))), None)
                        if done is None:
                            raise _failure(errs, procs)
                        break
                    if deadline is not None and time.monotonic() > deadline:
                        raise PoolError(f"item {waiting[0]} took more than {item_limit_s:g} s")
                    time.sleep(POLL_S)
                pending.remove(done)
                with open(_result(tmp, done), "rb") as fh:
                    result = pickle.load(fh)
                os.unlink(_result(tmp, done))
                yield done, result
            end = time.monotonic() + EXIT_WAIT_S
            while any(p.exitcode() is None for p in procs) and time.monotonic() < end:
                time.sleep(POLL_S)
        finally:
            for p in procs:
                p.kill()


def _result(folder, i):
    return os.path.join(folder, f"result{i}.pkl")


def _failure(errs, procs) -> PoolError:
    text = ""
    for e in errs:
        if os.path.exists(e):
            with open(e, "rb") as fh:
                text += fh.read().decode(errors="replace")
    lines = text.strip().splitlines()
    if lines:
        return PoolError("a worker failed: " + lines[-1], text)
    codes = [c for c in (p.exitcode() for p in procs) if c]
    if 128 + signal.SIGKILL in codes:
        return PoolError("a worker failed: it was killed (SIGKILL), most often by the system's out-of-memory "
                         "killer: run fewer workers or plan fewer waypoints at once", text)
    return PoolError(f"a worker failed: exit {codes[0] if codes else procs[0].exitcode()}", text)


def work(fn, shared, items, folder, parent, err_path=None) -> None:
    """The body of a worker process: take the next item k nobody has claimed
    (``folder/claim{k}``, created exclusively), compute ``fn(shared, items[k])`` and write it to
    ``folder/result{k}.pkl`` whole; its error output goes to ``err_path`` when given.

    It ends with its parent: SIGTERM and SIGHUP end it (:func:`fieldplan.lifetime.guard`: a
    parent gone without cleaning up, killed hard, leaves it the folder to remove), Ctrl-C is
    the parent's to handle (ignored here), and between items it also looks whether the parent
    is still there.

    Parameters
    ----------
    fn : callable
        The work.
    shared : object
        Its shared input.
    items : sequence
        The items.
    folder : str
        The pool's folder.
    parent : int
        The caller's process id.
    err_path : str, optional
        File for the error output (default: the process's stderr as it is).
    """
    if err_path is not None:
        fd = os.open(err_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        os.dup2(fd, 2)
        os.close(fd)
        sys.stderr = open(2, "w", buffering=1, closefd=False)   # whatever the caller had made of it
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    guard(parent, folder)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, WORKER_SIGNALS)
    for k, item in enumerate(items):
        if not parent_alive(parent):
            os.kill(os.getpid(), signal.SIGTERM)     # the guard's handler cleans up and exits
        try:
            os.close(os.open(os.path.join(folder, f"claim{k}"), os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        except FileExistsError:
            continue                                 # another worker has it
        result = fn(shared, item)
        tmp = os.path.join(folder, f".result{k}.tmp")
        with open(tmp, "wb") as fh:
            pickle.dump(result, fh, protocol=pickle.HIGHEST_PROTOCOL)
        os.replace(tmp, _result(folder, k))


def fork(run: Callable[[], object]) -> int:
    """Fork a child process that runs ``run()`` and exits: 0 when it returns, 1 when it raises
    (its traceback on the child's standard error). The signals that end a worker
    (``WORKER_SIGNALS``) wait in the child until ``run`` installs its handlers and unblocks
    them; the caller's signal mask is as it was. Returns the child's pid.

    Examples
    --------
    >>> pid = fork(lambda: None)
    >>> os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1])
    0
    """
    old = signal.pthread_sigmask(signal.SIG_BLOCK, WORKER_SIGNALS)     # a fork inherits the mask
    try:
        pid = os.fork()
        if pid == 0:
            code = 1
            try:
                run()
                code = 0
            except BaseException:
                traceback.print_exc()
            finally:
                sys.stderr.flush()
                os._exit(code)
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)
    return pid


class _ForkedWorker:
    """A worker forked from this process, running :func:`work`."""

    def __init__(self, fn, shared, items, folder, err_path):
        parent = os.getpid()
        self.pid = fork(lambda: work(fn, shared, items, folder, parent, err_path))
        self._code = None

    def exitcode(self):
        """None while it runs, else its exit code (128 + N when signal N ended it)."""
        if self._code is None:
            pid, status = os.waitpid(self.pid, os.WNOHANG)
            if pid:
                self._code = os.waitstatus_to_exitcode(status)
                if self._code < 0:
                    self._code = 128 - self._code
        return self._code

    def kill(self):
        """End it now (if it runs) and reap it."""
        if self.exitcode() is None:
            os.kill(self.pid, signal.SIGKILL)
            os.waitpid(self.pid, 0)
            self._code = 128 + signal.SIGKILL


class _FreshWorker:
    """A worker in a fresh interpreter (``python -m fieldplan.pool FOLDER PARENT`` under
    :mod:`fieldplan.lifetime`), its error output in ``err_path``."""

    def __init__(self, folder, err_path):
        parent = str(os.getpid())
        with open(err_path, "wb") as err:
            self.proc = subprocess.Popen([sys.executable, "-m", "fieldplan.lifetime", parent, folder,
                                          "fieldplan.pool", folder, parent],
                                         stdout=subprocess.DEVNULL, stderr=err)

    def exitcode(self):
        """None while it runs, else its exit code (128 + N when signal N ended it, as a forked
        worker's)."""
        code = self.proc.poll()
        return 128 - code if code is not None and code < 0 else code

    def kill(self):
        """End it now (if it runs) and reap it."""
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


def _main(argv) -> int:
    folder, parent = argv[0], int(argv[1])
    with open(os.path.join(folder, "in.pkl"), "rb") as fh:
        fn, shared, items = pickle.load(fh)
    work(fn, shared, items, folder, parent)
    return 0


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
