"""Shared helpers of the benchmarks: machine description, statistics, Markdown tables."""

from __future__ import annotations

import datetime
import importlib.metadata
import math
import os
import platform
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"

#: Shift of the shifted geometric mean of runtimes (seconds): 10 microseconds.
SGM_SHIFT = 10e-6

PACKAGES = ("footqp", "numpy", "scipy", "clarabel", "osqp", "cvxpy", "qpsolvers", "daqp",
            "quadprog", "piqp", "proxsuite", "highspy", "scs", "matplotlib")


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def versions(packages: Sequence[str] = PACKAGES) -> dict[str, str]:
    out = {}
    for p in packages:
        try:
            out[p] = importlib.metadata.version(p)
        except importlib.metadata.PackageNotFoundError:
            out[p] = "not installed"
    return out


def load_average() -> str:
    try:
        return " / ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:  # pragma: no cover
        return "n/a"


def machine_header(title: str, command: str) -> list[str]:
    """Markdown lines: title, date, command, machine, package versions."""
    now = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    vers = ", ".join(f"{k} {v}" for k, v in versions().items() if v != "not installed")
    return [
        f"# {title}",
        "",
        "Produced by the code: `" + command + "` (do not edit by hand).",
        "",
        f"- date: {now}",
        f"- machine: {platform.platform()}, CPU {cpu_model()}, {os.cpu_count()} logical CPUs, "
        f"Python {sys.version.split()[0]}",
        f"- load average (1/5/15 min) at start: {load_average()} "
        "(other processes share the machine: timings are noisy; medians are reported)",
        f"- versions: {vers}",
        "",
    ]


def sgm(times: np.ndarray, shift: float = SGM_SHIFT) -> float:
    """Shifted geometric mean ``exp(mean(log(t + shift))) - shift``."""
    t = np.asarray(times, float)
    if t.size == 0:
        return math.nan
    return float(np.exp(np.mean(np.log(t + shift))) - shift)


def pct(times: np.ndarray, q: float) -> float:
    t = np.asarray(times, float)
    return float(np.percentile(t, q)) if t.size else math.nan


def us(seconds: float) -> str:
    """Seconds -> microseconds text."""
    if seconds is None or not np.isfinite(seconds):
        return "-"
    v = seconds * 1e6
    return f"{v:.0f}" if v >= 10 else f"{v:.1f}"


def sci(v: float) -> str:
    if v is None or not np.isfinite(v):
        return "-"
    return f"{v:.1e}"


def md_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return lines


def per_call_interleaved(fns, *, repeats: int, target_s: float = 0.01,
                         warmup: int = 50) -> tuple[list[float], list[float]]:
    """Seconds per call of several functions, timed in blocks interleaved across them (so
    that a change of machine load hits them alike): (medians, minima) per function."""
    inner = []
    for fn in fns:
        for _ in range(warmup):
            fn()
        t0 = time.perf_counter()
        fn()
        inner.append(max(1, int(target_s / max(time.perf_counter() - t0, 1e-7))))
    out = [[] for _ in fns]
    for _ in range(repeats):
        for k, fn in enumerate(fns):
            t0 = time.perf_counter()
            for _ in range(inner[k]):
                fn()
            out[k].append((time.perf_counter() - t0) / inner[k])
    return [float(np.median(o)) for o in out], [float(np.min(o)) for o in out]
