"""The public API: ``import mambo_sim`` is cheap and complete; docs/api.md runs; the PID flies."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import mambo_sim as ms

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.subprocess
def test_import_is_cheap_and_every_public_name_resolves():
    code = (
        "import sys, mambo_sim, controllers.pid; "
        "print(sorted(m for m in ('mujoco', 'numpy', 'rerun', 'yaml') if m in sys.modules))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout.strip()
    assert out == "[]"  # the facade (and the PID written on it) load nothing heavy
    for name in ms.__all__:
        assert getattr(ms, name) is not None, name
        assert getattr(ms, name).__doc__, f"{name} has no docstring"
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        _ = ms.nope


@pytest.mark.slow
def test_docs_api_example_runs():
    """Every ```python block of docs/api.md, in order, in one namespace."""
    text = (ROOT / "docs" / "api.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert len(blocks) >= 5
    ns: dict = {"__name__": "__main__"}
    exec(compile("\n".join(blocks), str(ROOT / "docs" / "api.md"), "exec"), ns)
    assert ns["mine"].controller == "__main__:LevelHover"
    assert ns["pid"].controller == "pid"


@pytest.mark.slow
def test_read_recording_gives_the_trace_back(tmp_path):
    from tests.helpers import small_scenario

    res = ms.simulate(small_scenario(duration=1.0))
    back = ms.read_recording(ms.write_recording(tmp_path / "r.rrd", [res]))
    tr = res.trace
    np.testing.assert_array_equal(back.t, np.rint(tr.t * 1e9) * 1e-9)  # stored as whole ns
    for f in ("x", "y", "z"):
        np.testing.assert_array_equal(back.state[f], getattr(tr.state, f))
        np.testing.assert_array_equal(back.reference[f], getattr(tr.reference, f))
    for f in ("phi", "theta", "psi"):  # deg in the file, rad here: rounding only
        np.testing.assert_allclose(back.state[f], getattr(tr.state, f), rtol=1e-14, atol=1e-300)
    for f in ("F", "tau_phi", "tau_theta", "tau_psi"):
        np.testing.assert_array_equal(back.command[f], getattr(tr.command, f))
    np.testing.assert_allclose(back.command["theta_r"], tr.command.theta_r, rtol=1e-14, atol=1e-300)
    assert list(back.signals) == list(tr.command.signals)
    assert back.signals.units == tr.command.signals.units
    for k in tr.command.signals:
        np.testing.assert_array_equal(back.signals[k], tr.command.signals[k])
    np.testing.assert_array_equal(back.rotor_speed_radps, tr.rotor_speed_radps)
    assert back.summary["steps"] == res.summary.steps
    with pytest.raises(ms.RecordingError, match="no run of controller 'pid'"):
        ms.read_recording(tmp_path / "r.rrd", controller="pid")


@pytest.mark.slow
def test_pid_flies_the_papers_path_within_5_cm():
    """The fourth baseline on Sec. IV-B's three waypoints: within 5 cm of each waypoint
    before the next is given; its tilt references clipped at the 12 deg bound."""
    res = ms.simulate(ms.load_scenario("three_waypoint"), controller="pid")
    s = res.summary
    assert not s.crashed
    assert max(s.waypoint_errors_m) < 0.05, s.waypoint_errors_m
    assert all(t is not None for t in s.waypoint_reach_times_s)
    # the clip: references never beyond the bound, and they do reach it on these steps
    assert s.max_abs_roll_ref_deg == pytest.approx(12.0) and s.max_abs_pitch_ref_deg <= 12.0
    clipped = res.trace.command.signals["tilt_clipped"]
    assert set(np.unique(clipped)) == {0.0, 1.0}
    assert res.trace.command.signals.units["vx_des"] == "m/s"
