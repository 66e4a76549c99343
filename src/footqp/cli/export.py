"""``footqp export``: one load case's contact QP as a JSON or ``.npz`` file."""

from __future__ import annotations

import argparse

from ._common import EXIT_OK, _add_params, _load_case_from_args, command


@command
def _register_export(sub) -> None:
    p = sub.add_parser(
        "export",
        help="write one load case's contact QP (standard form) as JSON or .npz",
        description="Write the contact QP of one load case in footqp's standard form "
        "(min 1/2 x'Px + q'x, A x = b, G x <= h, x >= lb; docs/qp.md) for a solver "
        "elsewhere.  JSON is human-readable (variable names, units, the meaning of every "
        "multiplier, a format version); .npz holds the same arrays and header.  Both read "
        "back exactly with footqp.export.load_problem.  The file is written atomically.",
    )
    p.add_argument("--case", type=int, metavar="N", help="a case of Table 1 (1..28)")
    p.add_argument("--heel-height-cm", type=float, metavar="H", help="heel height (cm)")
    p.add_argument("--heel-load", type=float, metavar="F",
                   help="heel share R0 in [0, 1) (heel down only)")
    p.add_argument("--moment", type=float, metavar="M",
                   help="prescribe the talus moment M in W L (heel down only)")
    p.add_argument("--beta-deg", type=float, metavar="B", help="floor tilt (+ supination)")
    p.add_argument("--alpha-deg", type=float, metavar="A",
                   help="joint constant, degrees per W L, all joints")
    p.add_argument("--metatarsals", choices=("flexible", "rigid"))
    p.add_argument("--metatarsal-model", choices=("printed", "section"))
    p.add_argument("--kinematics", choices=("paper", "exact"))
    _add_params(p)
    p.add_argument("--format", metavar="json|npz",
                   help="file format (default: from the suffix of --out)")
    p.add_argument("--out", required=True, metavar="FILE", help="file to write")
    p.add_argument("--name", metavar="TEXT",
                   help="problem name kept in the file (default: parameter set and case)")
    p.set_defaults(func=_cmd_export)


def _cmd_export(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ..assembly import assemble
    from ..export import FORMATS, ProblemFileError, save_problem
    from ..parameters import load_parameters

    fmt = args.format
    if fmt is not None and fmt not in FORMATS:
        raise ProblemFileError(f"--format {fmt!r}: must be 'json' or 'npz'")
    out = Path(args.out)
    if fmt is None and out.suffix.lower().lstrip(".") not in FORMATS:
        raise ProblemFileError(
            f"--out {args.out!r}: give --format json|npz or name the file *.json / *.npz"
        )
    if out.is_dir():
        raise ProblemFileError(f"--out {args.out!r} is a directory")
    params = load_parameters(args.params)
    case = _load_case_from_args(args)
    foot = assemble(params, case)
    qp = foot.contact_problem  # checked: an indeterminate or tipping case is an error here
    name = args.name
    if name is None:
        which = f"case {args.case}" if args.case is not None else "load case"
        name = f"footqp {params.name} {which}: {case.describe()}"
    save_problem(foot, out, format=fmt, name=name)
    print(f"wrote {out} ({fmt or out.suffix.lower().lstrip('.')}: n = {qp.n}, "
          f"{qp.m_eq} equality and {qp.m_in} inequality rows)")
    return EXIT_OK
