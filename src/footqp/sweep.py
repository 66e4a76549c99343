"""Parameter sweeps: many load cases of one foot, streamed to a CSV or Parquet table.

A sweep is a table of load cases, one per row, with the inputs named like the
flags of ``footqp sweep`` (``heel_height_cm``, ``beta_deg``, ``alpha_deg``,
``heel_load``, ``moment``, ``metatarsals``, ``kinematics``, ``metatarsal_model``
and optional per-joint ``alpha_<joint name>``).  It comes from a grid
(:func:`parse_grid_spec`, :func:`grid_table`) or a file (:func:`read_cases_table`),
and :func:`run_sweep` solves it block by block with
:func:`footqp.batch.iter_solve_many` and writes one output row per input row, in
the input order: the inputs, then the result columns of
:meth:`footqp.BatchSolution.columns`.  Memory is bounded by the block size, never
by the table: the output is appended block by block, and a grid is never
materialised.

Empty cells: ``heel_load`` / ``moment`` empty (NaN) means "not given" (a row
gives at most one; neither means the heel share is 0 with the heel down, or
follows from equilibrium with the heel raised); ``alpha_deg`` empty takes the
parameter set's ``joint_alpha_deg_per_WL``; an empty ``alpha_<joint>`` takes the
row's ``alpha_deg``.  Any other non-finite input is an error.

Errors name the row (0-based, in the input table, header not counted) and the
column, keep their footqp type (:class:`~footqp.errors.LoadCaseError`,
:class:`~footqp.errors.InfeasibleLoadError`, ...), and leave the output holding
exactly the rows before the bad one.

Optional dependencies, imported only when used: pandas + pyarrow for tables
(``pip install "footqp[table]"``), dask.distributed for ``workers`` /
``scheduler`` (``pip install "footqp[dask]"``), matplotlib for plots
(``pip install "footqp[plot]"``).
"""

from __future__ import annotations

import math
import os
import re
import sys
import time
from collections import deque
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from decimal import Decimal, InvalidOperation
from pathlib import Path
from typing import Any

import numpy as np

from .errors import (
    FootqpError,
    IndeterminateError,
    InfeasibleLoadError,
    LoadCaseError,
    SolverError,
)
from .loadcase import KINEMATICS, METATARSAL_MODELS, METATARSALS
from .parameters import N_RAYS, FootParameters

__all__ = [
    "CATEGORICAL_COLUMNS",
    "DEFAULT_CHUNK",
    "INPUT_COLUMNS",
    "MAX_GRID_POINTS",
    "NUMERIC_COLUMNS",
    "GridTable",
    "SweepError",
    "SweepSummary",
    "grid_table",
    "parse_grid_spec",
    "plot_sweep",
    "read_cases_table",
    "result_columns",
    "run_sweep",
]

#: Numeric inputs, in output order (per-joint ``alpha_<joint>`` follow ``alpha_deg``).
NUMERIC_COLUMNS = ("heel_height_cm", "beta_deg", "alpha_deg", "heel_load", "moment")
#: Categorical inputs and their allowed values.
CATEGORICAL_COLUMNS: dict[str, tuple[str, ...]] = {
    "metatarsals": METATARSALS,
    "kinematics": KINEMATICS,
    "metatarsal_model": METATARSAL_MODELS,
}
#: Every fixed input column, in output order.
INPUT_COLUMNS = (*NUMERIC_COLUMNS, *CATEGORICAL_COLUMNS)
#: Defaults of missing columns (NaN: "not given" / "the parameter set's alpha").
DEFAULTS: dict[str, Any] = {
    "heel_height_cm": 0.0,
    "beta_deg": 0.0,
    "alpha_deg": math.nan,
    "heel_load": math.nan,
    "moment": math.nan,
    "metatarsals": "flexible",
    "kinematics": "paper",
    "metatarsal_model": "printed",
}
#: Load cases per solved (and written) block.
DEFAULT_CHUNK = 8192
#: Most points one grid spec may expand to.
MAX_GRID_POINTS = 10**8

_JOINT_PREFIX = "alpha_"
_TABLE_HINT = 'sweep tables need pandas and pyarrow: pip install "footqp[table]"'
_DASK_HINT = 'a distributed sweep needs dask.distributed: pip install "footqp[dask]"'
_FORMATS = {".csv": "csv", ".parquet": "parquet", ".pq": "parquet"}
# grid order, slowest to fastest: the foot (categoricals, heel height, alpha) changes
# least often, so consecutive rows share one KKT factorisation
_GRID_ORDER = ("metatarsals", "kinematics", "metatarsal_model", "heel_height_cm", "alpha_deg")
_GRID_FAST = ("heel_load", "moment", "beta_deg")
_MODES = ("neither", "heel_load", "moment")


class SweepError(FootqpError, ValueError):
    """A sweep is set up wrongly (output format, scheduler and workers, ...)."""


# ------------------------------------------------------------------ grids
def _decimal(name: str, text: str, whole: str) -> Decimal:
    try:
        d = Decimal(text.strip())
    except InvalidOperation:
        raise LoadCaseError(name, whole, f"{text.strip()!r} is not a number") from None
    if not d.is_finite() or not math.isfinite(float(d)):
        raise LoadCaseError(name, whole, "must be finite (no NaN or inf)")
    return d


def parse_grid_spec(name: str, text) -> np.ndarray:
    """Values of one swept input from its spec text.

    Parameters
    ----------
    name
        The flag or column, named in errors.
    text
        ``"start:stop:step"`` (``step > 0``, ``stop >= start``; ``stop`` is
        included when it lies on the grid, counted exactly in decimal so
        ``"0:1:0.1"`` has 11 points), a comma list ``"0,1,2"``, or one number.
        Range values are rounded to the decimals of the spec (``0.3``, not
        ``0.30000000000000004``).  A number or a sequence of numbers is taken as is.

    Raises
    ------
    LoadCaseError
        Non-numeric or non-finite parts, ``step <= 0``, ``stop < start``, an
        empty spec or more than :data:`MAX_GRID_POINTS` points.
    """
    if not isinstance(text, str):
        try:
            arr = np.atleast_1d(np.asarray(text, dtype=float))
        except (TypeError, ValueError):
            raise LoadCaseError(name, text, "is not a number or a list of numbers") from None
        if arr.ndim != 1 or arr.size == 0:
            raise LoadCaseError(name, text, "must be a number or a 1-D list of numbers")
        if not np.isfinite(arr).all():
            raise LoadCaseError(name, text, "must be finite (no NaN or inf)")
        return arr.copy()
    spec = text.strip()
    if not spec:
        raise LoadCaseError(name, text, "is empty")
    if ":" in spec:
        parts = spec.split(":")
        if len(parts) != 3:
            raise LoadCaseError(name, text, "a range is start:stop:step")
        start, stop, step = (_decimal(name, p, text) for p in parts)
        if step <= 0:
            raise LoadCaseError(name, text, "step must be > 0")
        if stop < start:
            raise LoadCaseError(
                name, text, "stop is below start (the step has the wrong sign)"
            )
        approx = (float(stop) - float(start)) / float(step)
        count = int((stop - start) // step) + 1 if approx < 2 * MAX_GRID_POINTS else -1
        if count > MAX_GRID_POINTS or count < 0:  # (the count is exact in decimal)
            raise LoadCaseError(
                name, text, f"{approx + 1:.4g} points, more than the limit {MAX_GRID_POINTS}"
            )
        values = float(start) + float(step) * np.arange(count, dtype=float)
        decimals = max(0, *(-d.as_tuple().exponent for d in (start, stop, step)))
        if decimals <= 15 and max(abs(start), abs(stop)) * 10**decimals < 10**15:
            values = np.round(values, decimals)
        if (stop - start) % step == 0:
            values[-1] = float(stop)
        return values
    items = spec.split(",")
    if any(not s.strip() for s in items):
        raise LoadCaseError(name, text, "has an empty item in the list")
    return np.array([float(_decimal(name, s, text)) for s in items])


def _categorical_values(name: str, spec) -> np.ndarray:
    allowed = CATEGORICAL_COLUMNS[name]
    items = [s.strip() for s in spec.split(",")] if isinstance(spec, str) else list(spec)
    if not items:
        raise LoadCaseError(name, spec, "is empty")
    for v in items:
        if v not in allowed:
            raise LoadCaseError(name, spec, f"{v!r} is not one of {allowed}")
    return np.array(items, dtype=object)


class GridTable(Mapping):
    """A Cartesian product of input values, as a read-only mapping column -> array.

    Rows are never stored: :meth:`block` computes any row range from the axes, and
    indexing a column materialises only that column.  ``len()`` is the number of
    columns (a mapping); the number of rows is :attr:`n_rows`.
    """

    def __init__(self, axes: Sequence[tuple[str, np.ndarray]], column_order: Sequence[str]):
        self._axes = [(k, np.asarray(v)) for k, v in axes]
        sizes = [len(v) for _, v in self._axes]
        self._strides = [math.prod(sizes[i + 1:]) for i in range(len(sizes))]
        self.n_rows = math.prod(sizes)
        self._order = tuple(column_order)

    @property
    def axes(self) -> dict[str, np.ndarray]:
        """Values of each input, slowest-varying first."""
        return {k: v.copy() for k, v in self._axes}

    def block(self, start: int, stop: int) -> dict[str, np.ndarray]:
        """Rows ``start..stop-1`` as columns."""
        idx = np.arange(start, stop, dtype=np.int64)
        cols = {k: v[(idx // s) % len(v)] for (k, v), s in zip(self._axes, self._strides,
                                                                strict=True)}
        return {k: cols[k] for k in self._order}

    def __getitem__(self, key: str) -> np.ndarray:
        if key not in self._order:
            raise KeyError(key)
        for (k, v), s in zip(self._axes, self._strides, strict=True):
            if k == key:
                return v[(np.arange(self.n_rows, dtype=np.int64) // s) % len(v)]
        raise KeyError(key)  # pragma: no cover

    def __iter__(self) -> Iterator[str]:
        return iter(self._order)

    def __len__(self) -> int:
        return len(self._order)

    def __repr__(self) -> str:
        sizes = ", ".join(f"{k}: {len(v)}" for k, v in self._axes)
        return f"GridTable({self.n_rows} rows; {sizes})"


def grid_table(**specs) -> GridTable:
    """The Cartesian product of swept inputs: a :class:`GridTable` of columns.

    Parameters
    ----------
    **specs
        Column name -> spec: ``heel_height_cm``, ``beta_deg``, ``alpha_deg``,
        ``heel_load``, ``moment`` and ``alpha_<joint name>`` take a
        :func:`parse_grid_spec` text, a number or a sequence; ``metatarsals``,
        ``kinematics``, ``metatarsal_model`` one value or a comma list
        (``"flexible,rigid"``).  ``None`` leaves the column out (its default).

    Row order: ``metatarsals``, ``kinematics``, ``metatarsal_model``,
    ``heel_height_cm``, ``alpha_deg``, ``alpha_<joint>`` (as given), ``heel_load``,
    ``moment``, ``beta_deg``, the last varying fastest.  Columns come in output
    order (:data:`INPUT_COLUMNS`, per-joint alphas after ``alpha_deg``).

    Raises
    ------
    LoadCaseError
        An unknown column, a bad spec, ``heel_load`` with ``moment``, or either
        with a raised heel in the grid.
    """
    given = {k: v for k, v in specs.items() if v is not None}
    unknown = [k for k in given if k not in INPUT_COLUMNS and not _is_joint_column(k)]
    if unknown:
        raise LoadCaseError(
            "columns", unknown, f"unknown inputs; known are {list(INPUT_COLUMNS)} and "
            "alpha_<joint name>"
        )
    values: dict[str, np.ndarray] = {}
    for k, spec in given.items():
        values[k] = (
            _categorical_values(k, spec) if k in CATEGORICAL_COLUMNS else parse_grid_spec(k, spec)
        )
    if "heel_load" in values and "moment" in values:
        raise LoadCaseError("moment", specs["moment"], "give either heel_load or moment, not both")
    for k in ("heel_load", "moment"):
        if k in values and np.any(values.get("heel_height_cm", np.zeros(1)) != 0):
            raise LoadCaseError(
                k, specs[k], "needs the heel down, but the heel_height_cm grid has values > 0"
            )
    joints = [k for k in given if _is_joint_column(k)]
    slow = [k for k in _GRID_ORDER if k in values] + joints
    axes = [(k, values[k]) for k in (*slow, *(k for k in _GRID_FAST if k in values))]
    order = _output_order(values)
    return GridTable(axes, order)


def _is_joint_column(name: str) -> bool:
    return name.startswith(_JOINT_PREFIX) and name != "alpha_deg" and len(name) > 6


def _output_order(names) -> tuple[str, ...]:
    """Input columns in output order: numeric, per-joint alphas after alpha_deg, categorical."""
    names = list(names)
    joints = [k for k in dict.fromkeys(names) if _is_joint_column(k)]
    order = ("heel_height_cm", "beta_deg", "alpha_deg", *joints, "heel_load", "moment",
             *CATEGORICAL_COLUMNS)
    return tuple(k for k in order if k in names)


# ----------------------------------------------------------------- tables
def _pandas():
    try:
        import pandas as pd
        import pyarrow  # noqa: F401
    except ImportError as exc:
        raise ImportError(_TABLE_HINT) from exc
    return pd


def _format_of(path, fmt: str | None) -> str:
    if fmt is not None:
        f = str(fmt).lower()
        if f not in ("csv", "parquet"):
            raise SweepError(f"table format {fmt!r}: must be 'csv' or 'parquet'")
        return f
    if path is None:
        return "csv"
    suffix = Path(path).suffix.lower()
    if suffix not in _FORMATS:
        raise SweepError(
            f"cannot tell the table format of {os.fspath(path)!r} from its suffix: "
            "use .csv, .parquet or .pq, or give the format"
        )
    return _FORMATS[suffix]


def _numeric(name: str, values) -> np.ndarray:
    """A numeric column as float, naming the first row that is not a number."""
    try:
        return np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        pass
    arr = np.asarray(values, dtype=object)
    for i, v in enumerate(arr.ravel()):
        if v is None or (isinstance(v, str) and not v.strip()):
            continue
        try:
            float(v)
        except (TypeError, ValueError):
            raise LoadCaseError(name, v, f"row {i}: is not a number") from None
    return np.array([math.nan if v is None or (isinstance(v, str) and not v.strip())
                     else float(v) for v in arr.ravel()], dtype=float).reshape(arr.shape)


def _check_names(names, params: FootParameters | None) -> None:
    joint_names = None if params is None else set(params.joint_names)
    unknown = []
    for k in names:
        if k in INPUT_COLUMNS:
            continue
        if _is_joint_column(k) and (joint_names is None or k[len(_JOINT_PREFIX):] in joint_names):
            continue
        unknown.append(k)
    if unknown:
        known = list(INPUT_COLUMNS) + (
            ["alpha_<joint name>"] if params is None
            else [_JOINT_PREFIX + j for j in params.joint_names]
        )
        raise LoadCaseError("columns", unknown, f"unknown columns; known are {known}")


def _check_alpha_given(names, params: FootParameters) -> None:
    joints = {k[len(_JOINT_PREFIX):] for k in names if _is_joint_column(k)}
    if (
        "alpha_deg" not in names
        and params.joint_alpha_deg_per_WL is None
        and not set(params.joint_names) <= joints
    ):
        raise LoadCaseError(
            "alpha_deg", None, f"column required: parameter set {params.name!r} has no "
            "joint_alpha_deg_per_WL (or give alpha_<joint> for every joint)"
        )


def read_cases_table(path, params: FootParameters | None = None) -> dict[str, np.ndarray]:
    """Load cases from a CSV or Parquet file (by suffix), as columns.

    Missing optional columns get their defaults (``heel_height_cm`` 0,
    ``beta_deg`` 0, ``heel_load`` / ``moment`` empty, ``metatarsals``
    ``"flexible"``, ``kinematics`` ``"paper"``, ``metatarsal_model``
    ``"printed"``; ``alpha_deg`` empty = the parameter set's alphas).  Row ``i``
    of errors is the ``i``-th data row (0-based, the header not counted).

    Parameters
    ----------
    params
        When given, ``alpha_<joint>`` columns are checked against its joints and
        a missing ``alpha_deg`` is an error unless it has ``joint_alpha_deg_per_WL``.

    Raises
    ------
    LoadCaseError
        Unknown columns (named), a missing required ``alpha_deg``, or a
        non-numeric cell in a numeric column (row and column named).
    ImportError
        pandas / pyarrow missing (``pip install "footqp[table]"``).
    """
    pd = _pandas()
    fmt = _format_of(path, None)
    if fmt == "csv":
        header = [str(c).strip() for c in pd.read_csv(path, nrows=0).columns]
        _check_names(header, params)
        frame = pd.read_csv(path, dtype={c: str for c in CATEGORICAL_COLUMNS if c in header},
                            keep_default_na=True, skipinitialspace=True)
        frame.columns = header
    else:
        frame = pd.read_parquet(path)
        frame.columns = [str(c).strip() for c in frame.columns]
        _check_names(list(frame.columns), params)
    if len(set(frame.columns)) != len(frame.columns):
        dup = sorted({c for c in frame.columns if list(frame.columns).count(c) > 1})
        raise LoadCaseError("columns", dup, "appear more than once")
    if params is not None:
        _check_alpha_given(list(frame.columns), params)
    n = len(frame)
    out: dict[str, np.ndarray] = {}
    for k in _output_order([*INPUT_COLUMNS, *frame.columns]):
        if k not in frame.columns:
            out[k] = np.full(n, DEFAULTS[k], dtype=object if k in CATEGORICAL_COLUMNS else float)
        elif k in CATEGORICAL_COLUMNS:
            col = frame[k]
            out[k] = np.array(["" if v is None or (isinstance(v, float) and math.isnan(v))
                               else str(v).strip() for v in col.to_numpy(dtype=object)],
                              dtype=object)
        else:
            col = frame[k]
            if pd.api.types.is_numeric_dtype(col.dtype):
                out[k] = np.array(col.to_numpy(dtype=float, na_value=np.nan), dtype=float)
            else:
                out[k] = _numeric(k, col.to_numpy(dtype=object))
    return out


# ----------------------------------------------------------------- source
class _Source:
    """The input rows, block by block, every column present (defaults filled)."""

    def __init__(self, params: FootParameters, columns):
        if isinstance(columns, GridTable):
            self._grid: GridTable | None = columns
            names = list(columns)
            self.n = columns.n_rows
            self._cols: dict[str, np.ndarray] = {}
        else:
            self._grid = None
            if hasattr(columns, "to_dict") and hasattr(columns, "columns"):  # a DataFrame
                columns = {str(k): columns[k].to_numpy() for k in columns.columns}
            if not isinstance(columns, Mapping):
                raise TypeError(f"columns must be a mapping of columns, got "
                                f"{type(columns).__name__}")
            names = [str(k) for k in columns]
            _check_names(names, params)
            arrays = {}
            for k, v in columns.items():
                k = str(k)
                if k in CATEGORICAL_COLUMNS:
                    a = np.asarray(v, dtype=object)
                else:
                    a = _numeric(k, v)
                if a.ndim > 1:
                    raise LoadCaseError(k, f"shape {a.shape}", "must be a 1-D column")
                arrays[k] = a
            sizes = {k: a.size for k, a in arrays.items() if a.ndim == 1}
            self.n = max(sizes.values(), default=1 if arrays else 0)
            for k, s in sizes.items():
                if s != self.n:
                    raise LoadCaseError(k, f"{s} rows", f"all columns need the same length "
                                        f"({self.n})")
            self._cols = {k: np.broadcast_to(a, (self.n,)) for k, a in arrays.items()}
        if self._grid is not None:
            _check_names(names, params)
        _check_alpha_given(names, params)
        self.joint_columns = tuple(
            _JOINT_PREFIX + j for j in params.joint_names if _JOINT_PREFIX + j in names
        )
        self.names = _output_order([*INPUT_COLUMNS, *names])

    def block(self, start: int, stop: int) -> dict[str, np.ndarray]:
        m = stop - start
        got = self._grid.block(start, stop) if self._grid is not None else {
            k: v[start:stop] for k, v in self._cols.items()
        }
        out = {}
        for k in self.names:
            if k in got:
                v = got[k]
                out[k] = np.asarray(v, dtype=object if k in CATEGORICAL_COLUMNS else float)
            else:
                out[k] = np.full(m, DEFAULTS[k],
                                 dtype=object if k in CATEGORICAL_COLUMNS else float)
        return out


# ---------------------------------------------------------- block solver
def result_columns() -> tuple[str, ...]:
    """Names of the result columns, in order (as :meth:`BatchSolution.columns`)."""
    r = [f"{n}{j + 1}" for n in ("R", "T") for j in range(N_RAYS)]
    g = [f"{n}{j + 1}" for n in ("gap", "slack") for j in range(N_RAYS)]
    return (*r, "M", "R0", *g, "floor", "heel_gap", "kkt_residual", "status")


_ROW = re.compile(r"^row (\d+): ?")


def _split_row(text: str) -> tuple[int | None, str]:
    m = _ROW.match(text)
    return (int(m.group(1)), text[m.end():]) if m else (None, text)


def _record(kind: str, pos: int, column: str | None, value, reason: str, **extra) -> dict:
    if isinstance(value, np.generic):
        value = value.item()
    return {"type": kind, "pos": pos, "column": column, "value": value, "reason": reason,
            **extra}


def _alpha_matrix(params: FootParameters, block, joint_columns, rows) -> np.ndarray:
    """Per-joint alphas ``(m, J)`` of ``rows``: joint column, else alpha_deg, else default."""
    defaults = params.joint_alpha_deg_per_WL or {}
    a = block["alpha_deg"][rows]
    out = np.empty((rows.size, len(params.joint_names)))
    for j, name in enumerate(params.joint_names):
        col = _JOINT_PREFIX + name
        v = block[col][rows].copy() if col in joint_columns else np.full(rows.size, np.nan)
        miss = np.isnan(v)
        v[miss] = a[miss]
        miss = np.isnan(v)
        v[miss] = defaults.get(name, np.nan)
        out[:, j] = v
    return out


def _group_error(exc: FootqpError, idx: np.ndarray, block, joint_columns) -> dict | None:
    """The record of an error raised by iter_solve_many on the rows ``idx`` of a block."""
    if isinstance(exc, LoadCaseError):
        rel, reason = _split_row(str(exc.reason))
    elif isinstance(exc, SolverError):
        rel, reason = _split_row(str(exc.status))
    else:
        rel, reason = _split_row(str(exc))
    if rel is None or not 0 <= rel < idx.size:
        return None
    pos = int(idx[rel])
    if isinstance(exc, LoadCaseError):
        column = exc.field
        if column == "joint_alpha_deg":
            column = "alpha_deg"
            for col in joint_columns:
                v = block[col][pos]
                if (np.isfinite(v) and v >= 0) or np.isnan(v):
                    continue
                column = col
                break
        value = block[column][pos] if column in block else exc.value
        return _record("LoadCaseError", pos, column, value, reason)
    if isinstance(exc, InfeasibleLoadError):
        return _record("InfeasibleLoadError", pos, "moment", block["moment"][pos], reason)
    if isinstance(exc, IndeterminateError):
        return _record("IndeterminateError", pos, "alpha_deg", block["alpha_deg"][pos], reason)
    if isinstance(exc, SolverError):
        return _record("SolverError", pos, None, None, reason, solver=exc.solver)
    return None


def _attempt(params, block, limit: int, joint_columns) -> tuple[dict, dict | None, dict]:
    """Solve rows ``0..limit-1`` of a block; stop at the first bad row (the smallest)."""
    from .batch import iter_solve_many

    errors: list[dict] = []
    # rows that cannot reach the solver: bad categoricals, both modes, no alpha
    codes = np.zeros(limit, dtype=np.int64)
    for k, allowed in CATEGORICAL_COLUMNS.items():
        v = block[k][:limit]
        ok = np.isin(v, np.array(allowed, dtype=object))
        if not ok.all():
            i = int(np.argmin(ok))
            errors.append(_record("LoadCaseError", i, k, v[i], f"must be one of {allowed}"))
        c = np.zeros(limit, dtype=np.int64)
        for n, name in enumerate(allowed):
            c[v == name] = n
        codes = codes * len(allowed) + c
    r0, mv = block["heel_load"][:limit], block["moment"][:limit]
    both = ~np.isnan(r0) & ~np.isnan(mv)
    if both.any():
        i = int(np.argmax(both))
        errors.append(_record("LoadCaseError", i, "moment", mv[i],
                              "give either heel_load or moment, not both"))
    mode = np.where(~np.isnan(mv), 2, np.where(~np.isnan(r0), 1, 0))
    a = block["alpha_deg"][:limit]
    per_joint = np.ones(limit, bool) if joint_columns else np.isnan(a)
    if per_joint.any():
        rows = np.flatnonzero(per_joint)
        ja = _alpha_matrix(params, block, joint_columns, rows)
        miss = np.isnan(ja)
        if miss.any():
            r, j = np.argwhere(miss)[0]
            col = _JOINT_PREFIX + params.joint_names[j]
            if col not in joint_columns:
                col = "alpha_deg"
            errors.append(_record(
                "LoadCaseError", int(rows[r]), col, math.nan,
                f"is empty and parameter set {params.name!r} has no joint_alpha_deg_per_WL"
            ))
    codes = (codes * 3 + mode) * 2 + per_joint
    cut = min([e["pos"] for e in errors], default=limit)

    out: dict[str, np.ndarray] = {}
    counts: dict[str, int] = {}
    for code in np.unique(codes[:cut]):
        idx = np.flatnonzero(codes[:cut] == code)
        if idx.size == 0:
            continue
        i0 = idx[0]
        kw = {k: block[k][i0] for k in CATEGORICAL_COLUMNS}
        kw["heel_height_cm"] = block["heel_height_cm"][idx]
        kw["beta_deg"] = block["beta_deg"][idx]
        m = _MODES[int(mode[i0])]
        if m != "neither":
            kw[m] = block[m][idx]
        if per_joint[i0]:
            kw["joint_alpha_deg"] = _alpha_matrix(params, block, joint_columns, idx)
        else:
            kw["alpha_deg"] = block["alpha_deg"][idx]
        try:
            parts = list(iter_solve_many(params, chunk_size=int(idx.size), **kw))
        except (LoadCaseError, InfeasibleLoadError, IndeterminateError, SolverError) as exc:
            rec = _group_error(exc, idx, block, joint_columns)
            if rec is None:
                raise
            errors.append(rec)
            cut = min(cut, rec["pos"])
            continue
        sol = parts[0] if len(parts) == 1 else type(parts[0]).concatenate(parts)
        for k, v in sol.columns().items():
            if k not in out:
                out[k] = np.empty(limit, dtype=object if k == "status" else float)
            out[k][idx] = v
        key = "/".join([*(str(kw[k]) for k in CATEGORICAL_COLUMNS), m])
        counts[key] = counts.get(key, 0) + int(idx.size)
    err = min(errors, key=lambda e: e["pos"]) if errors else None
    return out, err, counts


def _solve_block(params: FootParameters, block: dict, offset: int, joint_columns=()):
    """Solve one block of rows (a pure function of its arguments; a dask task).

    Returns ``(results, n_ok, error, counts)``: the result columns of the first
    ``n_ok`` rows, all of which solved, and the record of the error at row
    ``n_ok`` (``None`` when every row solved) with its global row ``offset + n_ok``.
    """
    n = len(block["heel_height_cm"])
    limit, err = n, None
    while True:
        out, e, counts = _attempt(params, block, limit, tuple(joint_columns))
        if e is None:
            break
        # rows before the bad one may hold other bad rows, checked later: solve again
        limit, err = e["pos"], e
    if not out:  # no rows (or all before a bad row 0): empty result columns
        out = {k: np.empty(0, dtype=object if k == "status" else float)
               for k in result_columns()}
    out = {k: v[:limit] for k, v in out.items()}
    if err is not None:
        err = dict(err, row=offset + err["pos"])
    return out, limit, err, counts


def _exception(rec: dict) -> FootqpError:
    """The footqp error of a row error record, naming the global row and the column."""
    row, col, reason = rec["row"], rec["column"], rec["reason"]
    kind = rec["type"]
    if kind == "LoadCaseError":
        exc: FootqpError = LoadCaseError(col, rec["value"], f"row {row}: {reason}")
    elif kind == "InfeasibleLoadError":
        exc = InfeasibleLoadError(f"row {row}, column {col!r}: {reason}")
    elif kind == "IndeterminateError":
        exc = IndeterminateError(f"row {row}, column {col!r}: {reason}")
    else:
        exc = SolverError(rec.get("solver", "active-set (batch)"), f"row {row}: {reason}")
    exc.row = row  # type: ignore[attr-defined]
    exc.column = col  # type: ignore[attr-defined]
    return exc


# ----------------------------------------------------------------- writer
class _Writer:
    """Appends blocks of rows to a CSV (pyarrow) or Parquet file, one schema throughout."""

    def __init__(self, out, fmt: str, names: Sequence[str]):
        try:
            import pyarrow as pa
        except ImportError as exc:
            raise ImportError(_TABLE_HINT) from exc
        self._pa = pa
        self.names = list(names)
        strings = {*CATEGORICAL_COLUMNS, "status"}
        self.schema = pa.schema(
            [(k, pa.string() if k in strings else pa.float64()) for k in self.names]
        )
        self.fmt = fmt
        self.rows = 0
        self._wrote = False
        self._own = None
        if fmt == "csv":
            import pyarrow.csv as pcsv

            if out is None:
                sys.stdout.flush()
                sink = sys.stdout.buffer
            else:
                sink = self._own = open(out, "wb")  # closed in close()
            # the header by hand: unquoted on every pyarrow version
            sink.write((",".join(self.names) + "\n").encode())
            self._w = pcsv.CSVWriter(
                sink, self.schema,
                write_options=pcsv.WriteOptions(include_header=False, quoting_style="none"),
            )
        else:
            if out is None:
                raise SweepError("a Parquet table needs an output file (out)")
            try:
                import pyarrow.parquet as pq
            except ImportError as exc:  # pragma: no cover
                raise ImportError(_TABLE_HINT) from exc
            self._w = pq.ParquetWriter(os.fspath(out), self.schema)

    def write(self, columns: Mapping[str, np.ndarray]) -> None:
        pa = self._pa
        arrays = []
        for f in self.schema:
            v = columns[f.name]
            if f.type == pa.string():
                arrays.append(pa.array(np.asarray(v, dtype=object), type=pa.string()))
            else:
                arrays.append(pa.array(np.asarray(v, dtype=float), type=pa.float64(),
                                       from_pandas=True))  # NaN -> empty cell
        table = pa.Table.from_arrays(arrays, schema=self.schema)
        if table.num_rows or not self._wrote:
            self._w.write_table(table)
            self._wrote = True
        self.rows += table.num_rows

    def close(self) -> None:
        try:
            if not self._wrote:
                self.write({k: np.empty(0) for k in self.names})
            self._w.close()
        finally:
            if self._own is not None:
                self._own.close()
            elif self.fmt == "csv":
                sys.stdout.flush()


# --------------------------------------------------------------- progress
class _Progress:
    """A one-line progress bar on stderr."""

    def __init__(self, total: int, enabled: bool, stream=None, width: int = 30):
        self.total, self.enabled, self.width = total, enabled, width
        self.stream = stream if stream is not None else sys.stderr
        self.t0 = time.perf_counter()
        self._last = -1.0

    def update(self, done: int, force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if not force and now - self._last < 0.2:
            return
        self._last = now
        frac = done / self.total if self.total else 1.0
        fill = round(self.width * frac)
        dt = now - self.t0
        rate = done / dt if dt > 0 else 0.0
        eta = (self.total - done) / rate if rate > 0 else math.inf
        eta_text = f"{eta:6.0f} s left" if math.isfinite(eta) else "      ? s left"
        self.stream.write(
            f"\rsweep [{'#' * fill}{'.' * (self.width - fill)}] {100 * frac:5.1f}% "
            f"{done}/{self.total} rows {rate:9.0f} rows/s {eta_text}"
        )
        self.stream.flush()

    def close(self, done: int) -> None:
        if self.enabled:
            self.update(done, force=True)
            self.stream.write("\n")
            self.stream.flush()


# ------------------------------------------------------------------- run
@dataclass(frozen=True)
class SweepSummary:
    """What :func:`run_sweep` did."""

    rows: int
    out: str | None
    fmt: str
    elapsed_s: float
    groups: dict[str, int] = field(default_factory=dict)
    fallback: int = 0
    max_kkt_residual: float = 0.0
    workers: int | None = None
    plot: str | None = None

    def __str__(self) -> str:
        where = self.out if self.out is not None else "stdout"
        text = (f"{self.rows} load cases -> {where} ({self.fmt}) in {self.elapsed_s:.2f} s; "
                f"max KKT residual {self.max_kkt_residual:.1e}")
        if self.fallback:
            text += f"; {self.fallback} by the fallback QP"
        if self.workers:
            text += f"; {self.workers} dask workers"
        if self.plot:
            text += f"; plot {self.plot}"
        return text


def _dask_client(scheduler, workers):
    try:
        import distributed
    except ImportError as exc:
        raise ImportError(_DASK_HINT) from exc
    if scheduler is not None:
        return distributed.Client(scheduler), None
    cluster = distributed.LocalCluster(
        n_workers=int(workers), threads_per_worker=1, processes=True,
        dashboard_address=None, scheduler_kwargs={"dashboard_address": ":0"},  # any free port
    )
    try:
        return distributed.Client(cluster), cluster
    except BaseException:
        cluster.close()
        raise


def _blocks(n: int, chunk: int):
    for start in range(0, n, chunk):
        yield start, min(n, start + chunk)


def run_sweep(
    params: FootParameters,
    columns,
    *,
    out: str | os.PathLike | None = None,
    fmt: str | None = None,
    chunk_size: int = DEFAULT_CHUNK,
    progress: bool | None = None,
    plot: str | os.PathLike | None = None,
    plot_x: str | None = None,
    scheduler: str | None = None,
    workers: int | None = None,
) -> SweepSummary:
    """Solve every load case of a table and stream one output row per case.

    Parameters
    ----------
    params
        The foot.
    columns
        Input columns: a :class:`GridTable`, a mapping column -> array (or
        scalar, broadcast), e.g. from :func:`read_cases_table`, or a DataFrame.
        Unknown columns are an error; missing ones take their defaults.
    out
        Output file (``None``: CSV on stdout).  Rows already solved stay in it
        when a later row fails.
    fmt
        ``"csv"`` or ``"parquet"``; ``None`` from the suffix of ``out``.
    chunk_size
        Rows per block: solved, then written, together (memory ~ 2 kB per row).
    progress
        Progress bar on stderr: ``None`` = when stderr is a terminal.
    plot, plot_x
        Write :func:`plot_sweep` of the result to this PNG, against ``plot_x``
        (default: the first numeric input that varies).  Keeps the inputs and
        ``R0..R5`` in memory (~100 bytes per row).
    scheduler, workers
        Solve the blocks as dask tasks on ``distributed.Client(scheduler)`` or on
        a ``LocalCluster`` of ``workers`` single-threaded processes; the output is
        the same, byte for byte, as without.

    Returns
    -------
    SweepSummary

    Raises
    ------
    LoadCaseError, InfeasibleLoadError, IndeterminateError, SolverError
        A bad row: the message names its global 0-based index and its column
        (also ``exc.row``, ``exc.column``).
    SweepError
        Bad ``fmt`` / ``out`` / ``workers`` / ``scheduler``.
    ImportError
        An optional dependency is missing (the message names the extra).
    """
    t0 = time.perf_counter()
    if not isinstance(params, FootParameters):
        raise TypeError(f"params must be FootParameters, got {type(params).__name__}")
    if not isinstance(chunk_size, (int, np.integer)) or chunk_size < 1:
        raise SweepError(f"chunk_size must be a positive integer, got {chunk_size!r}")
    if scheduler is not None and workers is not None:
        raise SweepError("give either a dask scheduler address or a number of workers, not both")
    if workers is not None and (not isinstance(workers, (int, np.integer)) or workers < 1):
        raise SweepError(f"workers must be a positive integer, got {workers!r}")
    fmt = _format_of(out, fmt)
    source = _Source(params, columns)
    if plot_x is not None and plot_x not in source.names:
        raise SweepError(f"plot_x {plot_x!r} is not an input column ({list(source.names)})")
    if plot is not None:
        _pyplot()  # fail before solving if matplotlib is missing
    names = [*source.names, *result_columns()]
    bar = _Progress(source.n, sys.stderr.isatty() if progress is None else bool(progress))
    keep: list[dict] | None = [] if plot is not None else None
    groups: dict[str, int] = {}
    stats = {"fallback": 0, "residual": 0.0}
    writer = _Writer(out, fmt, names)
    client = cluster = None
    n_workers = None
    try:
        def emit(block, result):
            res, n_ok, err, counts = result
            cols = {k: v[:n_ok] for k, v in block.items()}
            cols.update(res)
            writer.write(cols)
            for k, c in counts.items():
                groups[k] = groups.get(k, 0) + c
            if n_ok:
                stats["fallback"] += int(np.sum(res["status"] != "solved"))
                stats["residual"] = max(stats["residual"], float(np.max(res["kkt_residual"])))
            if keep is not None:
                keep.append({k: cols[k] for k in (*source.names, "R0",
                                                  *(f"R{j + 1}" for j in range(N_RAYS)))})
            bar.update(writer.rows)
            if err is not None:
                raise _exception(err)

        blocks = _blocks(source.n, int(chunk_size))
        if scheduler is None and workers is None:
            for start, stop in blocks:
                block = source.block(start, stop)
                emit(block, _solve_block(params, block, start, source.joint_columns))
        else:
            client, cluster = _dask_client(scheduler, workers)
            n_workers = int(sum(client.nthreads().values())) or 1
            remote_params = client.scatter(params, broadcast=True)
            window: deque = deque()
            try:
                for start, stop in blocks:
                    block = source.block(start, stop)
                    fut = client.submit(_solve_block, remote_params, block, start,
                                        source.joint_columns, pure=False)
                    window.append((block, fut))
                    while len(window) > 2 * n_workers + 1:
                        b, f = window.popleft()
                        emit(b, f.result())
                while window:
                    b, f = window.popleft()
                    emit(b, f.result())
            finally:
                if window:
                    client.cancel([f for _, f in window])
    finally:
        try:
            writer.close()
        finally:
            bar.close(writer.rows)
            if client is not None:
                client.close()
            if cluster is not None:
                cluster.close()
    plot_path = None
    if plot is not None:
        table = {k: np.concatenate([p[k] for p in keep]) if keep else np.empty(0)
                 for k in (keep[0] if keep else {})}
        x = plot_x or _swept_column(table, source.names)
        plot_path = os.fspath(plot_sweep(table, x, plot))
    return SweepSummary(
        rows=writer.rows, out=None if out is None else os.fspath(out), fmt=fmt,
        elapsed_s=time.perf_counter() - t0, groups=groups, fallback=stats["fallback"],
        max_kkt_residual=stats["residual"], workers=n_workers, plot=plot_path,
    )


# ------------------------------------------------------------------- plot
def _pyplot():
    from .plotting import _pyplot as pyplot  # one place imports matplotlib (Agg)

    return pyplot()


def _numeric_inputs(names) -> list[str]:
    return [k for k in names if k in NUMERIC_COLUMNS or _is_joint_column(k)]


def _varies(v: np.ndarray) -> bool:
    if v.size < 2:
        return False
    if v.dtype == object:
        return len(set(v.tolist())) > 1
    finite = v[~np.isnan(v)]
    return bool(finite.size and (finite.size < v.size or np.any(finite != finite[0])))


def _swept_column(table: Mapping[str, np.ndarray], names) -> str:
    for k in _numeric_inputs(names):
        if k in table and _varies(np.asarray(table[k], dtype=float)):
            return k
    raise SweepError("nothing is swept: no numeric input column varies (give plot_x)")


def _as_columns(table) -> dict[str, np.ndarray]:
    if isinstance(table, (str, os.PathLike)):
        pd = _pandas()
        frame = (pd.read_parquet(table) if _format_of(table, None) == "parquet"
                 else pd.read_csv(table))
        table = frame
    if hasattr(table, "to_dict") and hasattr(table, "columns"):
        return {str(k): table[k].to_numpy() for k in table.columns}
    return {str(k): np.asarray(v) for k, v in table.items()}


def plot_sweep(table, x_column: str, out_png, *, max_points: int = 2000) -> Path:
    """Load share ``R1..R5`` (and ``R0`` when nonzero) against a swept input, as PNG.

    The paper's figures 8-11 as continuous curves.  When other inputs vary too,
    one set of curves is drawn per combination of them (line styles; the first
    few are labelled).

    Parameters
    ----------
    table
        The output of :func:`run_sweep`: a mapping of columns, a DataFrame or the
        path of the CSV / Parquet file.
    x_column
        The swept input for the x axis.
    out_png
        The PNG to write (its directory is created).
    max_points
        Points per curve at most (evenly thinned).

    Raises
    ------
    ImportError
        matplotlib missing (``pip install "footqp[plot]"``).
    """
    plt = _pyplot()
    cols = _as_columns(table)
    for k in (x_column, *(f"R{j + 1}" for j in range(N_RAYS))):
        if k not in cols:
            raise SweepError(f"plot_sweep: the table has no column {k!r}")
    x = np.asarray(cols[x_column], dtype=float)
    others = [k for k in (*_numeric_inputs(cols), *CATEGORICAL_COLUMNS)
              if k in cols and k != x_column
              and _varies(np.asarray(cols[k], dtype=object if k in CATEGORICAL_COLUMNS
                                     else float))]
    if others:
        codes = np.zeros(x.size, dtype=np.int64)
        for k in others:
            v = np.asarray(cols[k])
            _, inv = np.unique(v.astype(str) if v.dtype == object else v, return_inverse=True)
            codes = codes * (int(inv.max()) + 1) + inv.ravel()
        _, first, combo = np.unique(codes, return_index=True, return_inverse=True)
        order = np.argsort(first)  # combinations in table order
    else:
        first, combo, order = np.zeros(1, dtype=int), np.zeros(x.size, dtype=int), [0]
    r0 = np.asarray(cols.get("R0", np.zeros(x.size)), dtype=float)
    show_r0 = bool(np.nanmax(np.abs(r0), initial=0.0) > 0)
    styles = ("-", "--", ":", "-.")
    labelled = len(order) <= len(styles)
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    try:
        for n, c in enumerate(order):
            rows = np.flatnonzero(combo.ravel() == c)
            rows = rows[np.argsort(x[rows], kind="stable")]
            if rows.size > max_points:
                rows = rows[np.linspace(0, rows.size - 1, max_points).astype(int)]
            ls = styles[n % len(styles)] if labelled else "-"
            lw = 1.6 if labelled else 0.6
            series = [(f"R{j + 1}", f"C{j}") for j in range(N_RAYS)]
            if show_r0:
                series.append(("R0", "k"))
            for name, color in series:
                label = name if n == 0 else None
                ax.plot(x[rows], np.asarray(cols[name], dtype=float)[rows], color=color,
                        linestyle=ls, linewidth=lw, label=label)
            if others and labelled:
                i = int(first[c])
                text = ", ".join(f"{k} = {_fmt(cols[k][i])}" for k in others)
                ax.plot([], [], color="0.3", linestyle=ls, label=text)
        ax.axhline(0.0, color="0.6", linewidth=0.8)
        ax.set_xlabel(x_column)
        ax.set_ylabel("load fraction (of W)")
        title = "Load share on the metatarsal heads" + (" and heel" if show_r0 else "")
        if others and not labelled:
            title += f" ({len(order)} curves per ray: {', '.join(others)} vary)"
        ax.set_title(title, fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
        from .plotting import _save_png

        return _save_png(fig, out_png)
    finally:
        plt.close(fig)


def _fmt(v) -> str:
    return f"{v:g}" if isinstance(v, (float, np.floating)) else str(v)
