"""The ``footqp`` command line, through its entry point ``footqp.cli.main``."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from footqp.cli import main


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def _toml(capsys) -> str:
    code, out, err = run(capsys, "params", "show", "salathe1986", "--toml")
    assert code == 0, err
    return out


# ----------------------------------------------------------------- params
def test_params_list(capsys):
    code, out, _ = run(capsys, "params", "list")
    assert code == 0
    assert "salathe1986" in out


def test_params_show_table_has_units_sources_and_inferred(capsys):
    code, out, _ = run(capsys, "params", "show", "salathe1986")
    assert code == 0
    for text in ("head_x_cm", "13.71", "cm", "p. 995", "INFERRED",
                 "aponeurosis_modulus_N_per_cm2", "proximal_joints", "talonavicular"):
        assert text in out
    line = next(ln for ln in out.splitlines() if ln.startswith("aponeurosis_modulus"))
    assert "INFERRED" in line
    line = next(ln for ln in out.splitlines() if ln.startswith("head_x_cm"))
    assert "INFERRED" not in line


def test_params_show_toml_is_parameters_to_toml(capsys):
    from footqp.parameters import load_parameters, parameters_from_toml, parameters_to_toml

    out = _toml(capsys)
    p = load_parameters("salathe1986")
    assert out == parameters_to_toml(p)
    assert parameters_from_toml(out) == p


def test_params_show_unknown_name(capsys):
    code, _, err = run(capsys, "params", "show", "no-such-foot")
    assert code == 2
    assert err.startswith("footqp: error: ")
    assert "no-such-foot" in err
    assert "Traceback" not in err


def test_no_command_prints_help(capsys):
    code, _, err = run(capsys)
    assert code == 2
    assert "reproduce" in err and "params" in err


def test_usage_error_returns_2(capsys):
    code, _, err = run(capsys, "reproduce", "--kinematics", "wrong")
    assert code == 2
    assert "invalid choice" in err


def test_help_returns_0(capsys):
    code, out, _ = run(capsys, "reproduce", "--help")
    assert code == 0
    assert "--metatarsal-model" in out


# --------------------------------------------------------------- reproduce
def test_reproduce_text_table(capsys):
    code, out, _ = run(capsys, "reproduce")
    assert code == 0
    lines = out.splitlines()
    for n in range(1, 29):
        assert any(ln[:4].strip().rstrip("*") == str(n) and "pub" in ln for ln in lines), n
    # invalid bilateral solutions are marked: cases 1, 3 (T < 0) and 24 (R5 < 0)
    assert any(ln.startswith(" 24*") for ln in lines)
    assert any(ln.startswith("  1*") for ln in lines)
    assert any(ln.startswith("  3*") for ln in lines)
    assert not any(ln.startswith("  2*") for ln in lines)
    assert "R5 < 0" in out
    assert "max |dT|" in out
    # the matrices beside the printed ones, and the section-vs-printed diagonals
    assert "Case 2 matrices" in out and "Case 1 matrices" in out
    assert "printed" in out and "section" in out


def _reproduce_json(capsys, *extra) -> dict:
    code, out, err = run(capsys, "reproduce", "--json", *extra)
    assert code == 0, err
    return json.loads(out)


def _check_layout(data: dict) -> None:
    assert set(data) >= {"cases", "matrices", "parameters", "parameters_sha256", "kinematics",
                         "metatarsal_model", "units"}
    assert set(data) <= {"cases", "matrices", "parameters", "parameters_sha256", "kinematics",
                         "metatarsal_model", "units", "contact_solver"}
    assert [c["case"] for c in data["cases"]] == list(range(1, 29))
    for c in data["cases"]:
        b = c["bilateral"]
        assert set(b) == {"R", "T", "M"}
        assert len(b["R"]) == 5 and len(b["T"]) == 5
        assert isinstance(b["M"], float)
        assert isinstance(c["valid"], bool)
    assert set(data["matrices"]) == {"case1", "case2"}
    for m in data["matrices"].values():
        assert set(m) == {"A", "B", "C", "D"}
        for k in "ABCD":
            assert len(m[k]) == 5 and all(len(row) == 5 for row in m[k])


def test_reproduce_json_layout_and_numbers(capsys):
    data = _reproduce_json(capsys)
    _check_layout(data)
    invalid = [c["case"] for c in data["cases"] if not c["valid"]]
    assert invalid == [1, 3, 24]
    for c in data["cases"]:
        assert sum(c["bilateral"]["R"]) == pytest.approx(1.0, abs=1e-12)
        dT = max(abs(a - b) for a, b in zip(c["bilateral"]["T"], c["published"]["T"],
                                             strict=True))
        assert dT <= 0.001  # Table 1 is printed to 3 decimals
        assert abs(c["bilateral"]["M"] - c["published"]["M"]) <= 0.001
    assert data["cases"][23]["bilateral"]["R"][4] < 0


def test_reproduce_params_file_roundtrip_gives_identical_numbers(capsys, tmp_path):
    path = tmp_path / "foot.toml"
    path.write_text(_toml(capsys), encoding="utf-8")
    by_name = _reproduce_json(capsys)
    by_file = _reproduce_json(capsys, "--params", str(path))
    assert by_file == by_name


@pytest.mark.parametrize(
    ("field", "line", "replacement"),
    [
        ("total_load_N", "total_load_N = 350.0", "total_load_N = nan"),
        ("bone_modulus_Pa", "bone_modulus_Pa = 18500000000.0", "bone_modulus_Pa = -1.0"),
        ("foot_length_cm", "foot_length_cm = 24.9", "foot_length_cm = -24.9"),
    ],
)
def test_reproduce_bad_params_file_exits_2_naming_the_field(
    capsys, tmp_path, field, line, replacement
):
    text = _toml(capsys)
    assert line in text, f"{line!r} not in the TOML"
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(line, replacement), encoding="utf-8")
    code, out, err = run(capsys, "reproduce", "--params", str(path))
    assert code == 2
    assert out == ""
    assert err.startswith("footqp: error: ")
    assert field in err
    assert "Traceback" not in err


def test_reproduce_missing_params_file(capsys, tmp_path):
    code, _, err = run(capsys, "reproduce", "--params", str(tmp_path / "missing.toml"))
    assert code == 2
    assert err.startswith("footqp: error: ")


def test_reproduce_exact_kinematics_moves_heel_up_cases_only(capsys):
    paper = _reproduce_json(capsys)
    exact = _reproduce_json(capsys, "--kinematics", "exact")
    from footqp.cases import paper_case

    for p, e in zip(paper["cases"], exact["cases"], strict=True):
        if paper_case(p["case"]).heel_down:
            assert e["bilateral"]["T"] == pytest.approx(p["bilateral"]["T"], abs=1e-12)
    assert max(
        abs(a - b)
        for p, e in zip(paper["cases"], exact["cases"], strict=True)
        for a, b in zip(p["bilateral"]["T"], e["bilateral"]["T"], strict=True)
    ) > 0.01


def test_reproduce_section_model_changes_case1_matrices(capsys):
    data = _reproduce_json(capsys, "--metatarsal-model", "section")
    _check_layout(data)
    A = data["matrices"]["case1"]["A"]
    assert all(A[j][j] > 0 for j in range(5))  # physical sign a* > 0 (docs/model.md §7.1)


def test_reproduce_plots(capsys, tmp_path):
    pytest.importorskip("matplotlib")
    outdir = tmp_path / "figs"
    code, out, err = run(capsys, "reproduce", "--json", "--plots", str(outdir))
    assert code == 0, err
    json.loads(out)  # the JSON on stdout stays clean
    names = sorted(p.name for p in outdir.glob("*.png"))
    assert names == [f"fig{n:02d}.png" for n in range(7, 12)]
    for p in outdir.glob("*.png"):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# ------------------------------------------------------- the installed script
def _installed_footqp() -> str | None:
    here = Path(sys.executable).parent / ("footqp.exe" if os.name == "nt" else "footqp")
    if here.exists():
        return str(here)
    return shutil.which("footqp")


def test_installed_entry_point_reproduce_json():
    exe = _installed_footqp()
    if exe is None:
        pytest.skip("the footqp script is not installed (pip install -e .)")
    proc = subprocess.run(
        [exe, "reproduce", "--json"], capture_output=True, text=True, timeout=300, check=False
    )
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    _check_layout(data)
    assert len(data["cases"]) == 28


def test_cli_import_is_light():
    code = (
        "import sys, footqp.cli; "
        "heavy = [m for m in ('matplotlib', 'cvxpy', 'qpsolvers') if m in sys.modules]; "
        "print(','.join(heavy))"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    )
    assert proc.stdout.strip() == ""


# ------------------------------------------- library behind the CLI: hooks
class _FakeContact:
    def __init__(self, R):
        self.R = R

    def as_dict(self):
        return {"R": self.R, "note": "fake"}


def test_reproduce_contact_hook_reaches_json_table_and_plots(tmp_path):
    import numpy as np

    from footqp.reproduce import format_comparison, reproduce_paper, results_to_json

    calls = []

    def fake(params, load_case):
        calls.append(load_case)
        return _FakeContact(np.full(5, 0.2))

    results = reproduce_paper(contact_solver=fake)
    assert len(calls) == 28
    data = results_to_json(results)
    assert {"cases", "matrices", "kinematics", "metatarsal_model", "parameters"} <= set(data)
    assert all(c["contact"] == {"R": [0.2] * 5, "note": "fake"} for c in data["cases"])
    assert "ctc" in format_comparison(results)
    assert "contact" not in reproduce_paper(cases=[24])["cases"][0]
    pytest.importorskip("matplotlib")
    from footqp.plotting import plot_paper_figures

    paths = plot_paper_figures(data, tmp_path)  # the JSON form plots too
    assert [p.name for p in paths] == [f"fig{n:02d}.png" for n in range(7, 12)]


def test_plotting_without_matplotlib_says_how_to_install(monkeypatch, tmp_path, capsys):
    import footqp.plotting

    monkeypatch.setitem(sys.modules, "matplotlib", None)
    with pytest.raises(ImportError, match=r'pip install "footqp\[plot\]"'):
        footqp.plotting.plot_paper_figures({"cases": []}, tmp_path / "x")
    code, out, err = run(capsys, "reproduce", "--plots", str(tmp_path / "y"))
    assert code == 1
    assert out == ""
    assert 'pip install "footqp[plot]"' in err
