"""Faults: a run that blew up never reads as a good run; unmeasurable metrics are None.

Real MuJoCo, real CLI subprocesses.  MuJoCo's own guard (a NaN, an infinity or a value
above 1e10 in qpos, qvel or qacc) warns, resets the state and carries on: each test makes
it fire and checks that the run ends there as a crash with MuJoCo's reason.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mambo_sim.campaigns.batch import simulate_batch
from mambo_sim.fast.jit import jit_unavailable
from mambo_sim.run.simulate import simulate, warning_crash
from tests.helpers import (
    CLI_WITH_FAST_PROGRESS,
    LONG,
    env,
    popen_with_default_sigint,
    small_scenario,
    wait_for_signal_handlers,
    wait_until_flying,
)

# A step of 1e11 N at t = 0.5 s (valid input: within +-1e12): 1.4e12 m/s^2 on 73 g, past
# MuJoCo's 1e10 "huge value" in qacc.
BLOW_AT_HALF = """\
disturbances:
  - {kind: force, vector: [1.0e+11, 0, 0], shape: step, start_s: 0.5}
"""


def _strict_json(text: str):
    def refuse(name):
        raise AssertionError(f"non-JSON constant {name} in the output")

    return json.loads(text, parse_constant=refuse)


def test_warning_rule_names_the_first_counted_warning():
    clean = [(0, 0)] * 7
    assert warning_crash(clean) is None
    qacc = list(clean)
    qacc[5] = (2, 1)  # mjWARN_BADQACC at DOF 2, counted once
    reason = warning_crash(qacc)
    assert reason.startswith("MuJoCo warning: ") and "QACC" in reason and "DOF 2" in reason


@pytest.mark.parametrize(
    ("sensors", "compiled", "loop"),
    [
        (False, None, "compiled"),
        (True, None, "compiled"),  # the compiled loop, when numba is in
        (False, False, "python"),
        (True, False, "python"),  # _loop, with and without its optional stages
    ],
    ids=["compiled", "compiled with sensors", "python loop", "python full loop"],
)
def test_a_warning_mid_run_ends_the_run_at_that_step(sensors, compiled, loop):
    extra = BLOW_AT_HALF + ("sensors: {delay_s: 0.002}\n" if sensors else "")
    sc = small_scenario(extra)
    r = simulate(sc, compiled=compiled)
    s = r.summary
    if compiled is False or s.loop_reason is None:  # (NUMBA_DISABLE_JIT: the Python loop)
        assert s.loop == loop
    assert s.crashed and s.crash_reason.startswith("MuJoCo warning: ")
    assert "QACC" in s.crash_reason
    # the step from t = 0.5 s failed: its row (the state it started from) is the last one
    assert s.crash_time_s == pytest.approx(0.5)
    assert s.steps == 501 and len(r.trace.t) == 501
    # no row holds MuJoCo's reset state (the model's qpos0, the origin): the vehicle is
    # where it hovered, 0.8 m up, in every row
    assert np.all(np.abs(r.trace.qpos[:, 2] - 0.8) < 0.05)
    assert np.all(np.isfinite(r.trace.qpos))


def test_batch_executor_applies_the_same_rule_per_variant():
    good = small_scenario()
    bad = small_scenario(BLOW_AT_HALF)
    scenarios = [good, bad, good]
    got = dict(simulate_batch(scenarios))
    for i, sc in enumerate(scenarios):
        ref = simulate(sc).summary
        s = got[i].summary
        assert (s.crashed, s.crash_reason, s.crash_time_s, s.steps) == (
            ref.crashed,
            ref.crash_reason,
            ref.crash_time_s,
            ref.steps,
        )
    assert got[1].summary.crash_reason.startswith("MuJoCo warning: ")
    assert not got[0].summary.crashed and not got[2].summary.crashed


def mambo(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "mambo_sim.cli", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=120,
    )


@pytest.mark.slow
@pytest.mark.subprocess
def test_cli_run_reports_the_blow_up_as_a_crash_with_null_metrics(tmp_path):
    scen = Path(__file__).resolve().parents[1] / "scenarios" / "three_waypoint.yaml"
    r = mambo(
        "run",
        str(scen),
        "--no-record",
        "--summary-json",
        "s.json",
        "--set",
        "disturbances=[{kind: force, vector: [1.0e+11,0,0]}]",
        cwd=tmp_path,
    )
    assert r.returncode == 1, r.stderr  # a crash is not a good run
    assert "CRASH at t = 0.000 s: MuJoCo warning: Nan, Inf or huge value in QACC" in r.stdout
    assert "crash: none" not in r.stdout
    assert "nan" not in r.stdout.lower().replace("nan, inf", "")
    assert "not given (run ended at 0.00 s)" in r.stdout  # the waypoints (issue 14's wording)
    assert "WARNING" not in r.stdout + r.stderr  # MuJoCo's own print is taken over
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
    s = _strict_json((tmp_path / "s.json").read_text())
    assert s["crashed"] is True and s["crash_reason"].startswith("MuJoCo warning")
    assert s["waypoint_errors_m"] == [None, None, None]
    assert s["waypoint_reach_times_s"] == [None, None, None]
    assert s["max_position_error_after_s"] is None


@pytest.mark.slow
@pytest.mark.subprocess
def test_check_and_compare_fail_on_the_blow_up(tmp_path):
    p = tmp_path / "blow.yaml"
    scen = Path(__file__).resolve().parents[1] / "scenarios" / "three_waypoint.yaml"
    text = scen.read_text()
    p.write_text(text + "\ndisturbances:\n  - {kind: force, vector: [1.0e+11, 0, 0]}\n")
    r = mambo("check", str(p), cwd=tmp_path)
    assert r.returncode == 1
    assert "FAIL" in r.stdout and "MuJoCo warning" in r.stdout
    r = mambo("compare", str(p), "--no-record", "--controllers", "bounded_ude,ude", cwd=tmp_path)
    assert r.returncode == 1
    assert r.stdout.count("crashed at t = 0.000 s: MuJoCo warning") == 2


# --- signals -----------------------------------------------------------------------------------


def _signalled(
    args, sig, *, cwd: Path, after_s: float = 0.0, flying: bool = False
) -> subprocess.CompletedProcess:
    """Run the CLI, send ``sig`` and wait for the exit: ``after_s`` seconds after its handlers
    are in place (its main's first line: before it the interpreter is starting, for as long
    as the machine's load makes it, and Python's defaults answer a signal), or, ``flying``,
    once a progress line says the loop has flown steps."""
    cmd = ["-c", CLI_WITH_FAST_PROGRESS] if flying else ["-m", "mambo_sim.cli"]
    proc = popen_with_default_sigint(
        [sys.executable, *cmd, *map(str, args)],
        env=env(),
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        if flying:
            lines, reader = wait_until_flying(proc, timeout_s=300)
        else:
            wait_for_signal_handlers(proc)
            time.sleep(after_s)
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(sig)
        if flying:
            out = proc.stdout.read()
            proc.wait(timeout=90)
            reader.join(timeout=60)
            err = "".join(lines)
        else:
            out, err = proc.communicate(timeout=90)
    finally:
        if proc.poll() is None:
            proc.kill()
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


SIGNAL_CASES = pytest.mark.parametrize(
    ("sig", "code"), [(2, 130), (15, 143)], ids=["SIGINT", "SIGTERM"]
)


@pytest.mark.slow
@pytest.mark.subprocess
@SIGNAL_CASES
@pytest.mark.parametrize("after_s", [0.0, 0.4, 0.9])  # its imports, its set-up
def test_an_early_signal_gives_its_code_never_an_internal_error(tmp_path, sig, code, after_s):
    (tmp_path / "long.yaml").write_text(LONG)
    r = _signalled(["run", "long.yaml", "--no-record"], sig, after_s=after_s, cwd=tmp_path)
    assert r.returncode == code, r.stderr
    assert "internal error" not in r.stderr and "Traceback" not in r.stderr, r.stderr


@pytest.mark.slow
@pytest.mark.subprocess
@SIGNAL_CASES
def test_an_interrupted_check_is_not_green(tmp_path, sig, code):
    import xml.etree.ElementTree as ET

    (tmp_path / "long.yaml").write_text(LONG)
    (tmp_path / "second.yaml").write_text(LONG.replace("name: long", "name: second"))
    r = _signalled(
        ["check", "long.yaml", "second.yaml", "--junit", "j.xml"], sig, flying=True, cwd=tmp_path
    )
    assert r.returncode == code, r.stdout + r.stderr
    assert "PASS" not in r.stdout  # the interrupted run's expectations are not results
    assert "INTERRUPTED at long.yaml bounded_ude" in r.stdout
    suite = ET.parse(tmp_path / "j.xml").getroot()
    assert suite.get("errors") == "1" and suite.get("skipped") == "1"
    names = [(c.get("classname"), c.get("name")) for c in suite.iter("testcase")]
    assert names == [("long.bounded_ude", "interrupted"), ("second.bounded_ude", "not run")]


@pytest.mark.slow
@pytest.mark.subprocess
@SIGNAL_CASES
def test_an_interrupted_serial_sweep_keeps_the_old_results(tmp_path, sig, code):
    (tmp_path / "long.yaml").write_text(LONG)
    out = tmp_path / "out"
    out.mkdir()
    (out / "runs.csv").write_text("old results\n")
    (out / "run-0007.rrd").write_text("old recording")
    r = _signalled(
        [
            "sweep",
            "long.yaml",
            "--grid",
            "plant.payload_kg=0,0.001",
            "--workers",
            "1",
            "-o",
            "out",
            "--overwrite",
        ],
        sig,
        after_s=2.5,
        cwd=tmp_path,
    )
    assert r.returncode == code, r.stdout + r.stderr
    assert "PASS" not in r.stdout
    assert sorted(p.name for p in out.iterdir()) == ["run-0007.rrd", "runs.csv"]
    assert (out / "runs.csv").read_text() == "old results\n"


@pytest.mark.slow
@pytest.mark.subprocess
def test_sweep_overwrite_replaces_old_results_once_it_has_new_ones(tmp_path):
    (tmp_path / "s.yaml").write_text(LONG.replace("duration_s: 600", "duration_s: 0.3"))
    out = tmp_path / "out"
    out.mkdir()
    (out / "runs.csv").write_text("old results\n")
    (out / "run-0007.rrd").write_text("old recording")
    r = mambo(
        "sweep",
        "s.yaml",
        "--grid",
        "plant.payload_kg=0,0.001",
        "--workers",
        "1",
        "-o",
        "out",
        "--overwrite",
        cwd=tmp_path,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert sorted(p.name for p in out.iterdir()) == ["runs.csv", "summary.json"]
    assert (out / "runs.csv").read_text().startswith("run,plant.payload_kg,")


def test_a_signal_while_a_file_is_written_waits_for_the_file(tmp_path):
    import os
    import signal

    from mambo_sim.errors import Terminated
    from mambo_sim.files import write_atomic
    from mambo_sim.signals import SIGNALS

    target = tmp_path / "f.json"
    with SIGNALS.installed():
        with pytest.raises(Terminated), SIGNALS.hold():
            os.kill(os.getpid(), signal.SIGTERM)  # first signal, inside the write
            os.kill(os.getpid(), signal.SIGINT)  # and a second one
            write_atomic(target, "complete\n", overwrite=False)
        assert SIGNALS.code == 143  # the first signal's
    assert target.read_text() == "complete\n"
    assert [p.name for p in tmp_path.iterdir()] == ["f.json"]  # no temporary left


# --- nothing overwritten, nothing half-written ---------------------------------------------------


@pytest.mark.slow
@pytest.mark.subprocess
def test_summary_json_and_junit_follow_the_recording_rules(tmp_path):
    (tmp_path / "s.yaml").write_text(LONG.replace("duration_s: 600", "duration_s: 0.2"))
    old = tmp_path / "old.rrd"
    old.write_bytes(b"a recording")
    for args in (
        ["run", "s.yaml", "--no-record", "--summary-json", "old.rrd"],
        ["compare", "s.yaml", "--no-record", "--summary-json", "old.rrd"],
        ["check", "s.yaml", "--junit", "old.rrd"],
        ["run", "s.yaml", "-o", "new.rrd", "--summary-json", "new.rrd"],
        ["run", "s.yaml", "-o", "new.rrd", "--summary-json", "old.rrd/x.json"],
        ["check", "s.yaml", "--junit", "old.rrd/j.xml"],
    ):
        r = mambo(*args, cwd=tmp_path)
        assert r.returncode == 2, (args, r.stdout, r.stderr)
        assert r.stdout == "" and len(r.stderr.strip().splitlines()) == 1, r.stderr
        assert sorted(p.name for p in tmp_path.iterdir()) == ["old.rrd", "s.yaml"], args
        assert old.read_bytes() == b"a recording"
    r = mambo(
        "run", "s.yaml", "--no-record", "--summary-json", "old.rrd", "--overwrite", cwd=tmp_path
    )
    assert r.returncode == 0, r.stderr
    assert _strict_json(old.read_text())["steps"] == 200
    r = mambo("check", "s.yaml", "--junit", "old.rrd", "--overwrite", cwd=tmp_path)
    assert r.returncode == 0 and old.read_text().startswith("<?xml")


# --- memory --------------------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.subprocess
def test_a_plan_too_large_for_memory_is_refused_before_it_is_made(tmp_path):
    import time

    (tmp_path / "s.yaml").write_text(LONG)
    start = time.perf_counter()
    r = mambo(
        "sweep",
        "s.yaml",
        "--random",
        "plant.payload_kg=uniform(0,0.01)",
        "--n",
        "100000000",
        "-o",
        "out",
        cwd=tmp_path,
    )
    assert r.returncode == 2, r.stderr
    assert time.perf_counter() - start < 20  # 1e8 variants would take minutes and 15 GB
    line = r.stderr.strip()
    assert "\n" not in line and "100000000 runs" in line and "TB of memory" in line, line
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
@pytest.mark.subprocess
def test_a_run_too_large_for_the_memory_limit_is_refused_with_estimate_and_limit(tmp_path):
    import os

    (tmp_path / "s.yaml").write_text(LONG)
    env = dict(os.environ, MAMBO_SIM_MEMORY_LIMIT="200M")
    r = subprocess.run(
        [sys.executable, "-m", "mambo_sim.cli", "run", "s.yaml", "-o", "x.rrd"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2, r.stderr
    line = r.stderr.strip()
    assert "s.yaml: duration_s: a run of 600000 steps with its recording needs about" in line
    # with its trace on disk it does not fit either (tests/test_trace_disk.py: what does)
    assert "with its trace on disk (or" in line, line
    assert "there are 200.0 MB of MAMBO_SIM_MEMORY_LIMIT" in line, line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.yaml"]
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "mambo_sim.cli",
            "sweep",
            "s.yaml",
            "--grid",
            "seed=1,2",
            "--workers",
            "2",
            "-o",
            "out",
        ],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and "the campaign on 2 worker(s) needs about" in r.stderr, r.stderr


@pytest.mark.parametrize("compiled", [None, False], ids=["compiled loop", "Python loop"])
def test_a_signal_that_a_c_callback_swallows_still_stops_the_run(compiled, capsys):
    """A signal landing while C calls back into Python (numba's cache, through llvmlite and
    ctypes) raises inside the callback, where Python drops the exception with an
    "Exception ignored" traceback: the run must still stop, at its next chunk, quietly."""
    import ctypes
    import os
    import signal as sg

    from mambo_sim.errors import Terminated
    from mambo_sim.signals import SIGNALS

    def inside() -> None:  # Python called from C, as llvmlite calls numba's cache
        os.kill(os.getpid(), sg.SIGTERM)
        for _ in range(10_000):  # the handler runs here, between two bytecodes
            pass

    callback = ctypes.CFUNCTYPE(None)(inside)
    with SIGNALS.installed():
        callback()  # Terminated raised inside, dropped by ctypes
        assert SIGNALS.first == sg.SIGTERM
        res = simulate(small_scenario(duration=2.0), compiled=compiled)
        assert res.summary.interrupted and res.summary.steps <= 1  # stopped at once
        SIGNALS.check()  # raised once, not again
        callback()
        with pytest.raises(Terminated):
            SIGNALS.check()
    err = capsys.readouterr().err
    assert "Exception ignored" not in err and "Traceback" not in err, err


@pytest.mark.skipif(jit_unavailable() is not None, reason="no compiled loop here")
def test_a_signal_during_the_compiled_loops_load_waits_for_it(monkeypatch):
    """numba's compile and cache cannot be interrupted cleanly: a signal that lands while the
    machine code loads is raised after it, before the first step."""
    import os
    import signal as sg

    from mambo_sim.fast import loop as fast_loop
    from mambo_sim.signals import SIGNALS

    finished = []
    real = fast_loop.announce_cold_compile

    def announce(cache) -> None:  # the first thing load() does: the signal lands here
        os.kill(os.getpid(), sg.SIGINT)
        for _ in range(10_000):
            pass
        real(cache)
        finished.append(True)

    monkeypatch.setattr(fast_loop, "announce_cold_compile", announce)
    with SIGNALS.installed():
        res = simulate(small_scenario(duration=2.0))
    assert finished == [True]  # the load was not cut short
    assert res.summary.loop == "compiled" and res.summary.interrupted
    assert res.summary.steps == 0


_PYRUN_MODULE = """
import ctypes, sys
from {module} import {name} as Raised

run = ctypes.pythonapi.PyRun_String
run.restype = ctypes.py_object
run.argtypes = (ctypes.c_char_p, ctypes.c_int, ctypes.py_object, ctypes.py_object)
scope = {{"Raised": Raised}}
try:  # as a Ctrl-C inside code that mujoco's import runs through PyRun_String
    run(b"raise Raised", 257, scope, scope)  # 257: Py_file_input
except KeyboardInterrupt:
    sys.exit(130)
"""


@pytest.mark.subprocess
@pytest.mark.parametrize(
    ("module", "name", "returncode"),
    [("builtins", "KeyboardInterrupt", -2), ("mambo_sim.errors", "Interrupted", 130)],
)
def test_the_sigint_exception_keeps_the_exit_code_under_python_m(
    tmp_path, module, name, returncode
):
    """CPython ends a ``python -m`` process by SIGINT (-2) once an exact KeyboardInterrupt
    has left PyRun_String, whatever it exits with; the CLI's ``Interrupted`` keeps 130."""
    (tmp_path / "pyrun_probe.py").write_text(_PYRUN_MODULE.format(module=module, name=name))
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = f"{tmp_path}:{Path(__file__).resolve().parent.parent}"
    proc = subprocess.run(
        [sys.executable, "-m", "pyrun_probe"], env=env, capture_output=True, timeout=120
    )
    assert proc.returncode == returncode, proc.stderr.decode()
