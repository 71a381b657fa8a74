"""The smoothing spline against scipy's make_smoothing_spline (another implementation of the
same problem) and its own defining properties; a path's straight ends kept as their lines and
the rest the whole path's fit."""

import numpy as np
import pytest
from scipy.interpolate import make_smoothing_spline

from fieldplan.planner.smoothing import smoothing_spline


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


def _u_turn(radius=4.0, rail_a=60.0, rail_b=50.0, heading=0.7):
    """Poses of a leg: a rail of ``rail_a`` m at 0.1 m steps, a half turn of ``radius`` at 5 cm
    steps, a rail of ``rail_b`` m back, the robot heading along its motion (theta unwrapped)."""
    c, s = np.cos(heading), np.sin(heading)
    ta = np.arange(0.0, rail_a + 1e-9, 0.1)
    a = np.column_stack([ta * c, ta * s, np.full(len(ta), heading)])
    phi = np.linspace(0.0, np.pi, int(np.pi * radius / 0.05) + 1)[1:]
    # the turn to the left about the centre radius to the left of the rail's end
    cx, cy = a[-1, 0] - radius * s, a[-1, 1] + radius * c
    mid = np.column_stack([cx + radius * np.cos(heading - np.pi / 2 + phi),
                           cy + radius * np.sin(heading - np.pi / 2 + phi), heading + phi])
    tb = np.arange(0.1, rail_b + 1e-9, 0.1)
    b = np.column_stack([mid[-1, 0] - tb * c, mid[-1, 1] - tb * s, np.full(len(tb), heading + np.pi)])
    return np.concatenate([a, mid, b])


@pytest.mark.parametrize("lam", [1e-2, 1e-5])
def test_a_paths_straight_ends_are_their_lines_and_the_rest_the_whole_fit(lam):
    """smooth keeps a straight run at each end as its line and fits the part between with
    10 m of each: the path is C2, exactly the runs' lines there, and the smoothing spline of
    the whole path (scipy's make_smoothing_spline on the same sites, spaced alike along the
    runs to the ends) to far below a micrometre everywhere."""
    from fieldplan import controller
    from fieldplan.planner.path import parameter, straight_pieces
    from fieldplan.planner.smoothing import STRAIGHT_MARGIN_M, smooth
    robot = controller.RobotParams.default()
    poses = _u_turn()
    path = smooth(poses, robot, lam)
    x = path.spline.x
    assert straight_pieces(path) == [0, len(x) - 2]
    s = parameter(poses, robot.rho_m)
    # each line ends on the run's last pose at least the margin from the turn (0.1 m apart)
    assert 60.0 - STRAIGHT_MARGIN_M - 0.1 - 1e-9 < x[1] <= 60.0 - STRAIGHT_MARGIN_M + 1e-9
    assert 50.0 - STRAIGHT_MARGIN_M - 0.1 - 1e-9 < x[-1] - x[-2] <= 50.0 - STRAIGHT_MARGIN_M + 1e-9
    # the rails' own poses, where the lines are kept
    on_a, on_b = s < x[1], s > x[-2]
    assert np.abs(path(s[on_a], 0) - poses[on_a]).max() < 1e-12
    assert np.abs(path(s[on_b], 0) - poses[on_b]).max() < 1e-11
    for join in (x[1], x[-2]):                       # C2 across the joins of line and fit
        for order in (0, 1, 2):
            left, right = path(np.array([join - 1e-10]), order), path(np.array([join]), order)
            assert np.abs(left - right).max() < 1e-8
    # the whole path's smoothing spline on the fit's sites, continued along the runs at its spacing
    mid = x[1:-1]
    h = mid[1] - mid[0]
    before = mid[0] - h * np.arange(int(mid[0] / h), 0, -1)
    after = mid[-1] + h * np.arange(1, int((path.length_m - mid[-1]) / h) + 1)
    sites = np.concatenate([[0.0], before[before > 1e-6], mid, after[after < path.length_m - 1e-6], [path.length_m]])
    y = np.column_stack([np.interp(sites, s, poses[:, k]) for k in range(3)])
    w = np.ones(len(sites))
    w[:3] = w[-3:] = 1e4
    grid = np.linspace(0.0, path.length_m, 20001)
    for order, tol in ((0, 1e-9), (1, 1e-9), (2, 1e-7)):
        ref = np.stack([make_smoothing_spline(sites, y[:, k], w=w, lam=lam).derivative(order)(grid) if order else
                        make_smoothing_spline(sites, y[:, k], w=w, lam=lam)(grid) for k in range(3)], -1)
        assert np.abs(path(grid, order) - ref).max() < tol
