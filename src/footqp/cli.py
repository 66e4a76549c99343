"""The ``footqp`` command line.

Subcommands are registered in :data:`COMMANDS`: each entry is a function
``register(subparsers)`` that adds one subcommand and sets its handler with
``parser.set_defaults(func=handler)``; a handler takes the parsed
``argparse.Namespace`` and returns the exit code.  To add a command, write a
``_register_xxx`` / ``_cmd_xxx`` pair and append the registrar (or decorate it
with :func:`command`).

Errors raised on purpose by footqp (:class:`footqp.errors.FootqpError`) are
printed as ``footqp: error: <message>`` on stderr with exit code 2.

This module stays light to import: numpy-heavy modules are imported inside the
handlers, matplotlib only by ``--plots``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

from .errors import FootqpError

__all__ = ["COMMANDS", "build_parser", "command", "main"]

Registrar = Callable[["argparse._SubParsersAction"], None]

#: Registrars of the subcommands, in the order they appear in ``footqp --help``.
COMMANDS: list[Registrar] = []

EXIT_OK = 0
EXIT_ERROR = 2
EXIT_MISSING_DEPENDENCY = 1


def command(register: Registrar) -> Registrar:
    """Decorator: add a subcommand registrar to :data:`COMMANDS`."""
    COMMANDS.append(register)
    return register


def _print_help(parser: argparse.ArgumentParser) -> Callable[[argparse.Namespace], int]:
    def handler(_args: argparse.Namespace) -> int:
        parser.print_help(sys.stderr)
        return EXIT_ERROR

    return handler


# ------------------------------------------------------------------ params
@command
def _register_params(sub) -> None:
    p = sub.add_parser(
        "params",
        help="list and show parameter sets",
        description="List the packaged parameter sets, or show one with units and sources.",
    )
    p.set_defaults(func=_print_help(p))
    psub = p.add_subparsers(title="params commands", metavar="{list,show}")
    ls = psub.add_parser("list", help="names of the packaged parameter sets")
    ls.set_defaults(func=_cmd_params_list)
    show = psub.add_parser(
        "show",
        help="show a parameter set (table, or TOML with --toml)",
        description="Show a parameter set: field, value, unit, source and whether the "
        "value is INFERRED (not printed in the paper).  With --toml, write it as a TOML "
        "file that `footqp reproduce --params FILE` loads back.",
    )
    show.add_argument("name", metavar="NAME", help="packaged set name or TOML file")
    show.add_argument("--toml", action="store_true", help="print as TOML (loadable)")
    show.set_defaults(func=_cmd_params_show)


def _cmd_params_list(args: argparse.Namespace) -> int:
    from .parameters import available_parameter_sets, load_parameters

    for name in available_parameter_sets():
        citation = load_parameters(name).citation
        print(f"{name}\t{citation}" if citation else name)
    return EXIT_OK


def _value_text(value) -> str:
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_value_text(v) for v in value) + "]"
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def _value_lines(value) -> list[str]:
    """A field's value as one or more lines (matrices one row a line)."""
    if isinstance(value, dict):
        return [f"{k} = {_value_text(v)}" for k, v in value.items()]
    if isinstance(value, (list, tuple)) and value and isinstance(value[0], dict):
        return [
            f"{d.get('name', '?')}: rays {_value_text(d.get('rays'))}, "
            f"x {_value_text(d.get('x_cm'))}, y {_value_text(d.get('y_cm'))}"
            for d in value
        ]
    if isinstance(value, (list, tuple)) and value and isinstance(value[0], (list, tuple)):
        return [_value_text(row) for row in value]
    return [_value_text(value)]


def _cmd_params_show(args: argparse.Namespace) -> int:
    from .parameters import FIELDS, load_parameters, parameters_to_toml

    params = load_parameters(args.name)
    if args.toml:
        sys.stdout.write(parameters_to_toml(params))
        return EXIT_OK
    data = params.to_dict()
    rows: list[tuple[str, list[str], str, str, str]] = []
    for key, value in data.items():
        if key in ("name", "citation", "notes"):
            continue
        doc = FIELDS.get(key)
        rows.append(
            (
                key,
                _value_lines(value),
                doc.unit if doc else "",
                "INFERRED" if doc and doc.inferred else "",
                doc.source if doc else "",
            )
        )
    # optional fields left unset: the reader still sees the rule used instead
    for key, doc in FIELDS.items():
        if key not in data:
            rows.append(
                (key, ["(not set)"], doc.unit, "INFERRED" if doc.inferred else "", doc.source)
            )
    print(f"parameter set {params.name!r}")
    if params.citation:
        print(f"citation: {params.citation}")
    if params.notes:
        print(f"notes: {params.notes}")
    print()
    header = ("field", ["value"], "unit", "", "source")
    w_field = max(len(r[0]) for r in [header, *rows])
    w_value = max(len(v) for r in [header, *rows] for v in r[1])
    w_unit = max(len(r[2]) for r in [header, *rows])
    w_inf = len("INFERRED")
    for key, lines, unit, inferred, source in [header, *rows]:
        first = (
            f"{key:<{w_field}}  {lines[0]:<{w_value}}  {unit:<{w_unit}}  "
            f"{inferred:<{w_inf}}  {source}"
        )
        print(first.rstrip())
        for extra in lines[1:]:
            print(f"{'':<{w_field}}  {extra}")
        if key == "field":
            print("-" * (w_field + w_value + w_unit + w_inf + 8 + len("source")))
    print()
    print("joints, in per-joint alpha order (LoadCase(alpha_deg={name: value}), "
          "joint_alpha_deg_per_WL):")
    print("  " + ", ".join(params.joint_names))
    print("INFERRED: not printed in the paper; the value reproduces Table 1.")
    return EXIT_OK


# --------------------------------------------------------------- reproduce
@command
def _register_reproduce(sub) -> None:
    p = sub.add_parser(
        "reproduce",
        help="run the paper's 28 cases and compare with Table 1",
        description="Run the 28 cases of Table 1 of Salathe et al. (1986) with the paper's "
        "bilateral method and compare with the published T_1..T_5 and M; show the "
        "compliance matrices of cases 1 and 2 beside the printed ones.",
    )
    _add_params(p)
    p.add_argument(
        "--kinematics", choices=("paper", "exact"), default="paper",
        help="'paper' reproduces Table 1; 'exact' keeps the sin(theta) terms of eqs. 3, 5",
    )
    p.add_argument(
        "--metatarsal-model", choices=("printed", "section"), default="printed",
        help="bone compliance: the paper's printed case-1 diagonals, or quadrature of the "
        "section data (eqs. 6-8)",
    )
    p.add_argument("--json", action="store_true", help="print JSON instead of the tables")
    p.add_argument("--plots", metavar="DIR", help="write figures 7-11 as PNG into DIR")
    p.add_argument("--solver", default="clarabel", metavar="NAME",
                   help="backend of the contact solutions (default clarabel)")
    p.add_argument("--no-contact", action="store_true",
                   help="only the paper's bilateral solutions (no contact solve)")
    p.set_defaults(func=_cmd_reproduce)


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from .reproduce import (
        format_comparison,
        format_matrices,
        reproduce_paper,
        results_to_json_text,
    )

    if args.plots:  # fail before any output if matplotlib is missing
        from .plotting import _pyplot

        _pyplot()
    contact_solver = None
    if not args.no_contact:
        from .contact import solve

        def contact_solver(params, case):
            return solve(params, case, solver=args.solver)

    results = reproduce_paper(
        args.params, kinematics=args.kinematics, metatarsal_model=args.metatarsal_model,
        contact_solver=contact_solver,
    )
    if args.json:
        print(results_to_json_text(results))
    else:
        print(format_comparison(results))
        print()
        print(format_matrices(results), end="")
    if args.plots:
        from .plotting import plot_paper_figures

        for path in plot_paper_figures(results, args.plots):
            print(f"wrote {path}", file=sys.stderr)
    return EXIT_OK


# ------------------------------------------------------------------- solve
@command
def _register_solve(sub) -> None:
    p = sub.add_parser(
        "solve",
        help="solve one load case with R >= 0 and T >= 0 (contact as complementarity)",
        description="Solve one load case: heads may lift off (R_j >= 0) and aponeurosis "
        "bands may go slack (T_j >= 0).  The answer is polished on its active set and "
        "certified by its KKT residuals; the paper's bilateral solution is shown beside it.",
    )
    p.add_argument("--case", type=int, metavar="N", help="a case of Table 1 (1..28)")
    p.add_argument("--heel-height-cm", type=float, metavar="H", help="heel height (cm)")
    p.add_argument("--heel-load", type=float, metavar="F",
                   help="heel share R0 in [0, 1) (heel down only)")
    p.add_argument("--moment", type=float, metavar="M",
                   help="prescribe the talus moment M in W L (heel down only); R0 follows")
    p.add_argument("--beta-deg", type=float, metavar="B", help="floor tilt (+ supination)")
    p.add_argument("--alpha-deg", type=float, metavar="A",
                   help="joint constant, degrees per W L, all joints (default: the case's, "
                   "or the parameter set's per-joint values)")
    p.add_argument("--metatarsals", choices=("flexible", "rigid"))
    p.add_argument("--metatarsal-model", choices=("printed", "section"))
    p.add_argument("--kinematics", choices=("paper", "exact"))
    _add_params_and_solver(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_solve)


def _add_params(p) -> None:
    p.add_argument("--params", default="salathe1986", metavar="FILE|NAME",
                   help="parameter set name or TOML file (default: salathe1986)")


def _add_params_and_solver(p) -> None:
    _add_params(p)
    p.add_argument("--solver", default="clarabel", metavar="NAME",
                   help="backend (see `footqp solvers`; default clarabel)")
    p.add_argument("--accuracy", default="default",
                   help="low, default, high or a tolerance (iterative backends)")
    p.add_argument("--no-polish", action="store_true",
                   help="keep the backend's own answer (certified at its tolerance)")
    p.add_argument("--no-scale", action="store_true", help="hand the backend unscaled data")
    p.add_argument("--fallback", action="store_true",
                   help="on failure, fall back to active-set, then lemke")


def _accuracy(text: str):
    try:
        return float(text)
    except ValueError:
        return text


def _load_case_from_args(args):
    from .cases import paper_case
    from .loadcase import LoadCase

    fields = {
        "heel_height_cm": args.heel_height_cm,
        "heel_load": args.heel_load,
        "moment": args.moment,
        "beta_deg": args.beta_deg,
        "alpha_deg": args.alpha_deg,
        "metatarsals": args.metatarsals,
        "metatarsal_model": args.metatarsal_model,
        "kinematics": args.kinematics,
    }
    given = {k: v for k, v in fields.items() if v is not None}
    if args.case is not None:
        return paper_case(args.case).replace(**given)
    return LoadCase(**given)


def _solve_kwargs(args) -> dict:
    return {
        "solver": args.solver,
        "accuracy": _accuracy(args.accuracy),
        "polish": not args.no_polish,
        "scale": not args.no_scale,
        "fallback": bool(args.fallback),
    }


def _cmd_solve(args: argparse.Namespace) -> int:
    import json

    from .contact import solve
    from .parameters import load_parameters

    params = load_parameters(args.params)
    case = _load_case_from_args(args)
    sol = solve(params, case, **_solve_kwargs(args))
    if args.json:
        print(json.dumps(sol.as_dict(), indent=2, allow_nan=False))
        return EXIT_OK
    title = f"case {args.case}: " if args.case is not None else ""
    print(title + sol.summary())
    bil = sol.bilateral()
    flags = ", ".join(
        [f"R{j + 1} < 0" for j in range(5) if bil.R[j] < 0]
        + [f"T{j + 1} < 0" for j in range(5) if bil.T[j] < 0]
        + (["R0 < 0"] if bil.R0 < 0 else [])
    )
    print("paper's bilateral solution (eq. 21): R = ["
          + ", ".join(f"{v:.4f}" for v in bil.R) + "], T = ["
          + ", ".join(f"{v:.4f}" for v in bil.T) + f"], M = {bil.M:.4f}"
          + (f"  INVALID: {flags}" if flags else "  (valid: equals the contact solution)"))
    return EXIT_OK


# ----------------------------------------------------------------- solvers
@command
def _register_solvers(sub) -> None:
    p = sub.add_parser(
        "solvers",
        help="list the QP/LCP backends and whether they are installed",
        description="List every registered backend and whether its packages are "
        "installed (found without importing them).",
    )
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_cmd_solvers)


def _cmd_solvers(args: argparse.Namespace) -> int:
    import json

    from .solvers import list_solvers

    infos = list_solvers()
    if args.json:
        print(json.dumps([{"name": i.name, "installed": i.installed, "exact": i.exact,
                           "requires": list(i.requires), "summary": i.summary}
                          for i in infos], indent=2))
        return EXIT_OK
    width = max(len(i.name) for i in infos)
    for i in infos:
        mark = "installed" if i.installed else "missing  "
        kind = "exact" if i.exact else "     "
        print(f"{i.name:<{width}}  {mark}  {kind}  {i.summary}"
              + ("" if i.installed else f"  (needs {', '.join(i.requires)})"))
    return EXIT_OK


# ------------------------------------------------------------------- sweep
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
    from .parameters import load_parameters
    from .sweep import grid_table, read_cases_table, run_sweep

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


# -------------------------------------------------------------------- main
def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every registered subcommand."""
    from . import __version__

    parser = argparse.ArgumentParser(
        prog="footqp",
        description="The foot model of Salathe, Arangio & Salathe (1986), "
        "J. Biomechanics 19(12), 989-1001.",
    )
    parser.add_argument("--version", action="version", version=f"footqp {__version__}")
    parser.set_defaults(func=_print_help(parser))
    sub = parser.add_subparsers(title="commands", metavar="COMMAND")
    for register in COMMANDS:
        register(sub)
    return parser


def _join_negative_values(argv: Sequence[str]) -> list[str]:
    """``--beta-deg -5:5:0.1`` -> ``--beta-deg=-5:5:0.1``.

    argparse takes a token starting with ``-`` for an option unless it is a plain
    negative number, so grid specs such as ``-5:5:0.1`` or ``-1,0,1`` are joined
    to their flag first.
    """
    out: list[str] = []
    it = iter(argv)
    for token in it:
        out.append(token)
        if token.startswith("--") and "=" not in token:
            nxt = next(it, None)
            if nxt is None:
                break
            if len(nxt) > 1 and nxt[0] == "-" and (nxt[1].isdigit() or nxt[1] == "."):
                out[-1] = f"{token}={nxt}"
            else:
                out.append(nxt)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``footqp``; returns the exit code."""
    parser = build_parser()
    argv = _join_negative_values(sys.argv[1:] if argv is None else list(argv))
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version or a usage error
        code = exc.code
        return code if isinstance(code, int) else (0 if code is None else EXIT_ERROR)
    try:
        return int(args.func(args))
    except FootqpError as exc:
        print(f"footqp: error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    except ImportError as exc:
        print(f"footqp: error: {exc}", file=sys.stderr)
        return EXIT_MISSING_DEPENDENCY
    except BrokenPipeError:  # pragma: no cover - e.g. `footqp reproduce | head`
        return EXIT_OK
    except OSError as exc:  # e.g. --plots into a directory that cannot be written
        print(f"footqp: error: {exc}", file=sys.stderr)
        return EXIT_ERROR


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
