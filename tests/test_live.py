"""--live / --serve: the flight streamed to a real rerun client while it flies."""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from mambo_sim.recording import inspect_recording, read_columns, write_recording
from mambo_sim.recording.live import LiveStream
from mambo_sim.run.simulate import simulate
from tests.helpers import SHORT, small_scenario

pytestmark = [pytest.mark.subprocess, pytest.mark.slow]

RERUN = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


_LEADERS: set[int] = set()  # pids of the rerun clients started by _rerun (group leaders)


def _stop(proc: subprocess.Popen, timeout: float = 20) -> None:
    """Ctrl-C: the rerun client writes its file out and exits.

    A rerun client leads a process group of its own (``_rerun``) and gets the Ctrl-C as a
    terminal gives it, to the whole group: the venv's ``rerun`` is a Python wrapper whose
    child is the viewer binary, which a signal to the wrapper alone would leave running.
    Returns once the process (and its group) is gone: SIGKILL after ``timeout``."""
    if proc.pid in _LEADERS:
        os.killpg(proc.pid, signal.SIGINT)
    else:
        proc.send_signal(signal.SIGINT)
    _kill(proc, grace=timeout)


def _kill(proc: subprocess.Popen, grace: float = 0.0) -> None:
    """SIGKILL to ``proc`` (to its group, if it leads one) if any of it is left after
    ``grace`` seconds; returns once all of it is gone."""
    group = proc.pid in _LEADERS
    deadline = time.monotonic() + grace
    while True:
        if not group and proc.poll() is not None:
            break
        if group:
            proc.poll()  # reaps the wrapper; init reaps its orphaned child
            try:
                os.killpg(proc.pid, 0)
            except ProcessLookupError:
                break
        if time.monotonic() >= deadline + 10.0:
            break  # only a zombie left, for a parent that does not reap it
        if time.monotonic() >= deadline:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL) if group else proc.kill()
        time.sleep(0.05)
    proc.wait()
    _LEADERS.discard(proc.pid)


def _rerun(*args: str, **kwargs) -> subprocess.Popen:
    """The rerun CLI in a session of its own (see ``_stop``), with the default SIGINT."""
    proc = subprocess.Popen(
        [RERUN, *args],
        env=_env(),
        start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        **kwargs,
    )
    _LEADERS.add(proc.pid)
    return proc


def _env() -> dict[str, str]:
    return {**os.environ, "RERUN_ANALYTICS": "0"}


def _receiver(port: int, out: Path) -> subprocess.Popen:
    """The rerun CLI as a gRPC server that saves what it receives (no window)."""
    proc = _rerun(
        "--port",
        str(port),
        "--save",
        str(out),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:  # wait until it listens
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return proc
        time.sleep(0.1)
    _kill(proc)
    raise RuntimeError("the rerun receiver did not start")


def _assert_decimated_copy(got: Path, run, rate_hz: float) -> None:
    """The received rows: every 1/rate_hz s exactly, values those of the run's Trace."""
    import rerun as rr

    cols, static, _ = read_columns(got)
    # the +-bound lines, over the whole flight, and the references drawn as steps, as in the
    # recording written after the run
    b = run.scenario.controller.bounds
    for e, lim in (("/attitude/roll_bound", b.roll_deg), ("/attitude/pitch_bound", b.pitch_deg)):
        bound = cols[(e, "Scalars:scalars")]
        np.testing.assert_array_equal(bound.numpy(), [[lim, -lim], [lim, -lim]])
        np.testing.assert_allclose(bound.t, [0.0, run.scenario.duration_s])
    step = rr.components.InterpolationMode.StepAfter.value
    for e in ("/attitude/roll_bound", "/attitude/roll", "/position/x_ref", "/position/y_ref"):
        assert static[(e, "SeriesLines:interpolation_mode")] == [step], e
    stride = round(1 / (rate_hz * 0.001))
    rows = np.arange(0, len(run.trace.t), stride)
    roll = cols[("/attitude/roll", "Scalars:scalars")]
    np.testing.assert_array_equal(np.rint(roll.t * 1e9), np.rint(rows * 1e6))  # no gap or repeat
    deg = 180.0 / np.pi
    v = roll.numpy()
    np.testing.assert_array_equal(v[:, 0], run.trace.state.phi[rows] * deg)
    np.testing.assert_array_equal(v[:, 1], run.trace.command.phi_r[rows] * deg)
    tr = cols[("/world/vehicle", "Transform3D:translation")]
    np.testing.assert_allclose(tr.numpy().reshape(-1, 3), run.trace.qpos[rows, :3], atol=1e-6)
    x = cols[("/position/x", "Scalars:scalars")].numpy()
    np.testing.assert_array_equal(x[:, 0], run.trace.state.x[rows])


@pytest.mark.slow
@pytest.mark.parametrize(
    ("compiled", "duration", "pause"),
    [
        (False, 1.5, 0.002),  # the Python loop reports progress ~200 times a run
        (None, 30.0, 0.02),  # the compiled loop once every 2048 steps: 15 times
    ],
    ids=["python loop", "compiled loop"],
)
def test_live_stream_sends_every_chunk_once_to_a_real_receiver(tmp_path, compiled, duration, pause):
    port = _free_port()
    got = tmp_path / "got.rrd"
    recv = _receiver(port, got)
    try:
        sc = small_scenario(duration=duration)
        live = LiveStream(
            sc,
            "bounded_ude",
            connect=f"rerun+http://127.0.0.1:{port}/proxy",
            rate_hz=50.0,
            flush_s=0.0,
        )
        sent_in_flight = []

        def slow(done: int, total: int) -> None:  # a flight long enough to watch (~0.3 s)
            time.sleep(pause)
            sent_in_flight.append(live.rows_sent)

        try:
            run = simulate(sc, live=live, progress=slow, compiled=compiled)
        finally:
            live.close()
        # the sender thread sent while the loop flew, chunk after chunk, not all at the end
        assert live.sends >= 5
        assert sent_in_flight[len(sent_in_flight) // 2] > 0
        assert live.rows_sent == round(duration * 50)
        time.sleep(0.5)
    finally:
        _stop(recv)
    _assert_decimated_copy(got, run, 50.0)
    # the recording written after the run is the lossless one, untouched by streaming
    full = inspect_recording(write_recording(tmp_path / "full.rrd", [run]))
    np.testing.assert_array_equal(
        full.resample("/attitude/roll[phi]", run.trace.t), run.trace.state.phi * (180.0 / np.pi)
    )


@pytest.mark.slow
def test_serve_prints_the_web_viewer_and_streams_to_a_connecting_client(tmp_path):
    scenario = tmp_path / "short.yaml"
    scenario.write_text(SHORT)
    web, grpc = _free_port(), _free_port()
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "mambo_sim.cli",
            "run",
            str(scenario),
            "--serve",
            "-q",
            "--web-port",
            str(web),
            "--grpc-port",
            str(grpc),
            "-o",
            "full.rrd",
        ],
        cwd=tmp_path,
        env=_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    client = None
    try:
        first = proc.stdout.readline()
        assert first.startswith(f"live: web viewer at http://127.0.0.1:{web}/?url="), first
        grpc_url = first.split("(gRPC ")[1].rstrip(")\n")
        assert grpc_url == f"rerun+http://127.0.0.1:{grpc}/proxy"
        page = urllib.request.urlopen(first.split()[4], timeout=20)
        assert page.status == 200 and b"<html" in page.read().lower()
        client = _rerun(
            "--connect",
            grpc_url,
            "--save",
            "got.rrd",
            "--port",
            str(_free_port()),
            cwd=tmp_path,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        lines = []
        while not any("still serving" in x for x in lines):
            line = proc.stdout.readline()
            assert line, proc.stderr.read()
            lines.append(line)
        time.sleep(1.0)  # the client pulls what the server holds
        _stop(proc)
        assert proc.returncode == 0, proc.stderr.read()
        client.wait(timeout=20)  # the stream ended: the client saves and exits
    finally:
        for p in (proc, client):
            if p is not None:
                _kill(p)
    run = simulate(parse_short(scenario))
    _assert_decimated_copy(tmp_path / "got.rrd", run, 100.0)
    assert (tmp_path / "full.rrd").exists()


def parse_short(path: Path):
    from mambo_sim.scenario.spec import load_scenario

    return load_scenario(path)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("flags", "words"),
    [
        (["--live", "localhost:9876"], "expected a viewer URL like rerun+http://"),
        (["--live", "rerun+http://127.0.0.1:9/proxy", "--serve"], "contradict"),
        (["--live"], "no display here"),
        (["--live-rate", "0", "--serve", "--grpc-port", "0"], "--live-rate: expected a rate > 0"),
    ],
)
def test_bad_live_flags_exit_2(tmp_path, flags, words):
    scenario = tmp_path / "short.yaml"
    scenario.write_text(SHORT)
    env = {k: v for k, v in _env().items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    r = subprocess.run(
        [sys.executable, "-m", "mambo_sim.cli", "run", str(scenario), "--no-record", *flags],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=env,
    )
    assert r.returncode == 2 and words in r.stderr and len(r.stderr.splitlines()) == 1


class _FailingStream(LiveStream):
    """A stream whose third send fails, as a send to a broken connection would."""

    def _send_rows(self, idx):
        if self.sends == 2:
            raise OSError("connection reset")
        super()._send_rows(idx)


def test_a_failing_live_send_never_costs_the_run(tmp_path):
    port = _free_port()
    recv = _receiver(port, tmp_path / "got.rrd")
    try:
        sc = small_scenario(duration=1.5)
        live = _FailingStream(
            sc,
            "bounded_ude",
            connect=f"rerun+http://127.0.0.1:{port}/proxy",
            rate_hz=50.0,
            flush_s=0.0,
        )
        try:
            run = simulate(
                sc, live=live, progress=lambda done, total: time.sleep(0.002), compiled=False
            )  # many progress calls: many sends
        finally:
            live.close()
    finally:
        _stop(recv)
    # the flight is whole and its own; the stream stopped at the failure and says why
    assert not run.summary.interrupted and run.summary.crash_reason is None
    assert len(run.trace.t) == sc.n_steps
    timing = ("wall_time_s", "real_time_factor")
    alone = simulate(sc, compiled=False).summary.to_json()
    assert {k: v for k, v in run.summary.to_json().items() if k not in timing} == {
        k: v for k, v in alone.items() if k not in timing
    }
    assert live.sends == 2 and live.error == "live viewer: connection reset"
