"""The CLI and its recordings, in real subprocesses: Ctrl-C, SIGTERM, --summary-json, overwrite."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mambo_sim import recording
from tests.helpers import env, popen_with_default_sigint, wait_until_flying

pytestmark = [pytest.mark.slow, pytest.mark.subprocess]

RERUN = Path(sys.executable).parent / "rerun"

SCENARIO = """
name: {name}
duration_s: {duration}
frame: paper
initial: {{position_m: [0, 0, -0.8]}}
reference:
  waypoints:
    - {{t_s: 0.5, position_m: [-0.1, 0.3, -0.8]}}
"""


def write_scenario(tmp_path: Path, duration: float, name: str = "clitest") -> Path:
    p = tmp_path / f"{name}.yaml"
    p.write_text(SCENARIO.format(name=name, duration=duration))
    return p


def cli(*args, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "mambo_sim.cli", *map(str, args)],
        env=env(),
        capture_output=True,
        text=True,
        timeout=120,
        **kwargs,
    )


def same_json(a, b) -> bool:
    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


@pytest.mark.parametrize(
    ("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)], ids=["SIGINT", "SIGTERM"]
)
def test_signal_mid_run_keeps_a_valid_recording(tmp_path, sig, code):
    # 1200 s of flight: 13-30 s of wall time if left alone; the first progress line (stderr is
    # a pipe: a line every 5 s) says the loop is flying, whatever the load (a fixed sleep was
    # too short on a loaded machine: the signal came before the first step).
    scenario = write_scenario(tmp_path, 1200, name="long")
    out, js = tmp_path / "long.rrd", tmp_path / "long.json"
    proc = popen_with_default_sigint(
        [
            sys.executable,
            "-m",
            "mambo_sim.cli",
            "run",
            str(scenario),
            "-o",
            str(out),
            "--summary-json",
            str(js),
        ],
        env=env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        lines, reader = wait_until_flying(proc, timeout_s=300)
        assert proc.poll() is None, "".join(lines)
        proc.send_signal(sig)
        stdout = proc.stdout.read()
        proc.wait(timeout=120)
        reader.join(timeout=60)
        stderr = "".join(lines)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == code, stderr
    assert "INTERRUPTED" in stdout
    verify = subprocess.run(
        [str(RERUN), "rrd", "verify", str(out)], capture_output=True, text=True, timeout=60
    )
    assert verify.returncode == 0, verify.stdout + verify.stderr
    summary = json.loads(js.read_text())
    assert summary["interrupted"] and 0 < summary["sim_time_s"] < 1200
    ins = recording.inspect_recording(out)
    assert same_json(ins.summary, summary)
    span = ins.time_span()
    assert span[0] == 0.0
    assert span[1] == pytest.approx(summary["sim_time_s"], abs=1e-9)
    last_row = ins.times["/attitude/roll[phi]"][-1]
    assert last_row == pytest.approx(summary["sim_time_s"] - 0.001, abs=1e-9)
    texts = [r[0] for r in ins.columns[("/events", "TextLog:text")].rows()]
    assert any(t.startswith("INTERRUPTED") for t in texts)


def test_inspect_agrees_with_summary_json_and_overwrite(tmp_path):
    scenario = write_scenario(tmp_path, 2.0)
    out, js = tmp_path / "run.rrd", tmp_path / "run.json"
    r = cli("run", scenario, "-o", out, "--summary-json", js)
    assert r.returncode == 0, r.stderr
    summary = json.loads(js.read_text())
    ins = recording.inspect_recording(out)
    assert same_json(ins.summary, summary)
    # the series statistics agree with the summary's own numbers
    assert np.max(np.abs(ins.series["/attitude/roll[phi_r]"])) == pytest.approx(
        summary["max_abs_roll_ref_deg"], rel=1e-12
    )
    assert np.max(np.abs(ins.series["/attitude/pitch[theta]"])) == pytest.approx(
        summary["max_abs_pitch_deg"], rel=1e-12
    )
    assert len(ins.times["/position/z[z]"]) <= summary["steps"]
    k_b = [ins.series[f"/controller/{k}[{k}]"].min() for k in ("k_b1", "k_b2")]
    assert min(k_b) == pytest.approx(summary["min_k_b"], rel=1e-12)

    shown = cli("inspect", out)
    assert shown.returncode == 0, shown.stderr
    assert f"steps: {summary['steps']}" in shown.stdout
    assert f"max_abs_roll_ref_deg: {summary['max_abs_roll_ref_deg']:.6g}" in shown.stdout
    assert "/attitude/roll[phi]" in shown.stdout

    before = out.read_bytes()
    again = cli("run", scenario, "-o", out)
    assert again.returncode == 2
    assert "--overwrite" in again.stderr and str(out) in again.stderr
    assert "Traceback" not in again.stderr
    assert out.read_bytes() == before
    replaced = cli("run", scenario, "-o", out, "--overwrite", "--summary-json", js)
    assert replaced.returncode == 0, replaced.stderr
    assert out.read_bytes() != before
    assert same_json(recording.inspect_recording(out).summary, json.loads(js.read_text()))


def test_inspect_errors_are_one_line(tmp_path):
    bad = tmp_path / "bad.rrd"
    bad.write_text("nope")
    for target in (bad, tmp_path / "missing.rrd"):
        r = cli("inspect", target)
        assert r.returncode == 2
        assert r.stderr.startswith("mambo-sim: error:") and "Traceback" not in r.stderr
        assert str(target) in r.stderr


def test_an_unwritable_recording_path_is_refused_before_the_run(tmp_path):
    """/proc accepts no files, even for root: exit 2 at once, one line, no traceback."""
    scenario = Path(__file__).resolve().parent.parent / "scenarios" / "three_waypoint.yaml"
    r = subprocess.run(
        [sys.executable, "-m", "mambo_sim.cli", "run", str(scenario), "-o", "/proc/x.rrd"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert r.returncode == 2, r.stderr
    assert r.stderr.startswith("mambo-sim: error: /proc/x.rrd: cannot write into /proc")
    assert "Traceback" not in r.stderr and r.stdout == ""  # refused before simulating
