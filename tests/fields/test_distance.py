"""fieldplan.fields.distance: the exact Euclidean distance transform against a brute-force
search of every False cell, and against scipy.ndimage's own transform (an independent
implementation) on grids of the free-ground raster's kind and size; the signed distance
against the same formula evaluated on scipy's transforms."""

import numpy as np
import pytest
from scipy import ndimage

from fieldplan import FieldplanError
from fieldplan.fields.distance import distance_to_false, signed_distance


def _brute_force(mask):
    """The distance from each cell to the nearest False one, by trying every False cell."""
    zi, zj = np.nonzero(~mask)
    if not len(zi):
        return np.full(mask.shape, np.inf)
    ii, jj = np.indices(mask.shape)
    d2 = (ii[..., None] - zi) ** 2 + (jj[..., None] - zj) ** 2
    return np.sqrt(d2.min(axis=-1).astype(np.float64))


def test_the_distances_are_those_of_a_search_of_every_false_cell():
    rng = np.random.default_rng(11)
    for _ in range(300):
        h, w = rng.integers(1, 25, 2)
        mask = rng.random((h, w)) < rng.choice([0.2, 0.7, 0.95, 0.995])
        assert np.array_equal(distance_to_false(mask), _brute_force(mask)), (h, w)


def test_the_distances_are_scipy_s_to_the_bit_on_field_sized_grids():
    """Large blobs and thin gaps (a field's free ground, obstacles, a boundary strip), and
    noise where the envelope of parabolas changes at every cell."""
    rng = np.random.default_rng(5)
    h, w = 700, 900
    ii, jj = np.indices((h, w))
    field = (ii > 20) & (ii < 680) & (jj > 15) & (jj < 880)
    for ci, cj, r in rng.uniform([50, 50, 5], [650, 850, 60], (12, 3)):
        field &= (ii - ci) ** 2 + (jj - cj) ** 2 > r * r
    field[:, 400:402] = False                               # a ditch across
    noise = rng.random((h, w)) < 0.999
    for mask in (field, ~field, noise, field & noise):
        assert np.array_equal(distance_to_false(mask), ndimage.distance_transform_edt(mask))


def _field_mask(h=700, w=900, seed=5):
    rng = np.random.default_rng(seed)
    ii, jj = np.indices((h, w))
    field = (ii > 20) & (ii < h - 20) & (jj > 15) & (jj < w - 20)
    for ci, cj, r in rng.uniform([50, 50, 5], [h - 50, w - 50, 60], (12, 3)):
        field &= (ii - ci) ** 2 + (jj - cj) ** 2 > r * r
    field[:, w // 2:w // 2 + 2] = False
    return field


def test_the_signed_distance_is_the_formula_on_scipy_s_transforms_to_the_bit():
    """d * s - s / 2 inside, its negative outside, rounded once to float32: the free-ground
    raster's values, for grid spacings of the kind a field gets."""
    rng = np.random.default_rng(8)
    field = _field_mask()
    for mask in (field, ~field, field & (rng.random(field.shape) < 0.999)):
        for spacing in (0.05, 0.0731, 0.1):
            inside = ndimage.distance_transform_edt(mask) * spacing
            outside = ndimage.distance_transform_edt(~mask) * spacing
            want = np.where(mask, inside - 0.5 * spacing, -(outside - 0.5 * spacing)).astype(np.float32)
            got = signed_distance(mask, spacing)
            assert got.dtype == np.float32 and np.array_equal(got.view(np.int32), want.view(np.int32))


def test_the_signed_distance_at_the_edges_of_the_input():
    assert signed_distance([[True, False, False, False]], 2.0).tolist() == [[1.0, -1.0, -3.0, -5.0]]
    assert np.isposinf(signed_distance(np.ones((3, 4), bool), 0.1)).all()     # nothing outside
    assert np.isneginf(signed_distance(np.zeros((3, 4), bool), 0.1)).all()    # nothing inside
    assert signed_distance(np.ones((0, 4), bool), 0.1).shape == (0, 4)
    with pytest.raises(FieldplanError, match="2-D"):
        signed_distance(np.ones(4, bool), 0.1)


def test_edges_of_the_input():
    assert distance_to_false(np.zeros((3, 4), bool)).tolist() == [[0.0] * 4] * 3
    assert np.isinf(distance_to_false(np.ones((3, 4), bool))).all()           # no False cell
    column = np.ones((5, 3), bool)
    column[4, 0] = False                                   # columns 1 and 2 have no False cell
    assert np.array_equal(distance_to_false(column), _brute_force(column))
    assert distance_to_false(np.ones((1, 5), bool) & (np.arange(5) != 2)).tolist() == [[2.0, 1.0, 0.0, 1.0, 2.0]]
    assert distance_to_false(np.ones((0, 4), bool)).shape == (0, 4)
    with pytest.raises(FieldplanError, match="2-D"):
        distance_to_false(np.ones(4, bool))
