"""What the subcommands share: the registry, exit codes, common flags and load cases."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable

__all__ = ["COMMANDS", "EXIT_ERROR", "EXIT_MISSING_DEPENDENCY", "EXIT_OK", "command"]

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
    from ..cases import paper_case
    from ..loadcase import LoadCase

    fields = {
        "heel_height_cm": args.heel_height_cm,
        "heel_load": args.heel_load,
        "moment": args.moment,
        "beta_deg": args.beta_deg,
        "alpha_deg": args.alpha_deg,
        "metatarsals": args.metatarsals,
        "metatarsal_model": args.metatarsal_model,
        "kinematics": args.kinematics,
        "floor_offset_cm": getattr(args, "floor_offset_cm", None),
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
