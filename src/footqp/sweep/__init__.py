"""Parameter sweeps: many load cases of one foot, written to a CSV or Parquet table.

A sweep is a table of load cases, one per row, with the inputs named like the
flags of ``footqp sweep``.  It comes from a grid (:func:`parse_grid_spec`,
:func:`grid_table`) or a file (:func:`read_cases_table`, read strictly), and
:func:`run_sweep` solves it block by block with
:func:`footqp.batch.iter_solve_many` and writes one output row per input row, in
the input order: the inputs, then the results.  Memory is bounded by the block
size, never by the table, and the output is written atomically (a temporary
file renamed into place on success; ``<out>.partial`` on an error or an
interruption).

Where things are:

- :mod:`~footqp.sweep.columns`: column names, defaults, units.
- :mod:`~footqp.sweep.specs`: grid specs and :class:`GridTable`.
- :mod:`~footqp.sweep.tables`: reading CSV / Parquet tables strictly.
- :mod:`~footqp.sweep.blocks`: solving a block, finding its first bad row.
- :mod:`~footqp.sweep.writers`: atomic CSV / Parquet writers.
- :mod:`~footqp.sweep.pipeline`: the writer thread (block k written while block k+1
  is solved).
- :mod:`~footqp.sweep.dataset`: ``out="DIR/"``, a partitioned Parquet dataset, each
  block solved and written by one task (a Dask worker).
- :mod:`~footqp.sweep.run`: :func:`run_sweep` (checks, progress, signals).
- :mod:`~footqp.sweep.dask_`: workers, scheduler, distributed blocks.
- the plot: :func:`footqp.plotting.sweep.plot_sweep` (``footqp.sweep.plot_sweep``
  imports it on first use).

Columns (forces / W and moments / W L as in the paper; every other column says
its unit in its name; the Parquet schema metadata ``footqp.units`` maps every
column to its unit):

========================================  ============  ==========================================
column                                    unit          meaning
========================================  ============  ==========================================
``heel_height_cm``                        cm            heel height (input, default 0)
``beta_deg``                              deg           floor tilt (input, default 0)
``alpha_deg``                             deg / (W L)   joint constant of every joint (input;
                                                        empty: the parameter set's alphas)
``alpha_<joint>``                         deg / (W L)   one joint's constant (input; empty:
                                                        the row's ``alpha_deg``)
``heel_load``                             W             heel share, heel down (input; empty:
                                                        not given)
``moment``                                W L           talus moment, heel down (input; empty:
                                                        not given)
``floor_offset1_cm..floor_offset5_cm``    cm            support height under each head (input,
                                                        default 0)
``metatarsals``                           --            ``flexible`` or ``rigid`` (input)
``kinematics``                            --            ``paper`` or ``exact`` (input)
``metatarsal_model``                      --            ``printed`` or ``section`` (input)
``R1..R5``                                W             head reactions
``T1..T5``                                W             aponeurosis forces
``M``                                     W L           talus moment
``R0``                                    W             heel reaction
``gap1_cm..gap5_cm``                      cm            lift-off gap of each head (0 on the floor)
``slack1_cm..slack5_cm``                  cm            slack of each aponeurosis band (0 taut)
``floor_height_cm``                       cm            rise of the floor plane at head 1 (NaN
                                                        when the moment is given)
``floor_rotation_rad``                    rad           rotation of the floor about the heel,
                                                        the multiplier of the moment equality
                                                        (NaN unless the moment is given)
``heel_gap_cm``                           cm            heel above the floor (NaN unless the
                                                        moment is given)
``kkt_residual``                          1             largest KKT residual of the answer
``status``                                --            ``solved`` or ``solved-fallback``
========================================  ============  ==========================================

Empty cells: ``heel_load`` / ``moment`` empty (NaN) means "not given" (a row
gives at most one; neither means the heel share is 0 with the heel down, or
follows from equilibrium with the heel raised); ``alpha_deg`` empty takes the
parameter set's ``joint_alpha_deg_per_WL``; an empty ``alpha_<joint>`` takes the
row's ``alpha_deg``.  Any other empty or non-finite input is an error.

Errors name the row (``data row 3``, 1-based, the header not counted; ``(line
4)`` too for a CSV file) and the column, keep their footqp type
(:class:`~footqp.errors.LoadCaseError`, :class:`~footqp.errors.InfeasibleLoadError`,
...), and keep the rows solved before the bad one in ``<out>.partial``.

Optional dependencies, imported only when used: pyarrow for Parquet (``pip
install "footqp[table]"``; CSV needs nothing beyond the base install and uses
pyarrow for speed when present), dask.distributed for ``workers`` /
``scheduler`` (``pip install "footqp[dask]"``), matplotlib for plots (``pip
install "footqp[plot]"``).
"""

from __future__ import annotations

from .blocks import solve_block
from .columns import (
    CATEGORICAL_COLUMNS,
    DEFAULTS,
    FLOOR_OFFSET_COLUMNS,
    INPUT_COLUMNS,
    NUMERIC_COLUMNS,
    UNITS,
    result_columns,
    unit_of,
)
from .errors import SweepError, SweepInterrupted, TableError
from .run import DEFAULT_CHUNK, DEFAULT_MAX_ROWS, DISTRIBUTED_CHUNK, SweepSummary, run_sweep
from .specs import MAX_GRID_POINTS, GridTable, grid_table, parse_grid_spec
from .tables import CasesTable, read_cases_table

__all__ = [
    "CATEGORICAL_COLUMNS",
    "DEFAULTS",
    "DEFAULT_CHUNK",
    "DEFAULT_MAX_ROWS",
    "DISTRIBUTED_CHUNK",
    "FLOOR_OFFSET_COLUMNS",
    "INPUT_COLUMNS",
    "MAX_GRID_POINTS",
    "NUMERIC_COLUMNS",
    "UNITS",
    "CasesTable",
    "GridTable",
    "SweepError",
    "SweepInterrupted",
    "SweepSummary",
    "TableError",
    "grid_table",
    "parse_grid_spec",
    "plot_sweep",
    "read_cases_table",
    "result_columns",
    "run_sweep",
    "solve_block",
    "unit_of",
]


def __getattr__(name: str):
    # the plot lives in footqp.plotting.sweep; imported on first use (matplotlib is optional)
    if name == "plot_sweep":
        from ..plotting.sweep import plot_sweep

        return plot_sweep
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
