"""The sweep's write-behind: block k written in a thread while block k+1 is solved.

Checked against a writer with no thread and the plain pyarrow writers (the bytes
the sweep wrote before the pipeline), for exact CSV round trips, and for the
interrupt guarantee: an error in the writer thread, a bad row while the block
before it is still being written, a signal while a block is being written.
"""

from __future__ import annotations

import csv
import io
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from footqp.cli import main
from footqp.errors import InfeasibleLoadError
from footqp.sweep import SweepError, grid_table, run_sweep, writers
from footqp.sweep.blocks import Source, solve_block
from footqp.sweep.columns import result_columns
from footqp.sweep.pipeline import WriteBehind

pa = pytest.importorskip("pyarrow")
pq = pytest.importorskip("pyarrow.parquet")
pcsv = pytest.importorskip("pyarrow.csv")

CHUNK = 100


def _mixed(n=730, seed=3):
    """Heel down and raised, heel share / moment / neither, categoricals mixed."""
    rng = np.random.default_rng(seed)
    h = np.where(rng.random(n) < 0.5, 0.0, rng.uniform(0.0, 3.0, n))
    heel_load = np.where((h == 0) & (rng.random(n) < 0.3), rng.uniform(0.0, 0.5, n), np.nan)
    moment = np.where((h == 0) & np.isnan(heel_load) & (rng.random(n) < 0.4),
                      rng.uniform(0.3, 0.55, n), np.nan)
    return {"heel_height_cm": h, "beta_deg": rng.uniform(-5.0, 5.0, n),
            "alpha_deg": rng.choice([0.5, 1.0, 2.0], n), "heel_load": heel_load,
            "moment": moment,
            "metatarsals": np.array(rng.choice(["flexible", "rigid"], n).tolist(), dtype=object),
            "kinematics": np.array(rng.choice(["paper", "exact"], n).tolist(), dtype=object)}


def _solved_blocks(params, cols, chunk=CHUNK):
    """Every block of the table solved in this thread: (names, [columns of each block])."""
    src = Source(params, cols)
    names = [*src.names, *result_columns()]
    blocks = []
    for start in range(0, src.n, chunk):
        block = src.block(start, min(src.n, start + chunk))
        res, n_ok, err, _ = solve_block(params, block, start, src.joint_columns)
        assert err is None and n_ok == len(block["beta_deg"])
        blocks.append({**block, **res})
    return names, blocks


def _plain_table(schema, cols):
    """The Arrow table the sweep used to build (pyarrow.array, NaN -> null)."""
    arrays = [pa.array(np.asarray(cols[f.name], dtype=object).tolist(), type=pa.string())
              if f.type == pa.string()
              else pa.array(np.asarray(cols[f.name], float), type=pa.float64(), from_pandas=True)
              for f in schema]
    return pa.Table.from_arrays(arrays, schema=schema)


def test_pipelined_output_is_byte_for_byte_the_plain_writers(tmp_path, foot_params,
                                                             monkeypatch):
    """run_sweep (write-behind, NumPy-buffer arrays, threaded CSV formatting, row groups
    gathered) writes the bytes of pyarrow's own writers fed in one thread."""
    cols = _mixed()
    names, blocks = _solved_blocks(foot_params, cols)
    meta = {"footqp.parameters": foot_params.name}
    schema = writers.parquet_schema(names, meta)
    # Parquet: one ParquetWriter, the blocks gathered into row groups of ROW_GROUP_ROWS
    ref_pq = tmp_path / "ref.parquet"
    monkeypatch.setattr(writers, "ROW_GROUP_ROWS", 250)  # several row groups, one partial
    with pq.ParquetWriter(ref_pq, schema, **writers.parquet_options(names)) as w:
        for i in range(0, len(blocks), 3):  # 3 blocks of 100 rows reach 250
            group = pa.concat_tables([_plain_table(schema, b) for b in blocks[i:i + 3]])
            w.write_table(group, row_group_size=group.num_rows)
    per_block = tmp_path / "per_block.parquet"
    with pq.ParquetWriter(per_block, schema, **writers.parquet_options(names)) as w:
        for b in blocks:  # one row group per block: the file before row groups were gathered
            w.write_table(_plain_table(schema, b))
    # CSV: the header by hand, then pyarrow's CSVWriter on the float table
    buf = io.BytesIO()
    buf.write((",".join(names) + "\n").encode())
    w = pcsv.CSVWriter(buf, writers.parquet_schema(names), write_options=pcsv.WriteOptions(
        include_header=False, quoting_style="none"))
    for b in blocks:
        w.write_table(_plain_table(writers.parquet_schema(names), b))
    w.close()
    for suffix, ref in ((".parquet", ref_pq.read_bytes()), (".csv", buf.getvalue())):
        out = tmp_path / f"out{suffix}"
        run_sweep(foot_params, cols, out=out, chunk_size=CHUNK, progress=False)
        assert out.read_bytes() == ref, suffix
    assert pq.ParquetFile(tmp_path / "out.parquet").metadata.num_row_groups == 3
    assert pq.read_table(tmp_path / "out.parquet").equals(pq.read_table(per_block))
    # the stdlib engine writes the same text
    run_sweep(foot_params, cols, out=tmp_path / "std.csv", chunk_size=CHUNK, progress=False,
              csv_engine="stdlib")
    assert (tmp_path / "std.csv").read_bytes() == buf.getvalue()


def _awkward_doubles(n, seed=0):
    rng = np.random.default_rng(seed)
    v = rng.standard_normal(n) * 10.0 ** rng.integers(-320, 300, n)
    v[::7] = rng.integers(-10**6, 10**6, v[::7].size)  # integers
    v[::11] = rng.random(v[::11].size)
    special = [0.0, -0.0, 5e-324, -5e-324, 2.2250738585072014e-308, 1.7976931348623157e308,
               1e-7, 1e-6, 9.999999999999999e9, 1e10, 0.1, 1 / 3, np.nan, math.inf, -math.inf]
    v[:len(special)] = special
    return v


def test_csv_floats_read_back_bit_for_bit_and_match_pyarrow(tmp_path):
    """Every double (subnormals, extremes, -0, integers, exponent edges) reads back
    bit-identical, and the threaded formatting gives pyarrow's CSV bytes."""
    n = 3000
    zeros = np.zeros(n)
    zeros[[5, 400, 401, 2999]] = -0.0  # -0 inside a run of +0: its own text
    zeros[1500:1510] = np.nan
    cols = {"beta_deg": _awkward_doubles(n), "R1": _awkward_doubles(n, 1),
            # long runs (a grid's slow axes, zeros): one value cast per run, then repeated
            "R2": np.repeat(_awkward_doubles(n // 50, 2), 50), "R3": zeros,
            "status": np.array(["solved", "solved-fallback"] * (n // 2), dtype=object)}
    names = list(cols)
    w = writers.TableWriter(tmp_path / "x.csv", "csv", names, csv_engine="pyarrow")
    w.write({k: v[:1000] for k, v in cols.items()})
    w.write({k: v[1000:] for k, v in cols.items()})
    w.commit()
    text = (tmp_path / "x.csv").read_bytes()
    with open(tmp_path / "x.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == names and len(rows) == n + 1
    for j, k in enumerate(names[:4]):
        back = np.array([float(r[j]) if r[j] else math.nan for r in rows[1:]])
        nan = np.isnan(cols[k])
        assert np.array_equal(np.isnan(back), nan)
        assert np.array_equal(back[~nan].view(np.int64), cols[k][~nan].view(np.int64)), k
    assert [r[4] for r in rows[1:]] == cols["status"].tolist()
    assert [r[3] for r in rows[1:]].count("-0") == 4
    buf = io.BytesIO()
    buf.write((",".join(names) + "\n").encode())
    schema = writers.parquet_schema(names)
    pw = pcsv.CSVWriter(buf, schema, write_options=pcsv.WriteOptions(include_header=False,
                                                                     quoting_style="none"))
    pw.write_table(_plain_table(schema, cols))
    pw.close()
    assert text == buf.getvalue()


def test_no_pandas_import_on_the_sweep_path(tmp_path):
    """pyarrow.array imports pandas when installed (~1 s, ~60 MB); the sweep does not call
    it.  (matplotlib, cvxpy and clarabel are not imported either.)"""
    code = ("import sys\nimport footqp\nfrom footqp.sweep import grid_table, run_sweep\n"
            "p = footqp.load_parameters()\n"
            f"for out in ({str(tmp_path / 'a.parquet')!r}, {str(tmp_path / 'a.csv')!r}):\n"
            "    run_sweep(p, grid_table(beta_deg='-5:5:1', heel_height_cm='0:9:3', "
            "alpha_deg='10'), out=out, progress=False)\n"
            "print(sorted(m for m in ('pandas', 'matplotlib', 'cvxpy', 'clarabel') "
            "if m in sys.modules))\n")
    got = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert got.returncode == 0, got.stderr
    assert got.stdout.strip() == "[]"


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_writer_thread_error_is_one_error_line_and_keeps_whole_blocks(tmp_path, monkeypatch,
                                                                      capsys, suffix):
    """The write of block 3 fails in the thread (disk full): one `footqp: error:` line,
    exit 2, and the partial holds blocks 1 and 2, whole."""
    write = writers.TableWriter.write
    calls = []

    def failing(self, columns):
        calls.append(len(columns["beta_deg"]))
        if len(calls) == 3:
            raise OSError(28, "No space left on device")
        write(self, columns)

    monkeypatch.setattr(writers.TableWriter, "write", failing)
    out = tmp_path / f"x{suffix}"
    rc = main(["sweep", "--beta-deg", "-5:5:0.01", "--alpha-deg", "10", "--chunk-size",
               str(CHUNK), "--no-progress", "--out", str(out)])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1, err
    partial = tmp_path / f"x{suffix}.partial"
    assert lines[0].startswith("footqp: error: cannot write")
    assert "No space left on device" in lines[0]
    assert f"the {2 * CHUNK} rows solved before it are in {partial}" in lines[0]
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == [partial.name]
    if suffix == ".parquet":
        t = pq.read_table(partial)
        beta = t.column("beta_deg").to_numpy()
    else:
        t = pcsv.read_csv(partial)
        beta = t.column("beta_deg").to_numpy()
    assert t.num_rows == 2 * CHUNK
    np.testing.assert_array_equal(beta, np.round(np.arange(2 * CHUNK) * 0.01 - 5, 12))
    assert t.column("status").to_pylist() == ["solved"] * (2 * CHUNK)


def test_a_write_failing_half_way_is_cut_back_to_the_block_before(tmp_path):
    """A CSV block is written in one call; if that call fails after writing some bytes,
    the file is cut back: the partial never ends in half a block."""
    names = ["beta_deg", "R1", "status"]
    w = writers.TableWriter(tmp_path / "x.csv", "csv", names, csv_engine="pyarrow")
    block = {"beta_deg": np.arange(50.0), "R1": np.arange(50.0) / 3,
             "status": np.array(["solved"] * 50, dtype=object)}
    w.write(block)
    real = w._fh

    class HalfFullRaw:  # a disk that fills up in the middle of a write (the raw file:
        def __getattr__(self, name):  # blocks are written to it unbuffered)
            return getattr(real.raw, name)

        def write(self, data):
            real.raw.write(bytes(data)[: len(data) // 2])
            raise OSError(28, "No space left on device")

    class HalfFull:
        raw = HalfFullRaw()

        def __getattr__(self, name):
            return getattr(real, name)

    w._fh = w._sink = HalfFull()
    with pytest.raises(OSError):
        w.write(block)
    w._fh = w._sink = real
    partial = w.abort()
    with open(partial, newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == names and len(rows) == 51
    assert [float(r[0]) for r in rows[1:]] == block["beta_deg"].tolist()


def test_bad_row_while_the_block_before_is_still_being_written(tmp_path, monkeypatch,
                                                               foot_params):
    """Block 2 holds an infeasible moment; block 1 is still in the writer thread when it
    is found: the partial has block 1 whole and block 2 up to the bad row, as a serial run."""
    write = writers.TableWriter.write
    started = []

    def slow(self, columns):
        started.append(time.monotonic())
        time.sleep(0.3)  # block 1 is still being written while block 2 is solved
        write(self, columns)

    n = 3 * CHUNK
    cols = {"beta_deg": np.linspace(-3, 3, n), "alpha_deg": np.full(n, 10.0),
            "moment": np.full(n, 0.4)}
    cols["moment"][CHUNK + 37] = 5.0
    ref = tmp_path / "ref.parquet"
    with pytest.raises(InfeasibleLoadError):
        run_sweep(foot_params, cols, out=ref, chunk_size=CHUNK, progress=False)
    monkeypatch.setattr(writers.TableWriter, "write", slow)
    out = tmp_path / "x.parquet"
    t0 = time.monotonic()
    with pytest.raises(InfeasibleLoadError, match=rf"data row {CHUNK + 38}") as info:
        run_sweep(foot_params, cols, out=out, chunk_size=CHUNK, progress=False)
    assert len(started) == 2 and time.monotonic() - t0 >= 0.6  # both writes finished
    assert f"the {CHUNK + 37} rows solved before it are in" in str(info.value)
    got = pq.read_table(info.value.partial)
    assert got.num_rows == CHUNK + 37
    assert got.equals(pq.read_table(tmp_path / "ref.parquet.partial"))
    assert not out.exists()


def test_write_behind_keeps_order_and_reports_the_first_error():
    seen = []

    def write(block):
        if block == 3:
            raise OSError(5, "Input/output error")
        seen.append(block)

    wb = WriteBehind(write, "'x.csv'")
    for b in (1, 2):
        wb.submit(b)
    wb.submit(3)
    wb.submit(4)  # after the failed write: dropped, never written
    with pytest.raises(SweepError, match=r"cannot write 'x.csv': .*Input/output error"):
        wb.close()
    assert seen == [1, 2]
    with pytest.raises(SweepError):  # closed: nothing more is accepted
        wb.submit(5)


# a sweep whose writes are slow, marking each start: the signal lands during a write
_SLOW_RUN = (
    "import signal, sys, time\n"
    "signal.signal(signal.SIGINT, signal.default_int_handler)\n"
    "from footqp.sweep import writers\n"
    "write = writers.TableWriter.write\n"
    "def slow(self, columns):\n"
    "    with open(sys.argv[1], 'a') as fh:\n"
    "        fh.write('%d\\n' % self.rows)\n"
    "    time.sleep(0.4)\n"
    "    write(self, columns)\n"
    "writers.TableWriter.write = slow\n"
    "from footqp.cli import main\n"
    "sys.exit(main(sys.argv[2:]))\n"
)


@pytest.mark.parametrize(("signum", "suffix"), [(signal.SIGTERM, ".parquet"),
                                                (signal.SIGINT, ".csv")])
def test_signal_while_a_block_is_written_in_the_background(tmp_path, signum, suffix):
    """The signal comes while the writer thread is inside a block's write: that block and
    the one queued behind it are finished and kept; the partial ends on a whole block."""
    marks = tmp_path / "marks.txt"
    out = tmp_path / f"x{suffix}"
    chunk = 500
    proc = subprocess.Popen(
        [sys.executable, "-c", _SLOW_RUN, str(marks), "sweep", "--beta-deg", "-40:40:0.01",
         "--alpha-deg", "10", "--no-progress", "--chunk-size", str(chunk), "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        if marks.exists() and len(marks.read_text().split()) >= 2:
            break
        time.sleep(0.02)
    time.sleep(0.1)  # inside the sleep of a write: the thread is writing
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=60)
    started = len(marks.read_text().split())
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert proc.returncode == 128 + signum, err
    assert len(lines) == 1 and "Traceback" not in err, err
    partial = tmp_path / f"x{suffix}.partial"
    name = signal.Signals(signum).name
    assert lines[0].startswith(f"footqp: interrupted by {name}: the ") and str(partial) in err
    n = int(lines[0].split("the ")[1].split(" rows")[0])
    t = pq.read_table(partial) if suffix == ".parquet" else pcsv.read_csv(partial)
    assert t.num_rows == n and n % chunk == 0
    assert n >= started * chunk  # every block whose write had started is there, whole
    beta = t.column("beta_deg").to_numpy()
    np.testing.assert_allclose(beta, -40 + 0.01 * np.arange(n), rtol=0, atol=1e-9)
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([marks.name, partial.name])


def test_grid_and_mapping_sources_give_the_same_file(tmp_path, foot_params):
    """The cached default columns (shared, read-only) change nothing: a grid and the same
    rows as a mapping give the same bytes."""
    g = grid_table(beta_deg="-5:5:0.05", heel_height_cm="0:2:1", alpha_deg="10")
    b = g.block(0, g.n_rows)
    run_sweep(foot_params, g, out=tmp_path / "g.csv", chunk_size=64, progress=False)
    run_sweep(foot_params, dict(b), out=tmp_path / "m.csv", chunk_size=64, progress=False)
    assert (tmp_path / "g.csv").read_bytes() == (tmp_path / "m.csv").read_bytes()
    assert os.path.getsize(tmp_path / "g.csv") > 0


def test_grid_dataset_on_dask_builds_rows_on_the_workers(tmp_path, foot_params):
    """With a grid, each task receives (grid, start, stop), not the rows: the parts read
    back row for row as the serial single file."""
    distributed = pytest.importorskip("distributed")
    g = grid_table(beta_deg="-5:5:0.01", heel_height_cm="0,1.5", alpha_deg="10",
                   metatarsals="flexible,rigid")
    run_sweep(foot_params, g, out=tmp_path / "one.parquet", chunk_size=300, progress=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        summary = run_sweep(foot_params, g, out=f"{tmp_path}/ds/", chunk_size=300,
                            progress=False, scheduler=cluster.scheduler_address)
    assert summary.rows == g.n_rows == 4004 and summary.workers == 2
    assert len(list((tmp_path / "ds").iterdir())) == 14
    assert pq.read_table(tmp_path / "ds").equals(pq.read_table(tmp_path / "one.parquet"))


@pytest.mark.parametrize("values", [
    ["solved"] * 9,  # a constant column: its bytes repeated
    ["flexible", "rigid", "flexible", "rigid", "rigid"],
    ["a", "é", "", "a", "ü̈"],  # non-ASCII and empty text
    [f"value{i}" for i in range(40)],  # more distinct values than the codes path takes
    [np.str_("paper"), "exact"],  # str subclasses
    [],
])
def test_string_columns_from_numpy_equal_pyarrow_array(values):
    got = writers.string_array(pa, np.array(values, dtype=object))
    got.validate(full=True)
    assert got.equals(pa.array([str(v) for v in values], type=pa.string()))
