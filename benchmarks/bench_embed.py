"""How fast is the cvxpy block: a DPP re-solve against a fresh build and its first solve.

Measured in one run (medians over repeats, after one warm-up of each):

(a) ``footqp.cvxpy_block(params, case)``: a fresh block (assembly, the per-joint factors of
    the Hessian, the cvxpy expressions);
(b) the first ``block.problem().solve(solver="CLARABEL")`` of a fresh block (cvxpy compiles
    the DPP problem, then Clarabel solves);
(c) a re-solve after a Parameter change (``tan_beta`` cycled through several values) of the
    same problem: cvxpy reuses its compiled program and only refills the data;
(d) ``block.solution()``: footqp's exact polish and certificate of (c)'s answer;
(e) ``footqp.solve(params, case)`` (assembly, Clarabel, polish, certificate), for scale;
(f) with ``requires_grad=True`` (diffcp, ``footqp.embed.GRADIENT_OPTIONS``): first solve of a
    fresh block, a re-solve after a Parameter change, and ``problem.backward()``.

Usage::

    python benchmarks/bench_embed.py [--repeats 101] [--fresh 15]

Prints the table and writes ``benchmarks/results/embed.md``.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import RESULTS, machine_header, md_table

import footqp
from footqp.embed import GRADIENT_OPTIONS

BETAS = (-2.0, -1.0, 0.5, 1.0, 2.0)


def _timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def measure(params, case, repeats: int, fresh: int, grad: bool) -> dict[str, list[float]]:
    t: dict[str, list[float]] = {k: [] for k in ("build", "first", "resolve", "solution",
                                                 "footqp", "grad_first", "grad_resolve",
                                                 "backward")}
    for i in range(fresh + 1):  # i == 0: warm-up (imports, caches)
        t0 = time.perf_counter()
        block = footqp.cvxpy_block(params, case)
        t1 = time.perf_counter()
        block.problem().solve(solver="CLARABEL")
        t2 = time.perf_counter()
        if i:
            t["build"].append(t1 - t0)
            t["first"].append(t2 - t1)
    prob = block.problem()
    for i in range(repeats + 1):
        block.set(beta_deg=BETAS[i % len(BETAS)])
        dt = _timed(lambda: prob.solve(solver="CLARABEL"))
        ds = _timed(block.solution)
        if i:
            t["resolve"].append(dt)
            t["solution"].append(ds)
    for i in range(repeats + 1):
        c = case.replace(beta_deg=BETAS[i % len(BETAS)])
        dt = _timed(lambda c=c: footqp.solve(params, c))
        if i:
            t["footqp"].append(dt)
    if grad:
        for i in range(fresh + 1):
            b = footqp.cvxpy_block(params, case)
            dt = _timed(lambda b=b: b.problem().solve(**GRADIENT_OPTIONS))
            if i:
                t["grad_first"].append(dt)
        p = b.problem()
        for i in range(repeats + 1):
            b.set(beta_deg=BETAS[i % len(BETAS)])
            dt = _timed(lambda p=p: p.solve(**GRADIENT_OPTIONS))
            db = _timed(p.backward)
            if i:
                t["grad_resolve"].append(dt)
                t["backward"].append(db)
    return t


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=101)
    parser.add_argument("--fresh", type=int, default=15)
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args(argv)
    command = "python benchmarks/bench_embed.py" + "".join(
        f" {a}" for a in (argv if argv is not None else sys.argv[1:]))
    started = time.perf_counter()
    params = footqp.load_parameters("salathe1986")
    try:
        import diffcp  # noqa: F401

        grad = True
    except ImportError:
        grad = False
    lines = machine_header("cvxpy block: DPP re-solve vs a fresh build", command)
    rows = []
    for label, case in (("paper case 12 (heel down)", footqp.paper_case(12)),
                        ("paper case 22 (heel up 10 cm)", footqp.paper_case(22))):
        t = measure(params, case, args.repeats, args.fresh, grad)
        med = {k: float(np.median(v)) if v else math.nan for k, v in t.items()}
        ms = {k: f"{1e3 * v:.2f}" if np.isfinite(v) else "-" for k, v in med.items()}
        rows.append([label, ms["build"], ms["first"], ms["resolve"], ms["solution"],
                     ms["footqp"],
                     f"{(med['build'] + med['first']) / med['resolve']:.1f}",
                     f"{med['first'] / med['resolve']:.1f}",
                     ms["grad_first"], ms["grad_resolve"], ms["backward"]])
    header = ["case", "(a) build ms", "(b) first solve ms", "(c) DPP re-solve ms",
              "(d) solution() ms", "(e) footqp.solve ms", "(a+b)/(c)", "(b)/(c)",
              "(f) grad first ms", "(f) grad re-solve ms", "(f) backward ms"]
    table = md_table(header, rows)
    lines += [
        "Medians over the repeats of one run (fresh builds: "
        f"{args.fresh}; re-solves: {args.repeats}). A re-solve changes `tan_beta` and calls "
        "`solve()` on the same problem; cvxpy reuses the compiled DPP program.",
        "",
        *table,
        "",
        f"Elapsed: {time.perf_counter() - started:.1f} s.",
    ]
    print("\n".join(table))
    args.out.mkdir(parents=True, exist_ok=True)
    target = args.out / "embed.md"
    fd, tmp = tempfile.mkstemp(dir=args.out, suffix=".md.tmp")
    with os.fdopen(fd, "w") as fh:
        fh.write("\n".join(lines) + "\n")
    os.replace(tmp, target)
    print(f"wrote {target}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
