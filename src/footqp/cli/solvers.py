"""``footqp solvers``: the registered backends."""

from __future__ import annotations

import argparse

from ._common import (
    EXIT_OK,
    command,
    json_stdout,
)


@command
def _register_solvers(sub) -> None:
    p = sub.add_parser(
        "solvers",
        help="list the QP/LCP backends and whether they are installed",
        description="List every registered backend and whether its packages are "
        "installed (found without importing them).",
    )
    p.add_argument("--json", action="store_true",
                   help="print a JSON list (name, installed, exact, requires, summary) "
                   "instead of the table (default: the table)")
    p.set_defaults(func=_cmd_solvers)


def _cmd_solvers(args: argparse.Namespace) -> int:
    import json

    from ..solvers import list_solvers

    with json_stdout(args.json):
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
