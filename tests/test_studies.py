"""The studies of issue 8 that use the cvxpy block and SALib run, print and are right."""

from __future__ import annotations

import runpy
from pathlib import Path

import numpy as np
import pytest

import footqp

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _load(name: str) -> dict:
    return runpy.run_path(str(EXAMPLES / name), run_name="example")


@pytest.fixture(scope="module")
def params():
    return footqp.load_parameters("salathe1986")


def test_foot_on_foam_runs_and_plots(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    ns = _load("foot_on_foam.py")
    png = tmp_path / "foam.png"
    assert ns["main"](["--plot", str(png)]) == 0
    out = capsys.readouterr().out
    assert "peak head load" in out and "max |dx|" in out
    assert png.stat().st_size > 1000 and png.read_bytes()[:4] == b"\x89PNG"
    worst = float(out.split("max |dx| = ")[1].split()[0])
    assert worst <= 1e-7  # the cvxpy composition equals the certified modified QP


def test_foot_on_foam_physics(params):
    """Rigid floor = the foot alone; every foam keeps equilibrium; sinks are c R."""
    ns = _load("foot_on_foam.py")
    case = footqp.paper_case(12)
    rows = ns["foam_study"](params, case, (0.0, 2e-3, 2e-2))
    alone = footqp.solve(params, case)
    np.testing.assert_allclose(rows[0]["R_N"], alone.R_N, rtol=0, atol=1e-8)
    for r in rows:
        assert abs(r["R_N"].sum() - params.total_load_N) <= 1e-8 * params.total_load_N
        np.testing.assert_allclose(r["sink_cm"], r["compliance_cm_per_N"] * r["R_N"])
        assert r["max_diff"] <= 1e-7
    # a uniform foam under every head evens the loads out
    spread = [np.ptp(r["R_N"]) for r in rows]
    assert spread[0] > spread[1] > spread[2]


def test_global_sensitivity_runs_and_plots(tmp_path, capsys):
    pytest.importorskip("SALib")
    pytest.importorskip("matplotlib")
    ns = _load("global_sensitivity.py")
    png = tmp_path / "sobol.png"
    assert ns["main"](["--n", "8", "--plot", str(png)]) == 0
    out = capsys.readouterr().out
    assert "measure first" in out and out.count("\n  R") == 5
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_global_sensitivity_sample_is_solved_right(params):
    """The grouped solve_many answers are footqp.solve's, row by row; indices are sane."""
    pytest.importorskip("SALib")
    ns = _load("global_sensitivity.py")
    out = ns["sobol_study"](params, n=8, seed=3)
    spec = ns["problem_spec"](params)
    D = spec["num_vars"]
    assert out["rows"] == 8 * (D + 2) and out["S1"].shape == (5, D)
    # rows that differ only in the joint constants share a foot: 8 (A) + 8 (B) + 8 per
    # foot-changing input
    assert out["feet"] == 8 * (2 + len(ns["FOOT_INPUTS"]))
    np.testing.assert_allclose(out["R"].sum(axis=1), 1.0, rtol=0, atol=1e-12)
    from SALib.sample import sobol as sobol_sample

    X = sobol_sample.sample(spec, 8, calc_second_order=False, seed=3)
    J = len(params.joint_names)
    rng = np.random.default_rng(0)
    for i in rng.choice(X.shape[0], size=4, replace=False):
        foot = ns["foot_of"](params, X[i, J:])
        case = footqp.LoadCase(alpha_deg=tuple(X[i, :J]), **ns["CASE"])
        ref = footqp.solve(foot, case)
        np.testing.assert_allclose(out["R"][i], ref.R, rtol=0, atol=1e-9)
    assert np.all(np.isfinite(out["S1"])) and np.all(out["ST"] >= -0.05)
