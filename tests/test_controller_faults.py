"""A user's controller that fails in flight is the user's fault: a ``ControllerError`` naming
the controller, the sim time and the cause, the flight so far kept, exit 4 on the CLI;
``compare``, ``check`` and sweeps go on with the other runs.

Real MuJoCo, real CLI subprocesses; the faulty controller is this file's ``Faulty``, which
the CLI imports by its type string from the checkout (as tests/test_plugins.py does).
"""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from mambo_sim import (
    Command,
    ControllerError,
    ScenarioError,
    parse_scenario,
    read_recording,
    recording,
    simulate,
)

ROOT = Path(__file__).resolve().parent.parent
FAULTY = "tests.test_controller_faults:Faulty"
G = 9.81
AT_S = 0.1  # the control step the fault comes at: 200 Hz, so step 100 of the 1 kHz physics


class Faulty:
    """Hovers on thrust alone (level: no torque needed) until ``at_s``, then fails as
    ``mode`` says; ``ok`` (and any other mode) never fails."""

    def __init__(self, *, context, mode: str = "raise", at_s: float = AT_S) -> None:
        if mode == "init":
            raise RuntimeError("cannot start")
        self.mode, self.at_s, self.m = mode, at_s, context.nominal.m_kg

    def reset(self, t, state, reference):
        if self.mode == "reset":
            raise RuntimeError("reset went wrong")

    def update(self, t, state, reference):
        if t >= self.at_s - 1e-12:
            fault = {
                "raise": lambda: (_ for _ in ()).throw(RuntimeError("boom")),
                "exit": lambda: sys.exit(3),
                "nan": lambda: Command(math.nan, 0.0, 0.0, 0.0),
                "inf": lambda: Command(math.inf, 0.0, 0.0, 0.0),  # was clipped silently
                "-inf_theta_r": lambda: Command(self.m * G, 0.0, 0.0, 0.0, 0.0, -math.inf),
                "type": lambda: "not a command",
            }.get(self.mode)
            if fault is not None:
                return fault()
        return Command(self.m * G, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


HOVER = """\
name: hover
duration_s: 0.3
frame: paper
control_rate_hz: 200
initial: {position_m: [0, 0, -0.8]}
"""


def _scenario(mode: str, extra: str = ""):
    return parse_scenario(
        HOVER + f"controller: {{type: '{FAULTY}', params: {{mode: {mode}}}}}\n" + extra
    )


@pytest.mark.parametrize("loop", ["plain", "with_sensors"])
@pytest.mark.parametrize(
    ("mode", "t_s", "field", "words"),
    [
        ("raise", AT_S, None, "update() raised RuntimeError: boom"),
        ("exit", AT_S, None, "update() raised SystemExit: 3"),
        ("nan", AT_S, "F", "update() returned F = nan; expected finite floats"),
        ("inf", AT_S, "F", "update() returned F = inf; expected finite floats"),
        ("-inf_theta_r", AT_S, "theta_r", "update() returned theta_r = -inf"),
        ("type", AT_S, None, "must return a Command(F, tau_phi"),
        ("reset", 0.0, None, "reset() raised RuntimeError: reset went wrong"),
    ],
)
def test_a_fault_is_a_controller_error_with_the_flight_so_far(loop, mode, t_s, field, words):
    extra = "sensors: {delay_s: 0.002}\n" if loop == "with_sensors" else ""  # the sensor stage
    with pytest.raises(ControllerError) as info:
        simulate(_scenario(mode, extra))
    err = info.value
    assert not isinstance(err, ScenarioError)  # the scenario is valid; the controller is not
    assert (err.controller, err.t_s, err.field) == (FAULTY, t_s, field)
    assert str(err).startswith(f"controller {FAULTY!r} failed at t = {t_s:.3f} s: ")
    assert words in str(err)
    assert isinstance(err.cause, (RuntimeError, SystemExit)) == (mode in ("raise", "exit", "reset"))
    res = err.result  # every physics step before the failing control step: rows 0..99
    steps = round(t_s / 0.001)
    assert len(res.trace.t) == steps and res.summary.steps == steps
    assert res.summary.controller_error == str(err) and not res.summary.passed
    assert not res.summary.interrupted and not res.summary.crashed
    if steps:  # the rows hold the good commands only, never the bad value
        assert np.all(np.isfinite(res.trace.state.z))
        assert np.all(res.trace.command.F[0] == res.trace.command.F)


def test_a_good_run_of_the_same_controller_has_no_error():
    res = simulate(_scenario("ok"))
    assert res.summary.controller_error is None and res.summary.steps == 300


def mambo(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    exe = Path(sys.executable).with_name("mambo-sim")
    return subprocess.run([str(exe), *args], cwd=cwd, capture_output=True, text=True, timeout=300)


@pytest.fixture
def hover_file(tmp_path) -> Path:
    p = tmp_path / "hover.yaml"
    p.write_text(HOVER + f"controller: {{type: '{FAULTY}'}}\n")
    return p


@pytest.mark.slow
@pytest.mark.subprocess
def test_cli_run_keeps_the_flight_and_exits_4_with_one_line(hover_file, tmp_path):
    rrd, js = tmp_path / "f.rrd", tmp_path / "f.json"
    r = mambo("run", str(hover_file), "-o", str(rrd), "--summary-json", str(js), "-q")
    assert r.returncode == 4, r.stdout + r.stderr
    [line] = r.stderr.strip().splitlines()
    assert line == (
        f"mambo-sim: controller error: controller {FAULTY!r} failed at t = 0.100 s: "
        "update() raised RuntimeError: boom (--traceback shows where)"
    )
    assert "internal error" not in r.stderr and "Traceback" not in r.stderr
    assert "CONTROLLER FAILED after 0.100 s" in r.stdout  # the summary of the flight so far
    s = json.loads(js.read_text())
    assert s["steps"] == 100 and s["controller_error"].endswith("RuntimeError: boom")
    back = read_recording(rrd)
    assert len(back.t) == 100 and back.summary["controller_error"] == s["controller_error"]
    tb = mambo("--traceback", "run", str(hover_file), "--no-record", "-q")
    assert tb.returncode == 4
    assert "Traceback (most recent call last)" in tb.stderr
    assert 'test_controller_faults.py", line' in tb.stderr and "RuntimeError: boom" in tb.stderr
    after = mambo("run", str(hover_file), "--no-record", "-q", "--traceback")  # either place
    assert after.returncode == 4 and "Traceback" in after.stderr


@pytest.mark.slow
@pytest.mark.subprocess
def test_cli_setup_errors_stay_bad_input(hover_file):
    r = mambo("run", str(hover_file), "--no-record", "--set", "controller.params={mode: x, k: 1}")
    assert r.returncode == 2 and "k" in r.stderr and len(r.stderr.strip().splitlines()) == 1


@pytest.mark.slow
@pytest.mark.subprocess
def test_compare_keeps_every_design_and_exits_4(hover_file, tmp_path):
    rrd = tmp_path / "c.rrd"
    r = mambo(
        "compare",
        str(hover_file),
        "--controllers",
        f"pid,{FAULTY},bounded_ude",
        "-o",
        str(rrd),
        "-q",
    )
    assert r.returncode == 4, r.stdout + r.stderr
    assert f"{FAULTY}: CONTROLLER FAILED: controller {FAULTY!r} failed at t = 0.100 s" in r.stdout
    ins = recording.inspect_recording(rrd)
    assert [x["controller"] for x in ins.runs] == ["pid", FAULTY, "bounded_ude"]
    steps = {x["controller"]: x["summary"]["steps"] for x in ins.runs}
    assert steps == {"pid": 300, FAULTY: 100, "bounded_ude": 300}


@pytest.mark.slow
@pytest.mark.subprocess
def test_check_writes_junit_and_goes_on_with_the_other_files(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(
        HOVER + f"expect:\n  '{FAULTY}': {{crashed: {{equals: false}}}}\n"
        "  bounded_ude: {crashed: {equals: false}}\n"
    )
    good = tmp_path / "good.yaml"
    good.write_text(
        HOVER.replace("name: hover", "name: good")
        + "expect:\n  bounded_ude: {crashed: {equals: false}}\n"
    )
    r = mambo("check", str(bad), str(good), "--junit", str(tmp_path / "j.xml"), "-q")
    assert r.returncode == 4, r.stdout + r.stderr
    assert f"ERROR {bad} {FAULTY}: controller {FAULTY!r} failed at t = 0.100 s" in r.stdout
    assert f"PASS {good} bounded_ude: crashed equals False" in r.stdout
    assert r.stdout.strip().splitlines()[-1] == "2 passed, 0 failed, 1 controller error(s)"
    suite = ET.parse(tmp_path / "j.xml").getroot()
    assert (suite.get("tests"), suite.get("errors"), suite.get("failures")) == ("3", "1", "0")
    [err] = [c for c in suite.iter("testcase") if c.find("error") is not None]
    assert err.get("classname") == f"hover.{FAULTY}" and err.get("name") == "controller failed"
    assert err.find("error").get("type") == "controller"
    # a constructor that raises is that run's error too; the other files go on
    init = tmp_path / "init.yaml"
    init.write_text(
        bad.read_text().replace("name: hover", "name: init")
        + f"controller: {{type: '{FAULTY}', params: {{mode: init}}}}\n"
    )
    r = mambo("check", str(init), str(good), "--junit", str(tmp_path / "k.xml"), "-q")
    assert r.returncode == 4, r.stdout + r.stderr
    assert f"ERROR {init} {FAULTY}: " in r.stdout
    assert "raised RuntimeError: cannot start" in r.stdout
    assert f"PASS {good} bounded_ude: crashed equals False" in r.stdout
    assert ET.parse(tmp_path / "k.xml").getroot().get("errors") == "1"


@pytest.mark.slow
@pytest.mark.subprocess
@pytest.mark.parametrize("workers", ["1", "2"])  # the serial and the process executor
def test_a_system_exit_in_one_variant_is_one_failed_row(hover_file, tmp_path, workers):
    out = tmp_path / "sw"
    r = mambo(
        "sweep",
        str(hover_file),
        "--grid",
        "controller.params.mode=ok,exit,never",
        "--workers",
        workers,
        "-o",
        str(out),
        "-q",
    )
    assert r.returncode == 1, r.stdout + r.stderr  # a run raised: docs/cli.md
    with (out / "runs.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["controller.params.mode"] for r in rows] == ["ok", "exit", "never"]
    assert [r["error"] for r in rows] == [
        "",
        f"ControllerError: controller {FAULTY!r} failed "
        "at t = 0.100 s: update() raised SystemExit: 3",
        "",
    ]
    assert rows[0]["steps"] == rows[2]["steps"] == "300"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["counts"]["errors"] == 1
