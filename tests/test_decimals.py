"""The compiled writer of fixed-decimal tables (fieldplan.decimals) against Python's own
``format(v, ".Nf")``: the digits it is sure of are Python's, and a whole table written by it is
the table written cell by cell (fieldplan.outputs.Column.cells)."""

import numpy as np
import pytest

from fieldplan.decimals import nearest_scaled
from fieldplan.outputs import COMPILED_CELLS, Column, csv_text


def _awkward(rng, n):
    """Numbers of every size, with exact ties and halves of binary fractions among them."""
    mag = 10.0 ** rng.uniform(-12, 17, n)
    v = rng.choice([-1.0, 1.0], n) * mag * rng.uniform(0.5, 1.0, n)
    k = rng.integers(-10**6, 10**6, n)
    d = rng.integers(0, 10, n)
    ties = (k + 0.5) / 10.0 ** d                       # decimal ties (binary near-ties)
    binary = k / 2.0 ** rng.integers(0, 12, n)         # exact binary fractions: exact ties too
    special = np.array([0.0, -0.0, 0.5, -0.5, 1.5, 2.5, 0.125, 2.675, 1e-300, -1e-300, np.nan, np.inf,
                        -np.inf, 2.0 ** 52, 2.0 ** 53 + 2, 1e300, -4e16])
    return np.concatenate([v, ties, binary, special])


@pytest.mark.parametrize("decimals", [0, 1, 2, 3, 4, 6, 9, 12, 15])
def test_the_digits_it_is_sure_of_are_pythons(decimals):
    v = _awkward(np.random.default_rng(decimals), 20_000)
    ints, sure = nearest_scaled(v, decimals)
    fmt = f".{decimals}f"
    truth = [int(format(x, fmt).replace(".", "")) for x in v[sure].tolist()]
    assert ints[sure].tolist() == truth
    # unsure only where it must be: not finite, too large, or within an ulp of a half
    assert not sure[~np.isfinite(v)].any()
    with np.errstate(over="ignore", invalid="ignore"):
        q = v * 10.0 ** decimals
        clear = np.isfinite(q) & (np.abs(q) < 2.0 ** 52) & \
            (np.abs(np.abs(q - np.trunc(q)) - 0.5) > 4 * np.spacing(np.abs(q)))
    assert sure[clear].all() and clear.sum() > 10_000


def test_a_large_table_is_the_table_written_cell_by_cell():
    rng = np.random.default_rng(7)
    rows = 3000
    words = {1: "forward", -1: "reverse", 0: "rest"}
    columns = [Column("t_s", ".3f"), Column("leg", "d"), Column("x_m", ".3f"), Column("lon_deg", ".9f"),
               Column("theta_rad", ".6f"), Column("v_m_s", ".4f"), Column("direction", "d", words),
               Column("kappa", ".4f"), Column("icr_distance_m", ".3f"), Column("whole", ".0f")]
    table = np.column_stack([
        np.arange(rows) * 0.1, rng.integers(0, 20, rows), rng.uniform(-5e5, 5e5, rows),
        rng.uniform(-180, 180, rows), rng.uniform(-np.pi, np.pi, rows),
        rng.choice([-1e-5, 0.0, -0.0, 0.00005, 1.23445], rows) * rng.choice([1.0, -1.0], rows),
        rng.choice([1.0, -1.0, 0.0], rows), rng.choice([np.nan, 3.5, 1e9], rows) * rng.uniform(0, 1, rows),
        rng.choice([np.inf, 1e16, 4.4e16, 12.5, np.nan], rows), _awkward(rng, rows)[:rows]])
    table[::7, 1] = -3.7                                # int(v) truncates towards zero
    assert table.size >= COMPILED_CELLS
    by_cell = [",".join(c.name for c in columns)] + \
        [",".join(row) for row in zip(*(c.cells(table[:, j]) for j, c in enumerate(columns)))]
    assert csv_text(columns, table) == "\n".join(by_cell) + "\n"
    assert csv_text(columns, table, header=False) == "\n".join(by_cell[1:]) + "\n"


def test_a_code_without_a_word_is_refused_as_cell_by_cell():
    columns = [Column("t_s", ".3f"), Column("direction", "d", {1: "forward"})]
    table = np.column_stack([np.arange(COMPILED_CELLS), np.full(COMPILED_CELLS, 2.0)])
    with pytest.raises(KeyError):
        csv_text(columns, table)
