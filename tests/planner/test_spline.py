"""The paths' piecewise polynomials against scipy.interpolate.PPoly (another implementation of
the same evaluation): the same numbers to the last bit, derivatives included, wherever they
are asked for."""

import numpy as np
import pytest
from fieldplan.planner.spline import Spline
from scipy.interpolate import PPoly

from fieldplan.errors import FieldplanError


def _same(a, b):
    return np.array_equal(a, b, equal_nan=True) and np.array_equal(np.signbit(a), np.signbit(b))


@pytest.mark.parametrize("values", [(), (3,), (2,)])
def test_a_spline_is_scipys_ppoly_to_the_last_bit(values):
    """Random pieces over uneven breakpoints, asked at random points (unsorted), at every
    breakpoint, at both ends, beyond them (extrapolated from the end pieces), at +-inf, nan and
    -0.0, for the value and three derivatives."""
    rng = np.random.default_rng(len(values))
    for _ in range(60):
        n = int(rng.integers(1, 80))
        x = np.cumsum(rng.uniform(0.01, 2.0, n + 1)) - rng.uniform(0.0, 5.0)
        c = rng.normal(0.0, 10.0, (int(rng.integers(1, 6)), n) + values) * 10.0 ** rng.integers(-3, 4)
        ours, theirs = Spline(c, x), PPoly(c, x)
        s = np.concatenate([rng.uniform(x[0] - 2, x[-1] + 2, 400), x, [np.nan, -np.inf, np.inf, -0.0, 0.0]])
        for order in range(4):
            a = ours.derivative(order) if order else ours
            b = theirs.derivative(order) if order else theirs
            assert _same(a(s), b(s)), (order, c.shape)
            assert a(s[3]).shape == b(s[3]).shape == values            # one point: one value
            assert a(s.reshape(-1, 1)).shape == b(s.reshape(-1, 1)).shape


def test_a_smoothed_path_is_the_same_path_through_either():
    """A path as the planner smooths it (5 cm pieces): its pose and both derivatives on a 1 cm
    grid are scipy's to the bit."""
    from fieldplan.planner.smoothing import smooth

    from fieldplan import controller
    u = np.linspace(0.0, 3.0, 400)
    path = smooth(np.column_stack([20 * u, 3 * np.sin(u), 0.5 * u]), controller.RobotParams.default(), 1e-4)
    ref = PPoly(path.spline.c, path.spline.x)
    s = np.arange(0.0, path.length_m, 0.01)
    for order in range(3):
        assert _same(path(s, order), (ref.derivative(order) if order else ref)(s))


@pytest.mark.parametrize("c,x", [(np.zeros((4, 3, 2)), np.arange(3.0)),            # n + 1 breakpoints
                                 (np.zeros((4, 2)), np.array([0.0, 2.0, 1.0])),    # decreasing
                                 (np.zeros(4), np.array([0.0, 1.0]))])             # no pieces
def test_a_spline_refuses_what_is_not_one(c, x):
    with pytest.raises(FieldplanError, match="spline"):
        Spline(c, x)
    assert issubclass(FieldplanError, ValueError)
