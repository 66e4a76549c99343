"""Load shares over a sweep: :func:`plot_sweep`.

Moved from :mod:`footqp.sweep`; this module imports nothing from it at import
time (the sweep package imports :func:`plot_sweep` from here).
"""

from __future__ import annotations

import csv
import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ..loadcase import KINEMATICS, METATARSAL_MODELS, METATARSALS
from ..parameters import N_RAYS
from ._mpl import _pyplot, _save_png

__all__ = ["plot_sweep"]

#: Numeric inputs of a sweep table (per-joint ``alpha_<joint>`` too).
NUMERIC_COLUMNS = ("heel_height_cm", "beta_deg", "alpha_deg", "heel_load", "moment")
#: Categorical inputs and their allowed values.
CATEGORICAL_COLUMNS: dict[str, tuple[str, ...]] = {
    "metatarsals": METATARSALS,
    "kinematics": KINEMATICS,
    "metatarsal_model": METATARSAL_MODELS,
}
_JOINT_PREFIX = "alpha_"


def _error(message: str) -> Exception:
    from ..sweep import SweepError  # at call time: footqp.sweep imports this module

    return SweepError(message)


def _is_joint_column(name: str) -> bool:
    return name.startswith(_JOINT_PREFIX) and name != "alpha_deg" and len(name) > 6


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
    raise _error("nothing is swept: no numeric input column varies (give plot_x)")


def _read_table(path) -> dict[str, np.ndarray]:
    """A sweep table file as columns: CSV with the stdlib, Parquet with pyarrow."""
    suffix = Path(path).suffix.lower()
    if suffix in (".parquet", ".pq"):
        try:
            import pyarrow.parquet as pq
        except ImportError as exc:
            raise ImportError('Parquet tables need pyarrow: pip install "footqp[table]"') from exc
        t = pq.read_table(path)
        return {str(k): np.asarray(t.column(k).to_numpy(zero_copy_only=False))
                for k in t.column_names}
    if suffix != ".csv":
        raise _error(f"cannot tell the table format of {os.fspath(path)!r}: use .csv or .parquet")
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        raise _error(f"{os.fspath(path)!r} is empty")
    header, data = rows[0], rows[1:]
    out: dict[str, np.ndarray] = {}
    for i, name in enumerate(header):
        raw = [r[i] if i < len(r) else "" for r in data]
        try:
            out[name] = np.array([float(v) if v != "" else np.nan for v in raw], dtype=float)
        except ValueError:
            out[name] = np.array(raw, dtype=object)
    return out


def _as_columns(table) -> dict[str, np.ndarray]:
    if isinstance(table, (str, os.PathLike)):
        return _read_table(table)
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
            raise _error(f"plot_sweep: the table has no column {k!r}")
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
        return _save_png(fig, out_png)
    finally:
        plt.close(fig)


def _fmt(v) -> str:
    return f"{v:g}" if isinstance(v, (float, np.floating)) else str(v)
