"""docs/envs.md: its example runs as printed and stays within 20 lines."""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

DOC = Path(__file__).resolve().parent.parent / "docs" / "envs.md"


def test_the_example_runs_and_flies_the_paper_flight_within_the_bound() -> None:
    text = DOC.read_text(encoding="utf-8")
    block = text.split("<!-- example -->\n```python\n", 1)[1]
    block = block.split("```\n<!-- end of example", 1)[0]
    assert len([ln for ln in block.splitlines() if ln.strip()]) <= 20
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(block, str(DOC), "exec"), {"__name__": "envs_example"})
    printed = out.getvalue()
    assert "crashed False" in printed
    roll = float(printed.split("max |roll| ")[1].split(" deg")[0])
    assert 0.0 < roll < 12.0  # the bounded design keeps the SLAM camera inside 12 deg
