"""Sweeps: grid specs, grids, streamed CSV / Parquet tables, row errors, dask, plots."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

import footqp
from footqp.errors import InfeasibleLoadError, LoadCaseError
from footqp.sweep import (
    INPUT_COLUMNS,
    GridTable,
    SweepError,
    grid_table,
    parse_grid_spec,
    plot_sweep,
    read_cases_table,
    result_columns,
    run_sweep,
)

pd = pytest.importorskip("pandas")
pytest.importorskip("pyarrow")


def _read(path):
    return pd.read_parquet(path) if str(path).endswith(".parquet") else pd.read_csv(path)


def _numeric(frame):
    return frame.select_dtypes("number").to_numpy(dtype=float)


def _mixed_table(n=1500, seed=0):
    """Heel down / raised, heel share / moment / neither, both categoricals mixed."""
    rng = np.random.default_rng(seed)
    h = np.where(rng.random(n) < 0.5, 0.0, rng.uniform(0.0, 3.0, n))
    heel_load = np.where((h == 0) & (rng.random(n) < 0.3), rng.uniform(0.0, 0.5, n), np.nan)
    moment = np.where(
        (h == 0) & np.isnan(heel_load) & (rng.random(n) < 0.4), rng.uniform(0.3, 0.55, n),
        np.nan,
    )
    return {
        "heel_height_cm": h,
        "beta_deg": rng.uniform(-5.0, 5.0, n),
        "alpha_deg": rng.choice([0.5, 1.0, 2.0], n),
        "heel_load": heel_load,
        "moment": moment,
        "metatarsals": rng.choice(["flexible", "rigid"], n),
        "kinematics": rng.choice(["paper", "exact"], n),
    }


# ------------------------------------------------------------ grid specs
def test_range_counts_exactly_despite_float_rounding():
    v = parse_grid_spec("beta_deg", "0:1:0.1")
    assert v.size == 11
    np.testing.assert_array_equal(v, [i / 10 for i in range(11)])  # 0.3, not 0.30000000000000004
    v = parse_grid_spec("--beta-deg", "-5:5:0.1")
    assert v.size == 101 and v[0] == -5.0 and v[-1] == 5.0 and 0.0 in v
    assert np.all(np.diff(v) > 0)
    assert parse_grid_spec("x", "0:1:0.3").tolist() == [0.0, 0.3, 0.6, 0.9]  # stop off grid
    assert parse_grid_spec("x", "1e-3:1e-2:1e-3").size == 10
    assert parse_grid_spec("x", "2:2:0.5").tolist() == [2.0]


def test_lists_and_numbers():
    assert parse_grid_spec("x", "0, 1,2").tolist() == [0.0, 1.0, 2.0]
    assert parse_grid_spec("x", "-1.5").tolist() == [-1.5]
    assert parse_grid_spec("x", 2).tolist() == [2.0]
    assert parse_grid_spec("x", [0.5, 1]).tolist() == [0.5, 1.0]


@pytest.mark.parametrize(
    "text",
    ["0:1:0", "0:1:-0.1", "1:0:0.1", "nan", "0:nan:1", "0:inf:1", "abc", "0:1", "0:1:2:3",
     "1,,2", "1,x", "", "0:1e9:1", "0:1e40:1e-10"],
)
def test_bad_specs_name_flag_and_text(text):
    with pytest.raises(LoadCaseError) as info:
        parse_grid_spec("--beta-deg", text)
    msg = str(info.value)
    assert "--beta-deg" in msg and repr(text) in msg


# ----------------------------------------------------------------- grids
def test_grid_table_is_the_product_in_documented_order():
    g = grid_table(beta_deg="-1:1:1", alpha_deg="0.5,1", metatarsals="flexible,rigid",
                   heel_height_cm=None)
    assert isinstance(g, GridTable) and g.n_rows == 12
    assert list(g) == ["beta_deg", "alpha_deg", "metatarsals"]  # output order
    full = {k: g[k] for k in g}
    expected = list(itertools.product(["flexible", "rigid"], [0.5, 1.0], [-1.0, 0.0, 1.0]))
    got = list(zip(full["metatarsals"], full["alpha_deg"], full["beta_deg"], strict=True))
    assert got == expected  # beta fastest, categoricals slowest
    block = g.block(5, 9)
    for k in g:
        np.testing.assert_array_equal(block[k], full[k][5:9])


def test_every_grid_point_appears_once(tmp_path, foot_params):
    axes = {"heel_height_cm": "0:2:1", "beta_deg": "-4:4:0.5", "alpha_deg": "0.5,1,2",
            "kinematics": "paper,exact"}
    g = grid_table(**axes)
    out = tmp_path / "grid.csv"
    summary = run_sweep(foot_params, g, out=out, chunk_size=50, progress=False)
    values = {k: (parse_grid_spec(k, v) if k != "kinematics" else v.split(","))
              for k, v in axes.items()}
    n = math.prod(len(v) for v in values.values())
    assert summary.rows == g.n_rows == n
    table = _read(out)
    assert len(table) == n and (table["status"].str.startswith("solved")).all()
    seen = list(zip(*(table[k].tolist() for k in axes), strict=True))
    assert len(set(seen)) == n
    assert set(seen) == set(itertools.product(*values.values()))


@pytest.mark.parametrize(
    ("specs", "word"),
    [
        ({"beta": "0"}, "beta"),
        ({"heel_load": "0.1", "moment": "0.5"}, "moment"),
        ({"heel_load": "0.1", "heel_height_cm": "0,1"}, "heel_load"),
        ({"metatarsals": "flexible,stiff"}, "stiff"),
    ],
)
def test_bad_grids(specs, word):
    with pytest.raises(LoadCaseError, match=word):
        grid_table(**specs)


# --------------------------------------------------------------- tables
@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_round_trip_equals_solve_many(tmp_path, foot_params, suffix):
    cols = _mixed_table()
    out = tmp_path / f"sweep{suffix}"
    summary = run_sweep(foot_params, cols, out=out, chunk_size=256, progress=False)
    assert summary.rows == 1500 and summary.fmt == suffix[1:]
    table = _read(out)
    assert list(table.columns) == [*INPUT_COLUMNS, *result_columns()]
    assert len(table) == 1500
    for k in ("heel_height_cm", "beta_deg", "alpha_deg", "heel_load", "moment"):
        np.testing.assert_array_equal(table[k].to_numpy(float), cols[k])  # NaN = not given
    # one group at a time through footqp.solve_many, in the original row order
    checked = 0
    for met, kin in itertools.product(("flexible", "rigid"), ("paper", "exact")):
        for mode in ("heel_load", "moment", None):
            given = {k: ~np.isnan(cols[k]) for k in ("heel_load", "moment")}
            sel = (cols["metatarsals"] == met) & (cols["kinematics"] == kin)
            sel &= given[mode] if mode else ~given["heel_load"] & ~given["moment"]
            if not sel.any():
                continue
            kw = {k: cols[k][sel] for k in ("heel_height_cm", "beta_deg", "alpha_deg")}
            if mode:
                kw[mode] = cols[mode][sel]
            ref = footqp.solve_many(foot_params, metatarsals=met, kinematics=kin, **kw)
            for k, v in ref.columns().items():
                got = table[k].to_numpy()[sel]
                if k == "status":
                    assert got.tolist() == v.tolist()
                else:
                    np.testing.assert_allclose(got.astype(float), v, rtol=0, atol=1e-12)
            checked += int(sel.sum())
    assert checked == 1500


def test_csv_and_parquet_hold_the_same_numbers(tmp_path, foot_params):
    cols = _mixed_table(400, seed=1)
    run_sweep(foot_params, cols, out=tmp_path / "a.csv", chunk_size=64)
    run_sweep(foot_params, cols, out=tmp_path / "a.parquet", chunk_size=64)
    a, b = _read(tmp_path / "a.csv"), _read(tmp_path / "a.parquet")
    np.testing.assert_array_equal(_numeric(a), _numeric(b))  # CSV keeps every bit
    assert a["status"].tolist() == b["status"].tolist()


def _bad(cols, **changes):
    out = {k: np.array(v, copy=True) for k, v in cols.items()}
    for k, (i, v) in changes.items():
        out[k][i] = v
    return out


BASE = 600


@pytest.mark.parametrize(
    ("change", "row", "column", "error"),
    [
        ({"heel_load": (437, 1.5)}, 437, "heel_load", LoadCaseError),
        ({"heel_height_cm": (123, 1.0), "heel_load": (123, 0.2)}, 123, "heel_load",
         LoadCaseError),
        ({"beta_deg": (300, np.nan)}, 300, "beta_deg", LoadCaseError),
        ({"alpha_deg": (0, -1.0)}, 0, "alpha_deg", LoadCaseError),
        ({"moment": (599, 5.0)}, 599, "moment", InfeasibleLoadError),
        ({"metatarsals": (257, "stiff")}, 257, "metatarsals", LoadCaseError),
        ({"heel_load": (70, 0.1), "moment": (70, 0.5)}, 70, "moment", LoadCaseError),
    ],
)
@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_bad_row_named_and_rows_before_written(tmp_path, foot_params, change, row, column,
                                               error, suffix):
    n = BASE
    good = {"heel_height_cm": np.zeros(n), "beta_deg": np.linspace(-5, 5, n),
            "alpha_deg": np.ones(n), "heel_load": np.full(n, np.nan),
            "moment": np.full(n, np.nan), "metatarsals": np.array(["flexible"] * n, object)}
    good["heel_load"][::4] = 0.1
    ref_path = tmp_path / f"good{suffix}"
    run_sweep(foot_params, good, out=ref_path, chunk_size=100)
    out = tmp_path / f"bad{suffix}"
    with pytest.raises(error) as info:
        run_sweep(foot_params, _bad(good, **change), out=out, chunk_size=100)
    msg = str(info.value)
    assert f"row {row}" in msg and repr(column) in msg, msg
    assert info.value.row == row and info.value.column == column
    written, ref = _read(out), _read(ref_path)
    assert len(written) == row
    assert list(written.columns) == list(ref.columns)
    # the rows of earlier blocks are bit for bit those of the good run; the rows of
    # the failing block were solved as a smaller batch (equal to rounding)
    numeric = list(ref.select_dtypes("number").columns)
    got, want = written[numeric].to_numpy(float), ref[numeric].iloc[:row].to_numpy(float)
    done = row // 100 * 100
    np.testing.assert_array_equal(got[:done], want[:done])
    np.testing.assert_allclose(got[done:], want[done:], rtol=0, atol=1e-12)
    assert written["status"].tolist() == ref["status"].iloc[:row].tolist()


def test_earliest_bad_row_of_a_block_wins(tmp_path, foot_params):
    n = 300
    cols = {"beta_deg": np.zeros(n), "alpha_deg": np.ones(n), "heel_height_cm": np.zeros(n)}
    cols["beta_deg"][150] = 99.0  # checked first by the solver, but later in the table
    cols["beta_deg"][120] = np.nan
    cols["heel_height_cm"][110] = -1.0
    out = tmp_path / "bad.csv"
    with pytest.raises(LoadCaseError, match=r"'heel_height_cm'.*row 110"):
        run_sweep(foot_params, cols, out=out, chunk_size=200)
    assert len(_read(out)) == 110


def test_unknown_columns_are_named(tmp_path, foot_params):
    with pytest.raises(LoadCaseError, match="zzz"):
        run_sweep(foot_params, {"beta_deg": [0.0], "alpha_deg": [1.0], "zzz": [1]},
                  out=tmp_path / "x.csv")
    with pytest.raises(LoadCaseError, match="alpha_nojoint"):
        run_sweep(foot_params, {"alpha_deg": [1.0], "alpha_nojoint": [1.0]},
                  out=tmp_path / "x.csv")
    path = tmp_path / "in.csv"
    path.write_text("beta_deg,alpha_deg,speed\n0,1,3\n")
    with pytest.raises(LoadCaseError, match="speed"):
        read_cases_table(path, foot_params)


def test_read_cases_table_defaults_and_errors(tmp_path, foot_params):
    path = tmp_path / "in.csv"
    path.write_text("beta_deg, alpha_deg,heel_load,metatarsals\n0,1,,flexible\n1,2,0.2,rigid\n")
    cols = read_cases_table(path, foot_params)
    assert list(cols) == list(INPUT_COLUMNS)
    np.testing.assert_array_equal(cols["heel_height_cm"], [0.0, 0.0])
    np.testing.assert_array_equal(cols["heel_load"], [np.nan, 0.2])
    assert cols["kinematics"].tolist() == ["paper", "paper"]
    assert cols["metatarsal_model"].tolist() == ["printed", "printed"]
    assert np.isnan(cols["moment"]).all()
    pq = tmp_path / "in.parquet"
    pd.DataFrame({"beta_deg": [0.0, 1.0], "alpha_deg": [1.0, 2.0], "heel_load": [None, 0.2],
                  "metatarsals": ["flexible", "rigid"]}).to_parquet(pq)
    from_pq = read_cases_table(pq, foot_params)
    for k in cols:
        np.testing.assert_array_equal(from_pq[k], cols[k])
    run_sweep(foot_params, cols, out=tmp_path / "o.csv")
    assert len(_read(tmp_path / "o.csv")) == 2

    path.write_text("beta_deg,alpha_deg\n0,1\n0.5,1\nabc,1\n")
    with pytest.raises(LoadCaseError, match=r"'beta_deg' = 'abc': row 2"):
        read_cases_table(path, foot_params)
    path.write_text("beta_deg\n0\n")  # this parameter set has no default alphas
    with pytest.raises(LoadCaseError, match="alpha_deg"):
        read_cases_table(path, foot_params)


def test_per_joint_alpha_columns(tmp_path, foot_params):
    names = foot_params.joint_names
    n = 50
    beta = np.linspace(-3, 3, n)
    cols = {"beta_deg": beta, "alpha_deg": np.ones(n), "alpha_talonavicular": np.full(n, 2.0)}
    cols["alpha_talonavicular"][::2] = np.nan  # empty: the row's alpha_deg
    run_sweep(foot_params, cols, out=tmp_path / "j.csv")
    table = _read(tmp_path / "j.csv")
    assert "alpha_talonavicular" in table.columns
    ja = np.ones((n, len(names)))
    ja[1::2, names.index("talonavicular")] = 2.0
    ref = footqp.solve_many(foot_params, beta_deg=beta, joint_alpha_deg=ja)
    np.testing.assert_allclose(table[[f"R{j}" for j in range(1, 6)]].to_numpy(), ref.R,
                               rtol=0, atol=1e-12)


def test_output_setup_errors(tmp_path, foot_params):
    cols = {"beta_deg": [0.0], "alpha_deg": [1.0]}
    with pytest.raises(SweepError, match="suffix"):
        run_sweep(foot_params, cols, out=tmp_path / "x.txt")
    with pytest.raises(SweepError, match="Parquet"):
        run_sweep(foot_params, cols, fmt="parquet")
    with pytest.raises(SweepError, match="not both"):
        run_sweep(foot_params, cols, out=tmp_path / "x.csv", workers=2, scheduler="tcp://x:1")
    run_sweep(foot_params, cols, out=tmp_path / "x.dat", fmt="parquet")
    assert len(pd.read_parquet(tmp_path / "x.dat")) == 1


def test_csv_to_stdout_and_forced_progress(capsys, foot_params):
    summary = run_sweep(foot_params, grid_table(beta_deg="0:1:0.5", alpha_deg=1), progress=True)
    out, err = capsys.readouterr()
    lines = out.splitlines()
    assert lines[0].split(",")[:3] == ["heel_height_cm", "beta_deg", "alpha_deg"]
    assert len(lines) == 4 and summary.rows == 3 and summary.out is None
    assert "100.0%" in err and "3/3 rows" in err


# ------------------------------------------------------------------ dask
def test_local_cluster_gives_the_same_bytes(tmp_path, foot_params):
    pytest.importorskip("dask")
    pytest.importorskip("distributed")
    cols = _mixed_table(2000, seed=2)
    run_sweep(foot_params, cols, out=tmp_path / "local.csv", chunk_size=256)
    summary = run_sweep(foot_params, cols, out=tmp_path / "dask.csv", chunk_size=256,
                        workers=2)
    assert summary.workers == 2 and summary.rows == 2000
    assert (tmp_path / "dask.csv").read_bytes() == (tmp_path / "local.csv").read_bytes()
    # a bad row: the same error and the same rows before it as locally
    bad = _bad(cols, beta_deg=(1234, np.inf))
    for name, kw in (("bad-local.csv", {}), ("bad-dask.csv", {"workers": 2})):
        with pytest.raises(LoadCaseError, match=r"'beta_deg'.*row 1234"):
            run_sweep(foot_params, bad, out=tmp_path / name, chunk_size=256, **kw)
    lines = (tmp_path / "bad-dask.csv").read_bytes().splitlines(keepends=True)
    assert len(lines) == 1 + 1234
    assert (tmp_path / "bad-dask.csv").read_bytes() == (tmp_path / "bad-local.csv").read_bytes()
    local = (tmp_path / "local.csv").read_bytes().splitlines(keepends=True)
    assert lines[:1 + 1024] == local[:1 + 1024]  # the blocks before the failing one


# ------------------------------------------------------------------ plot
def test_plot_written(tmp_path, foot_params):
    pytest.importorskip("matplotlib")
    png = tmp_path / "plots" / "beta.png"
    g = grid_table(beta_deg="-5:5:0.25", alpha_deg="0.5,1")
    summary = run_sweep(foot_params, g, out=tmp_path / "b.parquet", plot=png)
    assert summary.plot == str(png)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    run_sweep(foot_params, grid_table(heel_load="0:0.8:0.05", alpha_deg=1),
              out=tmp_path / "h.csv")
    again = plot_sweep(tmp_path / "h.csv", "heel_load", tmp_path / "heel.png")
    assert again.stat().st_size > 1000
