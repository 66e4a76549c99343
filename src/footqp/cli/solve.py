"""``footqp solve``: one load case, contact as complementarity, certified."""

from __future__ import annotations

import argparse

from ._common import (
    EXIT_OK,
    _add_params_and_solver,
    _load_case_from_args,
    _solve_kwargs,
    command,
)


def _floor_offsets(text: str) -> tuple[float, ...]:
    """``s1,s2,s3,s4,s5`` -> five floats (validated further by LoadCase)."""
    parts = [t.strip() for t in text.split(",")]
    if len(parts) != 5:
        raise argparse.ArgumentTypeError(
            f"needs 5 comma-separated heights (heads 1..5, cm), got {len(parts)}: {text!r}"
        )
    try:
        return tuple(float(t) for t in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a list of numbers: {text!r}") from None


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
    p.add_argument("--floor-offset-cm", type=_floor_offsets, metavar="S1,S2,S3,S4,S5",
                   help="support heights under heads 1..5 above the floor plane, cm "
                   "(each >= 0, the lowest 0), e.g. 0.3,0,0,0,0 for a pad under head 1")
    p.add_argument("--metatarsals", choices=("flexible", "rigid"))
    p.add_argument("--metatarsal-model", choices=("printed", "section"))
    p.add_argument("--kinematics", choices=("paper", "exact"))
    _add_params_and_solver(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_solve)


def _cmd_solve(args: argparse.Namespace) -> int:
    import json

    from ..contact import solve
    from ..parameters import load_parameters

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
