"""Settling, overshoot and actual-angle metrics on constructed traces with known answers;
the yaw warning; the CLI's wording for what has no bound or was never given."""

from __future__ import annotations

import json
import math
import warnings
from types import SimpleNamespace

import numpy as np
import pytest

from controllers.base import Command, State
from mambo_sim.cli import format_summary
from mambo_sim.errors import YawMapWarning
from mambo_sim.run.metrics import format_measured, summarize
from mambo_sim.run.simulate import simulate
from mambo_sim.run.yaw import PAPER_YAW_MAP_LIMIT_DEG, YAW_STEP_LIMIT_DEG, yaw_warnings
from mambo_sim.scenario.spec import parse_scenario
from tests.helpers import small_scenario

DT = 0.001
SCENARIO = """\
name: s
duration_s: 6.0
frame: paper
physics: {timestep_s: 0.001}
initial: {position_m: [0, 0, -0.8]}
reference:
  waypoints:
    - {t_s: 1.0, position_m: [1.0, 0, -0.8]}
    - {t_s: 4.0, position_m: [1.0, 2.0, -0.8]}
controller: {bounds: {roll_deg: 12, pitch_deg: 10}}
"""


def _trace(x, y, phi, theta):
    n = len(x)
    z = np.full(n, -0.8)
    zero = np.zeros(n)
    state = State(x, y, z, zero, zero, zero, phi, theta, zero, zero, zero, zero, zero, zero, zero)
    command = Command(
        *([zero] * 4), phi, theta, zero, signals={"k_b1": np.ones(n), "k_b2": np.ones(n)}
    )
    return SimpleNamespace(
        t=np.arange(n) * DT, state=state, command=command, saturated=np.zeros((n, 4), dtype=bool)
    )


def _summary(trace, scenario_text=SCENARIO, controller="bounded_ude"):
    sc = parse_scenario(scenario_text)
    return summarize(
        scenario=sc,
        controller=controller,
        trace=trace,
        wall_time_s=1.0,
        crash_reason=None,
        crash_time_s=None,
        interrupted=False,
    )


def _piecewise(n, pieces):
    """Value per row: pieces of (start time s, value), each until the next."""
    out = np.zeros(n)
    for k, (t0, v) in enumerate(pieces):
        t1 = pieces[k + 1][0] if k + 1 < len(pieces) else math.inf
        i0, i1 = round(t0 / DT), min(n, round(t1 / DT) if math.isfinite(t1) else n)
        out[i0:i1] = v
    return out


def test_settle_overshoot_and_time_outside_bound_on_a_constructed_flight():
    n = 6000
    # Waypoint 1 (x = 1, given at 1 s): 3 cm away at 2.0 s (reached, 1.0 s after), 20 cm
    # away from 2.5 to 2.8 s (overshoot 0.2), 1 cm from 2.8 s on: settles 1.8 s after.
    # Waypoint 2 (y = 2, at 4 s): reached 0.5 s after, then out again at the end: no settling.
    x = _piecewise(n, [(0, 0.0), (2.0, 0.97), (2.5, 1.2), (2.8, 1.01)])
    y = _piecewise(n, [(0, 0.0), (4.5, 1.99), (5.5, 2.08)])
    # Roll 13 deg (1 deg past 12) for 0.25 s; pitch 10.5 deg (0.5 past 10) for 0.1 s,
    # overlapping the roll by 0.05 s: outside for 0.3 s in all.
    phi = _piecewise(n, [(0, 0.0), (3.0, math.radians(13.0)), (3.25, 0.0)])
    theta = _piecewise(n, [(0, 0.0), (3.2, math.radians(10.5)), (3.3, 0.0)])
    s = _summary(_trace(x, y, phi, theta))
    assert s.waypoint_reach_times_s == pytest.approx((1.0, 0.5), abs=1e-9)
    assert s.waypoint_settle_times_s[0] == pytest.approx(1.8, abs=1e-9)
    assert s.waypoint_settle_times_s[1] is None
    # max over waypoints of the farthest point after first arrival: 0.2 (wp 1) vs 0.08 (wp 2)
    assert s.max_overshoot_m == pytest.approx(0.2, abs=1e-12)
    assert s.time_outside_bound_s == pytest.approx(0.3, abs=1e-9)
    assert s.max_actual_over_bound_deg == pytest.approx(1.0, abs=1e-9)
    js = s.to_json()
    assert js["waypoint_settle_times_s"][1] is None


def _second_order(tau: np.ndarray, zeta: float, peak_s: float) -> np.ndarray:
    """Unit step response of w^2 / (s^2 + 2 zeta w s + w^2), 0 before tau = 0, with w
    chosen so that its peak (tau = pi / w_d) falls on ``peak_s``."""
    wd = math.pi / peak_s
    w = wd / math.sqrt(1.0 - zeta * zeta)
    a = np.maximum(tau, 0.0)  # (no exp overflow before the step)
    r = 1.0 - np.exp(-zeta * w * a) * (
        np.cos(wd * a) + zeta / math.sqrt(1 - zeta * zeta) * np.sin(wd * a)
    )
    return np.where(tau >= 0.0, r, 0.0)


def _closed_form_overshoot(zeta: float) -> float:
    return math.exp(-zeta * math.pi / math.sqrt(1.0 - zeta * zeta))


@pytest.mark.parametrize(("zeta_1", "zeta_2"), [(0.3, 0.7), (1.0 - 1e-9, 0.5)])
def test_overshoot_is_the_step_responses_along_the_leg(zeta_1, zeta_2):
    """Leg 1 (0 -> x = 1 m at 1 s) and leg 2 (-> y = 2 m at 4 s) as second-order step
    responses: max_overshoot_m is the larger of exp(-zeta pi / sqrt(1 - zeta^2)) times each
    leg's length.  During leg 2 x swings 0.5 m across the leg: sideways, no overshoot (the
    distance from the waypoint after arrival, the old metric, read 0.5 there)."""
    n = 6000
    t = np.arange(n) * DT
    x = _second_order(t - 1.0, zeta_1, 0.5)
    x = np.where(t >= 4.0, 1.0 + 0.5 * np.sin(2 * math.pi * (t - 4.0)), x)
    y = 2.0 * _second_order(t - 4.0, zeta_2, 0.5)
    s = _summary(_trace(x, y, np.zeros(n), np.zeros(n)))
    expected = max(_closed_form_overshoot(zeta_1), 2.0 * _closed_form_overshoot(zeta_2))
    assert s.max_overshoot_m == pytest.approx(expected, abs=1e-9)  # the peak is a sample
    assert s.max_overshoot_m < 0.4


def test_overshoot_is_zero_without_passing_and_none_without_a_leg():
    n = 6000
    t = np.arange(n) * DT
    x = 0.99 * np.clip(t - 1.0, 0.0, 1.0)  # creeps up to 1 cm short of waypoint 1
    s = _summary(_trace(x, np.zeros(n), np.zeros(n), np.zeros(n)))
    assert s.max_overshoot_m == 0.0
    hover = SCENARIO.split("reference:")[0]  # no waypoints: no leg
    assert _summary(_trace(x, np.zeros(n), np.zeros(n), np.zeros(n)), hover).max_overshoot_m is None


def test_settles_at_once_and_never_reached():
    n = 6000
    x = _piecewise(n, [(0, 0.0), (1.0, 1.0)])  # on waypoint 1 the moment it is given
    s = _summary(_trace(x, np.zeros(n), np.zeros(n), np.zeros(n)))
    assert s.waypoint_reach_times_s[0] == 0.0 and s.waypoint_settle_times_s[0] == 0.0
    assert s.waypoint_reach_times_s[1] is None and s.waypoint_settle_times_s[1] is None
    assert s.max_overshoot_m == 0.0
    assert s.time_outside_bound_s == 0.0 and s.max_actual_over_bound_deg == pytest.approx(-10.0)


def test_waypoints_never_given_are_null_in_json_and_said_so():
    # Gravity 100: it hits the floor in about 0.2 s, before the waypoint at 0.5 s.
    sc = small_scenario("plant: {gravity_mps2: 100}", t_waypoint=0.5)
    res = simulate(sc)
    assert res.summary.crashed
    js = json.loads(json.dumps(res.summary.to_json(), allow_nan=False))  # no NaN anywhere
    assert js["waypoint_errors_m"] == [None] and js["waypoint_settle_times_s"] == [None]
    text = format_summary(res)
    assert f"not given (run ended at {res.summary.sim_time_s:.2f} s)" in text
    assert "never within" not in text


def _small(*overrides):
    sc = small_scenario()
    text = (
        "name: t\nduration_s: 1.0\nframe: paper\ncontrol_rate_hz: 200\n"
        "initial: {position_m: [0, 0, -0.8]}\n"
        "reference: {waypoints: [{t_s: 0.2, position_m: [-0.1, 0.1, -0.8]}]}\n"
    )
    assert sc.reference.waypoints[0].t_s == 0.2  # the same flight as small_scenario()
    return parse_scenario(text, overrides=overrides)


def test_every_design_is_measured_against_the_scenarios_bound():
    """run prints the bound, the flags and the outside-the-bound line for every design, as
    compare and --summary-json measure them; ude (no bound of its own) says so."""
    sc = _small(
        "controller.type=ude", "controller.bounds.roll_deg=1", "controller.bounds.pitch_deg=1"
    )
    res = simulate(sc)
    s = res.summary
    assert s.max_abs_roll_ref_deg > 1.0 and (s.roll_bound_deg, s.pitch_bound_deg) == (1.0, 1.0)
    text = format_summary(res)
    rows = [line for line in text.splitlines() if line.lstrip().startswith(("roll", "pitch"))]
    assert len(rows) == 2 and all(r.rstrip().endswith("1.0 deg") and "!" in r for r in rows)
    assert "(bound: the scenario's controller.bounds; ude has no bound of its own)" in text
    assert (
        f"actual angle outside the bound {s.time_outside_bound_s:.3f} s, worst "
        f"{s.max_actual_over_bound_deg:+.2f} deg past it"
    ) in text
    assert s.time_outside_bound_s > 0  # the same numbers --summary-json writes
    bounded = format_summary(simulate(_small("controller.bounds.roll_deg=1")))
    assert "1.0 deg" in bounded and "no bound of its own" not in bounded


def test_measured_values_show_why_a_limit_fails():
    assert format_measured(12.0, 12.0) == "12.0 = the limit"
    near = math.nextafter(12.0, 0.0)
    assert format_measured(near, 12.0) == repr(near) != "12"
    assert float(format_measured(near, 12.0)) == near
    assert format_measured(11.5, 12.0) == "11.5"
    assert format_measured([0.01, None, math.nan], 0.05) == "[0.01, none, none]"
    assert format_measured(True, True) == "True"


def _yaw_scenario(yaw, initial=None, yaw_map="paper", controller="bounded_ude"):
    init = yaw if initial is None else initial
    return parse_scenario(
        f"name: y\nduration_s: 1\ninitial: {{position_m: [0, 0, 0.8], yaw_deg: {init}}}\n"
        f"reference: {{yaw_deg: {yaw}}}\ncontroller: {{type: {controller}, yaw_map: {yaw_map}}}\n"
    )


@pytest.mark.parametrize("name", sorted(PAPER_YAW_MAP_LIMIT_DEG))
def test_yaw_warning_only_past_the_measured_limit_and_only_for_the_paper_map(name):
    limit = PAPER_YAW_MAP_LIMIT_DEG[name]
    assert yaw_warnings(_yaw_scenario(limit, controller=name)) == []
    assert yaw_warnings(_yaw_scenario(-limit, controller=name)) == []
    (msg,) = yaw_warnings(_yaw_scenario(limit + 1, controller=name))
    assert "controller.yaw_map: rotate" in msg and "\n" not in msg and name in msg
    assert len(yaw_warnings(_yaw_scenario(-(limit + 1), controller=name))) == 1
    assert len(yaw_warnings(_yaw_scenario(360 + limit + 1, controller=name))) == 1
    assert yaw_warnings(_yaw_scenario(limit + 1, controller=name, yaw_map="rotate")) == []
    # The controller a run flies decides (compare flies several).
    other = "bounded_ude" if name != "bounded_ude" else "ude"
    s = _yaw_scenario(limit + 0.5, controller=other)
    assert bool(yaw_warnings(s, name)) is True


def test_yaw_step_warning_holds_for_both_maps():
    for yaw_map in ("paper", "rotate"):
        s = _yaw_scenario(YAW_STEP_LIMIT_DEG + 5, initial=0, yaw_map=yaw_map)
        assert any("steps by" in m for m in yaw_warnings(s))
    assert yaw_warnings(_yaw_scenario(20, initial=0)) == []


def test_simulate_warns_and_rotate_does_not():
    sc = parse_scenario(
        "name: w\nduration_s: 0.05\ninitial: {position_m: [0, 0, 0.8], yaw_deg: 60}\n"
        "reference: {yaw_deg: 60}\n"
    )
    with pytest.warns(YawMapWarning, match="yaw_map: rotate"):
        simulate(sc)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        simulate(
            parse_scenario(
                "name: w\nduration_s: 0.05\ninitial: {position_m: [0, 0, 0.8], yaw_deg: 60}\n"
                "reference: {yaw_deg: 60}\ncontroller: {yaw_map: rotate}\n"
            )
        )


@pytest.mark.slow
@pytest.mark.subprocess
def test_cli_warning_is_one_stderr_line_and_compare_prints_the_bound_rows(tmp_path):
    import subprocess
    import sys

    p = tmp_path / "s.yaml"
    p.write_text(SCENARIO.replace("duration_s: 6.0", "duration_s: 4.5"))

    def mambo(*args):
        return subprocess.run(
            [sys.executable, "-m", "mambo_sim.cli", *args],
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=120,
        )

    # stderr holds the warning's lines alone: numba's cache warm (no compile notice), and -q
    # (no progress line, written every 5 s when stderr is a pipe: a loaded machine takes
    # longer than that for these 4.5 s of flight)
    simulate(small_scenario(duration=0.02, t_waypoint=0.01), compiled=True)
    r = mambo(
        "run",
        str(p),
        "--no-record",
        "-q",
        "--set",
        "reference.yaw_deg=50",
        "--set",
        "initial.yaw_deg=50",
    )
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mambo-sim: warning: s: reference.yaw_deg")
    assert "controller.yaw_map: rotate" in lines[0]
    r = mambo(
        "run",
        str(p),
        "--no-record",
        "--set",
        "reference.yaw_deg=50",
        "--set",
        "initial.yaw_deg=50",
        "--set",
        "controller.yaw_map=rotate",
    )
    assert "warning" not in r.stderr
    r = mambo(
        "compare",
        str(p),
        "--no-record",
        "--controllers",
        "bounded_ude,ude",
        "--summary-json",
        "c.json",
    )
    assert r.returncode == 0, r.stderr
    data = json.loads((tmp_path / "c.json").read_text())
    row = next(ln for ln in r.stdout.splitlines() if "actual outside the bound s" in ln)
    assert row.split()[-2:] == [f"{d['time_outside_bound_s']:.3f}" for d in data]
    row = next(ln for ln in r.stdout.splitlines() if "actual past the bound deg" in ln)
    assert row.split()[-2:] == [f"{d['max_actual_over_bound_deg']:+.2f}" for d in data]


@pytest.mark.slow
@pytest.mark.subprocess
def test_a_reference_latched_on_its_bound_reads_as_the_limit_in_run_and_inspect(tmp_path):
    """1 deg bounds and a 0.7 m step latch the integrators (k_b < 1e-8, so u_b rounds to
    u_max): ``below: 1`` fails by 0 deg, and both commands say so."""
    import subprocess
    import sys

    p = tmp_path / "latch.yaml"
    p.write_text(
        "name: latch\nduration_s: 0.6\nframe: paper\ncontrol_rate_hz: 200\n"
        "initial: {position_m: [0, 0, -0.8]}\n"
        "reference: {waypoints: [{t_s: 0.1, position_m: [-0.5, 0.5, -0.8]}]}\n"
        "controller: {bounds: {roll_deg: 1, pitch_deg: 1}}\n"
        "expect: {bounded_ude: {max_abs_roll_ref_deg: {below: 1}}}\n"
    )

    def mambo(*args):
        return subprocess.run(
            [sys.executable, "-m", "mambo_sim.cli", *args],
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=120,
        )

    r = mambo("run", str(p), "-o", "r.rrd")
    assert "FAIL bounded_ude: max_abs_roll_ref_deg below 1.0 (measured 1.0 = the limit)" in r.stdout
    r = mambo("inspect", "r.rrd")
    assert r.returncode == 0, r.stderr
    assert "FAIL: max_abs_roll_ref_deg below 1.0 (measured 1.0 = the limit)" in r.stdout
