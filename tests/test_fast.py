"""The compiled loop (mambo_sim.fast): the same bits as the Python loop, chosen automatically,
MuJoCo warnings as crashes, and a cache that never serves machine code of an edited file."""

from __future__ import annotations

import contextlib
import json
import os
import queue
import re
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from controllers.base import Command
from mambo_sim.fast import jit
from mambo_sim.fast.loop import ncon_offset
from mambo_sim.run.simulate import simulate
from mambo_sim.scenario.spec import parse_scenario
from tests.helpers import (
    CLI_WITH_FAST_PROGRESS,
    LONG,
    cpu_seconds,
    env,
    is_zombie,
    popen_with_default_sigint,
    small_scenario,
    variant,
)

SHIPPED = Path(__file__).resolve().parent.parent / "scenarios"

pytestmark = pytest.mark.skipif(
    jit.jit_unavailable() is not None, reason=f"compiled loop unavailable: {jit.jit_unavailable()}"
)


def _arrays(trace) -> dict[str, np.ndarray]:
    out = {
        f: getattr(trace, f)
        for f in ("t", "thrust_cmd_N", "thrust_N", "saturated", "qpos", "wrench_world")
    }
    for rec in ("state", "reference", "command"):
        r = getattr(trace, rec)
        out.update({f"{rec}.{k}": getattr(r, k) for k in r._fields if k != "signals"})
    out.update({f"signals.{k}": v for k, v in trace.signals.items()})
    out.update({f"d.{k}": getattr(trace.disturbance, k) for k in ("phi", "x", "z")})
    # what only some runs have: None (no such array) compares as an empty one
    w = trace.plant_wrench_world
    out["plant_wrench_world"] = np.zeros((0, 6)) if w is None else w
    m = trace.measured
    out["measured"] = np.zeros((0, 15)) if m is None else np.column_stack(m)
    u = trace.pose_updated
    out["pose_updated"] = np.zeros(0, dtype=bool) if u is None else u
    return out


def _same_arrays(fast, slow) -> dict[str, np.ndarray]:
    """Every array of two Traces the same bits (NaN where NaN); the first's arrays."""
    a, b = _arrays(fast), _arrays(slow)
    assert a.keys() == b.keys()
    for k in a:
        assert a[k].shape == b[k].shape and np.array_equal(a[k], b[k], equal_nan=True), k
    return a


CASES = {  # --set style overrides of tests/test_batch.py's small flight
    "plain": (),
    "world disturbances": (
        "disturbances=[{kind: force, vector: [0.03, 0.01, 0], shape: step, start_s: 0.3}, "
        "{kind: torque, vector: [0.00001, 0, 0.00002], shape: sine, period_s: 0.4}]",
    ),
    "body and d_eta": (
        "disturbances=[{kind: force, frame: body, vector: [0.01, 0, 0]}, "
        "{kind: accel_eta, vector: [2, -1, 0.5], shape: step, start_s: 0.2}]",
    ),
    "flip": ("controller.gains.lambda_eta1=3000", "controller.gains.k_eta1=3000"),
    "floor": ("plant.gravity_mps2=100",),
    "rotate at 60 deg": ("controller.yaw_map=rotate", "initial.yaw_deg=60", "reference.yaw_deg=60"),
    "rate_bounded_ude at 60 deg/s": (
        "controller.type=rate_bounded_ude",
        "controller.bounds.rate_dps=60",
    ),
    "rate_bounded_ude, closed-form rate, wind": (
        "controller.type=rate_bounded_ude",
        "controller.bounds.rate_dps=120",
        "controller.reference_rate=closed_form",
        "disturbances=[{kind: force, vector: [0.3, 0.1, 0], shape: step, start_s: 0.3}]",
    ),
    # plant effects (plant.aero.effects_wrench), each alone, then all with motor lag
    "gyroscopic": ("plant.gyroscopic=true",),
    "gyroscopic, motor lag": ("plant.gyroscopic=true", "plant.motor_tau_s=0.02"),
    "body drag, wind": (
        "plant.body_drag_Ns_per_m=[0.02, 0.03, 0.05]",
        "disturbances=[{kind: force, vector: [0.03, 0.01, 0], shape: step, start_s: 0.3}]",
    ),
    "rotor drag": ("plant.rotor_drag_kg_per_rad=[1.0e-6, 1.0e-6, 5.0e-7]",),
    "ground effect at 6 cm": (
        "plant.ground_effect=true",
        "initial.position_m=[0, 0, -0.06]",
        "reference.waypoints.0.position_m=[-0.1, 0.1, -0.05]",
    ),
    "ground effect clamped": (
        "plant.ground_effect=true",
        "initial.position_m=[0, 0, -0.06]",
        "plant.ground_effect_min_z_over_R=3",
    ),
    "all effects, lag, body disturbances": (
        "plant.gyroscopic=true",
        "plant.motor_tau_s=0.02",
        "plant.ground_effect=true",
        "plant.body_drag_Ns_per_m=[0.02, 0.03, 0.05]",
        "initial.position_m=[0, 0, -0.1]",
        "plant.rotor_drag_kg_per_rad=[1.0e-6, 1.0e-6, 5.0e-7]",
        "disturbances=[{kind: force, frame: body, vector: [0.01, 0, 0]}, "
        "{kind: accel_eta, vector: [2, -1, 0.5], shape: step, start_s: 0.2}]",
    ),
    # sensors (plant.sensors.sensor_reading on the pre-drawn noise)
    "sensor delay": ("sensors={delay_s: 0.005}",),
    "sensor noise, no delay": (
        "sensors={position_noise_m: 0.005, attitude_noise_deg: 0.5, rate_noise_degps: 1, seed: 3}",
    ),
    "sensors, 30 Hz pose, dropout": (
        "sensors={delay_s: 0.003, pose_rate_hz: 30, position_noise_m: 0.005, "
        "velocity_noise_mps: 0.02, attitude_noise_deg: 0.1, rate_noise_degps: 0.2, "
        "pose_dropout: 0.3}",
    ),
    "sensors, effects, lag, body disturbances": (
        "sensors={delay_s: 0.002, pose_rate_hz: 100, position_noise_m: 0.002}",
        "plant.gyroscopic=true",
        "plant.motor_tau_s=0.02",
        "plant.body_drag_Ns_per_m=[0.02, 0.03, 0.05]",
        "disturbances=[{kind: force, frame: body, vector: [0.01, 0, 0]}, "
        "{kind: accel_eta, vector: [2, -1, 0.5], shape: step, start_s: 0.2}]",
    ),
}


@pytest.mark.parametrize("case", list(CASES))
def test_compiled_loop_equals_python_loop_bit_for_bit(case):
    sc = variant(CASES[case])
    fast, slow = simulate(sc), simulate(sc, compiled=False)
    assert fast.summary.loop == "compiled" and fast.summary.loop_reason is None
    assert slow.summary.loop == "python" and slow.summary.loop_reason == "compiled=False"
    a = _same_arrays(fast.trace, slow.trace)
    assert fast.summary.crash_reason == slow.summary.crash_reason
    if case == "flip":
        assert fast.summary.crash_reason.startswith("flipped")
    if case == "floor":
        assert "floor" in fast.summary.crash_reason
    if slow.trace.plant_wrench_world is not None:  # the effects acted: a real comparison
        assert np.count_nonzero(a["plant_wrench_world"]) > len(a["t"])
    if slow.trace.measured is not None:  # the controller saw something else than the truth
        assert not np.array_equal(a["measured"], np.column_stack(slow.trace.state))


@pytest.mark.slow
def test_the_shipped_realistic_flight_is_compiled_bit_for_bit():
    """scenarios/realistic_three_waypoint.yaml: motor lag, gyroscopic torque and every sensor
    option of the Mambo's flight software at once, 25 s."""
    sc = parse_scenario(SHIPPED.joinpath("realistic_three_waypoint.yaml").read_text())
    fast, slow = simulate(sc), simulate(sc, compiled=False)
    assert fast.summary.loop == "compiled" and fast.summary.steps == 25_000
    _same_arrays(fast.trace, slow.trace)


def test_the_loop_is_chosen_automatically_and_named():
    sc = small_scenario("sensors: {delay_s: 0.005}\nplant: {ground_effect: true}")
    assert simulate(sc).summary.loop == "compiled"
    assert simulate(small_scenario(), compiled=True).summary.loop == "compiled"

    class Hover:  # a plug-in controller: only the Python loop can call it
        def __init__(self) -> None:
            self.signals: dict[str, str] = {}  # declares no signals

        def update(self, t, state, reference):
            return Command(0.73 * 9.81, 0.0, 0.0, 0.0)

    hover = small_scenario(duration=0.05, t_waypoint=0.01)
    res = simulate(hover, controller=Hover())
    assert res.summary.loop == "python" and "not the cascade" in res.summary.loop_reason
    with pytest.raises(ValueError, match=r"compiled=True.*not the cascade"):
        simulate(hover, controller=Hover(), compiled=True)


def test_progress_is_reported_by_chunks():
    calls = []
    simulate(small_scenario(), progress=lambda i, n: calls.append((i, n)))
    assert calls[-1] == (1000, 1000) and len(calls) >= 1
    assert all(0 < i <= n for i, n in calls)


def test_a_mujoco_warning_is_a_crash_not_an_exit():
    """A force past MuJoCo's limits makes it warn (bad qacc) inside the raw mj_step: the run
    ends as a crash with the warning's name, the process lives on."""
    sc = small_scenario(
        "disturbances: [{kind: force, vector: [1.0e+12, 0, 0], shape: step, start_s: 0.1}]"
    )
    res = simulate(sc, compiled=True)
    assert res.summary.crashed and "MuJoCo warning" in res.summary.crash_reason
    assert "QACC" in res.summary.crash_reason  # MuJoCo's own text (simulate.warning_crash)
    assert 100 <= res.summary.steps <= 102


_PROGRESS_LINE = re.compile(r": (\d+)/(\d+) steps")


@pytest.mark.slow
@pytest.mark.subprocess
@pytest.mark.parametrize(
    ("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)], ids=["SIGINT", "SIGTERM"]
)
@pytest.mark.usefixtures("warm_jit_cache")
def test_a_signal_stops_the_compiled_loop_within_a_fraction_of_a_second(tmp_path, sig, code):
    """Ctrl-C and SIGTERM act between the kernel's chunks (CHUNK_STEPS, tens of ms): the run
    ends at once with the signal's exit code and an interrupted partial result.

    "At once" is counted in the CPU time the process spends after the signal (its last
    chunk, the summary, the interpreter's exit), not in wall time: on a machine shared with
    other jobs the wall time of the same work has no bound."""
    (tmp_path / "long.yaml").write_text(LONG)  # 600 s of flight: several seconds compiled
    proc = popen_with_default_sigint(
        [
            sys.executable,
            "-c",
            CLI_WITH_FAST_PROGRESS,
            "run",
            "long.yaml",
            "--no-record",
            "--summary-json",
            "s.json",
        ],
        cwd=tmp_path,
        env=env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    lines: queue.Queue = queue.Queue()
    reader = threading.Thread(target=lambda: [lines.put(x) for x in proc.stderr], daemon=True)
    reader.start()
    try:
        flying = None
        deadline = time.monotonic() + 120  # a cold compile on a loaded machine included
        while flying is None and time.monotonic() < deadline and proc.poll() is None:
            with contextlib.suppress(queue.Empty):
                m = _PROGRESS_LINE.search(lines.get(timeout=0.5))
                if m and 0 < int(m[1]) < int(m[2]):
                    flying = int(m[1])
        assert flying is not None, "no progress line of a flying loop"
        cpu_at_signal = cpu_seconds(proc.pid)
        proc.send_signal(sig)
        stdout = proc.stdout.read()
        deadline = time.monotonic() + 60
        while not is_zombie(proc.pid) and time.monotonic() < deadline:  # exited, not reaped
            time.sleep(0.01)
        took = cpu_seconds(proc.pid) - cpu_at_signal
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    reader.join(timeout=5)
    err = "".join(lines.queue)
    assert proc.returncode == code, err
    assert took < 2.0, f"exited after {took:.2f} s of CPU time past the signal"
    assert "INTERRUPTED" in stdout and "Traceback" not in err, stdout + err
    s = json.loads((tmp_path / "s.json").read_text())
    assert s["loop"] == "compiled" and s["interrupted"] is True
    assert flying <= s["steps"] < 600_000  # it flew on until the signal, and stopped there


def _bits(values) -> list[int]:
    return np.array(values, dtype=float).view(np.int64).tolist()


def test_effects_and_sensor_functions_compiled_give_the_python_bits():
    """The pure functions on inputs a flight rarely reaches: negative thrusts (rotor speed
    0), rotors below the ground effect's clamp, large tilts, every noise sign."""
    from mambo_sim.plant import aero, sensors
    from mambo_sim.plant.build import build_plant

    k = jit.kernels()
    sc = variant(
        (
            "plant.gyroscopic=true",
            "plant.motor_tau_s=0.02",
            "plant.ground_effect=true",
            "plant.body_drag_Ns_per_m=[0.02, 0.03, 0.05]",
            "plant.rotor_drag_kg_per_rad=[1.0e-6, 1.0e-6, 5.0e-7]",
        )
    )
    E = aero.effects_params(build_plant(sc), sc.plant)
    rng = np.random.default_rng(18)
    for _ in range(300):
        q = rng.standard_normal(4)
        qpos = np.array([*rng.uniform(-1, 1, 2), rng.uniform(-0.02, 0.2), *(q / np.linalg.norm(q))])
        qvel = rng.uniform(-3, 3, 6)
        f = rng.uniform(-0.05, 0.5, 4).tolist()
        want = aero.effects_wrench(E, qpos.tolist(), qvel.tolist(), *f)
        assert _bits(k.effects_wrench(E, qpos, qvel, *f)) == _bits(want)
        m = tuple(rng.uniform(-1.5, 1.5, 15).tolist())
        pose = tuple(rng.standard_normal(6).tolist())
        noise = rng.standard_normal(6).tolist()
        assert _bits(k.sensor_reading(m, pose, *noise)) == _bits(
            sensors.sensor_reading(m, pose, *noise)
        )
        assert _bits(k.pose_sample(m, *noise)) == _bits(sensors.pose_sample(m, *noise))
    # and the compile cache follows the files they come from
    assert {"aero.py", "sensors.py"} <= {p.name for p in jit.source_files()}


def test_ncon_offset_is_checked():
    assert ncon_offset() > 0


_KERNEL_A = "def f(x):\n    return x + {add}\n"
_KERNEL_B = "from pkg_a import f\n\n\ndef g(x):\n    return 2 * f(x)\n"
_RUN = textwrap.dedent("""
    import sys
    from pathlib import Path
    from mambo_sim.fast import jit
    sources = {"pkg_a": ("f",), "pkg_b": ("g",)}
    root = Path(sys.argv[1])
    cache = jit.cache_dir(sources, root=root)
    ns = jit.compile_sources(sources, cache)
    jit.announce_cold_compile([ns.g])
    print(ns.g(1.0))
""")


@pytest.mark.slow
@pytest.mark.subprocess
def test_cache_follows_every_source_file(tmp_path):
    """numba's own cache would serve g's old machine code (with the old f inlined) after an
    edit of f's file; the cache keyed on every source file compiles afresh instead."""
    (tmp_path / "pkg_a.py").write_text(_KERNEL_A.format(add=1.0))
    (tmp_path / "pkg_b.py").write_text(_KERNEL_B)
    (tmp_path / "run.py").write_text(_RUN)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), os.getcwd()])}

    def run(script: Path = tmp_path / "run.py"):
        p = subprocess.run(
            [sys.executable, str(script), str(tmp_path / "cache")],
            capture_output=True,
            text=True,
            env=env,
            timeout=300,
        )
        assert p.returncode == 0, p.stderr
        return float(p.stdout.split()[-1]), jit.COMPILE_NOTICE in p.stderr

    assert run() == (4.0, True)  # cold: compiled, announced
    assert run() == (4.0, False)  # warm: loaded from the cache, silent
    (tmp_path / "pkg_a.py").write_text(_KERNEL_A.format(add=2.0))
    assert run() == (6.0, True)  # f's file changed: compiled again, the new f
    assert len(list((tmp_path / "cache").iterdir())) == 2
    assert run() == (6.0, False)
    # The same files in another folder (a fresh install of the same version): the same
    # cache directory (it is named by the files' contents), in which numba keeps each
    # source folder's index apart: nothing cached for this one, compiled and announced,
    # although the directory holds the other folder's machine code.
    other = tmp_path / "install2"
    other.mkdir()
    for name in ("pkg_a.py", "pkg_b.py", "run.py"):
        (other / name).write_bytes((tmp_path / name).read_bytes())
    env["PYTHONPATH"] = os.pathsep.join([str(other), os.getcwd()])
    assert run(other / "run.py") == (6.0, True)
    assert len(list((tmp_path / "cache").iterdir())) == 2
    assert run(other / "run.py") == (6.0, False)
