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


def test_a_float_wraps_as_numpy_wraps_it():
    """wrap_mpi_pi's float path (Python's float modulo) against numpy.mod, bit for bit: at the
    ends of the range, at whole periods, signed zeros, tiny and huge angles and random ones."""
    rng = np.random.default_rng(5)
    edge = [0.0, -0.0, math.pi, -math.pi, 3 * math.pi, -3 * math.pi, 2 * math.pi, -2 * math.pi, 1e-300, -1e-300,
            5e-324, 1e16, -1e16, 1e300, math.nextafter(math.pi, 0.0), math.nextafter(-math.pi, 0.0)]
    for x in edge + list(rng.uniform(-1e3, 1e3, 5000)) + list(rng.normal(0.0, 1e-8, 500)):
        want = np.mod(np.add(np.float64(x), math.pi), 2 * math.pi) - math.pi
        got = wrap_mpi_pi(float(x))
        assert type(got) is float and np.float64(got).tobytes() == np.float64(want).tobytes(), x
