"""What the tests of processes share: waiting for a condition, a bounded time."""

import time


def wait_for(cond, timeout: float, every: float = 0.02) -> bool:
    """Whether ``cond()`` became true within ``timeout`` seconds (asked every ``every``)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(every)
    return False
