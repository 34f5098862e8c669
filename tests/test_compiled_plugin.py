"""A plug-in on the compiled loop (controllers.compiled, examples/compiled_pd.py): it flies
there, and gives the very trace the Python loop gives the same controller (its ``update``
runs the same step as CPython); a step that does not fit the protocol is a ControllerError."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import mambo_sim as ms
from mambo_sim.fast import jit

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"

pytestmark = pytest.mark.skipif(
    jit.jit_unavailable() is not None, reason=f"compiled loop unavailable: {jit.jit_unavailable()}"
)


@pytest.fixture(scope="module")
def compiled_pd():
    sys.path.insert(0, str(EXAMPLES))
    try:
        import compiled_pd

        yield compiled_pd
    finally:
        sys.path.remove(str(EXAMPLES))


def arrays(trace) -> dict[str, np.ndarray]:
    out = {f"state.{k}": v for k, v in trace.state._asdict().items()}
    out.update(
        {f"command.{k}": v for k, v in trace.command._asdict().items() if isinstance(v, np.ndarray)}
    )
    out.update({f"signals.{k}": v for k, v in trace.signals.items()})
    out.update(
        thrust=trace.thrust_N,
        thrust_cmd=trace.thrust_cmd_N,
        qpos=trace.qpos,
        saturated=trace.saturated,
        wrench=trace.wrench_world,
    )
    if trace.measured is not None:
        out.update({f"measured.{k}": v for k, v in trace.measured._asdict().items()})
    return out


@pytest.mark.parametrize("name", ["three_waypoint", "realistic_three_waypoint", "wind_gusts"])
@pytest.mark.slow
@pytest.mark.filterwarnings("ignore::mambo_sim.errors.ExpectationWarning")
def test_compiled_pd_flies_compiled_with_the_python_loops_bits(compiled_pd, name):
    sc = ms.load_scenario(name, overrides=["duration_s=17"])
    fast = ms.simulate(sc, controller=compiled_pd.CompiledPD)
    slow = ms.simulate(sc, controller=compiled_pd.CompiledPD, compiled=False)
    assert (fast.summary.loop, fast.summary.loop_reason) == ("compiled", None)
    assert (slow.summary.loop, slow.summary.loop_reason) == ("python", "compiled=False")
    a, b = arrays(fast.trace), arrays(slow.trace)
    assert a.keys() == b.keys() and len(fast.trace.t) == 17000
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    assert not fast.summary.crashed
    # it flies, it does not merely agree: within 0.1 m of each waypoint before the next
    assert max(fast.summary.waypoint_errors_m[:2]) < 0.1
    # the references it gave, never past the scenario's bounds (the step's clip)
    bound = math.radians(sc.controller.bounds.roll_deg) + 1e-12
    assert np.max(np.abs(fast.trace.command.phi_r)) <= bound


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore::mambo_sim.errors.ExpectationWarning")
def test_a_step_that_breaks_the_protocol_is_a_controller_error(compiled_pd):
    class Short(compiled_pd.CompiledPD):
        def compiled_control(self):
            return ms.CompiledControl(short_step, self.params, self._C)

    class Untyped(compiled_pd.CompiledPD):
        def compiled_control(self):
            return ms.CompiledControl(untyped_step, self.params, self._C)

    sc = ms.load_scenario("three_waypoint", overrides=["duration_s=17"])
    with pytest.raises(ms.ControllerError, match=r"a command of 4 \(expected 10"):
        ms.simulate(sc, controller=Short, compiled=True)
    with pytest.raises(ms.ControllerError, match="nopython"):
        ms.simulate(sc, controller=Untyped, compiled=True)


def short_step(P, C, s, r):
    return C, (0.0, 0.0, 0.0, 0.0)


def untyped_step(P, C, s, r):
    return C, (object(),) * 10


@pytest.mark.slow
@pytest.mark.subprocess
def test_the_cli_flies_the_example_on_the_compiled_loop(tmp_path):
    out = tmp_path / "s.json"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(EXAMPLES), str(ROOT)]))
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "mambo_sim.cli",
            "run",
            "three_waypoint",
            "--controller",
            "compiled_pd:CompiledPD",
            "--set",
            "duration_s=17",
            "--no-record",
            "--summary-json",
            str(out),
        ],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(out.read_text())
    assert summary["loop"] == "compiled" and summary["controller"] == "compiled_pd:CompiledPD"
