"""Fixtures shared by the test modules (their helper functions: tests/helpers.py).

Markers (registered in pyproject.toml; when to mark a test: README, Tests):
``slow`` (seconds to minutes: out of ``pytest -m "not slow"``), ``render`` (offscreen
OpenGL, EGL or OSMesa), ``subprocess`` (runs the CLI or another program in a child
process), ``nojit`` (meaningful with NUMBA_DISABLE_JIT=1: .ci/run runs these without numba).
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from tests.helpers import SHORT, small_scenario


@pytest.fixture
def short(tmp_path) -> Path:
    """tmp_path/short.yaml: ``tests.helpers.SHORT`` (3 s, a gust, two expectations)."""
    p = tmp_path / "short.yaml"
    p.write_text(SHORT)
    return p


@pytest.fixture
def tiny_disk(tmp_path):
    """A 2 MiB tmpfs mounted in tmp_path (skips where mounting is not allowed), for files
    that do not fit; ``tests.helpers.fill`` fills it up."""
    d = tmp_path / "tiny"
    d.mkdir()
    r = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(d)], capture_output=True, text=True
    )
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
    try:
        yield d
    finally:
        subprocess.run(["umount", "-l", str(d)], capture_output=True)


@pytest.fixture
def warm_jit_cache() -> None:
    """numba's cache holds the compiled loop of this checkout: a CLI started after it prints
    no compile notice and spends no compile time (a tiny compiled flight, in this process;
    a no-op where the compiled loop is unavailable)."""
    from mambo_sim.fast import jit
    from mambo_sim.run.simulate import simulate

    if jit.jit_unavailable() is None:
        simulate(small_scenario(duration=0.02, t_waypoint=0.01), compiled=True)
