"""Processes that end with the one that started them.

A worker process (candidate sampling, Monte Carlo evaluation) must not outlive the command
that started it, however that command ends: Ctrl-C, SIGTERM or SIGHUP (handled by the caller,
which stops its workers), or a hard kill that leaves no chance to clean up. For the last case a
worker asks the kernel for a signal of its own when its parent dies (Linux
``PR_SET_PDEATHSIG`` with :data:`PARENT_DEATH_SIGNAL`: it then knows the parent is gone,
however long the dying process takes to be reaped) and also checks :func:`parent_alive` where
it can, so it notices either way.

``python -m fieldplan.lifetime PARENT_PID FOLDER MODULE [ARGS...]`` runs MODULE as a worker
guarded from its first moment, before MODULE's own (heavy) imports: on SIGTERM or SIGHUP, or
when PARENT_PID is found gone, it removes FOLDER if the parent is no longer there to do it, and
exits with 128 + the signal number.
"""

from __future__ import annotations

import ctypes
import os
import runpy
import shutil
import signal
import sys
import time

_PR_SET_PDEATHSIG = 1
#: How long (s) a signalled worker waits to see its parent gone before it leaves the cleanup to
#: it: the kernel signals when the parent's *thread* ends, and a process being killed may still
#: have other threads then (the worker is handed to one of them, so the parent looks alive).
PARENT_GONE_WAIT_S = 0.5
#: The signal the kernel sends when the parent dies: one nobody else sends a worker, so that its
#: handler need not guess whether the parent is gone (SIGTERM may also come from a terminal or a
#: service manager while the parent is alive and cleaning up). The parent's thread that forked
#: the worker has ended: what it would have removed is the worker's to remove.
PARENT_DEATH_SIGNAL = signal.SIGUSR2


def die_with_parent(signum: int = PARENT_DEATH_SIGNAL) -> int:
    """Ask for ``signum`` when the parent process dies; returns the parent's pid now (for
    :func:`parent_alive`; a parent that may have died before this call is better named by the
    pid it gave the child). Where the kernel has no such request, only the polling remains."""
    parent = os.getppid()
    try:
        libc = ctypes.CDLL(None, use_errno=True)          # the process's own libc, no lookup
        libc.prctl(_PR_SET_PDEATHSIG, int(signum), 0, 0, 0)
    except (OSError, AttributeError):
        pass
    return parent


def parent_alive(parent: int) -> bool:
    """Whether the process that started this one is still its parent."""
    return os.getppid() == parent


def guard(parent: int, folder: str) -> None:
    """Make this process end with ``parent``: SIGTERM and SIGHUP exit it (removing ``folder``
    when the parent is gone), the kernel sends :data:`PARENT_DEATH_SIGNAL` when the parent dies
    (``folder`` removed, exit), and a parent already gone ends it now. The handlers are
    installed before the request, so that a parent dying in between still finds them."""

    def on_term(signum, frame):
        deadline = time.monotonic() + PARENT_GONE_WAIT_S
        while parent_alive(parent) and time.monotonic() < deadline:
            time.sleep(0.005)
        if not parent_alive(parent):                     # nobody left to clean up
            shutil.rmtree(folder, ignore_errors=True)
        os._exit(128 + signum)

    def on_parent_death(signum, frame):
        # a process killed hard may look alive for a while (its other threads end, the
        # machine is busy): the kernel's signal says its forking thread is gone either way
        shutil.rmtree(folder, ignore_errors=True)
        os._exit(128 + signum)

    signal.signal(signal.SIGTERM, on_term)
    signal.signal(signal.SIGHUP, on_term)
    signal.signal(PARENT_DEATH_SIGNAL, on_parent_death)
    die_with_parent(PARENT_DEATH_SIGNAL)
    if not parent_alive(parent):                         # it died before the request
        on_parent_death(PARENT_DEATH_SIGNAL, None)


def main(argv) -> None:
    parent, folder, module, args = int(argv[0]), argv[1], argv[2], argv[3:]
    guard(parent, folder)
    sys.argv = [module, *args]
    runpy.run_module(module, run_name="__main__", alter_sys=True)


if __name__ == "__main__":
    main(sys.argv[1:])
