"""Dubins paths in closed form against OMPL's DubinsStateSpace and against their geometry."""

import math

import numpy as np
import pytest

from fieldplan.planner.dubins import WORDS, dubins_length, dubins_poses, dubins_word


def _ompl_length(radius, a, b):
    from ompl import base as ob
    space = ob.DubinsStateSpace(radius)
    s, g = space.allocState(), space.allocState()
    s.setXY(float(a[0]), float(a[1]))
    s.setYaw(float(a[2]))
    g.setXY(float(b[0]), float(b[1]))
    g.setYaw(float(b[2]))
    return space.distance(s, g)


def _pairs(rng, n):
    for i in range(n):
        a = np.array([*rng.uniform(-8, 8, 2), rng.uniform(-math.pi, math.pi)])
        b = np.array([*rng.uniform(-8, 8, 2), rng.uniform(-math.pi, math.pi)])
        if i % 5 == 0:                       # close together: the CCC words
            b[:2] = a[:2] + rng.normal(0, 0.4, 2)
        yield a, b


def test_length_is_ompl_s():
    rng = np.random.default_rng(0)
    for radius in (0.6, 1.2, 3.0):
        for a, b in _pairs(rng, 400):
            assert dubins_length(radius, a, b) == pytest.approx(_ompl_length(radius, a, b), abs=1e-9)


def test_sampled_path_joins_the_poses_within_the_turning_radius():
    rng = np.random.default_rng(1)
    words = set()
    for a, b in _pairs(rng, 300):
        r = 1.2
        word, lengths = dubins_word(r, a, b)
        words.add(word)
        p = dubins_poses(r, a, b, 0.05)
        np.testing.assert_allclose(p[0], a, atol=1e-12)
        np.testing.assert_allclose(p[-1, :2], b[:2], atol=1e-9)
        assert abs(math.remainder(p[-1, 2] - b[2], 2 * math.pi)) < 1e-9
        step = np.hypot(*np.diff(p[:, :2], axis=0).T)
        assert step.max() <= 0.05 + 1e-12
        # the robot drives forward along its heading, and turns at most 1/r per metre: between
        # two samples a chord c of an arc of at least radius r, so a turn of at most 2 asin(c / 2r)
        d = np.diff(p[:, :2], axis=0)
        fwd = np.cos(p[:-1, 2]) * d[:, 0] + np.sin(p[:-1, 2]) * d[:, 1]
        assert np.all(fwd >= -1e-12)
        turn = np.abs(np.diff(p[:, 2]))
        assert np.all(turn <= 2 * np.arcsin(np.minimum(step / (2 * r), 1.0)) + 1e-9)
        assert sum(lengths) == pytest.approx(step.sum(), rel=2e-3, abs=1e-9)
    assert words == set(WORDS)                # every word is met


def test_no_motion_when_the_goal_is_the_start():
    p = dubins_poses(1.0, (2.0, 3.0, 0.5), (2.0, 3.0, 0.5), 0.05)
    assert dubins_length(1.0, (2.0, 3.0, 0.5), (2.0, 3.0, 0.5)) == 0.0
    np.testing.assert_allclose(p, [[2.0, 3.0, 0.5]] * len(p))


def test_an_edge_is_checked_as_ompl_checks_it_state_by_state():
    """fieldplan.planner.dubins.motion_clear (and the planner's checker of it, whose queue holds a
    given number of ranges) against OMPL's own motion check on a Dubins space (its validity
    callback called per state): the same verdict and the same number of states checked, on random edges from clear poses across the small example field (most blocked, some 90
    clear)."""
    import warnings
    from ompl import base as ob
    from fieldplan import controller
    from fieldplan import fields
    from fieldplan.planner.dubins import motion_checker, motion_clear
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        f = fields.load_field(fields.example_path("small"))
    robot = controller.RobotParams.default()
    pose_ok = f.clearance(robot).pose_checker()
    edge = f.clearance(robot).bind(motion_clear)
    checker, short = motion_checker(f.clearance(robot)), motion_checker(f.clearance(robot), rows=3)
    minx, miny, maxx, maxy = f.boundary.bounds
    rng = np.random.default_rng(4)
    verdicts = []
    for radius, offset in ((1.0, 0.0), (2.5, math.pi)):
        space = ob.DubinsStateSpace(radius)
        b = ob.RealVectorBounds(2)
        b.setLow(0, minx)
        b.setHigh(0, maxx)
        b.setLow(1, miny)
        b.setHigh(1, maxy)
        space.setBounds(b)
        si = ob.SpaceInformation(space)
        calls = [0]

        def valid(s, offset=offset):
            calls[0] += 1
            return pose_ok(s.getX(), s.getY(), s.getYaw() + offset)
        si.setStateValidityChecker(valid)
        si.setStateValidityCheckingResolution(0.05 / space.getMaximumExtent())
        si.setup()
        step = space.getLongestValidSegmentLength()
        for _ in range(300):
            p0 = np.zeros(3)
            while not pose_ok(p0[0], p0[1], p0[2] + offset):        # OMPL's edges start clear
                p0 = np.array([rng.uniform(minx, maxx), rng.uniform(miny, maxy), rng.uniform(-math.pi, math.pi)])
            p1 = np.array([*(p0[:2] + rng.normal(0.0, 1.5, 2)), rng.uniform(-math.pi, math.pi)])
            a, z = space.allocState(), space.allocState()
            a.setXY(*p0[:2])
            a.setYaw(p0[2])
            z.setXY(*p1[:2])
            z.setYaw(p1[2])
            calls[0] = 0
            ok = si.checkMotion(a, z)
            ends = (a.getX(), a.getY(), a.getYaw()), (z.getX(), z.getY(), z.getYaw()), (radius, step, offset)
            n = edge(*ends)
            assert (n > 0) == ok and abs(n) == calls[0]
            # the planner's checker, with its own queue, and with one too short for most edges
            assert checker(*ends) == n and short(*ends) == n
            verdicts.append(ok)
    assert 0.05 < np.mean(verdicts) < 0.95                     # both kinds, many of each
