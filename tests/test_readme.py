"""Every Python block of the README runs (and prints what it says)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), re.S)


def test_readme_has_python_examples():
    assert len(BLOCKS) >= 3


@pytest.mark.parametrize("code", BLOCKS, ids=[f"block{i}" for i in range(len(BLOCKS))])
def test_readme_block_runs(code, capsys):
    exec(compile(code, str(README), "exec"), {"__name__": "__readme__"})
    assert capsys.readouterr().out.strip()  # every example prints its result


def test_readme_case24_output_matches():
    """The printed output under the first example is what the code prints."""
    text = README.read_text(encoding="utf-8")
    shown = re.search(r"Output:\n\n```\n(.*?)```", text, re.S).group(1)
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        exec(compile(BLOCKS[0], str(README), "exec"), {"__name__": "__readme__"})
    assert buf.getvalue().strip() == shown.strip()
