"""A sweep whose main process is SIGKILLed: no worker outlives it, and the next sweep into the
same folder is not refused for the staging folder the killed one left.  A worst-run
recording that cannot be written is said, not dropped.  Real processes, real signals."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.helpers import fill, small_scenario_text

pytestmark = [pytest.mark.slow, pytest.mark.subprocess]


def _descendants(pid: int) -> set[int]:
    """Every process under ``pid`` (by /proc's parent links)."""
    kids: dict[int, list[int]] = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                stat = Path(f"/proc/{d}/stat").read_text()
            except OSError:
                continue
            ppid = int(stat.rsplit(")", 1)[1].split()[1])
            kids.setdefault(ppid, []).append(int(d))
    out, todo = set(), [pid]
    while todo:
        for k in kids.get(todo.pop(), []):
            out.add(k)
            todo.append(k)
    return out


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc and PR_SET_PDEATHSIG")
def test_sigkill_of_a_sweep_leaves_no_worker_and_no_stale_staging(tmp_path):
    (tmp_path / "s.yaml").write_text(small_scenario_text(duration=60.0))
    args = [
        sys.executable,
        "-m",
        "mambo_sim.cli",
        "sweep",
        "s.yaml",
        "--grid",
        "plant.payload_kg=0,0.002,0.004,0.006",
        "--executor",
        "process",
        "--workers",
        "2",
        "-q",
        "-o",
        "out",
    ]
    proc = subprocess.Popen(args, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 90
        workers: set[int] = set()
        while time.monotonic() < deadline and len(workers) < 3:  # fork server + 2 workers
            time.sleep(0.5)
            workers = _descendants(proc.pid)
            assert proc.poll() is None, proc.communicate()
        assert len(workers) >= 3, workers
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and any(_alive(p) for p in workers):
            time.sleep(0.2)
        left = [p for p in workers if _alive(p)]
    finally:
        for p in _descendants(proc.pid) | {proc.pid}:
            with contextlib.suppress(ProcessLookupError):
                os.kill(p, signal.SIGKILL)
    assert left == [], f"workers alive after the main process was killed: {left}"
    staging = [p.name for p in (tmp_path / "out").iterdir()]
    assert len(staging) == 1 and staging[0].startswith(".staging-"), staging
    # the next sweep into the folder: the dead sweep's staging is removed, not "not empty"
    (tmp_path / "s.yaml").write_text(small_scenario_text(duration=0.3))
    again = [*args[:6], "plant.payload_kg=0,0.002", "--workers", "1", "-q", "-o", "out"]
    r = subprocess.run(again, cwd=tmp_path, capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["runs.csv", "summary.json"]


def test_a_worst_run_recording_that_cannot_be_written_is_reported(tmp_path, tiny_disk):
    # every run fails its expectation (a bound of 0.1 deg), so run 0's recording is due;
    # the disk has room for runs.csv and summary.json, not for the recording
    (tmp_path / "s.yaml").write_text(
        small_scenario_text(
            "expect:\n  bounded_ude:\n    max_abs_roll_ref_deg: {below: 0.1}\n", duration=3.0
        )
    )
    fill(tiny_disk, 96 * 1024)
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "mambo_sim.cli",
            "sweep",
            "s.yaml",
            "--grid",
            "plant.payload_kg=0,0.002",
            "--workers",
            "1",
            "-o",
            str(tiny_disk / "out"),
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert r.returncode == 1, r.stderr  # an expectation failed
    s = json.loads((tiny_disk / "out" / "summary.json").read_text())
    e = s["expectations"]["max_abs_roll_ref_deg below 0.1"]
    assert e["recording"] is None
    assert "no space left on the device" in e["recording_error"]
    assert "its recording could not be written: " in r.stdout
    assert not list((tiny_disk / "out").glob("*.rrd"))
