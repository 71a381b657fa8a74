"""fieldplan.planner.timing's row reductions against numpy's own, NaN and infinities included."""

import numpy as np

from fieldplan.planner import timing


def test_row_reductions_are_numpys():
    rng = np.random.default_rng(5)
    for shape in [(0, 4), (1, 4), (257, 4), (1000, 6), (50, 1)]:
        a = rng.normal(size=shape)
        a[rng.random(shape) < 0.05] = np.nan
        a[rng.random(shape) < 0.05] = np.inf
        a[rng.random(shape) < 0.05] = -np.inf
        assert np.array_equal(timing._row_min(a), a.min(axis=1), equal_nan=True)
        assert np.array_equal(timing._row_max(a), a.max(axis=1), equal_nan=True)
