"""Long outputs go to disk as they are written (``AtomicFile.stream_sync``), and a write
that fails anywhere (opening, mid-table, the footer) is one ``SweepError`` naming the file.
"""

from __future__ import annotations

import errno
import os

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
