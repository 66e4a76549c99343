"""Long outputs go to disk as they are written (``AtomicFile.stream_sync``), and a write
that fails anywhere (opening, mid-table, the footer) is one ``SweepError`` naming the file.
"""

from __future__ import annotations

import errno
import os

import numpy as np
import pytest

from footqp import _atomic
from footqp._atomic import AtomicFile
from footqp.sweep import SweepError, grid_table, run_sweep


@pytest.fixture
def synced(monkeypatch):
    """Record (and still do) every fdatasync / posix_fadvise(DONTNEED)."""
    calls = []
    sync = getattr(os, "fdatasync", os.fsync)
    advise = getattr(os, "posix_fadvise", None)

    def fdatasync(fd):
        calls.append(("sync", os.fstat(fd).st_size))
        sync(fd)

    monkeypatch.setattr(os, "fdatasync", fdatasync, raising=False)
    if advise is not None:
        def fadvise(fd, offset, length, advice):
            calls.append(("drop", offset, length, advice))
            advise(fd, offset, length, advice)

        monkeypatch.setattr(os, "posix_fadvise", fadvise)
    return calls


def test_every_threshold_of_bytes_is_synced_and_dropped_and_the_file_is_whole(tmp_path,
                                                                             synced):
    target = tmp_path / "big.bin"
    af = AtomicFile(target)
    fh = af.open()
    data = os.urandom(10_000)
    for i in range(0, len(data), 700):
        fh.write(data[i:i + 700])
        af.stream_sync(every=2_000)
    syncs = [c for c in synced if c[0] == "sync"]
    assert len(syncs) == 4  # at 2100, 4200, 6300, 8400 bytes: each once 2000 more are in
    assert [s[1] for s in syncs] == [2100, 4200, 6300, 8400]  # the data was on the file
    if hasattr(os, "posix_fadvise"):
        drops = [c for c in synced if c[0] == "drop"]
        assert [d[2] for d in drops] == [2100, 4200, 6300, 8400]
        assert all(d[1] == 0 and d[3] == os.POSIX_FADV_DONTNEED for d in drops)
    af.commit()
    assert target.read_bytes() == data


def test_not_for_a_file_the_caller_syncs_nor_below_the_threshold(tmp_path, synced):
    af = AtomicFile(tmp_path / "part.bin", fsync=False)
    af.open().write(b"x" * 5000)
    af.stream_sync(every=10)
    af.commit()
    af = AtomicFile(tmp_path / "small.bin")
    af.open().write(b"x" * 5000)
    af.stream_sync()  # the default threshold (32 MB) is not reached
    af.commit()
    assert not synced


def test_an_io_error_of_the_sync_is_raised(tmp_path, monkeypatch):
    def broken(fd):
        raise OSError(errno.EIO, "Input/output error")

    monkeypatch.setattr(os, "fdatasync", broken, raising=False)
    monkeypatch.setattr(os, "fsync", broken)
    af = AtomicFile(tmp_path / "x.bin")
    af.open().write(b"y" * 100)
    with pytest.raises(OSError, match="Input/output"):
        af.stream_sync(every=10)
    af.discard()
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_a_sweep_synced_block_by_block_writes_the_same_file(foot_params, tmp_path,
                                                             monkeypatch, synced, fmt):
    if fmt == "parquet":
        pytest.importorskip("pyarrow")
    g = grid_table(beta_deg="-3:3:0.01", heel_height_cm="0,1.5", alpha_deg=10)
    plain = tmp_path / f"plain.{fmt}"
    run_sweep(foot_params, g, out=plain, chunk_size=64)
    assert not [c for c in synced if c[0] == "sync"]  # 1,202 rows: below 32 MB
    monkeypatch.setattr(_atomic, "STREAM_SYNC_BYTES", 4096)
    if fmt == "parquet":
        from footqp.sweep import writers

        monkeypatch.setattr(writers, "ROW_GROUP_ROWS", 128)  # bytes reach the file often
    streamed = tmp_path / f"streamed.{fmt}"
    run_sweep(foot_params, g, out=streamed, chunk_size=64)
    syncs = [c[1] for c in synced if c[0] == "sync"]
    assert len(syncs) >= 5 and syncs == sorted(syncs)
    if fmt == "csv":
        assert streamed.read_bytes() == plain.read_bytes()
    else:
        import pyarrow.parquet as pq

        assert pq.read_table(streamed).equals(pq.read_table(plain))


class _FullAfter:
    """A file object that takes ``room`` bytes, then fails as a full disk does."""

    def __init__(self, path, room):
        self._fh = open(path, "wb")
        self.room = room
        self.closed = False

    def write(self, data):
        n = len(memoryview(data).cast("B"))
        if n > self.room:
            raise OSError(errno.ENOSPC, "No space left on device")
        self.room -= n
        return self._fh.write(data)

    def tell(self):
        return self._fh.tell()

    def flush(self):
        self._fh.flush()

    def close(self):
        self.closed = True
        self._fh.close()


@pytest.mark.parametrize("room", [0, 3000, 200_000])
def test_parquet_disk_full_at_the_start_or_mid_table_is_one_sweep_error_and_no_file(
        foot_params, tmp_path, monkeypatch, room):
    pa = pytest.importorskip("pyarrow")
    from footqp.sweep import writers

    real = pa.OSFile

    def full(path, mode="r"):
        if mode != "w":
            return real(path, mode)
        return pa.PythonFile(_FullAfter(path, room), mode="w")

    monkeypatch.setattr(pa, "OSFile", full)
    monkeypatch.setattr(writers, "ROW_GROUP_ROWS", 256)
    out = tmp_path / "out.parquet"
    g = grid_table(beta_deg="-4:4:0.002", alpha_deg=10)  # 4,001 rows, ~600 kB
    with pytest.raises(SweepError, match=r"cannot write .*out\.parquet.*No space left") as info:
        run_sweep(foot_params, g, out=out, chunk_size=500)
    text = str(info.value)
    assert "\n" not in text
    assert not out.exists()
    # pyarrow closes a writer whose row group failed without a footer: such a file is
    # never kept as the partial (a partial must read back); the rows are reported lost
    assert list(tmp_path.iterdir()) == []
    assert text.endswith("[no output written]") and info.value.partial is None


def test_parquet_and_csv_to_a_folder_whose_name_is_not_utf8(foot_params, tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    folder = os.path.join(os.fsencode(tmp_path), b"runs-\xff")
    os.mkdir(folder)
    g = grid_table(beta_deg="-1:1:0.5", alpha_deg=10)
    for fmt in ("parquet", "csv"):
        out = os.fsdecode(os.path.join(folder, f"o.{fmt}".encode()))
        summary = run_sweep(foot_params, g, out=out)
        assert summary.rows == 5
        if fmt == "parquet":
            with open(out, "rb") as fh:
                assert pq.read_table(fh).num_rows == 5


@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_a_failed_sync_keeps_no_file_whose_pages_may_be_lost(foot_params, tmp_path,
                                                               monkeypatch, fmt):
    """After a failed fdatasync Linux may drop the written pages and report success on the
    next fsync: the rows are not kept as a partial that looks whole."""
    if fmt == "parquet":
        pytest.importorskip("pyarrow")
        from footqp.sweep import writers

        monkeypatch.setattr(writers, "ROW_GROUP_ROWS", 128)
    calls = []

    def once(fd):
        calls.append(fd)
        if len(calls) == 2:
            raise OSError(errno.EIO, "Input/output error")

    monkeypatch.setattr(os, "fdatasync", once, raising=False)
    monkeypatch.setattr(_atomic, "STREAM_SYNC_BYTES", 4096)
    out = tmp_path / f"out.{fmt}"
    with pytest.raises(SweepError, match=r"cannot write .*Input/output error") as info:
        run_sweep(foot_params, grid_table(beta_deg="-3:3:0.005", alpha_deg=10), out=out,
                  chunk_size=100)
    assert str(info.value).endswith("[no output written]")
    assert list(tmp_path.iterdir()) == []


_FULL_DISK_CHILD = r"""
import resource, sys
import footqp
from footqp.sweep import grid_table, run_sweep
out, chunk = sys.argv[1], int(sys.argv[2])
p = footqp.load_parameters()
run_sweep(p, grid_table(beta_deg="0:1:0.5", alpha_deg=10), out=out + ".warm.csv")
resource.setrlimit(resource.RLIMIT_FSIZE, (60_000, 60_000))  # a file may not grow past it
try:
    run_sweep(p, grid_table(beta_deg="-4:4:0.01", alpha_deg=10), out=out, chunk_size=chunk)
except Exception as exc:
    print(type(exc).__name__, exc)
"""


@pytest.mark.parametrize("chunk", [1, 16, 64])
def test_csv_on_a_full_disk_keeps_every_whole_block_written_before(tmp_path, chunk):
    """A real refusal (RLIMIT_FSIZE: EFBIG), blocks smaller than a write buffer: the
    partial holds the blocks before the one refused, whole, and the message counts them."""
    import subprocess
    import sys

    out = tmp_path / "out.csv"
    got = subprocess.run([sys.executable, "-c", _FULL_DISK_CHILD, str(out), str(chunk)],
                         capture_output=True, text=True, timeout=300)
    text = got.stdout.strip().splitlines()[-1]
    assert text.startswith("SweepError cannot write") and "File too large" in text, text
    partial = tmp_path / "out.csv.partial"
    lines = partial.read_bytes().splitlines()
    rows = len(lines) - 1
    assert f"[the {rows} rows solved before it are in {partial}]" in text
    assert rows > 0 and rows % chunk == 0 and partial.stat().st_size <= 60_000
    assert all(line.count(b",") == lines[0].count(b",") for line in lines)
    assert not out.exists()


def test_an_error_that_is_not_a_write_is_not_called_one(foot_params, tmp_path, monkeypatch):
    from footqp.sweep import run as run_mod

    real = run_mod.solve_block
    seen = []

    def lost_worker(*args, **kw):
        seen.append(1)
        if len(seen) == 3:
            raise ConnectionResetError(104, "Connection reset by peer")
        return real(*args, **kw)

    monkeypatch.setattr(run_mod, "solve_block", lost_worker)
    out = tmp_path / "out.csv"
    with pytest.raises(ConnectionResetError):
        run_sweep(foot_params, grid_table(beta_deg="-1:1:0.01", alpha_deg=10), out=out,
                  chunk_size=50)


def test_a_partial_that_cannot_be_kept_says_why_and_where_the_rows_are(foot_params,
                                                                       tmp_path):
    from footqp.errors import LoadCaseError

    (tmp_path / "out.csv.partial").mkdir()  # in the way of the partial file
    cols = {"beta_deg": np.r_[np.zeros(30), 60.0], "alpha_deg": 10.0}
    with pytest.raises(LoadCaseError, match=r"data row 31") as info:
        run_sweep(foot_params, cols, out=tmp_path / "out.csv", chunk_size=10)
    text = str(info.value)
    assert "could not be kept" in text and "directory" in text
    left = text.rsplit("they are in ", 1)[1].rstrip("]")
    assert os.path.exists(left)
    with open(left) as fh:
        assert len(fh.read().splitlines()) == 1 + 30


def test_grid_text_axes_keep_their_type_in_every_block():
    g = grid_table(metatarsals="flexible,rigid", kinematics="exact", beta_deg="-1:1:1")
    for start, stop in [(0, 2), (2, 4), (0, 6), (3, 6)]:
        block = g.block(start, stop)
        for k in ("metatarsals", "kinematics"):
            assert block[k].dtype == object and all(type(x) is str for x in block[k]), k
    assert g["kinematics"].dtype == object and type(g["kinematics"][0]) is str


def test_out_of_memory_solving_a_block_is_one_error_and_keeps_the_blocks_before(
        foot_params, tmp_path, monkeypatch):
    from footqp.sweep import run as run_mod

    real = run_mod.solve_block
    seen = []

    def no_memory(*args, **kw):
        seen.append(1)
        if len(seen) == 3:
            raise MemoryError("Unable to allocate 57.2 MiB")
        return real(*args, **kw)

    monkeypatch.setattr(run_mod, "solve_block", no_memory)
    out = tmp_path / "out.csv"
    with pytest.raises(SweepError, match=r"out of memory .*smaller chunk_size") as info:
        run_sweep(foot_params, grid_table(beta_deg="-1:1:0.01", alpha_deg=10), out=out,
                  chunk_size=50)
    assert "[the 100 rows solved before it are in" in str(info.value)
    assert len((tmp_path / "out.csv.partial").read_bytes().splitlines()) == 1 + 100


def test_a_partial_fifo_no_one_reads_does_not_hang(foot_params, tmp_path):
    """The partial would be written into a FIFO: with no reader the open fails at once
    (SIGINT and SIGTERM are ignored while the partial is kept: a blocking open would
    wait for ever), and the message says where the rows are."""
    from footqp.errors import LoadCaseError

    os.mkfifo(tmp_path / "out.csv.partial")
    cols = {"beta_deg": np.r_[np.zeros(30), 60.0], "alpha_deg": 10.0}
    with pytest.raises(LoadCaseError, match=r"data row 31") as info:
        run_sweep(foot_params, cols, out=tmp_path / "out.csv", chunk_size=10)
    text = str(info.value)
    assert "could not be kept" in text
    left = text.rsplit("they are in ", 1)[1].rstrip("]")
    with open(left) as fh:
        assert len(fh.read().splitlines()) == 1 + 30


def test_rows_written_into_a_fifo_before_an_error_are_counted(foot_params, tmp_path):
    import threading

    from footqp.errors import LoadCaseError

    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)
    got = []
    reader = threading.Thread(target=lambda: got.append(open(fifo, "rb").read()))
    reader.start()
    cols = {"beta_deg": np.r_[np.zeros(30), 60.0], "alpha_deg": 10.0}
    with pytest.raises(LoadCaseError) as info:
        run_sweep(foot_params, cols, out=fifo, chunk_size=10)
    reader.join(30)
    assert f"[the 30 rows before it were written to {fifo}]" in str(info.value)
    assert len(got[0].splitlines()) == 1 + 30
