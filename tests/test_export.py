"""The contact QP as data: exact JSON / .npz round trips, qpsolvers, ``footqp export``."""

from __future__ import annotations

import json

import numpy as np
import pytest

import footqp
from footqp.cli import main
from footqp.export import FORMAT_VERSION, ProblemFileError, load_problem, save_problem
from footqp.problem import QuadraticProgram

ARRAYS = ("P", "q", "A", "b", "G", "h", "lb")

CASES = {
    "case24 heel up": footqp.paper_case(24),
    "heel share": footqp.LoadCase(heel_load=0.3, beta_deg=2.0, alpha_deg=3.0),
    "moment": footqp.LoadCase(moment=0.5, alpha_deg=1.0, beta_deg=-1.5),
    "exact section": footqp.LoadCase(heel_height_cm=6.0, kinematics="exact",
                                     metatarsal_model="section", alpha_deg=2.0),
}


@pytest.fixture(scope="module")
def params():
    return footqp.load_parameters("salathe1986")


def _same(a: QuadraticProgram, b: QuadraticProgram) -> None:
    for k in ARRAYS:
        x, y = getattr(a, k), getattr(b, k)
        assert x.shape == y.shape, k
        # bit for bit, signed zeros included
        assert x.tobytes() == y.tobytes(), k
    assert a.names == b.names
    assert a.name == b.name


@pytest.mark.parametrize("fmt", ["json", "npz"])
@pytest.mark.parametrize("label", list(CASES))
def test_round_trip_is_exact(params, tmp_path, fmt, label):
    foot = footqp.assemble(params, CASES[label])
    path = save_problem(foot, tmp_path / f"p.{fmt}", name=label)
    qp, head = load_problem(path, with_header=True)
    _same(qp, footqp.QuadraticProgram(**{k: getattr(foot.contact_problem, k) for k in ARRAYS},
                                      names=foot.contact_problem.names, name=label))
    assert head["format_version"] == FORMAT_VERSION
    assert [v["name"] for v in head["variables"]] == list(foot.contact_problem.names)
    assert head["scales"] == {"W_N": params.total_load_N, "L_cm": params.foot_length_cm}
    # the header's load case rebuilds the same problem
    again = footqp.assemble(params, footqp.LoadCase(**head["case"]["load_case"]))
    _same(again.contact_problem, footqp.QuadraticProgram(
        **{k: getattr(qp, k) for k in ARRAYS}, names=qp.names))


def test_round_trip_of_a_generic_problem(tmp_path):
    """No names, no G rows, awkward floats: still exact, and the format told by content."""
    rng = np.random.default_rng(3)
    M = rng.standard_normal((4, 4))
    qp = QuadraticProgram(P=M @ M.T + np.eye(4), q=rng.standard_normal(4) * 1e-300,
                          A=rng.standard_normal((1, 4)), b=[np.pi], G=np.zeros((0, 4)), h=[],
                          lb=[-0.0, 0.0, -1.0, 1 / 3])
    for fmt in ("json", "npz"):
        path = save_problem(qp, tmp_path / f"generic.{fmt}")
        renamed = tmp_path / f"no_suffix_{fmt}"
        path.rename(renamed)
        _same(load_problem(renamed), qp)


def test_json_is_human_readable(params, tmp_path):
    foot = footqp.assemble(params, CASES["moment"])
    path = save_problem(foot, tmp_path / "m.json")
    text = path.read_text()
    doc = json.loads(text)
    assert doc["format"] == "footqp.qp" and doc["format_version"] == 1
    assert doc["variables"][0] == {"name": "R1", "unit": "W",
                                   "meaning": "reaction of the floor on metatarsal head 1 "
                                              "(eq. 1)"}
    assert [m["unit"] for m in doc["multipliers"]["w"]] == ["L"] * 10
    assert len(doc["multipliers"]["y"]) == doc["m_eq"] == 1
    assert len(doc["multipliers"]["z"]) == doc["m_in"] == 1
    # one matrix row per line
    assert text.count("\n  [") >= 10


@pytest.mark.parametrize("label", list(CASES))
def test_qpsolvers_solve_of_the_export_equals_footqp(params, tmp_path, label):
    """An outside solver on the file: the same forces and the documented multipliers."""
    qpsolvers = pytest.importorskip("qpsolvers")
    if "daqp" not in qpsolvers.available_solvers:
        pytest.skip("daqp not installed")
    foot = footqp.assemble(params, CASES[label])
    ref = footqp.solve(foot)
    qp = load_problem(save_problem(foot, tmp_path / "p.npz", name="foot"))
    problem = qp.to_qpsolvers()
    assert problem.name == "foot"
    assert qp.to_qpsolvers(name="other").name == "other"
    sol = qpsolvers.solve_problem(problem, solver="daqp")
    assert sol.found
    np.testing.assert_allclose(sol.x, ref.x, rtol=0, atol=1e-9)
    # docs/qp.md: w = head gaps and band slacks, -y = floor height or rotation, z = heel gap
    w = -np.asarray(sol.z_box)
    np.testing.assert_allclose(w, np.concatenate([ref.gap, ref.slack]), atol=1e-9)
    floor = ref.floor_rotation if foot.case.prescribes_moment else ref.floor_height
    np.testing.assert_allclose(-sol.y[0], floor, atol=1e-9)
    if foot.case.prescribes_moment:
        np.testing.assert_allclose(sol.z[0], ref.heel_gap, atol=1e-9)


def test_bad_files(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "something", "format_version": 1}')
    with pytest.raises(ProblemFileError, match="not a footqp problem file"):
        load_problem(bad)
    bad.write_text(json.dumps({"format": "footqp.qp", "format_version": 99}))
    with pytest.raises(ProblemFileError, match="format_version 99"):
        load_problem(bad)
    bad.write_text(json.dumps({"format": "footqp.qp", "format_version": 1, "variables": [],
                               "P": [[1.0]], "q": [0.0]}))
    with pytest.raises(ProblemFileError, match="'A' is missing"):
        load_problem(bad)
    bad.write_text("not json")
    with pytest.raises(ProblemFileError, match=r"neither JSON nor \.npz"):
        load_problem(bad)
    qp = QuadraticProgram(P=np.eye(1), q=[0.0], A=np.ones((1, 1)), b=[1.0], G=np.zeros((0, 1)),
                          h=[], lb=[0.0])
    with pytest.raises(ProblemFileError, match="suffix"):
        save_problem(qp, tmp_path / "p.txt")
    with pytest.raises(ProblemFileError, match="does not exist"):
        save_problem(qp, tmp_path / "missing" / "p.json")


# ---------------------------------------------------------------------------- CLI
def test_cli_export_writes_the_contact_problem(params, tmp_path, capsys):
    for fmt in ("json", "npz"):
        out = tmp_path / f"c24.{fmt}"
        assert main(["export", "--case", "24", "--beta-deg", "1.5", "--out", str(out)]) == 0
        qp, head = load_problem(out, with_header=True)
        expected = footqp.assemble(params, footqp.paper_case(24).replace(beta_deg=1.5))
        for k in ARRAYS:
            assert getattr(qp, k).tobytes() == getattr(expected.contact_problem, k).tobytes()
        assert "case 24" in qp.name and "beta 1.5 deg" in head["case"]["description"]
    out = tmp_path / "pad.json"
    assert main(["export", "--case", "12", "--floor-offset-cm", "0,0,0,0,0.3",
                 "--out", str(out)]) == 0
    expected = footqp.assemble(params, footqp.paper_case(12).replace(
        floor_offset_cm=(0.0, 0.0, 0.0, 0.0, 0.3)))
    assert load_problem(out).q.tobytes() == expected.contact_problem.q.tobytes()
    out = tmp_path / "named.bin"
    assert main(["export", "--moment", "0.5", "--alpha-deg", "1", "--format", "npz",
                 "--name", "mine", "--out", str(out)]) == 0
    assert load_problem(out).name == "mine"
    assert "wrote" in capsys.readouterr().out
    assert not list(tmp_path.glob(".*.tmp"))  # no temporary file left behind


@pytest.mark.parametrize(
    "argv, field",
    [
        (["--case", "24", "--format", "xml"], "--format"),
        (["--case", "99"], "'case'"),
        (["--case", "2", "--alpha-deg", "0"], "rigid"),
        (["--moment", "5.0", "--alpha-deg", "1"], "moment"),
    ],
)
def test_cli_export_bad_input(tmp_path, capsys, argv, field):
    out = tmp_path / "keep.json"
    out.write_text("old")
    assert main(["export", *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("footqp: error:") and field in err[0]
    assert out.read_text() == "old"  # a failed export never clobbers the target


def test_cli_export_bad_out(tmp_path, capsys):
    assert main(["export", "--case", "1", "--out", str(tmp_path / "x.txt")]) == 2
    assert main(["export", "--case", "1", "--out", str(tmp_path / "no" / "x.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(e.startswith("footqp: error:") for e in err)
    assert "--out" in err[0] and "does not exist" in err[1]
