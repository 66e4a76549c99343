"""The compiled CSV formatter (footqp.sweep._float_text) writes pyarrow's bytes exactly.

The reference is the route the CSV writer took before: ``pyarrow.compute.cast(float64 ->
string)`` then ``pyarrow.csv.write_csv`` (NaN as null: an empty cell).  Every class of
double where a shortest-digits formatter can go wrong is compared byte for byte on a
seeded sample: uniform bit patterns, powers of ten and their neighbouring doubles,
subnormals, the extremes, integers up to 2^53 and past it, values whose shortest text has
17 digits, the edges of the plain / exponential notation, and a real sweep's columns.  The
text read back gives the same bits.
"""

from __future__ import annotations

import numpy as np
import pytest

pa = pytest.importorskip("pyarrow")
pc = pytest.importorskip("pyarrow.compute")
pcsv = pytest.importorskip("pyarrow.csv")

import footqp  # noqa: E402
from footqp.sweep import grid_table, run_sweep  # noqa: E402
from footqp.sweep._float_text import csv_block_bytes, format_block, format_floats  # noqa: E402
from footqp.sweep.writers import _format_floats, float_array, record_batch  # noqa: E402

_OPTIONS = pcsv.WriteOptions(include_header=False, quoting_style="none")


def arrow_text(v: np.ndarray) -> bytes:
    """One value a line, as pyarrow's cast + CSV writer give them."""
    t = pc.cast(float_array(pa, v), pa.string())
    sink = pa.BufferOutputStream()
    pcsv.write_csv(pa.table({"x": t}), sink, write_options=_OPTIONS)
    return sink.getvalue().to_pybytes()


def compiled_text(v: np.ndarray) -> bytes:
    v = np.ascontiguousarray(v, dtype=np.float64)
    return format_block(v.reshape(1, -1), np.zeros(1, np.int64), np.zeros((0, v.size), np.int64),
                        np.zeros(0, np.uint8), np.zeros(0, np.int64)).tobytes()


def assert_same_text(v: np.ndarray) -> None:
    got, want = compiled_text(v), arrow_text(v)
    if got != want:  # name the first value that differs
        for x, a, b in zip(v, got.split(b"\n"), want.split(b"\n"), strict=False):
            assert a == b, f"{x!r} (bits {np.float64(x).view(np.uint64):#018x}): {a!r} != {b!r}"
        raise AssertionError("the texts differ in length")


def with_neighbours(v: np.ndarray, ulps: int = 3) -> np.ndarray:
    """``v``, both signs, and the ``ulps`` doubles on each side of each value."""
    v = np.abs(np.asarray(v, dtype=np.float64))
    v = v[np.isfinite(v)]
    out = [v]
    up = down = v
    for _ in range(ulps):
        up = np.nextafter(up, np.finfo(float).max)
        down = np.nextafter(down, 0.0)
        out += [up, down]
    a = np.concatenate(out)
    a = a[np.isfinite(a)]
    return np.concatenate([a, -a])


RNG = np.random.default_rng(20261215)


def test_specials():
    v = np.array([0.0, -0.0, np.inf, -np.inf, np.nan, -np.nan, 1.0, -1.0, 0.5, 10.0, 100.0,
                  5e-324, -5e-324, 2.2250738585072014e-308, 2.225073858507201e-308,
                  1.7976931348623157e308, -1.7976931348623157e308, 0.1, 0.2, 0.3, 1 / 3])
    assert_same_text(v)
    text = compiled_text(v).split(b"\n")
    assert text[:6] == [b"0", b"-0", b"inf", b"-inf", b"", b""]
    assert text[11] == b"5e-324" and text[15] == b"1.7976931348623157e+308"


def test_uniform_bit_patterns():
    bits = RNG.integers(0, 2**64, 200_000, dtype=np.uint64, endpoint=False)
    assert_same_text(bits.view(np.float64))


def test_powers_of_ten_and_neighbours():
    p = np.array([float(f"1e{k}") for k in range(-323, 309)])
    assert_same_text(with_neighbours(p, ulps=4))
    # and multiples of them: 2e-7, 9.5e9, 1.25e22 ...
    m = np.array([2.0, 5.0, 9.0, 9.5, 1.25, 9.999999999999998])
    with np.errstate(over="ignore"):
        multiples = (m[:, None] * p[None, :]).ravel()
    assert_same_text(with_neighbours(multiples, ulps=1))


def test_notation_edges():
    """The first digit at 10^-7 / 10^-6 and 10^9 / 10^10: plain or d.ddde+X text."""
    edges = np.array([1e-7, 1e-6, 1e9, 1e10, 9.999999999e9, 1.5e-7, 1.23456789e-6,
                      123456789.5, 1234567890.125, 0.000001234, 999999999.9999999])
    assert_same_text(with_neighbours(edges, ulps=3))
    x = 10.0 ** RNG.uniform(-8, 11, 50_000)
    assert_same_text(np.concatenate([x, np.round(x, 3), np.round(x, 7)]))


def test_subnormals_and_extremes():
    sub = RNG.integers(1, 2**52, 50_000, dtype=np.uint64).view(np.float64)
    small = np.array([5e-324, 1e-323, 1.5e-323, 2.2250738585072009e-308,
                      2.2250738585072014e-308, 4.9406564584124654e-324])
    big = np.array([1.7976931348623157e308, 8.98846567431158e307, 1e308, 2.0**1023])
    assert_same_text(np.concatenate([sub, -sub, with_neighbours(small, 3),
                                     with_neighbours(big, 3)]))


def test_integers_to_two_to_the_53_and_beyond():
    ints = np.concatenate([np.arange(-1000, 1001), RNG.integers(0, 2**53, 50_000),
                           RNG.integers(0, 10**6, 20_000)]).astype(np.float64)
    twos = np.array([2.0**k for k in range(0, 80)])
    tens = np.array([10.0**k for k in range(0, 23)])
    assert_same_text(np.concatenate([ints, with_neighbours(twos, 2), with_neighbours(tens, 2),
                                     RNG.integers(2**53, 2**63, 20_000).astype(np.float64)]))


def test_seventeen_digit_values():
    x = RNG.uniform(0.0, 1.0, 100_000) * 10.0 ** RNG.integers(-30, 30, 100_000)
    seventeen = np.array([v for v in x.tolist() if len(repr(v).split("e")[0].strip("-0.")
                                                       .replace(".", "")) == 17])
    assert seventeen.size > 10_000  # about half of uniform doubles need 17 digits
    assert_same_text(seventeen)


def test_same_text_as_the_stdlib_engine():
    """The stdlib engine (repr-based) gives the same cells: a third implementation."""
    v = np.concatenate([RNG.integers(0, 2**64, 5000, dtype=np.uint64).view(np.float64),
                        with_neighbours(np.array([1e-7, 1e-6, 1e9, 1e10, 5e-324]), 2)])
    assert format_floats(v) == [s.encode() for s in _format_floats(v)]


@pytest.fixture(scope="module")
def sweep_files(tmp_path_factory):
    """A real sweep (both kinematics, metatarsal models, heel heights) to CSV and Parquet."""
    folder = tmp_path_factory.mktemp("csv_text")
    params = footqp.load_parameters()
    grid = grid_table(beta_deg="-5:5:0.37", heel_height_cm="0:9:1.5", alpha_deg="0.5,10,25",
                      metatarsals="flexible,rigid", floor_offset2_cm="0,0.15")
    run_sweep(params, grid, out=folder / "s.csv", progress=False, chunk_size=1000)
    run_sweep(params, grid, out=folder / "s.parquet", progress=False, chunk_size=1000)
    return folder / "s.csv", folder / "s.parquet", grid


def test_sweep_csv_is_pyarrows_text_and_reads_back_bit_for_bit(sweep_files):
    import pyarrow.parquet as pq

    csv_path, pq_path, _ = sweep_files
    table = pq.read_table(pq_path)
    names = table.column_names
    columns = {k: table.column(k).to_numpy(zero_copy_only=False) for k in names}
    for k in names:
        if table.schema.field(k).type == pa.float64():
            columns[k] = np.where(table.column(k).is_null().to_numpy(zero_copy_only=False),
                                  np.nan, table.column(k).fill_null(np.nan).to_numpy())
    strings = [table.schema.field(k).type == pa.string() for k in names]
    m = table.num_rows
    new = b"".join(bytes(memoryview(p)) for p in csv_block_bytes(columns, names, strings, m))
    # the writer's former route: every float column cast to text, then pyarrow's writer
    batch = record_batch(table.schema, columns)
    text = pa.RecordBatch.from_arrays(
        [c if c.type == pa.string() else pc.cast(c, pa.string()) for c in batch.columns],
        names=names)
    sink = pa.BufferOutputStream()
    pcsv.write_csv(text, sink, write_options=_OPTIONS)
    old = sink.getvalue().to_pybytes()
    assert new == old
    data = csv_path.read_bytes()
    assert data == (",".join(names) + "\n").encode() + old
    back = pcsv.read_csv(csv_path, convert_options=pcsv.ConvertOptions(
        column_types={k: table.schema.field(k).type for k in names}))
    for k in names:
        if table.schema.field(k).type == pa.float64():
            a = back.column(k).fill_null(np.nan).to_numpy()
            b = columns[k]
            assert np.array_equal(np.isnan(a), np.isnan(b)), k
            ok = ~np.isnan(b)
            assert np.array_equal(a[ok].view(np.uint64), b[ok].view(np.uint64)), k
        else:
            assert back.column(k).to_pylist() == table.column(k).to_pylist(), k


def test_sweep_csv_to_stdout_is_the_same_bytes(sweep_files, capsysbinary):
    """Streamed to stdout (the reused buffers written as they are) or to a file: one text."""
    csv_path, _, grid = sweep_files
    run_sweep(footqp.load_parameters(), grid, out=None, progress=False, chunk_size=1000)
    assert capsysbinary.readouterr().out == csv_path.read_bytes()


def test_text_columns_pyarrow_must_write_go_to_pyarrow():
    """Many distinct values, a value that is not ``str`` or would need quotes: no bytes
    from the compiled formatter (pyarrow writes, or refuses, that block)."""
    names, strings = ["x", "status"], [False, True]
    x = np.arange(20.0)

    def text_of(status):
        return csv_block_bytes({"x": x, "status": np.array(status, dtype=object)}, names,
                               strings, 20)

    assert text_of([f"s{i}" for i in range(20)]) is None
    assert text_of([None] * 20) is None
    assert text_of(["a,b"] * 20) is None
    parts = text_of(["ok", "flagged"] * 10)
    text = b"".join(bytes(memoryview(p)) for p in parts)
    assert text.split(b"\n")[:3] == [b"0,ok", b"1,flagged", b"2,ok"]
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(2) as pool:  # two halves, the same bytes
        halves = csv_block_bytes({"x": x, "status": np.array(["ok", "flagged"] * 10,
                                                             dtype=object)},
                                 names, strings, 20, pool)
    assert len(halves) == 2 and b"".join(bytes(memoryview(p)) for p in halves) == text


def test_rows_of_short_and_long_cells_are_written_whole():
    """Each number's leading digits are written 8 bytes at a time, the bytes past its end
    overwritten by the cells after it: rows mixing one-digit numbers, 17-digit ones,
    NaN (empty cells) and text, in every order, give pyarrow's CSV bytes exactly, and a
    buffer reused from a longer block leaves nothing of it behind."""
    rng = np.random.default_rng(5)
    n = 4000
    kinds_of = [
        lambda: rng.integers(0, 10, n).astype(float),  # one digit
        lambda: rng.random(n),  # 16-17 digits
        lambda: np.where(rng.random(n) < 0.5, np.nan, rng.integers(0, 10**9, n) * 1.0),
        lambda: 10.0 ** rng.uniform(-12, 25, n) * rng.choice([-1, 1], n),
        lambda: np.full(n, 7.0),
    ]
    names = [f"c{j}" for j in range(9)] + ["t"]
    floats = {f"c{j}": kinds_of[int(rng.integers(0, len(kinds_of)))]() for j in range(9)}
    floats["c8"] = rng.integers(0, 10, n).astype(float)  # a short number last in the row
    text = np.array(["ab", "c"], dtype=object)[rng.integers(0, 2, n)]
    columns = {**floats, "t": text}
    strings = [False] * 9 + [True]
    schema = pa.schema([pa.field(k, pa.string() if k == "t" else pa.float64())
                        for k in names])
    batch = record_batch(schema, columns)
    cols = [c if c.type == pa.string() else pc.cast(c, pa.string()) for c in batch.columns]
    sink = pa.BufferOutputStream()
    pcsv.write_csv(pa.RecordBatch.from_arrays(cols, names=names), sink, write_options=_OPTIONS)
    want = sink.getvalue().to_pybytes()
    buffers = [None, None]
    longer = {k: (np.full(2 * n, 0.12345678901234567) if k != "t"
                  else np.array(["ab"] * 2 * n, dtype=object)) for k in names}
    csv_block_bytes(longer, names, strings, 2 * n, None, buffers)  # fills the buffers
    for pool in (None, _Pool()):
        parts = csv_block_bytes(columns, names, strings, n, pool, buffers)
        assert b"".join(p.tobytes() for p in parts) == want


class _Pool:
    """An executor that runs each call in turn (the halves, in this thread)."""

    def map(self, fn, *iterables):
        return [fn(*args) for args in zip(*iterables, strict=True)]
