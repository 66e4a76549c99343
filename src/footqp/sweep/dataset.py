"""A sweep written as a partitioned Parquet dataset: one part per block, by whoever solved it.

``out`` ending in ``/`` (or an existing directory) selects it.  Each block is
solved **and written** by one task (:func:`solve_and_write`, a Dask task with
``workers`` / ``scheduler``, else a plain call), as ``part-000123.parquet`` of
block 123, so no rows funnel through the client.  The parts, read in name
order (``pyarrow.parquet.read_table(out)``), are row for row the table a
serial run writes to one file.

Atomic like a single file: parts go to a temporary directory beside ``out``,
which replaces ``out`` only when every block solved (an existing dataset is
untouched until then).  On an error or an interruption the parts before the
first unsolved row are kept in ``<out>.partial/`` (the part of the failing block
holding its rows before the bad one); parts of later blocks are removed.  With a
real cluster, ``out`` must be on a file system every worker sees.
"""

from __future__ import annotations

import contextlib
import os
import re
import secrets
import shutil
import stat
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .._atomic import atomic_output, fsync_dir, fsync_file
from .errors import SweepError
from .tables import PARQUET_HINT
from .writers import arrow_table, parquet_options, parquet_schema, partial_path

__all__ = ["Dataset", "is_dataset_target", "pack_block", "solve_and_write",
           "solve_and_write_rows", "unpack_block"]

_PART = re.compile(r"^part-(\d{6})\.parquet$")


def is_dataset_target(out) -> bool:
    """``out`` names a dataset directory: it ends with a separator or is a directory."""
    if out is None:
        return False
    text = os.fspath(out)
    return text.endswith(("/", os.sep)) or os.path.isdir(text)


def part_name(index: int) -> str:
    return f"part-{index:06d}.parquet"


def write_part(folder: str, index: int, names, metadata, columns) -> int:
    """Write one part atomically inside ``folder``; returns its rows."""
    try:
        import pyarrow.parquet as pq
    except ImportError as exc:  # pragma: no cover
        raise ImportError(PARQUET_HINT) from exc
    schema = parquet_schema(names, metadata)
    table = arrow_table(schema, columns)
    # atomic (footqp._atomic): a part appears whole or not at all; after an abort moved
    # the folder away, the temporary file's directory is gone and nothing is written.
    # No fsync here: the parts are flushed once, before the folder is published
    # (Dataset._sync; an fsync per part right after writing it cost 0.5 s per 10^6 rows)
    # a failed write is one SweepError naming the part (not a lost worker's OSError)
    with atomic_output(os.path.join(folder, part_name(index)), fsync=False,
                       error=SweepError) as fh:
        pq.write_table(table, fh, **parquet_options(names))
    return table.num_rows


class _Packed(NamedTuple):
    """A text column of a task's block: its distinct values and a code per row."""

    values: list
    codes: np.ndarray


def pack_block(block: dict) -> dict:
    """A block as a Dask task ships it: each text column as codes into its values.

    Pickling an object array of 65,536 strings costs ~0.08 s per column, and the
    three categoricals made each task's round trip 0.26 s instead of 0.02 s (more than
    solving the block); codes pickle as one buffer.  Only columns of plain ``str``
    values are packed (exact equality), the others travel as they are;
    :func:`unpack_block` restores the same object arrays.
    """
    out = {}
    for k, v in block.items():
        if isinstance(v, np.ndarray) and v.dtype == object and v.ndim == 1:
            values = list(dict.fromkeys(v.tolist()))
            if len(values) <= 255 and all(type(x) is str for x in values):
                codes = np.zeros(v.size, dtype=np.uint8)
                for i, x in enumerate(values[1:], 1):
                    codes[v == x] = i
                out[k] = _Packed(values, codes)
                continue
        out[k] = v
    return out


def unpack_block(block: dict) -> dict:
    """The block :func:`pack_block` packed, text columns as object arrays again."""
    return {k: (np.array(v.values, dtype=object)[v.codes] if isinstance(v, _Packed) else v)
            for k, v in block.items()}


def solve_and_write(params, block, start, joint_columns, folder, index, names, metadata,
                    keep_columns=()):
    """Solve one block and write its solved rows as part ``index`` (a Dask task).

    Returns ``(n_ok, error, counts, fallback, max_residual, kept)``: only small
    summaries travel back, plus the columns ``keep_columns`` (for a plot).
    """
    from .blocks import solve_block

    block = unpack_block(block)  # a no-op on a plain block (the serial path)
    res, n_ok, err, counts = solve_block(params, block, start, joint_columns)
    cols = {k: v[:n_ok] for k, v in block.items()}
    cols.update(res)
    if n_ok:
        write_part(folder, index, names, metadata, cols)
    fallback = int(np.sum(res["status"] != "solved")) if n_ok else 0
    residual = float(np.max(res["kkt_residual"])) if n_ok else 0.0
    kept = {k: cols[k] for k in keep_columns}
    return n_ok, err, counts, fallback, residual, kept


def solve_and_write_rows(params, source, start, stop, joint_columns, folder, index, names,
                         metadata, keep_columns=()):
    """:func:`solve_and_write` of rows ``start..stop-1`` of ``source`` (a Dask task).

    ``source`` is a :class:`~footqp.sweep.blocks.Source` over a grid, sent to every
    worker once: the task builds its own rows instead of receiving them.
    """
    return solve_and_write(params, source.block(start, stop), start, joint_columns, folder,
                           index, names, metadata, keep_columns)


class Dataset:
    """The temporary directory of a dataset run, committed or kept as ``.partial``."""

    def __init__(self, out):
        text = os.fspath(out).rstrip("/" + os.sep) or os.fspath(out)
        self.path = Path(text)  # the name asked for (its .partial goes beside it)
        # a symlink to a dataset is written through: its directory replaced, the link kept
        self.target = (Path(os.path.realpath(self.path)) if self.path.is_symlink()
                       else self.path)
        parent = self.target.parent if str(self.target.parent) else Path(".")
        if not parent.is_dir():
            raise SweepError(f"output {os.fspath(out)!r}: directory {os.fspath(parent)!r} does "
                             "not exist")
        self.mode = None  # a new directory: 0o777 less the umask (mkdir's)
        if self.target.exists():
            if not self.target.is_dir():  # a file, a device or a FIFO: never replaced
                raise SweepError(f"output {os.fspath(out)!r} is a file, not a dataset directory")
            self.mode = stat.S_IMODE(os.stat(self.target).st_mode)  # kept on replace
            foreign = [p.name for p in self.target.iterdir() if not _PART.match(p.name)]
            if foreign:
                raise SweepError(f"output {os.fspath(out)!r} holds files that are not parts of a "
                                 f"sweep dataset ({foreign[:3]}): refusing to replace it")
        self.tmp = parent / f".{self.target.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp"
        self.tmp.mkdir()
        if self.mode is not None:
            os.chmod(self.tmp, self.mode)
        self.rows = 0
        self.parts = 0

    @property
    def folder(self) -> str:
        return os.fspath(self.tmp)

    def sync_part(self, index: int) -> None:
        """Flush a finished part to disk now and drop it from the page cache.

        Called by the client of a distributed run as each part is reported written: it
        waits for the workers anyway, so the flush costs nothing there, and the flush of
        every part before the folder is published (:meth:`commit`) has only the last
        parts left.  Dropping the pages lets the workers' next parts reuse them (see
        :meth:`footqp._atomic.AtomicFile.stream_sync` for why that matters).  A part that
        is not there (no rows) is skipped; the publishing flush still checks them all.
        """
        path = self.tmp / part_name(index)
        try:
            fd = os.open(path, os.O_RDONLY)
        except FileNotFoundError:
            return
        try:
            os.fsync(fd)
            advise = getattr(os, "posix_fadvise", None)
            if advise is not None:
                with contextlib.suppress(OSError):  # advice only
                    advise(fd, 0, 0, os.POSIX_FADV_DONTNEED)
        finally:
            os.close(fd)

    def _sync(self) -> None:
        """Flush every part and the folder to disk before the folder is renamed."""
        for p in self.tmp.iterdir():
            if _PART.match(p.name):
                fsync_file(p)
        fsync_dir(self.tmp)

    def commit(self) -> str:
        """Put the finished dataset in place of ``out`` (an old one is removed after)."""
        self._sync()
        old = None
        if self.target.exists():
            old = self.target.with_name(f".{self.target.name}.{secrets.token_hex(4)}.old")
            os.replace(self.target, old)
        os.replace(self.tmp, self.target)
        fsync_dir(self.target.parent if str(self.target.parent) else Path("."))
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        return os.fspath(self.path) + os.sep

    def abort(self, keep_parts: int) -> str | None:
        """Keep parts ``0..keep_parts-1`` as ``<out>.partial/``; ``None`` if no rows are kept.

        The directory is first moved to a private name, so a task still running on a
        worker (cancelling does not stop it) cannot add a part after the cleanup: its
        rename into the old path fails.
        """
        work = self.tmp.with_name(self.tmp.name + ".abort")
        os.replace(self.tmp, work)
        self.tmp = work
        for p in self.tmp.iterdir():
            m = _PART.match(p.name)
            if m is None or int(m.group(1)) >= keep_parts:
                p.unlink(missing_ok=True)  # later blocks, temporary files
        import pyarrow.parquet as pq

        # the rows kept, counted from the parts themselves (their footers)
        self.rows = sum(pq.ParquetFile(p).metadata.num_rows for p in self.tmp.iterdir()
                        if _PART.match(p.name))
        if self.rows == 0:
            shutil.rmtree(self.tmp, ignore_errors=True)
            return None
        self._sync()
        named = Path(partial_path(self.path))
        partial = Path(os.path.realpath(named)) if named.is_symlink() else named
        if partial.exists() and not (partial.is_dir() or partial.is_file()):
            # a device or FIFO is never replaced
            raise SweepError(f"cannot keep the parts solved in {os.fspath(named)!r}: it is "
                             "a device or FIFO")
        if partial.is_dir():
            os.chmod(self.tmp, stat.S_IMODE(os.stat(partial).st_mode))  # its mode kept
            shutil.rmtree(partial)
        elif partial.exists():
            partial.unlink()
        os.replace(self.tmp, partial)
        return os.fspath(named) + os.sep
