"""Faults: a run that blew up never reads as a good run; unmeasurable metrics are None.

Real MuJoCo, real CLI subprocesses.  MuJoCo's own guard (a NaN, an infinity or a value
above 1e10 in qpos, qvel or qacc) warns, resets the state and carries on: each test makes
it fire and checks that the run ends there as a crash with MuJoCo's reason.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mambo_sim.campaigns.batch import simulate_batch
from mambo_sim.run.simulate import simulate, warning_crash
from tests.small_scenario import small_scenario

# An impulse of 1e-300 s width: a force of 1e298 N for one step at t = 0.5 s.
BLOW_AT_HALF = """\
disturbances:
  - {kind: force, vector: [0.01, 0, 0], shape: impulse, start_s: 0.5, duration_s: 1.0e-300}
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


@pytest.mark.parametrize("sensors", [False, True], ids=["plain loop", "full loop"])
def test_a_warning_mid_run_ends_the_run_at_that_step(sensors):
    extra = BLOW_AT_HALF + ("sensors: {delay_s: 0.002}\n" if sensors else "")
    sc = small_scenario(extra)
    r = simulate(sc)
    s = r.summary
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
            ref.crashed, ref.crash_reason, ref.crash_time_s, ref.steps)  # fmt: skip
    assert got[1].summary.crash_reason.startswith("MuJoCo warning: ")
    assert not got[0].summary.crashed and not got[2].summary.crashed


def mambo(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "mambo_sim.cli", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=120)  # fmt: skip


def test_cli_run_reports_the_blow_up_as_a_crash_with_null_metrics(tmp_path):
    scen = Path(__file__).resolve().parents[1] / "scenarios" / "three_waypoint.yaml"
    r = mambo("run", str(scen), "--no-record", "--summary-json", "s.json",
              "--set", "disturbances=[{kind: force, vector: [1.0e+300,0,0]}]", cwd=tmp_path)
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


def test_check_and_compare_fail_on_the_blow_up(tmp_path):
    p = tmp_path / "blow.yaml"
    scen = Path(__file__).resolve().parents[1] / "scenarios" / "three_waypoint.yaml"
    text = scen.read_text()
    p.write_text(text + "\ndisturbances:\n  - {kind: force, vector: [1.0e+300, 0, 0]}\n")
    r = mambo("check", str(p), cwd=tmp_path)
    assert r.returncode == 1
    assert "FAIL" in r.stdout and "MuJoCo warning" in r.stdout
    r = mambo("compare", str(p), "--no-record", "--controllers", "bounded_ude,ude",
              cwd=tmp_path)  # fmt: skip
    assert r.returncode == 1
    assert r.stdout.count("crashed at t = 0.000 s: MuJoCo warning") == 2
