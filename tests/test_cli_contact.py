"""The contact commands of the CLI: ``footqp solve``, ``footqp solvers``, ``footqp sweep``."""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import numpy as np
import pytest

import footqp
from footqp.cases import paper_case
from footqp.cli import main


def _json(capsys, argv) -> dict:
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_solve_case_24_json(capsys, foot_params):
    data = _json(capsys, ["solve", "--case", "24", "--json"])
    assert set(data) >= {"R", "T", "M", "R0", "gap", "slack", "active", "status", "solver",
                         "residuals", "bilateral"}
    assert data["R"][4] == 0.0 and data["gap"][4] > 0  # head 5 lifts off
    assert data["active"]["lifted_heads"] == [5]
    assert data["bilateral"]["R"][4] < 0  # the paper's invalid solution, beside it
    ref = footqp.solve(foot_params, paper_case(24), solver="active-set")
    np.testing.assert_allclose(data["R"], ref.R, rtol=0, atol=1e-10)
    np.testing.assert_allclose(data["T"], ref.T, rtol=0, atol=1e-10)
    assert max(data["residuals"][k] for k in ("primal", "dual", "complementarity")) <= 1e-10


def test_solve_text_names_lifted_head_and_invalid_paper_solution(capsys):
    assert main(["solve", "--case", "24"]) == 0
    out = capsys.readouterr().out
    assert "head 5 lifted off the floor" in out
    assert "INVALID: R5 < 0" in out


def test_solve_explicit_case_equals_paper_case(capsys):
    explicit = _json(capsys, ["solve", "--heel-height-cm", "10", "--beta-deg", "-2",
                              "--alpha-deg", "10", "--metatarsals", "rigid", "--json"])
    by_case = _json(capsys, ["solve", "--case", "24", "--json"])
    assert explicit["R"] == by_case["R"] and explicit["T"] == by_case["T"]


def test_solve_moment_and_solver_choice(capsys, foot_params):
    data = _json(capsys, ["solve", "--moment", "0.3", "--alpha-deg", "10", "--solver",
                          "lemke", "--json"])
    ref = footqp.solve(foot_params, footqp.LoadCase(moment=0.3, alpha_deg=10.0),
                       solver="active-set")
    assert data["solver"] == "lemke+polish"
    assert abs(data["R0"] - ref.R0) <= 1e-10 and data["R0"] > 0
    assert data["M"] == 0.3


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["solve", "--heel-height-cm", "5", "--heel-load", "0.2", "--alpha-deg", "1"],
         "heel_load"),
        (["solve", "--heel-load", "1.0", "--alpha-deg", "1"], "heel_load"),
        (["solve", "--moment", "2.0", "--alpha-deg", "1"], "tips"),
        (["solve", "--case", "24", "--solver", "nope"], "installed solvers"),
        (["solve", "--alpha-deg", "0", "--metatarsals", "rigid"], "undetermined"),
        (["solve", "--beta-deg", "nan", "--alpha-deg", "1"], "beta_deg"),
        (["solve", "--case", "99"], "1..28"),
    ],
)
def test_solve_bad_input_exits_2_with_a_message(capsys, argv, needle):
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "footqp: error:" in captured.err and needle in captured.err


def test_solvers_lists_availability(capsys):
    data = _json(capsys, ["solvers", "--json"])
    names = {d["name"]: d for d in data}
    for name in ("clarabel", "osqp", "cvxpy", "active-set", "lemke"):
        assert names[name]["installed"]
    assert names["active-set"]["exact"] and names["lemke"]["exact"]
    assert set(footqp.available_solvers()) == {n for n, d in names.items() if d["installed"]}


def test_sweep_grid_with_negative_spec(tmp_path, capsys, foot_params):
    out = tmp_path / "sweep.csv"
    assert main(["sweep", "--beta-deg", "-2:2:0.5", "--heel-height-cm", "0,10",
                 "--alpha-deg", "10", "--metatarsals", "rigid", "--out", str(out),
                 "--no-progress"]) == 0
    with open(out, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 18  # 9 betas x 2 heel heights, each once
    pairs = {(float(r["heel_height_cm"]), float(r["beta_deg"])) for r in rows}
    assert len(pairs) == 18
    row = next(r for r in rows if float(r["heel_height_cm"]) == 10 and float(r["beta_deg"]) == -2)
    ref = footqp.solve(foot_params, paper_case(24), solver="active-set")
    got = np.array([float(row[f"R{j}"]) for j in range(1, 6)])
    np.testing.assert_allclose(got, ref.R, rtol=0, atol=1e-12)


def test_sweep_bad_spec_exits_2(capsys):
    assert main(["sweep", "--beta-deg", "-5:5:x", "--alpha-deg", "10"]) == 2
    assert "beta_deg" in capsys.readouterr().err


def test_solve_process_does_not_import_heavy_packages():
    """``footqp solve --case 24`` needs neither cvxpy, qpsolvers nor matplotlib."""
    code = (
        "import sys, footqp.cli as c; rc = c.main(['solve', '--case', '24']); "
        "print([m for m in ('cvxpy', 'qpsolvers', 'matplotlib', 'pandas', 'dask') "
        "if m in sys.modules])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip().splitlines()[-1] == "[]"
