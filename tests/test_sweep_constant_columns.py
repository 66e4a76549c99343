"""Columns that hold one value over a block: broadcast (stride 0), checked once, same answers.

A sweep block's defaults, scalars and grid axes slower than the block are the value
broadcast over the rows (:func:`footqp.sweep.columns.one_value` tells them without
reading them); one support row for a whole batch is checked once and broadcast by
``solve_many``; a chunk with one heel height computes one row of ray angles and moment
arms.  Each shortcut must give the same numbers, bit for bit, as the row-by-row path,
and the same errors naming the same rows.
"""

from __future__ import annotations

import numpy as np
import pytest

import footqp
from footqp.batch import solve_many
from footqp.errors import LoadCaseError
from footqp.sweep import grid_table, run_sweep
from footqp.sweep.blocks import Source, solve_block
from footqp.sweep.columns import FLOOR_OFFSET_COLUMNS, one_value

_FIELDS = ("R", "T", "M", "R0", "gap", "slack", "floor", "heel_gap", "residual")


def _same(a, b):
    for k in _FIELDS:
        x, y = np.asarray(getattr(a, k)), np.asarray(getattr(b, k))
        assert x.shape == y.shape, k
        assert np.array_equal(x.view(np.int64), y.view(np.int64)), k  # bits, NaN and -0 too


def test_one_value_tells_broadcast_columns_from_stored_ones():
    assert one_value(np.broadcast_to(np.float64(2.0), (100,)))
    assert one_value(np.array([3.0]))
    assert one_value(np.zeros(0))
    assert not one_value(np.full(100, 2.0))  # stored: one value, but it must be read
    assert not one_value(np.arange(10.0)[::2])


def test_grid_blocks_broadcast_the_slow_axes_and_equal_the_rows():
    g = grid_table(heel_height_cm="0:3:1", alpha_deg="5,10", beta_deg="-1:1:0.5",
                   metatarsals="flexible,rigid")
    n = g.n_rows
    every = {k: np.asarray(g[k]) for k in g}
    for start, stop in [(0, 5), (3, 9), (0, n), (7, 8), (19, 41), (n - 1, n)]:
        block = g.block(start, stop)
        for k, v in block.items():
            assert v.shape == (stop - start,), k
            np.testing.assert_array_equal(v, every[k][start:stop])
            assert not v.flags.writeable, k
            stored = every[k][start:stop]
            if one_value(v):
                assert np.all(stored == stored[0]), k  # a broadcast column is constant
    # beta varies fastest: within a 5-row block aligned on it, the other axes are broadcast
    block = g.block(0, 5)
    assert not one_value(block["beta_deg"])
    for k in ("heel_height_cm", "alpha_deg", "metatarsals"):
        assert one_value(block[k]), k
    # an indexed column is the caller's own writable copy
    col = g["beta_deg"]
    col[0] = 99.0
    assert g["beta_deg"][0] != 99.0


def test_source_defaults_are_broadcast_and_a_user_table_is_read_as_given(foot_params):
    src = Source(foot_params, {"beta_deg": np.linspace(-2, 2, 50), "alpha_deg": 10.0})
    block = src.block(10, 30)
    for k in (*FLOOR_OFFSET_COLUMNS, "metatarsals", "kinematics", "heel_load"):
        assert one_value(block[k]), k
    assert not one_value(block["beta_deg"])
    np.testing.assert_array_equal(block["beta_deg"], np.linspace(-2, 2, 50)[10:30])
    # a stored column of one value is still read row by row (a bad row further down)
    src = Source(foot_params, {"beta_deg": np.zeros(40), "alpha_deg": np.full(40, 10.0),
                               "metatarsals": np.array(["flexible"] * 39 + ["bendy"])})
    _, n_ok, err, _ = solve_block(foot_params, src.block(0, 40), 0)
    assert n_ok == 39 and err["column"] == "metatarsals" and err["pos"] == 39


def test_one_support_row_for_the_batch_is_the_same_as_that_row_repeated(foot_params):
    rng = np.random.default_rng(7)
    n = 300
    beta = rng.uniform(-5, 5, n)
    h = np.where(rng.random(n) < 0.5, 0.0, rng.uniform(0, 3, n))
    for support in ([0.0] * 5, [0.0, 0.2, 0.0, 0.1, 0.05]):
        for kw in ({"heel_height_cm": h}, {"heel_load": rng.uniform(0, 0.5, n)},
                   {"moment": rng.uniform(0.2, 0.4, n)}):
            a = solve_many(foot_params, beta_deg=beta, alpha_deg=10.0, chunk_size=128,
                           floor_offset_cm=np.array(support), **kw)
            b = solve_many(foot_params, beta_deg=beta, alpha_deg=10.0, chunk_size=128,
                           floor_offset_cm=np.tile(support, (n, 1)), **kw)
            _same(a, b)


@pytest.mark.parametrize("support, reason", [
    ([0.0, np.nan, 0, 0, 0], "must be finite"),
    ([0.0, -0.1, 0, 0, 0], "must be >= 0"),
    ([0.1, 0.2, 0.3, 0.1, 0.1], "lifts the whole forefoot"),
    ([0.0, 50.0, 0, 0, 0], "out of the foot's reach"),
])
def test_one_bad_support_row_names_row_0_as_the_repeated_rows_do(foot_params, support,
                                                                  reason):
    n = 20
    for given in (np.array(support), np.tile(support, (n, 1))):
        with pytest.raises(LoadCaseError, match=reason) as info:
            solve_many(foot_params, beta_deg=np.zeros(n), alpha_deg=10.0,
                       floor_offset_cm=given)
        assert "row 0:" in str(info.value)


def test_one_heel_height_per_chunk_is_bit_identical_to_the_row_by_row_angles(foot_params):
    rng = np.random.default_rng(11)
    n = 2000
    beta = rng.uniform(-5, 5, n)
    for h0 in (0.4, 2.5, 6.0):
        one = solve_many(foot_params, heel_height_cm=np.full(n, h0), beta_deg=beta,
                         alpha_deg=12.0)
        # two heel heights in the batch: the angles and arms row by row
        h = np.full(n + 1, h0)
        h[-1] = 1.0
        rows = solve_many(foot_params, heel_height_cm=h, beta_deg=np.r_[beta, 0.0],
                          alpha_deg=12.0)
        for k in _FIELDS:
            x, y = np.asarray(getattr(one, k)), np.asarray(getattr(rows, k))[:n]
            assert np.array_equal(x.view(np.int64), y.view(np.int64)), (h0, k)
        # and each row agrees with the single-case solve
        for i in rng.choice(n, 5, replace=False):
            s = footqp.solve(foot_params, footqp.LoadCase(heel_height_cm=h0,
                                                          beta_deg=float(beta[i]),
                                                          alpha_deg=12.0))
            np.testing.assert_allclose(one.R[i], s.R, rtol=0, atol=1e-12)
            np.testing.assert_allclose(one.M[i], s.M, rtol=0, atol=1e-12)


def test_sweep_of_broadcast_columns_writes_what_stored_columns_write(foot_params, tmp_path):
    """A grid (broadcast slow axes and defaults) and the same rows as a stored table
    (every column read row by row) give the same file, byte for byte."""
    pytest.importorskip("pyarrow")
    g = grid_table(heel_height_cm="0,2", alpha_deg="8,12", beta_deg="-2:2:0.5",
                   kinematics="paper,exact")
    stored = {k: np.array(g[k]) for k in g}
    for fmt in ("csv", "parquet"):
        a, b = tmp_path / f"grid.{fmt}", tmp_path / f"table.{fmt}"
        run_sweep(foot_params, g, out=a, chunk_size=7)
        run_sweep(foot_params, stored, out=b, chunk_size=7)
        if fmt == "csv":
            assert a.read_bytes() == b.read_bytes()
        else:
            import pyarrow.parquet as pq

            assert pq.read_table(a).equals(pq.read_table(b))
