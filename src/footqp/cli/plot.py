"""``footqp plot foot``: the foot drawn under one solved load case."""

from __future__ import annotations

import argparse
import sys

from ._common import (
    EXIT_OK,
    _add_params_and_solver,
    _load_case_from_args,
    _print_help,
    _solve_kwargs,
    command,
)


def _png_path(text: str) -> str:
    if not text.lower().endswith(".png"):
        raise argparse.ArgumentTypeError(f"{text!r}: the picture is a PNG, give FILE.png")
    return text


def _add_load_case(p) -> None:
    from .solve import _floor_offsets

    p.add_argument("--case", type=int, metavar="N",
                   help="a case of Table 1 (1..28); other load-case flags override it")
    p.add_argument("--heel-height-cm", type=float, metavar="H",
                   help="heel height, cm (default 0: heel down)")
    p.add_argument("--heel-load", type=float, metavar="F",
                   help="heel share R0 in [0, 1), of W (heel down only; default 0)")
    p.add_argument("--moment", type=float, metavar="M",
                   help="prescribe the talus moment M, in W L (heel down only); R0 follows")
    p.add_argument("--beta-deg", type=float, metavar="DEG",
                   help="floor tilt beta, degrees, + supination (default 0)")
    p.add_argument("--alpha-deg", type=float, metavar="A",
                   help="joint constant, degrees per W L, all joints (default: the case's, "
                   "or the parameter set's per-joint values)")
    p.add_argument("--floor-offset-cm", type=_floor_offsets, metavar="S1,S2,S3,S4,S5",
                   help="support heights under heads 1..5 above the floor plane, cm")
    p.add_argument("--metatarsals", choices=("flexible", "rigid"),
                   help="bone model (default flexible)")
    p.add_argument("--metatarsal-model", choices=("printed", "section"),
                   help="bone compliance: the paper's printed diagonals or section "
                   "quadrature (default printed)")
    p.add_argument("--kinematics", choices=("paper", "exact"),
                   help="heel-up kinematics: 'paper' reproduces Table 1 (default), 'exact' "
                   "keeps the sin(theta) terms of eqs. 3, 5")


@command
def _register_plot(sub) -> None:
    p = sub.add_parser(
        "plot",
        help="draw pictures of the model (footqp plot foot --case 24 --out foot.png)",
        description="Draw pictures of the model.",
    )
    p.set_defaults(func=_print_help(p))
    what = p.add_subparsers(title="pictures", metavar="PICTURE")
    f = what.add_parser(
        "foot",
        help="the foot under one load case: side views of the rays, loads from below",
        description="Solve one load case (contact: R >= 0, T >= 0, certified) and draw it: "
        "a side view of each ray (metatarsal arc, joints, talus load, aponeurosis band, "
        "floor) and a view from below of the heads and the heel, each load a disc of area "
        "proportional to R_j (lifted heads hollow, with their gap in mm).",
    )
    _add_load_case(f)
    _add_params_and_solver(f)
    f.add_argument("--compare", choices=("bilateral",),
                   help="'bilateral': draw the paper's signs-ignored solution (eq. 21) beside "
                   "the contact one")
    f.add_argument("--out", required=True, type=_png_path, metavar="FILE.png",
                   help="the PNG to write")
    f.set_defaults(func=_cmd_plot_foot)


def _cmd_plot_foot(args: argparse.Namespace) -> int:
    from ..plotting import _pyplot

    _pyplot()  # fail before solving if matplotlib is missing
    from ..contact import solve
    from ..parameters import load_parameters
    from ..plotting.foot import plot_foot

    params = load_parameters(args.params)
    case = _load_case_from_args(args)
    sol = solve(params, case, **_solve_kwargs(args))
    title = None
    if args.case is not None:
        title = f"case {args.case} of Table 1: {case.describe()}"
    path = plot_foot(sol, args.out, compare_bilateral=args.compare == "bilateral", title=title)
    print(f"wrote {path}", file=sys.stderr)
    return EXIT_OK
