"""The examples run and print what they promise."""

from __future__ import annotations

import runpy
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_reproduce_paper_example(capsys):
    namespace = runpy.run_path(str(EXAMPLES / "reproduce_paper.py"), run_name="example")
    assert namespace["main"]() == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    for n in range(1, 29):
        assert any(
            ln[:4].strip().rstrip("*") == str(n) and "pub" in ln for ln in lines
        ), f"case {n} missing from the output"
    assert "max |dT|" in out
    assert "cases 1, 3, 24" in out
