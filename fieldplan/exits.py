"""How a fieldplan command ends: SIGTERM and SIGHUP unwind like Ctrl-C (so every worker and
temporary folder ends), and whatever stops the command is one exit code with one line on
stderr: 0-1 the command's own, 2 bad input, usage or out of memory, 3 an internal error,
128 + N stopped by signal N (the exit codes of :mod:`fieldplan.cli`).
"""

from __future__ import annotations

import signal
import sys
from typing import Callable

from .errors import FieldplanError


class Stopped(KeyboardInterrupt):
    """SIGTERM or SIGHUP: unwinds like Ctrl-C, so every worker and temporary folder ends."""

    def __init__(self, signum):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def on_signal(signum, frame):
    """The handler of SIGTERM and SIGHUP while a command runs: raises :class:`Stopped`."""
    raise Stopped(signum)


def interrupted(exc: KeyboardInterrupt) -> int:
    """The end of a command that Ctrl-C (or :class:`Stopped`'s signal) stopped: its line on
    stderr and its exit code, 128 + the signal's number.

    Examples
    --------
    >>> interrupted(Stopped(signal.SIGTERM))   # and on stderr: fieldplan: interrupted (SIGTERM); ...
    143
    """
    signum = getattr(exc, "signum", signal.SIGINT)
    print(f"fieldplan: interrupted ({signal.Signals(signum).name}); nothing half-written was left",
          file=sys.stderr)
    return 128 + signum


def run(command: Callable[[], int], name: str, verbose: bool = False) -> int:
    """Run ``command()`` (the command ``name``) with SIGTERM and SIGHUP raising :class:`Stopped`,
    and its end as an exit code: its own return value, or one line on stderr for what stopped
    it (``verbose``: bad input and internal errors raised again, for their traceback, an
    internal error's ``details`` printed first).

    Examples
    --------
    >>> run(lambda: 0, "nothing")
    0
    >>> def bad():
    ...     raise FieldplanError("no field named 'north'")
    >>> run(bad, "plan")          # and on stderr: fieldplan: error: no field named 'north'
    2
    """
    for signum in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(signum, on_signal)
    try:
        return command()
    except KeyboardInterrupt as exc:
        return interrupted(exc)
    except (FieldplanError, OSError) as exc:             # bad input: one line, exit 2
        if verbose:
            raise
        print(f"fieldplan: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except MemoryError:                                # too large for this machine: one line, exit 2
        print(f"fieldplan: error: out of memory in '{name}': plan fewer waypoints at once (a part of "
              "the field, or a coarser --waypoints), or on a machine with more memory", file=sys.stderr)
        return 2
    except Exception as exc:                           # a failure of fieldplan itself
        if verbose:
            details = getattr(exc, "details", "")
            if details:
                print(details, file=sys.stderr, end="" if details.endswith("\n") else "\n")
            raise
        print(f"fieldplan: internal error: {type(exc).__name__}: {' '.join(str(exc).split())} "
              "(run with -v for the traceback)", file=sys.stderr)
        return 3
