"""``footqp reproduce``: the paper's 28 cases against Table 1."""

from __future__ import annotations

import argparse
import sys

from ._common import (
    EXIT_OK,
    _add_params,
    command,
)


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
    from ..reproduce import (
        format_comparison,
        format_matrices,
        reproduce_paper,
        results_to_json_text,
    )

    if args.plots:  # fail before any output if matplotlib is missing
        from ..plotting import _pyplot

        _pyplot()
    contact_solver = None
    if not args.no_contact:
        from ..contact import solve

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
        from ..plotting import plot_paper_figures

        for path in plot_paper_figures(results, args.plots):
            print(f"wrote {path}", file=sys.stderr)
    return EXIT_OK
