"""Edges where a command could hang or lose data: special files, racing runs, what a
killed run left behind.  Real CLI subprocesses, real FIFOs and devices, real processes."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.helpers import small_scenario_text

pytestmark = [pytest.mark.slow, pytest.mark.subprocess]


def mambo(*args: str, cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "mambo_sim.cli", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


@pytest.mark.skipif(not os.path.exists("/dev/zero"), reason="no /dev/zero")
def test_dev_zero_and_a_fifo_as_a_scenario_are_refused_at_once(tmp_path):
    # /dev/zero never ends and a FIFO blocks until a writer comes: neither is read
    r = mambo("run", "/dev/zero", "--no-record", cwd=tmp_path, timeout=60)
    assert r.returncode == 2, r.stderr
    assert "/dev/zero: is a device, expected a YAML scenario file" in r.stderr
    os.mkfifo(tmp_path / "s.yaml")
    r = mambo("run", "s.yaml", "--no-record", cwd=tmp_path, timeout=60)
    assert r.returncode == 2 and "is a FIFO (named pipe)" in r.stderr, r.stderr
    r = mambo(
        "sweep",
        "s.yaml",
        "--grid",
        "plant.payload_kg=0,0.01",
        "-o",
        "out",
        cwd=tmp_path,
        timeout=60,
    )
    assert r.returncode == 2 and "is a FIFO (named pipe)" in r.stderr, r.stderr
    # a huge regular file is refused without reading all of it
    with open(tmp_path / "big.yaml", "wb") as f:
        f.truncate(64 << 20)  # sparse: 64 MiB of zeros, no disk used
    r = mambo("run", "big.yaml", "--no-record", cwd=tmp_path, timeout=60)
    assert r.returncode == 2 and "larger than 8 MiB" in r.stderr, r.stderr


def test_a_fifo_as_a_recording_or_an_output_is_refused_never_opened(tmp_path):
    (tmp_path / "s.yaml").write_text(small_scenario_text(duration=0.3))
    os.mkfifo(tmp_path / "pipe.rrd")
    os.mkfifo(tmp_path / "pipe.json")
    for args in (
        ["inspect", "pipe.rrd"],
        ["video", "pipe.rrd", "-o", "v.mp4"],
        ["run", "s.yaml", "-o", "pipe.rrd", "--overwrite"],
        ["run", "s.yaml", "--no-record", "--summary-json", "pipe.json", "--overwrite"],
    ):
        r = mambo(*args, cwd=tmp_path, timeout=60)
        assert r.returncode == 2, (args, r.stderr)
        assert "is a FIFO (named pipe)" in r.stderr, (args, r.stderr)
    assert (tmp_path / "pipe.rrd").is_fifo() and (tmp_path / "pipe.json").is_fifo()


def test_three_runs_at_once_with_the_default_path_all_get_a_file(tmp_path):
    """docs/recordings.md: a default name that exists gets -2, -3, ... The three start in
    the same second, pick the same free name before flying, and race for it at the end."""
    (tmp_path / "s.yaml").write_text(small_scenario_text(duration=0.3))
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "mambo_sim.cli", "run", "s.yaml", "-q"],
            cwd=tmp_path,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for _ in range(3)
    ]
    outs = [p.communicate(timeout=180) for p in procs]
    assert [p.returncode for p in procs] == [0, 0, 0], [o[1] for o in outs]
    files = sorted((tmp_path / "runs").iterdir())
    assert len(files) == 3 and not any(f.name.startswith(".") for f in files), files
    printed = sorted(
        line.split()[1]
        for o in outs
        for line in o[0].splitlines()
        if line.startswith("recording: ")
    )
    assert printed == sorted(str(Path("runs") / f.name) for f in files)


def test_temporaries_of_a_killed_run_are_removed_by_the_next_run(tmp_path):
    (tmp_path / "s.yaml").write_text(small_scenario_text(duration=0.3))
    runs = tmp_path / "runs"
    runs.mkdir()
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    ).stdout.strip()  # a pid now free
    stale = runs / f".x.rrd.{dead}.0123abcd.tmp"
    stale_video = runs / f".x.mp4.{dead}.89abcdef.tmp.mp4"
    live = runs / f".y.rrd.{os.getpid()}.0123abcd.tmp"  # its writer (this process) lives
    other = runs / ".notes.tmp"  # not a name mambo-sim makes
    for f in (stale, stale_video, live, other):
        f.write_bytes(b"partial")
    r = mambo("run", "s.yaml", "-o", "runs/new.rrd", "-q", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in runs.iterdir()) == sorted([live.name, other.name, "new.rrd"])


def test_a_signal_during_the_recording_write_keeps_summary_and_json(tmp_path):
    """docs/cli.md: the recording, the printed summary and --summary-json are one block a
    signal waits for.  SIGTERM goes while the
    recording of 120 s of flight (about 1 s to write) is being written: when its hidden
    temporary file has appeared."""
    import json
    import signal

    from tests.helpers import popen_with_default_sigint

    (tmp_path / "s.yaml").write_text(small_scenario_text(duration=120.0))
    proc = popen_with_default_sigint(
        [
            sys.executable,
            "-m",
            "mambo_sim.cli",
            "run",
            "s.yaml",
            "-o",
            "r.rrd",
            "--summary-json",
            "s.json",
        ],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        import time

        deadline = time.monotonic() + 150
        # the recording's temporary file appears: the write has begun
        while not any(p.name.startswith(".r.rrd.") for p in tmp_path.iterdir()):
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
            time.sleep(0.005)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 143
    assert "crash: none" in out, err  # the summary, printed
    assert json.loads((tmp_path / "s.json").read_text())["steps"] == 120000
    from mambo_sim.recording import inspect_recording

    assert inspect_recording(tmp_path / "r.rrd").summary["steps"] == 120000
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.rrd", "s.json", "s.yaml"]
