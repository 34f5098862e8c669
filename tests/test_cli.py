"""The command line and the runner, end to end: real MuJoCo, real subprocesses."""

from __future__ import annotations

import json
import math
import textwrap
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from mambo_sim.run.simulate import simulate
from mambo_sim.scenario.spec import parse_scenario
from tests.helpers import SHORT, mambo


@pytest.mark.slow
@pytest.mark.subprocess
@pytest.mark.parametrize(
    ("edit", "words"),
    [
        (("duration_s: 3", "duratoin_s: 3"), "did you mean 'duration_s'"),
        (("duration_s: 3", "duration_s: -1"), "duration_s: expected a number > 0"),
        (("{t_s: 0.5,", "{t_s: 9,"), "reference.waypoints.0.t_s"),
        (("name: short\n", "name: short\ncontrol_rate_hz: 333\n"), "control_rate_hz"),
        (("frame: paper", "frame: [oops"), "YAML syntax error"),
    ],
)
def test_bad_scenario_exits_2_with_one_line_and_writes_nothing(tmp_path, edit, words):
    bad = tmp_path / "bad.yaml"
    bad.write_text(SHORT.replace(*edit))
    for cmd in (["run", str(bad)], ["check", str(bad)], ["compare", str(bad)]):
        r = (
            mambo(*cmd, "--summary-json", "s.json", cwd=tmp_path)
            if cmd[0] == "run"
            else mambo(*cmd, cwd=tmp_path)
        )
        assert r.returncode == 2, r.stderr
        assert "Traceback" not in r.stderr
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1, r.stderr
        assert str(bad) in lines[0] and words in lines[0], lines[0]
        assert r.stdout == ""
        assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.yaml"]


@pytest.mark.slow
@pytest.mark.subprocess
def test_bad_arguments_exit_2(tmp_path, short):
    for args in (
        ["run", str(short), "--controller", "bounded"],
        ["run", str(short), "--set", "controller.bounds.roll_deg=abc"],
        ["run", str(short), "--set", "nonsense"],
        ["compare", str(short), "--controllers", "ude,foo"],
        ["run"],
        ["frobnicate"],
        ["run", str(short.parent / "missing.yaml")],
    ):
        r = (
            mambo(*args, "--no-record", cwd=tmp_path)
            if args[0] == "run" and len(args) > 1
            else mambo(*args, cwd=tmp_path)
        )
        assert r.returncode == 2, (args, r.stderr)
        assert "Traceback" not in r.stderr
    r = mambo("run", str(short), "--controller", "bounded", "--no-record", cwd=tmp_path)
    assert "did you mean 'bounded_ude'" in r.stderr


@pytest.mark.slow
@pytest.mark.subprocess
def test_help_on_every_command_has_an_example(tmp_path):
    for cmd in ([], ["run"], ["check"], ["compare"], ["schema"], ["inspect"], ["plot"], ["sweep"]):
        r = mambo(*cmd, "--help", cwd=tmp_path)
        assert r.returncode == 0, r.stderr
        assert "example" in r.stdout and "mambo-sim" in r.stdout


@pytest.mark.slow
@pytest.mark.subprocess
def test_schema_command_prints_json(tmp_path):
    r = mambo("schema", cwd=tmp_path)
    assert r.returncode == 0
    schema = json.loads(r.stdout)
    assert "duration_s" in schema["properties"]


@pytest.mark.slow
@pytest.mark.subprocess
def test_run_summary_json_has_the_documented_keys(tmp_path, short):
    r = mambo("run", str(short), "--no-record", "--summary-json", "out/s.json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    data = json.loads((tmp_path / "out" / "s.json").read_text())
    for key in (
        "scenario",
        "controller",
        "steps",
        "sim_time_s",
        "wall_time_s",
        "max_abs_roll_ref_deg",
        "max_abs_pitch_ref_deg",
        "max_abs_roll_deg",
        "max_abs_pitch_deg",
        "final_position_error_m",
        "waypoint_errors_m",
        "rotor_saturation_s",
        "crashed",
        "expectations",
    ):
        assert key in data, key
    assert data["steps"] == 3000 and data["sim_time_s"] == pytest.approx(3.0)
    assert data["controller"] == "bounded_ude" and data["crashed"] is False
    assert len(data["waypoint_errors_m"]) == 1
    assert {e["name"] for e in data["expectations"]} == {
        "max_abs_roll_ref_deg below 12.0",
        "crashed equals False",
    }
    for e in data["expectations"]:
        assert set(e) >= {"name", "controller", "limit", "value", "passed"}
    # The printed summary shows the same numbers.
    assert f"{data['max_abs_roll_ref_deg']:.2f} deg" in r.stdout
    assert "real time" in r.stdout and "crash: none" in r.stdout
    assert not (tmp_path / "runs").exists()  # --no-record wrote nothing else


def test_summary_metrics_against_the_trace(short):
    s = parse_scenario(short.read_text(), source=str(short))
    r = simulate(s)
    tr, sm = r.trace, r.summary
    assert sm.max_abs_roll_ref_deg == pytest.approx(np.degrees(np.abs(tr.command.phi_r).max()))
    assert sm.max_abs_pitch_deg == pytest.approx(np.degrees(np.abs(tr.state.theta).max()))
    goal = np.array([-0.1, -0.1, -0.8])
    last = np.array([tr.state.x[-1], tr.state.y[-1], tr.state.z[-1]])
    assert sm.final_position_error_m == pytest.approx(np.linalg.norm(last - goal))
    assert sm.waypoint_errors_m[0] == pytest.approx(sm.final_position_error_m)
    # The injected gust is exactly F/m in the x channel, 0 elsewhere (a world force).
    assert tr.disturbance.x.max() == pytest.approx(0.02 / 0.073, rel=1e-3)
    assert np.abs(tr.disturbance.phi).max() < 1e-12
    assert np.all(np.diff(tr.t) == pytest.approx(0.001))


@pytest.mark.slow
@pytest.mark.subprocess
def test_set_override_equals_editing_the_file(tmp_path, short):
    edited = tmp_path / "edited.yaml"
    edited.write_text(SHORT.replace("vector: [0.02, 0, 0]", "vector: [0, 0.03, 0]"))
    a = mambo("run", str(edited), "--no-record", "--summary-json", "a.json", cwd=tmp_path)
    b = mambo(
        "run",
        str(short),
        "--no-record",
        "--summary-json",
        "b.json",
        "--set",
        "disturbances.0.vector=[0, 0.03, 0]",
        cwd=tmp_path,
    )
    assert a.returncode == b.returncode == 0
    ja, jb = (json.loads((tmp_path / f).read_text()) for f in ("a.json", "b.json"))
    for j in (ja, jb):
        j.pop("wall_time_s"), j.pop("real_time_factor")
    assert ja == jb
    assert ja["max_abs_roll_deg"] > 0.1  # the edit matters: a y gust rolls the vehicle


def test_runs_are_bit_identical(short):
    s = parse_scenario(short.read_text() + "  ude:\n    crashed: {equals: false}\n", source="s")
    a, b = simulate(s, controller="ude"), simulate(s, controller="ude")
    for name in ("x", "y", "z", "phi", "theta", "psi", "p"):
        assert np.array_equal(getattr(a.trace.state, name), getattr(b.trace.state, name))
    assert np.array_equal(a.trace.signals.d_hat_x, b.trace.signals.d_hat_x)
    assert np.array_equal(a.trace.thrust_N, b.trace.thrust_N)


def test_random_disturbance_is_seeded(short):
    text = SHORT.replace("shape: gust", "shape: random, bandwidth_hz: 2")
    s1 = parse_scenario(text + "seed: 4\n", source="s")
    s2 = parse_scenario(text + "seed: 5\n", source="s")
    a, b, c = simulate(s1), simulate(s1), simulate(s2)
    assert np.array_equal(a.trace.wrench_world, b.trace.wrench_world)
    assert not np.array_equal(a.trace.wrench_world, c.trace.wrench_world)


@pytest.mark.slow
@pytest.mark.subprocess
def test_flip_is_detected_reported_and_trace_kept(tmp_path):
    flip = tmp_path / "flip.yaml"
    flip.write_text(
        textwrap.dedent(
            """\
        name: flip
        duration_s: 5
        initial: {position_m: [0, 0, 2.0]}
        disturbances:
          - {kind: accel_eta, vector: [400, 0, 0], shape: step, start_s: 0.5}
        expect:
          bounded_ude:
            crashed: {equals: false}
        """
        )
    )
    r = mambo("run", str(flip), "--no-record", "--summary-json", "f.json", cwd=tmp_path)
    assert r.returncode == 1  # a crash, and a failed expectation: not a good run
    assert "CRASH at t = " in r.stdout and "flipped" in r.stdout
    data = json.loads((tmp_path / "f.json").read_text())
    assert data["crashed"] is True and "flipped" in data["crash_reason"]
    assert 0.5 < data["crash_time_s"] < 1.5
    assert data["steps"] == round(data["crash_time_s"] / 0.001) + 1
    c = mambo("check", str(flip), cwd=tmp_path)
    assert c.returncode == 1 and "FAIL" in c.stdout


def test_floor_impact_is_a_crash():
    s = parse_scenario(
        textwrap.dedent(
            """\
        name: fall
        duration_s: 3
        initial: {position_m: [0, 0, 0.3]}
        disturbances:
          - {kind: force, vector: [0, 0, -2.0], shape: step, start_s: 0.2}
        """
        ),
        source="fall",
    )
    r = simulate(s)
    assert r.summary.crashed and "floor" in r.summary.crash_reason
    # kept up to the impact: the last recorded altitude is near the floor, not at 0.3 m
    assert -r.trace.state.z[-1] < 0.05


@pytest.mark.slow
@pytest.mark.subprocess
def test_check_gate_can_fail_and_writes_junit(tmp_path, short):
    impossible = tmp_path / "impossible.yaml"
    impossible.write_text(
        SHORT.replace("max_abs_roll_ref_deg: {below: 12}", "max_abs_roll_ref_deg: {below: 0.001}")
    )
    ok = mambo("check", str(short), "--junit", "ok.xml", cwd=tmp_path)
    assert ok.returncode == 0, ok.stdout + ok.stderr
    assert "2 passed, 0 failed" in ok.stdout
    bad = mambo("check", str(short), str(impossible), "--junit", "j.xml", cwd=tmp_path)
    assert bad.returncode == 1
    assert "FAIL" in bad.stdout and "3 passed, 1 failed" in bad.stdout
    suite = ET.parse(tmp_path / "j.xml").getroot()
    assert suite.get("tests") == "4" and suite.get("failures") == "1"
    failed = [c for c in suite.iter("testcase") if c.find("failure") is not None]
    assert [c.get("name") for c in failed] == ["max_abs_roll_ref_deg below 0.001"]


@pytest.mark.slow
@pytest.mark.subprocess
def test_compare_prints_one_table(tmp_path, short):
    r = mambo(
        "compare",
        str(short),
        "--controllers",
        "bounded_ude,ude",
        "--no-record",
        "--summary-json",
        "c.json",
        cwd=tmp_path,
    )
    assert r.returncode == 0, r.stderr
    header = [ln for ln in r.stdout.splitlines() if "bounded_ude" in ln and "ude" in ln]
    assert header
    data = json.loads((tmp_path / "c.json").read_text())
    assert [d["controller"] for d in data] == ["bounded_ude", "ude"]
    assert "max |phi_r| deg" in r.stdout and "waypoint 1 error m" in r.stdout


def test_control_rate_holds_the_command_between_updates(short):
    s = parse_scenario(short.read_text() + "control_rate_hz: 200\n", source="s")
    r = simulate(s)
    F = r.trace.command.F
    # Held for 5 physics steps, changed at control steps only.
    changes = np.flatnonzero(np.diff(F) != 0) + 1
    assert len(changes) > 10 and np.all(changes % 5 == 0)
    assert not math.isnan(r.summary.final_position_error_m)


@pytest.mark.slow
@pytest.mark.subprocess
def test_check_fails_when_the_bounded_controller_is_weakened(tmp_path):
    """The CI gate catches a bounded controller whose bound is gone (here: raised to 90 deg)."""
    scenario = Path(__file__).resolve().parent.parent / "scenarios" / "three_waypoint.yaml"
    intact = mambo("check", str(scenario), cwd=tmp_path)
    assert intact.returncode == 0, intact.stdout
    weakened = mambo(
        "check",
        str(scenario),
        "--set",
        "controller.bounds.roll_deg=90",
        "--set",
        "controller.bounds.pitch_deg=90",
        cwd=tmp_path,
    )
    assert weakened.returncode == 1, weakened.stdout
    failed = [ln for ln in weakened.stdout.splitlines() if ln.startswith("FAIL")]
    assert any("bounded_ude: max_abs_roll_ref_deg below 12" in ln for ln in failed), failed
    assert any("bounded_ude: max_abs_pitch_ref_deg below 12" in ln for ln in failed), failed
