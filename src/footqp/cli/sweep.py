"""``footqp sweep``: many load cases to a CSV or Parquet table."""

from __future__ import annotations

import argparse
import sys

from ._common import (
    EXIT_ERROR,
    EXIT_OK,
    _add_params,
    command,
)


@command
def _register_sweep(sub) -> None:
    p = sub.add_parser(
        "sweep",
        help="solve a grid or a table of load cases (CSV/Parquet out)",
        description="Solve many load cases exactly (vectorised, certified) and write one "
        "row per case: the inputs, then R1..R5, T1..T5, M, R0, gap1..gap5, slack1..slack5, "
        "status.  Grid specs are START:STOP:STEP (inclusive), a comma list or a number, "
        "e.g. --beta-deg -5:5:0.1 --heel-height-cm 0:12:0.5.",
    )
    p.add_argument("--cases", metavar="FILE", help="a CSV or Parquet table of load cases "
                   "(columns named like these flags) instead of a grid")
    for flag, help_ in (
        ("--heel-height-cm", "heel heights (cm)"),
        ("--beta-deg", "floor tilts (deg)"),
        ("--alpha-deg", "joint constants (deg per W L)"),
        ("--heel-load", "heel shares (heel down)"),
        ("--moment", "talus moments in W L (heel down)"),
        ("--metatarsals", "flexible, rigid or both: flexible,rigid"),
        ("--kinematics", "paper, exact or paper,exact"),
        ("--metatarsal-model", "printed, section or printed,section"),
    ):
        p.add_argument(flag, metavar="SPEC", help=help_)
    _add_params(p)
    p.add_argument("--out", metavar="FILE", help="output .csv or .parquet (default: CSV on "
                   "stdout)")
    p.add_argument("--format", choices=("csv", "parquet"), help="override the output format")
    p.add_argument("--chunk-size", type=int, default=8192, metavar="N",
                   help="rows per vectorised block (bounds memory)")
    p.add_argument("--plot", metavar="FILE.png", help="plot load share against the swept "
                   "variable")
    p.add_argument("--plot-x", metavar="COLUMN", help="x axis of --plot (default: the first "
                   "swept column)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run on a Dask scheduler")
    p.add_argument("--workers", type=int, metavar="N", help="run on a local Dask cluster "
                   "of N worker processes")
    bar = p.add_mutually_exclusive_group()
    bar.add_argument("--progress", dest="progress", action="store_true", default=None,
                     help="always show the progress bar (default: on a terminal)")
    bar.add_argument("--no-progress", dest="progress", action="store_false")
    p.set_defaults(func=_cmd_sweep)


def _cmd_sweep(args: argparse.Namespace) -> int:
    from ..parameters import load_parameters
    from ..sweep import grid_table, read_cases_table, run_sweep

    params = load_parameters(args.params)
    grid_flags = ("heel_height_cm", "beta_deg", "alpha_deg", "heel_load", "moment",
                  "metatarsals", "kinematics", "metatarsal_model")
    if args.cases:
        given = [f for f in grid_flags if getattr(args, f) is not None]
        if given:
            print("footqp: error: --cases takes the load cases from the table; do not also "
                  f"give {', '.join('--' + g.replace('_', '-') for g in given)}",
                  file=sys.stderr)
            return EXIT_ERROR
        columns = read_cases_table(args.cases, params)
    else:
        columns = grid_table(**{f: getattr(args, f) for f in grid_flags})
    summary = run_sweep(
        params, columns, out=args.out, fmt=args.format, chunk_size=args.chunk_size,
        progress=args.progress, plot=args.plot, plot_x=args.plot_x,
        scheduler=args.scheduler, workers=args.workers,
    )
    print(summary, file=sys.stderr)
    return EXIT_OK
