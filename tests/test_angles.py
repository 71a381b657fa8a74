"""The project's angle wraps: each lands in its range, differs from its input by a whole
number of periods, and treats the ends of the range as its name says."""

import math

import numpy as np
import pytest

from fieldplan.angles import wrap_mpi2_pi2_upper, wrap_mpi_pi, wrap_mpi_pi_upper

CASES = [(wrap_mpi_pi, 2 * math.pi, -math.pi, math.pi, True),          # [-pi, pi)
         (wrap_mpi_pi_upper, 2 * math.pi, -math.pi, math.pi, False),   # (-pi, pi]
         (wrap_mpi2_pi2_upper, math.pi, -math.pi / 2, math.pi / 2, False)]   # (-pi/2, pi/2]


@pytest.mark.parametrize("fn,period,lo,hi,low_closed", CASES, ids=lambda c: getattr(c, "__name__", ""))
def test_range_and_whole_periods(fn, period, lo, hi, low_closed):
    a = np.random.default_rng(0).uniform(-50.0, 50.0, 20001)
    r = fn(a)
    assert np.all(r >= lo) and np.all(r <= hi)
    assert np.all(r > lo) if not low_closed else np.all(r < hi)
    k = (a - r) / period
    np.testing.assert_allclose(k, np.round(k), atol=1e-12)
    # scalars give the same as arrays, as floats
    for x in a[:200]:
        y = fn(float(x))
        assert isinstance(y, float) and y == fn(np.array([x]))[0]


@pytest.mark.parametrize("fn,period,lo,hi,low_closed", CASES, ids=lambda c: getattr(c, "__name__", ""))
def test_ends_of_the_range(fn, period, lo, hi, low_closed):
    kept, moved = (lo, hi) if low_closed else (hi, lo)
    assert fn(kept) == kept and fn(moved) == kept
    assert fn(kept + 3 * period) == pytest.approx(kept, abs=1e-12)
    assert fn(0.0) == 0.0
