"""fieldplan.planner.assembly against numpy's own functions: the poses and signatures of the
compiled pass are the bits that numpy.concatenate/unwrap/cumsum/hypot/linspace/interp give."""

import numpy as np
import pytest

from fieldplan.planner.assembly import SIGNATURE_POSES, assemble, signature, unwrap


def numpy_assemble(a, m, b):
    p = np.concatenate([a, m, b[::-1]])
    keep = np.r_[True, np.any(np.abs(np.diff(p, axis=0)) > 1e-9, axis=1)]
    p = p[keep]
    p[:, 2] = np.unwrap(p[:, 2])
    return p


def numpy_signature(poses):
    d = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(poses[:, :2], axis=0).T))])
    f = np.linspace(0.0, d[-1], SIGNATURE_POSES)
    return np.column_stack([np.interp(f, d, poses[:, k]) for k in range(3)])


def random_part(rng, n):
    """A pose path with steps of every scale, repeated poses and turns on the spot."""
    scale = rng.choice([1e-10, 0.05, 1.0, 4.0], size=(n, 3))
    p = np.cumsum(rng.normal(size=(n, 3)) * scale, axis=0)
    if n and rng.random() < 0.3:
        p[rng.integers(0, n, n // 3)] = p[0]
    if n and rng.random() < 0.3:
        p[:, :2] = np.round(p[:, :2])                 # positions repeat while the heading turns
    return p


def test_assembled_poses_and_signatures_are_numpys_to_the_bit():
    rng = np.random.default_rng(7)
    checked = 0
    for _ in range(2000):
        parts = [random_part(rng, int(n)) for n in rng.integers(0, 150, 3)]
        if sum(len(p) for p in parts) == 0:
            continue
        mine, ref = assemble(*parts), numpy_assemble(*parts)
        assert mine.shape == ref.shape
        assert np.array_equal(mine, ref)
        assert np.array_equal(signature(mine), numpy_signature(mine))
        checked += 1
    assert checked > 1900


def test_a_leg_of_rails_and_a_headland_turn():
    # rail A out of a gap heading east, a half turn over the headland (its heading given
    # wrapped, jumping at +-pi), rail B back into the next gap, driven inwards
    s = np.arange(0, 31) * 0.1
    rail_a = np.c_[s, np.zeros_like(s), np.zeros_like(s)]
    t = np.linspace(0.0, np.pi, 200)
    turn = np.c_[3.0 + 0.75 * np.sin(t), 0.75 - 0.75 * np.cos(t), np.angle(np.exp(1j * t))]
    rail_b = np.c_[s, np.full_like(s, 1.5), np.full_like(s, np.pi)]
    poses = assemble(rail_a, turn, rail_b)
    assert np.array_equal(poses, numpy_assemble(rail_a, turn, rail_b))
    # the joins' repeated poses dropped: 31 + 200 + 31 - 2; the heading continuous up to pi
    assert len(poses) == 260
    assert np.max(np.abs(np.diff(poses[:, 2]))) < 0.02
    assert poses[-1, 2] == pytest.approx(np.pi)
    sig = signature(poses)
    assert np.array_equal(sig, numpy_signature(poses))
    # the signature's first and last poses are the path's ends; its points are equally spaced
    # along the path (3 + 3 m of rails and 199 chords of a half circle of radius 0.75 m)
    assert np.array_equal(sig[0], poses[0]) and np.array_equal(sig[-1], poses[-1])
    length = 6.0 + 199 * 2 * 0.75 * np.sin(np.pi / 398)
    assert np.hypot(*(sig[1, :2] - sig[0, :2])) == pytest.approx(length / 63, rel=1e-9)


def test_unwrap_is_numpys_including_jumps_of_exactly_pi():
    rng = np.random.default_rng(3)
    for _ in range(1000):
        n = int(rng.integers(0, 200))
        a = np.cumsum(rng.normal(size=n) * rng.choice([0.1, 2.0, 5.0, 10.0]))
        if n and rng.random() < 0.3:
            a[rng.integers(0, n, n // 4)] += np.pi * rng.choice([-1.0, 1.0])
        assert np.array_equal(unwrap(a), np.unwrap(a))
    exact = np.array([0.0, np.pi, 0.0, -np.pi, 2 * np.pi, 0.0, 3 * np.pi])
    assert np.array_equal(unwrap(exact), np.unwrap(exact))


def test_edge_cases():
    none = np.zeros((0, 3))
    assert assemble(none, none, none).shape == (0, 3)
    one = np.array([[1.0, 2.0, 7.0]])
    assert np.array_equal(assemble(one, one, one), one)         # a pose repeated is one pose
    assert np.array_equal(signature(one), np.repeat(one, SIGNATURE_POSES, axis=0))
    with pytest.raises(ValueError, match="at least one pose"):
        signature(none)
    assert unwrap([]).shape == (0,)
