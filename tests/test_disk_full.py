"""A full disk: a real 2 MiB tmpfs (mount needs root; skipped where it is not allowed).

Nothing ends truncated under its final name, nothing hangs, the message is one line that
says the disk is full, and what could still be written (the summary, --summary-json
elsewhere) is.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from mambo_sim.errors import RecordingError
from tests.helpers import fill, small_scenario, small_scenario_text

pytestmark = pytest.mark.subprocess


def mambo(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "RUST_LOG"}
    return subprocess.run(
        [sys.executable, "-m", "mambo_sim.cli", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=180,
    )


@pytest.mark.slow
@pytest.mark.parametrize("leave", [0, 160 * 1024], ids=["full", "nearly full"])
def test_run_on_a_full_disk_prints_its_summary_and_one_clear_error(tmp_path, tiny_disk, leave):
    # 40 s of flight: a recording of ~15 MB, far more than the disk holds; with 160 KiB
    # free rerun's file writer dies mid-recording (where rerun 0.41 could wait for ever)
    (tmp_path / "s.yaml").write_text(small_scenario_text(duration=40.0))
    fill(tiny_disk, leave)
    r = mambo(
        "run", "s.yaml", "-o", str(tiny_disk / "out.rrd"), "--summary-json", "s.json", cwd=tmp_path
    )
    assert r.returncode == 2, r.stderr
    err = [x for x in r.stderr.splitlines() if x and "steps (" not in x]  # not the progress
    assert len(err) == 1, r.stderr  # no raw rerun log lines, no traceback
    assert err[0].startswith(f"mambo-sim: error: {tiny_disk / 'out.rrd'}: cannot write")
    assert "no space left on the device" in err[0] and "internal" not in err[0]
    assert "crash: none" in r.stdout and "recording:" not in r.stdout  # the summary, printed
    assert json.loads((tmp_path / "s.json").read_text())["steps"] == 40000
    assert sorted(p.name for p in tiny_disk.iterdir()) == ["fill"]  # nothing truncated


def test_write_recording_and_the_gym_env_on_a_full_disk(tiny_disk):
    import gymnasium

    from mambo_sim import envs
    from mambo_sim.recording import write_recording
    from mambo_sim.run.simulate import simulate

    run = simulate(small_scenario(duration=3.0))
    fill(tiny_disk, 64 * 1024)
    with pytest.raises(RecordingError, match="no space left on the device"):
        write_recording(tiny_disk / "a.rrd", [run])
    assert sorted(p.name for p in tiny_disk.iterdir()) == ["fill"]
    env = gymnasium.make(
        "mambo_sim/Hover-v0",
        scenario="three_waypoint",
        action="attitude",
        overrides=["duration_s=3", "reference.waypoints=[]"],
        record_path=tiny_disk / "ep.rrd",
    ).unwrapped
    policy = envs.ControllerPolicy(env, "bounded_ude")
    obs, _ = env.reset(seed=0)
    with pytest.raises(RecordingError, match="no space left on the device"):
        done = False
        while not done:
            obs, _, term, trunc, _ = env.step(policy(obs))
            done = term or trunc
    assert sorted(p.name for p in tiny_disk.iterdir()) == ["fill"]


@pytest.mark.slow
@pytest.mark.render
def test_video_on_a_full_disk_is_a_clear_error(tmp_path, tiny_disk):
    from mambo_sim.recording import write_recording
    from mambo_sim.run.simulate import simulate

    rrd = write_recording(tmp_path / "run.rrd", [simulate(small_scenario(duration=2.0))])
    fill(tiny_disk)
    r = mambo(
        "video",
        str(rrd),
        "-o",
        str(tiny_disk / "f.mp4"),
        "--fps",
        "10",
        "--size",
        "160x120",
        cwd=tmp_path,
    )
    assert r.returncode == 2, r.stderr
    assert "no space left on the device" in r.stderr and "internal" not in r.stderr
    assert sorted(p.name for p in tiny_disk.iterdir()) == ["fill"]
