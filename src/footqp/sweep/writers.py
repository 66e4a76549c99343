"""Atomic table writers: CSV (stdlib, or pyarrow when installed) and Parquet (pyarrow).

A writer to a file writes to a temporary file beside the target (same
directory, so the rename is atomic; :mod:`footqp._atomic`: a symlink is written
through, a device or FIFO written into, a replaced file keeps its mode) and
touches the target only in :meth:`TableWriter.commit`, which renames the
finished file into place.
:meth:`TableWriter.abort` keeps what was written as ``<out>.partial`` (a valid,
closed file: a Parquet footer is written) or removes the temporary file when
nothing was written.  CSV to stdout is streamed (no file to protect).

CSV is plain: the header is the column names, numbers are written so that they
read back to the same double (pyarrow's shortest round-trip digits, written by the
compiled formatter :mod:`footqp.sweep._float_text` byte for byte as pyarrow's cast and
CSV writer write them; the stdlib engine writes the same text), NaN is an empty cell.
Parquet stores each column's unit in its field metadata (``unit``) and all of
them, as JSON, in the schema metadata under ``footqp.units``.
"""

from __future__ import annotations

import contextlib
import csv
import errno
import json
import math
import os
import stat
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from .._atomic import AtomicFile, resolve_output
from .columns import CATEGORICAL_COLUMNS, one_value, unit_of
from .errors import SweepError, write_error
from .tables import PARQUET_HINT

__all__ = ["TableWriter", "partial_path"]

_STRINGS = {*CATEGORICAL_COLUMNS, "status"}
#: Rows per Parquet row group: blocks are gathered to this size.  The writer keeps
#: ~23 kB of metadata per row group until the footer is written: a row group per
#: 8192-row block made that 28 MB for 10^7 rows (growing with the table).
ROW_GROUP_ROWS = 65536


def partial_path(out) -> str:
    """Where a failed or interrupted run keeps its rows: ``<out>.partial``."""
    return os.fspath(out) + ".partial"


def text_columns(names) -> list[str]:
    """The text columns (categoricals, ``status``); every other column is float64."""
    return [k for k in names if k in _STRINGS]


def parquet_options(names) -> dict:
    """Writer options: dictionary encoding for the text columns only (on float columns it
    costs ~8x the write time and makes the file larger), min/max statistics for the
    inputs only (what a reader filters on; on the results they cost half the write)."""
    from .columns import result_columns

    results = set(result_columns())
    return {"use_dictionary": text_columns(names),
            "write_statistics": [k for k in names if k not in results]}


def parquet_schema(names, metadata: Mapping[str, str] | None = None):
    """The Arrow schema of a sweep table: float64 / text, each field with its unit."""
    import pyarrow as pa

    fields = [pa.field(k, pa.string() if k in _STRINGS else pa.float64(),
                       metadata={"unit": unit_of(k)}) for k in names]
    meta = {"footqp.units": json.dumps({k: unit_of(k) for k in names})}
    meta.update(metadata or {})
    return pa.schema(fields, metadata=meta)


def arrow_table(schema, columns: Mapping[str, np.ndarray]):
    """Columns as an Arrow table of ``schema`` (NaN -> null: an empty CSV cell)."""
    import pyarrow as pa

    return pa.Table.from_batches([record_batch(schema, columns)], schema=schema)


def record_batch(schema, columns: Mapping[str, np.ndarray]):
    """Columns as one Arrow record batch of ``schema`` (NaN -> null: an empty CSV cell).

    Built from the NumPy buffers (:func:`float_array`, :func:`string_array`), not with
    ``pyarrow.array``: that imports pandas on every call when it is installed (~1 s and
    ~60 MB the first time, for nothing here) and goes through a Python list for text.
    """
    import pyarrow as pa

    arrays = [string_array(pa, columns[f.name]) if f.type == pa.string()
              else float_array(pa, columns[f.name]) for f in schema]
    return pa.RecordBatch.from_arrays(arrays, schema=schema)


def float_array(pa, values):
    """A float64 Arrow array on the NumPy buffer (no copy when contiguous), NaN as null."""
    v = np.ascontiguousarray(values, dtype=np.float64)
    nan = np.isnan(v)
    n_null = int(np.count_nonzero(nan))
    valid = None
    if n_null:
        valid = pa.py_buffer(np.packbits(~nan, bitorder="little"))
    return pa.Array.from_buffers(pa.float64(), v.size, [valid, pa.py_buffer(v)],
                                 null_count=n_null)


def _repeated(pa, b: bytes, n: int):
    """A string array of ``n`` times the UTF-8 bytes ``b``."""
    offsets = np.arange(n + 1, dtype=np.int32) * np.int32(len(b))
    return pa.Array.from_buffers(pa.string(), n, [None, pa.py_buffer(offsets),
                                                  pa.py_buffer(b * n)])


def _listed(pa, items: list):
    """A string array of a list of ``str`` (without pyarrow.array, which imports pandas)."""
    if not all(isinstance(x, str) for x in items):
        return pa.array(items, type=pa.string())  # not text: pyarrow says what is wrong
    enc = [x.encode() for x in items]
    offsets = np.zeros(len(enc) + 1, dtype=np.int64)
    np.cumsum(np.fromiter(map(len, enc), dtype=np.int64, count=len(enc)), out=offsets[1:])
    if offsets[-1] >= 2**31:  # pragma: no cover - blocks are at most 10^6 rows
        return pa.array(items, type=pa.string())
    return pa.Array.from_buffers(pa.string(), len(enc), [
        None, pa.py_buffer(offsets.astype(np.int32)), pa.py_buffer(b"".join(enc))])


def _int_array(pa, values):
    """An int64 Arrow array on a NumPy buffer (no pyarrow.array: it imports pandas)."""
    v = np.ascontiguousarray(values, dtype=np.int64)
    return pa.Array.from_buffers(pa.int64(), v.size, [None, pa.py_buffer(v)])


_MAX_DISTINCT = 16


def text_codes(values: np.ndarray):
    """``(codes, distinct values' UTF-8 bytes)`` of an object column of at most
    ``_MAX_DISTINCT`` distinct ``str`` values, or ``None`` (many values, not ``str``).

    One ``==`` pass per distinct value (the categoricals and ``status`` have two or
    three).  Shared by the Arrow text arrays (:func:`string_array`) and the compiled
    CSV formatter (:mod:`footqp.sweep._float_text`), so both read a column alike.
    """
    v = np.asarray(values, dtype=object).reshape(-1)
    n = v.size
    codes = np.zeros(n, dtype=np.int64)
    if n and type(v[0]) is str and (one_value(v) or bool(np.all(v == v[0]))):
        return codes, [v[0].encode()]
    distinct: list[bytes] = []
    left = np.ones(n, dtype=bool)
    start = 0
    while start < n:
        x = v[start]
        if type(x) is not str or len(distinct) == _MAX_DISTINCT:
            return None
        same = v == x
        codes[same] = len(distinct)
        distinct.append(x.encode())
        left &= ~same
        nxt = np.flatnonzero(left[start:])
        start = start + int(nxt[0]) if nxt.size else n
    return codes, distinct


def string_array(pa, values):
    """A string Arrow array of a column of few distinct ``str`` values (codes -> bytes,
    :func:`text_codes`); anything else (many values, not ``str``) goes through a list.
    """
    v = np.asarray(values, dtype=object)
    n = v.size
    if (n and type(v[0]) is str and len(v[0]) * n < 2**31
            and (one_value(v) or bool(np.all(v == v[0])))):
        return _repeated(pa, v[0].encode(), n)  # one value (a constant column)
    got = text_codes(v)
    if got is None:
        return _listed(pa, v.tolist())
    codes, distinct = got
    lengths = np.array([len(b) for b in distinct] or [0], dtype=np.int64)
    row_len = lengths[codes]
    offsets = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(row_len, out=offsets[1:])
    if offsets[-1] >= 2**31:  # pragma: no cover - blocks are at most 10^6 rows
        return _listed(pa, v.tolist())
    width = int(lengths.max()) if n else 0
    table = np.zeros((len(distinct) or 1, max(width, 1)), dtype=np.uint8)
    for i, b in enumerate(distinct):
        table[i, :len(b)] = np.frombuffer(b, dtype=np.uint8)
    data = table[codes][np.arange(max(width, 1)) < row_len[:, None]]
    return pa.Array.from_buffers(pa.string(), n, [None, pa.py_buffer(offsets.astype(np.int32)),
                                                  pa.py_buffer(np.ascontiguousarray(data))])


def _have_pyarrow() -> bool:
    try:
        import pyarrow.csv  # noqa: F401
    except ImportError:
        return False
    return True


def check_target(out) -> Path:
    """An output path that can be written (:func:`footqp._atomic.resolve_output`: not a
    directory, its directory exists and is writable); a symlink is written through."""
    target, st = resolve_output(out, error=SweepError)
    if st is not None and not stat.S_ISREG(st.st_mode):
        return target  # a device or FIFO: written into
    parent = target.parent if str(target.parent) else Path(".")
    if not os.access(parent, os.W_OK):
        raise SweepError(f"output {os.fspath(out)!r}: directory {os.fspath(parent)!r} is not "
                         "writable")
    return target


class TableWriter:
    """Appends blocks of rows to one CSV or Parquet table, one schema throughout.

    Parameters
    ----------
    out
        Target file, or ``None`` for CSV on stdout.
    fmt
        ``"csv"`` or ``"parquet"``.
    names
        Column names, in order; categoricals and ``status`` are text, the rest
        float64.
    csv_engine
        ``"pyarrow"`` (fast; the default when pyarrow is installed) or
        ``"stdlib"``.
    metadata
        Extra Parquet schema metadata (``str -> str``).
    """

    def __init__(self, out, fmt: str, names: Sequence[str], *, csv_engine: str | None = None,
                 metadata: Mapping[str, str] | None = None):
        self.names = list(names)
        self.fmt = fmt
        self.rows = 0
        self.target = None if out is None else Path(os.fspath(out))
        if out is not None:
            check_target(out)
        self._file: AtomicFile | None = None
        self._fh = None
        self._native = None  # Parquet: pyarrow's own handle on the temporary file
        self._w = None
        self._arrow_csv = False
        self._pool = None
        self._buffers: list = [None, None]  # CSV: the formatter's byte buffers, reused
        self._pending: list = []  # Parquet: record batches of the row group being gathered
        # Parquet: a row group failed to write; pyarrow's writer then closes without a
        # footer, so the file is not kept (a partial must be a file that reads back)
        self._broken = False
        self._pending_rows = 0
        self._done = False
        self._strings = [k in _STRINGS for k in self.names]
        if fmt == "parquet":
            if out is None:
                raise SweepError("a Parquet table needs an output file (out)")
            try:
                import pyarrow as pa
                import pyarrow.parquet as pq
            except ImportError as exc:
                raise ImportError(PARQUET_HINT) from exc
            self._pa = pa
            self.schema = self._schema(pa, metadata)
            self._fh = self._open()
            try:
                # a regular temporary file is written by pyarrow itself (its own handle on
                # it): a Python file object made every page write take the GIL back from
                # the solving thread (0.2-0.4 s per 10^6 rows here); a device or FIFO
                # target is written through the file object opened on it
                self._native = (pa.OSFile(os.fsencode(self.tmp), mode="w")  # any file name
                                if self.tmp is not None else None)
                self._w = pq.ParquetWriter(self._native or self._fh, self.schema,
                                           **parquet_options(self.names))
            except BaseException as exc:
                self._close_native()
                self._discard()
                raise self._io_error(exc) from exc
            return
        engine = csv_engine or ("pyarrow" if _have_pyarrow() else "stdlib")
        if engine not in ("pyarrow", "stdlib"):
            raise SweepError(f"csv_engine {engine!r}: must be 'pyarrow' or 'stdlib'")
        self.engine = engine
        if out is None:
            sys.stdout.flush()
            self._sink = sys.stdout.buffer
        else:
            self._fh = self._open()
            self._sink = self._fh
        # the header by hand: unquoted on every pyarrow version, the same for both engines
        try:
            self._sink.write((",".join(self.names) + "\n").encode())
        except BaseException as exc:
            self._discard()
            raise self._io_error(exc) from exc
        if engine == "pyarrow":
            import pyarrow as pa
            import pyarrow.compute as pc
            import pyarrow.csv as pcsv

            self._pa, self._pc, self._pcsv = pa, pc, pcsv
            self.schema = self._schema(pa, None)
            self._text_schema = pa.schema([pa.field(k, pa.string()) for k in self.names])
            self._csv_options = pcsv.WriteOptions(include_header=False, quoting_style="none")
            self._arrow_csv = True  # a block is formatted in memory, then written at once

    def _io_error(self, exc: BaseException) -> BaseException:
        """An OS or Arrow error writing the output as a :class:`SweepError` naming it
        (:func:`~footqp.sweep.errors.write_error`)."""
        return write_error("stdout" if self.target is None else repr(os.fspath(self.target)),
                           exc)

    def _format_pool(self):
        """Two threads that format CSV rows (``pyarrow.compute.cast`` frees the GIL)."""
        if self._pool is None:
            from concurrent.futures import ThreadPoolExecutor

            self._pool = ThreadPoolExecutor(2, thread_name_prefix="footqp-csv-format")
        return self._pool

    def _open(self):
        """The temporary file beside the target (:mod:`footqp._atomic`)."""
        self._file = AtomicFile(self.target, error=SweepError)
        return self._file.open()

    @property
    def tmp(self) -> Path | None:
        """The temporary file being written (``None``: stdout, a device, or finished)."""
        return None if self._file is None else self._file.tmp

    def _schema(self, pa, metadata):
        return parquet_schema(self.names, metadata)

    # ------------------------------------------------------------------ write
    def write(self, columns: Mapping[str, np.ndarray]) -> None:
        """Append rows (every column of :attr:`names`, equal lengths).

        :func:`~footqp.sweep.run_sweep` calls this in its writer thread
        (:mod:`footqp.sweep.pipeline`), which signals never interrupt: a block is
        written whole.  Parquet gathers blocks into row groups of
        :data:`ROW_GROUP_ROWS` rows; :meth:`commit` / :meth:`abort` write the last
        one, so :attr:`rows` counts exactly the rows in the finished file.  A CSV
        block is formatted in memory, then written; the file is cut back to the
        block before if that fails.
        """
        if self._done:
            raise SweepError("the table writer is closed")
        m = len(columns[self.names[0]]) if self.names else 0
        if self.fmt == "parquet":
            if m:
                self._pending.append(record_batch(self.schema, columns))
                self._pending_rows += m
                self.rows += m
                if self._pending_rows >= ROW_GROUP_ROWS:
                    self._flush()
            return
        if self._arrow_csv:  # the block's text, then one write
            parts = self._csv_bytes(columns, m)
            if parts is None:  # a text column pyarrow must write (many values, not str...)
                parts = self._csv_text(record_batch(self.schema, columns))
            self._write_all(parts)
        elif m:
            self._write_all([self._stdlib_bytes(columns, m)])
        self.rows += m  # the block is in the file: counted before it is synced
        self._stream_sync()

    def _stream_sync(self) -> None:
        """Long outputs go to disk as they are written, out of the page cache
        (:meth:`footqp._atomic.AtomicFile.stream_sync`; the writer thread waits, not
        the solving).  A failed sync may have lost written pages (Linux drops them and
        a later fsync reports success): the file is then never kept."""
        if self._file is None or self._file.device:  # a device or FIFO: nothing to sync
            return
        try:
            self._file.stream_sync(self._raw_pos() if self._native is None
                                   else self._native.tell())
        except BaseException:
            self._broken = True
            raise

    def _close_native(self) -> None:
        native, self._native = self._native, None
        if native is not None and not native.closed:
            native.close()

    def _flush(self) -> None:
        """Write the gathered blocks as one Parquet row group."""
        if not self._pending:
            return
        table = self._pa.Table.from_batches(self._pending, schema=self.schema)
        self._pending, self._pending_rows = [], 0
        try:
            self._w.write_table(table, row_group_size=table.num_rows)
        except BaseException:
            self._broken = True
            raise
        self._stream_sync()

    def _csv_bytes(self, columns, m: int):
        """The CSV text of a block by :func:`~footqp.sweep._float_text.csv_block_bytes`,
        each half of the block
        formatted in its own thread; ``None``: pyarrow writes the block."""
        from ._float_text import csv_block_bytes

        return csv_block_bytes(columns, self.names, self._strings, m, self._format_pool(),
                               self._buffers)

    def _csv_text(self, batch):
        """The CSV text of a block, by pyarrow's CSV writer (a block the compiled formatter
        leaves to pyarrow).

        The writer formats a float column with ``cast(float64 -> string)`` (the shortest
        digits that read back exactly).  Each half of the block is cast and written to
        memory in its own thread (both free the GIL), and the halves joined: the same
        bytes in about half the time.
        """
        n = batch.num_rows
        if n < 2:
            return [self._csv_rows(batch)]
        h = n // 2
        return list(self._format_pool().map(self._csv_rows, (batch.slice(0, h),
                                                             batch.slice(h))))

    def _csv_rows(self, batch):
        """CSV text of some rows: floats cast to strings, then pyarrow's CSV writer."""
        pa = self._pa
        cols = [c if c.type == pa.string() else self._float_text(c) for c in batch.columns]
        text = pa.RecordBatch.from_arrays(cols, schema=self._text_schema)
        sink = pa.BufferOutputStream()
        self._pcsv.write_csv(text, sink, write_options=self._csv_options)
        return sink.getvalue()

    def _float_text(self, c):
        """``cast(c, string)``; a column of long runs of one value (a grid's slow axes, a
        constant, zeros) casts one value per run and repeats its text (``take``)."""
        pa, pc = self._pa, self._pc
        n = len(c)
        if n >= 64:
            # runs of the same bits: -0.0 is not 0.0 here, a NaN is its own run
            bits = np.frombuffer(c.buffers()[1], dtype=np.int64, count=c.offset + n)[c.offset:]
            starts = np.flatnonzero(bits[1:] != bits[:-1]) + 1
            if starts.size < n // 8:
                starts = np.concatenate([np.zeros(1, np.int64), starts])
                lengths = np.diff(np.append(starts, n))
                text = pc.cast(c.take(_int_array(pa, starts)), pa.string())
                return text.take(_int_array(pa, np.repeat(np.arange(starts.size), lengths)))
        return pc.cast(c, pa.string())

    def _raw_pos(self) -> int:
        return self._fh.raw.tell() if hasattr(self._fh, "raw") else self._fh.tell()

    def _write_all(self, parts) -> None:
        """Write a block's text (its parts in order); on a failure the file is cut back
        to the block before (never half a block in ``<out>.partial``).

        A file's blocks go to its raw (unbuffered) file, whole: a buffered writer keeps
        the bytes a full disk refused and fails again on every flush after, so the cut
        back (and then keeping the rows before it) would fail too.
        """
        if self._fh is None:
            for data in parts:
                self._sink.write(data)
            return
        raw = getattr(self._fh, "raw", None)
        if raw is None:  # a file object without a raw layer: written through it
            for data in parts:
                self._fh.write(data)
            return
        self._fh.flush()  # the header, written through the buffer, goes first
        try:
            pos = raw.tell()
        except OSError:  # a FIFO: nothing to cut back
            pos = None
        try:
            for data in parts:
                view = memoryview(data).cast("B")
                while view.nbytes:  # a raw write may take only part of it
                    n = raw.write(view)
                    if not n:
                        raise OSError(errno.EIO, "the file took no bytes")
                    view = view[n:]
        except BaseException:
            if pos is not None:
                with contextlib.suppress(OSError, ValueError):
                    os.ftruncate(raw.fileno(), pos)
                    raw.seek(pos)
            raise

    def _stdlib_bytes(self, columns, m: int) -> bytes:
        """The CSV text of a block by the stdlib engine."""
        texts = []
        plain = True
        for k, is_text in zip(self.names, self._strings, strict=True):
            if is_text:
                col = [str(x) for x in columns[k]]
                plain = plain and not any(_NEEDS_QUOTES.intersection(x) for x in set(col))
                texts.append(col)
            else:
                texts.append(_format_floats(np.asarray(columns[k], dtype=float)))
        rows = zip(*texts, strict=True)
        if plain:  # the usual case: no cell needs quoting, join directly (4x csv.writer)
            return ("\n".join(map(",".join, rows)) + "\n").encode()
        buf = _StrBuffer()  # pragma: no cover - categoricals and status are plain words
        csv.writer(buf, lineterminator="\n", quoting=csv.QUOTE_MINIMAL).writerows(rows)
        return buf.getvalue().encode()

    # ------------------------------------------------------------------ finish
    def _close(self) -> None:
        """Close the table (a Parquet footer); the file itself is finished by _file."""
        if self._done:
            return
        self._done = True
        if self._pool is not None:
            self._pool.shutdown()
        if self.fmt == "parquet":
            try:
                if not self._broken:
                    self._flush()  # the last row group: every row accepted is in the file
            finally:
                try:
                    if self._broken:
                        with contextlib.suppress(Exception):
                            self._w.close()
                    else:
                        self._w.close()
                finally:
                    self._close_native()  # then the file object's fsync covers it all
        if self._file is None:
            sys.stdout.flush()

    def commit(self) -> str | None:
        """Finish the table and rename it into place; returns the target (``None``: stdout).

        A symlink is written through (its target replaced), a device or FIFO written
        into, a replaced file keeps its mode (:mod:`footqp._atomic`).
        """
        try:
            self._close()
        except BaseException:
            self._discard()
            raise
        if self._broken:  # never publish a table whose row group failed
            self._discard()
            raise SweepError(f"cannot write {os.fspath(self.target)!r}: a row group failed "
                             "to write")
        if self._file is None:
            return None
        self._file.commit()
        self._file = None
        return os.fspath(self.target)

    def abort(self) -> str | None:
        """Finish what was written: keep it as ``<out>.partial`` if any row was written.

        Returns the partial file, or ``None`` (nothing kept, stdout, or a device: the
        rows went into it).
        """
        try:
            self._close()
        except BaseException:
            self._discard()
            raise
        if self._file is None:
            return None
        if self._broken:  # a row group failed: no valid table to keep
            self._discard()
            return None
        if self._file.device:  # the rows went into it: nothing to keep
            self._file.commit()
            self._file = None
            return None
        if self.rows == 0:
            self._discard()
            return None
        partial = partial_path(self.target)
        self._file.keep_as(partial)
        self._file = None
        return partial

    def _discard(self) -> None:
        if self._file is not None:
            self._file.discard()
            self._file = None


_NEEDS_QUOTES = frozenset(',"\n\r')


def _format_floats(v: np.ndarray) -> list[str]:
    """The text pyarrow's CSV writer gives each value; NaN -> ''.

    The same file whatever is installed: the shortest digits that read back exactly
    (``repr``'s), written plainly for decimal exponents -6..9 (``10``, ``0.0000015``)
    and as ``1.5e-7`` / ``1e+10`` outside them, as pyarrow (double-conversion's shortest
    form) writes them.
    """
    return ["" if x != x else _float_text(x) for x in v.tolist()]


def _float_text(x: float) -> str:
    if x == 0.0:
        return "-0" if math.copysign(1.0, x) < 0 else "0"
    if x in (math.inf, -math.inf):
        return "inf" if x > 0 else "-inf"
    text = repr(x)
    sign = "-" if text[0] == "-" else ""
    mant, _, exp = text.lstrip("-").partition("e")
    whole, _, frac = mant.partition(".")
    every = whole + frac  # the value is 0.<every> x 10**(len(whole) + exp)
    digits = every.lstrip("0")
    # digits before the decimal point; each leading zero moves it one place left
    point = len(whole) + (int(exp) if exp else 0) - (len(every) - len(digits))
    digits = digits.rstrip("0")
    e10 = point - 1  # decimal exponent of the first digit
    if -6 <= e10 < 10:
        if point <= 0:
            return f"{sign}0.{'0' * -point}{digits}"
        if point >= len(digits):
            return f"{sign}{digits}{'0' * (point - len(digits))}"
        return f"{sign}{digits[:point]}.{digits[point:]}"
    rest = f".{digits[1:]}" if len(digits) > 1 else ""
    return f"{sign}{digits[0]}{rest}e{'+' if e10 > 0 else '-'}{abs(e10)}"


class _StrBuffer:
    """A minimal text sink for csv.writer (faster than io.StringIO for many rows)."""

    def __init__(self):
        self._parts: list[str] = []

    def write(self, s: str) -> None:
        self._parts.append(s)

    def getvalue(self) -> str:
        return "".join(self._parts)
