"""Processes that end with the one that started them.

A worker process (candidate sampling, Monte Carlo evaluation) must not outlive the command
that started it, however that command ends: Ctrl-C, SIGTERM or SIGHUP (handled by the caller,
which stops its workers), or a hard kill that leaves no chance to clean up. For the last case a
worker asks the kernel for a signal when its parent dies (Linux ``PR_SET_PDEATHSIG``) and also
checks :func:`parent_alive` where it can, so it notices either way.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal

_PR_SET_PDEATHSIG = 1


def die_with_parent(signum: int = signal.SIGTERM) -> int:
    """Ask for ``signum`` when the parent process dies; returns the parent's pid now (for
    :func:`parent_alive`; a parent that may have died before this call is better named by the
    pid it gave the child). Where the kernel has no such request, only the polling remains."""
    parent = os.getppid()
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, int(signum), 0, 0, 0)
    except (OSError, AttributeError):
        pass
    return parent


def parent_alive(parent: int) -> bool:
    """Whether the process that started this one is still its parent."""
    return os.getppid() == parent
