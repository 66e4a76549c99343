"""Dask that helps: a sweep written as a Parquet dataset by the workers that solved it.

On one grid of ``--n`` load cases (the grid of ``bench_sweep.py``), timed in the same
run, medians of ``--repeats`` runs (in alternation, per cluster size):

* ``solve_many`` of the whole grid (one call, the baseline of issue 9 §3);
* ``run_sweep`` to one Parquet file, serial (the default);
* ``run_sweep`` to a dataset directory (``out/``: one part per block), serial;
* the same on a ``distributed.LocalCluster`` of 1 and 2 single-threaded worker
  processes (issue 9 §4: with 2 workers not slower than serial).

The distributed dataset is checked row for row against the serial file (read back
with pyarrow) once per cluster size.

Usage::

    python benchmarks/bench_dask.py [--n 1000000] [--repeats 4] [--chunk-size 131072]

Prints the figures and writes its section of ``benchmarks/results/sweep.md``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _common import RESULTS, machine_header, md_table
from bench_sweep import RESULTS_FILE, grid, write_section

import footqp
from footqp.batch import solve_many
from footqp.sweep import DISTRIBUTED_CHUNK, grid_table, run_sweep
from footqp.sweep.dask_ import local_cluster


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=1_000_000, help="grid rows (about)")
    ap.add_argument("--repeats", type=int, default=4,
                    help="timed rounds per cluster size (the order turns each round)")
    ap.add_argument("--chunk-size", type=int, default=DISTRIBUTED_CHUNK,
                    help="rows per block (one dataset part each)")
    ap.add_argument("--workers", default="1,2", help="LocalCluster sizes to time")
    ap.add_argument("--tmp", default=None, help="folder for the output files")
    ap.add_argument("--out", type=Path, default=RESULTS, help="results folder")
    args = ap.parse_args(argv)
    try:
        import distributed  # noqa: F401 - the workers need it: fail here, not in them
        import pyarrow.parquet as pq
    except ImportError as exc:
        raise SystemExit(f"bench_dask needs dask.distributed and pyarrow: pip install "
                         f'"footqp[dask,parquet]" ({exc})') from None
    t_start = time.perf_counter()
    params = footqp.load_parameters()
    g = grid(args.n)
    n = g.n_rows
    block = g.block(0, n)
    case = {"beta_deg": block["beta_deg"], "heel_height_cm": block["heel_height_cm"],
            "alpha_deg": block["alpha_deg"]}
    folder = tempfile.mkdtemp(prefix="footqp-bench-dask-", dir=args.tmp)
    times: dict[str, list[float]] = {}
    serial_file = os.path.join(folder, "serial.parquet")
    same: dict[int, bool] = {}

    def timed(label, fn):
        # a new output each run: the last one is removed before the clock starts
        # (replacing an existing file adds the unlink of the old one to the run)
        if os.path.exists(serial_file) and label == "one Parquet file, serial":
            os.unlink(serial_file)
        t = time.perf_counter()
        fn()
        times.setdefault(label, []).append(time.perf_counter() - t)
        print(f"  {label}: {times[label][-1]:.2f} s", flush=True)

    def sweep(out, **kw):
        def run():
            run_sweep(params, g, out=out, progress=False, chunk_size=args.chunk_size, **kw)
        return run

    try:
        solve_many(params, **case)  # warm-up: numba cache, KKT caches
        run_sweep(params, grid_table(beta_deg="0", alpha_deg=10),
                  out=os.path.join(folder, "warm.parquet"))
        sizes = [int(w) for w in args.workers.split(",") if w.strip()]
        for k in sizes:
            # the cluster `run_sweep(workers=k)` starts (footqp.sweep.dask_.local_cluster),
            # started once here so that the runs time the sweep, not the start-up
            with local_cluster(k) as cluster:
                address = cluster.scheduler_address
                # warm every worker (imports, the numba kernels of heel down and heel up)
                run_sweep(params, grid(20 * k * 100), out=os.path.join(folder, f"warm{k}/"),
                          scheduler=address, chunk_size=100)
                label = f"dataset out/, LocalCluster {k} worker(s)"
                runs = [("solve_many (whole grid, one call)", lambda: solve_many(params, **case)),
                        ("one Parquet file, serial", sweep(serial_file)),
                        ("dataset out/, serial", sweep(os.path.join(folder, "s/"))),
                        (label, sweep(os.path.join(folder, "p/"), scheduler=address))]
                for r in range(args.repeats):
                    # the order turns each round: what ran just before (a 210 MB solve_many
                    # freed, a dataset deleted) changes how fast memory comes (see README)
                    for name, fn in runs[r % len(runs):] + runs[:r % len(runs)]:
                        timed(name, fn)
                        if name == label and k not in same:
                            a = pq.read_table(serial_file)
                            b = pq.read_table(os.path.join(folder, "p"))
                            same[k] = a.num_rows == n and a.select(a.column_names).equals(
                                b.select(a.column_names))
                        for sub in ("s", "p"):
                            if os.path.isdir(os.path.join(folder, sub)):
                                shutil.rmtree(os.path.join(folder, sub))
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    med = {k: statistics.median(v) for k, v in times.items()}
    base = med["solve_many (whole grid, one call)"]
    serial = med["one Parquet file, serial"]
    rows = [[k, f"{m:.2f}", f"{n / m:,.0f}", f"{m / base:.2f}x", f"{m / serial:.2f}x",
             str(len(times[k]))] for k, m in med.items()]
    elapsed = time.perf_counter() - t_start
    print(f"\nn = {n:,} rows, chunk {args.chunk_size}, medians:")
    for r in rows:
        print(f"  {r[0]:<42} {r[1]:>7} s  {r[3]:>6} solve_many  {r[4]:>6} serial file")
    verdicts = []
    for k in sizes:
        m = med[f"dataset out/, LocalCluster {k} worker(s)"]
        verdicts.append(f"- {k} worker(s): {m / serial:.2f}x the serial file "
                        f"({'not slower' if m <= serial else 'SLOWER'}), output "
                        f"{'equal row for row to' if same.get(k) else 'DIFFERENT from'} the "
                        "serial file")
    given = sys.argv[1:] if argv is None else list(argv)
    lines = machine_header("Sweep on Dask: a Parquet dataset written by the workers",
                           " ".join(["python benchmarks/bench_dask.py", *given]))
    lines += [
        f"- grid: as bench_sweep ({n:,} rows); chunk {args.chunk_size} (one part per "
        f"chunk); LocalCluster of single-threaded worker processes on {os.cpu_count()} "
        f"logical CPUs; elapsed {elapsed:.0f} s",
        "",
        *md_table(["path", "median (s)", "rows/s", "x solve_many", "x serial file", "runs"],
                  rows),
        "",
        "Target (issue 9 §4): with 2 workers not slower than the serial file.",
        "",
        *verdicts,
    ]
    write_section(args.out / RESULTS_FILE, "bench_dask", lines)
    print(f"wrote {args.out / RESULTS_FILE}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
