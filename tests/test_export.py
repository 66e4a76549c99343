"""The contact QP as data: exact JSON / .npz round trips, qpsolvers, ``footqp export``."""

from __future__ import annotations

import json
import os
import re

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
    assert "wrote" in capsys.readouterr().err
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


# ------------------------------------------------------- every kind of case, tampering
ROUND_TRIP_CASES = {
    **CASES,
    "supports, heel share": footqp.LoadCase(heel_load=0.2, alpha_deg=5.0, beta_deg=3.0,
                                            floor_offset_cm=(0.0, 0.2, 0.1, 0.3, 0.05)),
    "moment, exact, rigid, per-joint alpha": footqp.LoadCase(
        moment=0.3, kinematics="exact", metatarsals="rigid",
        alpha_deg=(1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0)),
    "heel up, supports, exact, section": footqp.LoadCase(
        heel_height_cm=4.0, kinematics="exact", metatarsal_model="section", alpha_deg=2.0,
        floor_offset_cm=(0.1, 0.0, 0.2, 0.0, 0.3)),
}


@pytest.mark.parametrize("fmt", ["json", "npz"])
@pytest.mark.parametrize("label", list(ROUND_TRIP_CASES))
def test_every_kind_of_case_round_trips_and_rebuilds(params, tmp_path, fmt, label):
    """Bit-for-bit arrays, and the header's load case rebuilds the same QP, whose
    solution by footqp's generic solver is footqp.solve's."""
    case = ROUND_TRIP_CASES[label]
    foot = footqp.assemble(params, case)
    path = save_problem(foot, tmp_path / f"p.{fmt}")
    qp, head = load_problem(path, with_header=True)
    _same(qp, foot.contact_problem)
    rebuilt = footqp.LoadCase(**head["case"]["load_case"])
    assert rebuilt == case
    ref = footqp.solve(params, case, solver="active-set")
    sol = footqp.solve_qp(qp, solver="active-set")
    np.testing.assert_allclose(sol.x, np.concatenate([ref.R, ref.T]), rtol=0, atol=1e-12)


def _tamper_json(doc: dict, key: str, value):
    doc = json.loads(json.dumps(doc))
    if value is KeyError:
        doc.pop(key)
    else:
        doc[key] = value
    return json.dumps(doc)


_P10 = [[float(i == j) for j in range(10)] for i in range(10)]
_TAMPERED_JSON = [
    ("format_version", True, "format_version True"),
    ("q", [True] + [0.5] * 9, "'q' holds True"),
    ("q", [10**400] * 10, "'q' holds an integer beyond"),
    ("q", "abc", "'q' holds 'abc'"),
    ("P", [[[1.0]] * 10] * 10, "'P' is nested deeper"),
    ("P", [[1.0] * 10] * 9 + [[1.0] * 8], "'P' is not a rectangular"),
    ("P", [[-x for x in row] for row in _P10], "not positive semidefinite"),
    ("P", [[1.0 if i <= j else 0.0 for j in range(10)] for i in range(10)], "not symmetric"),
    ("A", [1.0] * 10, "'A' has shape (10,)"),
    ("A", [[1.0] * 5] * 2, "needs 10 columns"),
    ("n", 3, "the header says n = 3"),
    ("m_eq", 2, "m_eq = 2"),
    ("names_given", "no", "'names_given'"),
    ("name", 5, "'name' = 5"),
    ("b", KeyError, "field 'b' is missing"),
]


@pytest.mark.parametrize(("key", "value", "match"), _TAMPERED_JSON,
                         ids=[f"{k}-{i}" for i, (k, _, _) in enumerate(_TAMPERED_JSON)])
def test_tampered_json_is_refused(params, tmp_path, key, value, match):
    path = save_problem(footqp.assemble(params, footqp.paper_case(24)), tmp_path / "p.json")
    path.write_text(_tamper_json(json.loads(path.read_text()), key, value))
    with pytest.raises(ProblemFileError, match=re.escape(match)):
        load_problem(path)


def test_json_duplicate_keys_deep_nesting_and_names(params, tmp_path):
    path = save_problem(footqp.assemble(params, footqp.paper_case(24)), tmp_path / "p.json")
    doc = json.loads(path.read_text())
    bad = tmp_path / "bad.json"
    bad.write_text(path.read_text().replace('"format": "footqp.qp"',
                                            '"format": "footqp.qp", "format": "footqp.qp"', 1))
    with pytest.raises(ProblemFileError, match="'format' appears twice"):
        load_problem(bad)
    bad.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(ProblemFileError, match="neither JSON"):
        load_problem(bad)
    bad.write_text(_tamper_json(doc, "variables", doc["variables"][:3]))
    with pytest.raises(ProblemFileError, match="3 variable names for 10"):
        load_problem(bad)


def _npz_bytes(**arrays) -> bytes:
    import io

    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def test_tampered_npz_is_refused_and_nothing_is_unpickled(params, tmp_path):
    import io
    import pickle
    import zipfile

    path = save_problem(footqp.assemble(params, footqp.paper_case(24)), tmp_path / "p.npz")
    good = dict(np.load(path))
    bad = tmp_path / "bad.npz"
    cases = [
        ({"q": np.ones(10) * 1j}, "dtype complex128"),
        ({"q": np.ones(10, bool)}, "dtype bool"),
        ({"header": np.array("5")}, "header is not a JSON object"),
        ({"header": np.array(["a", "b"])}, "one JSON text"),
        ({"names": np.array(["R1", "R2"])}, "2 variable names for 10"),
        ({"A": np.ones(10)}, "'A' has shape (10,)"),
        ({"header": np.array([{"format": "footqp.qp"}], dtype=object)}, "unreadable .npz"),
    ]
    for change, match in cases:
        bad.write_bytes(_npz_bytes(**{**good, **change}))
        with pytest.raises(ProblemFileError, match=re.escape(match)):
            load_problem(bad)

    class Boom:  # unpickling this would run os.system
        def __reduce__(self):
            return (os.system, ("touch " + str(tmp_path / "pwned"),))

    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        zf.writestr("header.npy", pickle.dumps(Boom()))
        for k, v in good.items():
            if k != "header":
                zf.writestr(f"{k}.npy", _npy(v))
    bad.write_bytes(buf.getvalue())
    with pytest.raises(ProblemFileError, match="not arrays"):
        load_problem(bad)
    bad.write_bytes(b"PK\x03\x04garbage")
    with pytest.raises(ProblemFileError, match=r"unreadable \.npz"):
        load_problem(bad)
    assert not (tmp_path / "pwned").exists()


def _npy(arr) -> bytes:
    import io

    buf = io.BytesIO()
    np.save(buf, arr)
    return buf.getvalue()


def test_devices_and_directories_are_not_read(tmp_path):
    with pytest.raises(ProblemFileError, match="is a device"):
        load_problem("/dev/zero")
    with pytest.raises(ProblemFileError, match="is a directory"):
        load_problem(tmp_path)


def test_header_must_be_json_ready(params, tmp_path):
    foot = footqp.assemble(params, footqp.paper_case(24))
    for header in ({"x": float("nan")}, {"x": object()}):
        with pytest.raises(ProblemFileError, match="not JSON-ready"):
            save_problem(foot, tmp_path / "p.json", header=header)
    assert not list(tmp_path.iterdir())


def test_a_failed_write_leaves_the_old_file_and_no_temporary(params, tmp_path, monkeypatch):
    import footqp.export as export

    path = tmp_path / "p.json"
    path.write_bytes(b"old")

    def disk_full(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(export.os, "fsync", disk_full)
    with pytest.raises(ProblemFileError, match=r"cannot write .*p\.json.*No space left"):
        save_problem(footqp.assemble(params, footqp.paper_case(24)), path)
    assert path.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["p.json"]
    monkeypatch.undo()

    def ctrl_c(*args):
        raise KeyboardInterrupt

    monkeypatch.setattr(export.os, "replace", ctrl_c)
    with pytest.raises(KeyboardInterrupt):
        save_problem(footqp.assemble(params, footqp.paper_case(24)), path)
    assert path.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["p.json"]
    monkeypatch.undo()
    save_problem(footqp.assemble(params, footqp.paper_case(24)), path)
    assert load_problem(path).n == 10
