"""A path's pickle and its outline against the path itself."""

import numpy as np
import shapely

from fieldplan.planner.path import fine_grid, outline


def test_a_pickled_path_evaluates_as_the_original():
    """A SmoothPath travels between processes without its derivatives (made again on loading):
    values and both derivatives after a round trip are the original's, bit for bit, and the
    pickle holds one spline, not three."""
    import pickle
    from fieldplan import controller
    from fieldplan.planner.smoothing import smooth
    robot = controller.RobotParams.default()
    u = np.linspace(0.0, 3.0, 300)
    path = smooth(np.column_stack([10 * u, np.sin(u), 0.3 * u]), robot, 1e-4)
    back = pickle.loads(pickle.dumps(path))
    s = np.linspace(0.0, path.length_m, 1001)
    for order in range(3):
        np.testing.assert_array_equal(back(s, order), path(s, order))
    assert back.length_m == path.length_m
    from fieldplan.planner.smoothing import FIT_STEP_M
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
