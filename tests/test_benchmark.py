"""benchmarks/run.py runs and reports every figure (not a timing test: no figure is judged)."""

from __future__ import annotations

import importlib.util
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
RUN = ROOT / "benchmarks" / "run.py"

FIGURES = (
    "bare_steps_per_s",
    "run_steps_per_s",
    "recorded_steps_per_s",
    "run_loop_steps_per_s",
    "bare_cpu_steps_per_s",
    "run_cpu_steps_per_s",
    "recorded_cpu_steps_per_s",
    "run_over_bare",
    "recorded_over_run",
    "record_write_s",
    "recording_bytes",
    "cli_wall_s",
    "cli_recorded_wall_s",
    "python_startup_s",
    "import_sim_s",
    "controller_us_per_step",
    "state_conversion_us_per_step",
    "mixer_us_per_step",
    "row_writes_us_per_step",
    "sweep_1000_s",
    "sweep_1000_cpu_projection_s",
    "flight_mj_step_us",
    "free_controller_run_steps_per_s",
    "controller_over_flight_step",
    "vision_flight_wall_s",
    "vision_over_plain",
    "vision_render_ms_per_subframe",
    "vision_frontend_ms_per_frame",
    "env_steps_per_s",
    "env_vec_steps_per_s",
    "env_sync_steps_per_s",
    "env_physics_steps_per_s",
    "env_steps_per_cpu_s",
    "env_vec_steps_per_cpu_s",
    "env_sync_steps_per_cpu_s",
    "live_over_run",
    "serve_over_run",
    "live_wall_s",
    "run_python_steps_per_s",
    "run_python_over_bare",
    "cli_cold_wall_s",
    "sweep_1000_physics_limit_s",
    "sweep_1000_fraction_of_limit",
    "realistic_steps_per_s",
    "realistic_python_steps_per_s",
    "realistic_compiled_over_python",
)


@pytest.mark.slow
@pytest.mark.render
@pytest.mark.subprocess
def test_quick_benchmark_reports_every_figure(tmp_path):
    out = tmp_path / "bench.json"
    p = subprocess.run(
        [
            sys.executable,
            str(RUN),
            "--quick",
            "--sweep",
            "--sweep-sizes",
            "2",
            "--sweep-workers",
            "1,2",
            "--json",
            str(out),
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert p.returncode == 0, p.stderr
    fig = json.loads(out.read_text())
    for key in FIGURES:
        assert isinstance(fig[key], (int, float)) and math.isfinite(fig[key]), key
        assert fig[key] > 0, key
    # a difference of two best times: finite, and exactly the difference, whatever its sign
    assert fig["record_overhead_s"] == fig["recorded_wall_s"] - fig["run_wall_s"]
    assert fig["controller_over_flight_step"] == (
        fig["controller_us_per_step"] / fig["flight_mj_step_us"]
    )
    assert fig["steps"] == 2000 and fig["quick"] is True
    assert {"cpu", "cores", "python", "mujoco", "numpy"} <= set(fig["machine"])
    assert {(b["integrator"], b["nthread"]) for b in fig["batch"]} == {
        ("RK4", 1),
        ("RK4", 2),
        ("implicitfast", 1),
        ("implicitfast", 2),
    }
    assert all(b["sim_steps_per_s"] > 0 for b in fig["batch"])
    assert [(b["nsim"], b["nthread"]) for b in fig["batch_cascade"]] == [(8, 1), (8, 2)]
    assert all(b["crashed"] == 0 for b in fig["batch_cascade"])  # the stand-in flies
    assert [(s["executor"], s["variants"], s["workers"]) for s in fig["sweeps"]] == [
        ("process", 2, 1),
        ("process", 2, 2),
        ("batch", 2, 1),
        ("batch", 2, 2),
    ]
    assert fig["profile_top"] and fig["targets"]
    for line in ("| A |", "| B |", "| C |", "| D |", "controller update", "Batch", "Targets"):
        assert line in p.stdout


def test_update_docs_replaces_only_the_generated_block(tmp_path):
    spec = importlib.util.spec_from_file_location("bench_run", RUN)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    doc = tmp_path / "performance.md"
    doc.write_text("# Performance\n\nprose before\n")
    mod.update_docs("first", doc)
    mod.update_docs("second", doc)
    text = doc.read_text()
    assert text.startswith("# Performance\n\nprose before\n")
    assert "second" in text and "first" not in text
    assert text.count(mod.BEGIN) == 1 and text.count(mod.END) == 1
    doc.write_text(text + "\nprose after\n")
    mod.update_docs("third", doc)
    assert doc.read_text().endswith("\nprose after\n")


@pytest.mark.subprocess
def test_floats_benchmark_runs_and_its_two_controllers_agree():
    # The script exits non-zero if the float and numpy controllers disagree (rtol 1e-12),
    # so a change to one of them that the other does not follow fails here.
    out = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "floats.py"), "--number", "20", "--repeat", "1"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )
    assert out.returncode == 0, out.stderr
    rows = [
        line for line in out.stdout.splitlines() if line.startswith("| ") and "us |" not in line
    ]
    assert len(rows) == 5 and all(float(r.rsplit("|", 2)[1]) > 0.0 for r in rows), out.stdout
