"""Progress for a person at a terminal: steps as lines, then a bar with the elapsed time and an
estimate of the time left. Silent unless the stream is a terminal (a log file or a pipe gets
nothing), so a program reading the output never sees it."""

from __future__ import annotations

import sys
import time

#: Width of the bar, characters.
BAR = 28


def clock_text(seconds: float) -> str:
    """A duration for people: ``42 s``, ``3 min 05 s``, ``1 h 02 min``.

    Parameters
    ----------
    seconds : float
        The duration, s (negative or not finite: ``?``).

    Returns
    -------
    str

    Examples
    --------
    >>> clock_text(42.4), clock_text(185), clock_text(3725)
    ('42 s', '3 min 05 s', '1 h 02 min')
    """
    if not (seconds >= 0 and seconds < float("inf")):
        return "?"
    s = int(round(seconds))
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {s % 3600 // 60:02d} min"


class Meter:
    """Steps and a bar on a terminal.

    Parameters
    ----------
    what : str
        What is counted (``legs``, ``candidates``, ``manoeuvres``).
    stream : file, optional
        Where to write (default sys.stderr); nothing is written unless it is a terminal.
    quiet : bool, optional
        Write nothing.
    clock : callable, optional
        Seconds now (default time.monotonic).

    Examples
    --------
    >>> import io
    >>> out = io.StringIO(); out.isatty = lambda: True
    >>> t = iter([0.0, 10.0])
    >>> m = Meter("legs", out, clock=lambda: next(t))
    >>> m(0, 4); m(1, 4); m.text
    '[#######                     ] 1/4 legs, 10 s elapsed, about 30 s left'
    """

    def __init__(self, what: str, stream=None, quiet: bool = False, clock=time.monotonic):
        self.what, self.clock = what, clock
        self.stream = sys.stderr if stream is None else stream
        self.on = not quiet and bool(getattr(self.stream, "isatty", lambda: False)())
        self.t0 = None
        self.text = ""

    def step(self, text: str) -> None:
        """One line: a step before the counting (reading the file, ordering the waypoints)."""
        if self.on:
            self.stream.write(f"{text}\n")
            self.stream.flush()

    def __call__(self, done: int, total: int, last: str = "") -> None:
        """The bar after ``done`` of ``total`` (the clock starts at the first call)."""
        now = self.clock()
        if self.t0 is None:
            self.t0 = now
        elapsed = now - self.t0
        left = elapsed / done * (total - done) if done else float("nan")
        bar = "#" * int(BAR * done / total) if total else ""
        self.text = (f"[{bar:<{BAR}s}] {done}/{total} {self.what}, {clock_text(elapsed)} elapsed"
                     + (f", about {clock_text(left)} left" if 0 < done < total else "")
                     + (f", last {last}" if last else ""))
        if self.on:
            self.stream.write("\r" + self.text + "  ")
            if done == total:
                self.stream.write("\n")
            self.stream.flush()
