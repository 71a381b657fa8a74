"""What the tests of processes share: waiting for a condition, a bounded time; a command's
standard error on a terminal."""

import os
import pty
import subprocess
import time


def wait_for(cond, timeout: float, every: float = 0.02) -> bool:
    """Whether ``cond()`` became true within ``timeout`` seconds (asked every ``every``)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(every)
    return False


def on_a_terminal(cmd, timeout: float, **popen) -> tuple:
    """(exit code, text) of ``cmd`` run with its standard error on a terminal (a pty) and its
    output thrown away: what it shows a user at a terminal."""
    master, slave = pty.openpty()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=slave, **popen)
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 4096)
        except OSError:                              # the terminal closed with the process
            break
        if not data:
            break
        chunks.append(data)
    os.close(master)
    return proc.wait(timeout=timeout), b"".join(chunks).decode()
