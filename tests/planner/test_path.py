"""The smoothing spline against scipy's make_smoothing_spline (another implementation of the
same problem) and its own defining properties; a path's outline against the path."""

import numpy as np
import pytest
import shapely
from scipy.interpolate import make_smoothing_spline

from fieldplan.planner.path import fine_grid, outline, smoothing_spline


@pytest.mark.parametrize("n,lam", [(8, 1e-2), (57, 1e-5), (800, 1e-2), (800, 1e-4)])
def test_smoothing_spline_equals_scipys(n, lam):
    rng = np.random.default_rng(n)
    x = np.cumsum(rng.uniform(0.02, 0.08, n))                      # uneven knots too
    y = np.cumsum(rng.normal(size=(n, 3)), axis=0)
    w = rng.uniform(0.5, 2.0, n)
    w[:3] = w[-3:] = 1e4
    pp = smoothing_spline(x, y, w, lam)
    xs = np.linspace(x[0], x[-1], 2001)
    for order in (0, 1, 2):
        got = pp.derivative(order)(xs) if order else pp(xs)
        ref = np.stack([make_smoothing_spline(x, y[:, k], w=w, lam=lam).derivative(order)(xs)
                        for k in range(3)], -1)
        assert np.abs(got - ref).max() <= 1e-9 * (1 + np.abs(ref).max())


def test_smoothing_spline_is_natural_and_c2():
    rng = np.random.default_rng(1)
    x = np.linspace(0, 5, 40)
    pp = smoothing_spline(x, rng.normal(size=(40, 2)), np.ones(40), 1e-3)
    d2 = pp.derivative(2)
    assert np.abs(d2(x[[0, -1]])).max() < 1e-9                     # natural ends
    inner = x[1:-1]
    for order in (0, 1, 2):                                        # continuous across knots
        f = pp.derivative(order) if order else pp
        assert np.abs(f(inner - 1e-9) - f(inner + 1e-9)).max() < 1e-5     # jumps would be O(1)
    # lam -> 0 interpolates, lam -> inf is the weighted least-squares line
    y = rng.normal(size=40)
    assert np.abs(smoothing_spline(x, y, np.ones(40), 1e-12)(x) - y).max() < 1e-6
    line = np.polyfit(x, y, 1)
    assert np.abs(smoothing_spline(x, y, np.ones(40), 1e9)(x) - np.polyval(line, x)).max() < 1e-5


def test_a_pickled_path_evaluates_as_the_original():
    """A SmoothPath travels between processes without its derivatives (made again on loading):
    values and both derivatives after a round trip are the original's, bit for bit, and the
    pickle holds one spline, not three."""
    import pickle
    from fieldplan import controller
    from fieldplan.planner.path import smooth
    robot = controller.RobotParams.default()
    u = np.linspace(0.0, 3.0, 300)
    path = smooth(np.column_stack([10 * u, np.sin(u), 0.3 * u]), robot, 1e-4)
    back = pickle.loads(pickle.dumps(path))
    s = np.linspace(0.0, path.length_m, 1001)
    for order in range(3):
        np.testing.assert_array_equal(back(s, order), path(s, order))
    assert back.length_m == path.length_m
    from fieldplan.planner.path import FIT_STEP_M
    knots = max(8, int(np.ceil(path.length_m / FIT_STEP_M)) + 1)
    one_spline = (knots - 1) * 4 * 3 * 8 + knots * 8           # cubic coefficients of x, y, theta; knots
    assert len(pickle.dumps(path)) < 1.1 * one_spline


def test_an_outline_is_the_path_to_a_millimetre_with_its_straight_runs_as_their_ends(small_plan):
    paths = [c.in_full().path for leg in small_plan.legs for c in leg.candidates if c.smoothed]
    assert len(paths) > 5
    kept = total = 0
    for path in paths:
        xy = outline(path)
        every = path(fine_grid(path.length_m, 0.25), 0)[:, :2]
        # every sample within 1 mm of the outline, whose points are samples, ends included
        gap = shapely.distance(shapely.points(every), shapely.LineString(xy))
        assert gap.max() <= 1e-3 + 1e-12
        assert np.array_equal(xy[[0, -1]], every[[0, -1]])
        assert all(np.any(np.all(every == p, axis=1)) for p in xy)
        kept, total = kept + len(xy), total + len(every)
    assert kept < total / 3          # the small field's legs run mostly along their crop gaps
