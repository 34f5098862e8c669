"""The mambo-sim benchmark: what a step, a run, a recording and a campaign cost.

    python benchmarks/run.py [--json FILE] [--quick] [--sweep] [--update-docs]

Everything is measured in this one process (D and the sweeps in child processes) on the same
model, integrator and time step (the three-waypoint scenario: RK4, 1 ms, 25 s):

  A  bare physics: a Python loop of mj_step with constant (hover) ctrl, MuJoCo's profiling
     clock off as in every run (mambo_sim.plant.mjlib.timers_off; Aclk: with the clock the
     mujoco bindings install, their default)
  B  simulate(): the three-waypoint run with the bounded controller, no recording (the
     compiled loop, mambo_sim.fast, when numba is installed; Bpy: the Python loop; Bpd:
     the plug-in examples/compiled_pd.py, which supplies compiled stages, on the compiled loop)
  R  the same on realistic_three_waypoint.yaml's plant effects and sensors, compiled and
     Python loop in alternation (Rpy)
  C  the same plus recording.write_recording to a temporary file
  D  the whole `mambo-sim run` process, start to exit (--no-record, and with a recording)
  +  the controller update alone on recorded states, and a breakdown of a loop step
  +  mujoco.batch.Batch raw physics with a trivial vectorised controller
  V  simulate() with `vision: {}` (camera, blur and ORB front end in the loop), its
     render and front-end costs, and its ratio to B measured in alternation
  E  the Gymnasium env (mambo_sim.envs): MamboEnv.step, and 8 copies by gymnasium.make_vec
     (one compiled call a step, fast/envkernel.py) and by a SyncVectorEnv, a constant hover
     action (benchmarks/envs.py: per copy-step in CPU time, 8 and 32 copies, Async too)
  +  (--sweep) `mambo-sim sweep` campaigns of 16/64/256 variants on 1 and 2 workers

Each figure is the best of ``--repeat`` runs (other work on a 2-core machine only ever makes
a run slower).  ``--quick`` uses a 2 s flight and tiny sizes: it checks that the benchmark
works, its figures mean little.  ``--update-docs`` rewrites the generated block of
docs/performance.md.  Not a test: nothing here fails on a slow machine.
"""

from __future__ import annotations

import argparse
import contextlib
import cProfile
import io
import itertools
import json
import math
import os
import platform
import pstats
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:  # `python benchmarks/run.py` from a checkout
    sys.path.insert(0, str(ROOT))

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from controllers import POSITION_MODE_OF  # noqa: E402
from controllers.base import Bounds, Command, Reference, State  # noqa: E402
from controllers.cascade import UDE_SIGNALS, CascadeUDE, UDESignals  # noqa: E402
from mambo_sim import recording  # noqa: E402
from mambo_sim.errors import ExpectationWarning  # noqa: E402
from mambo_sim.plant.build import INTEGRATORS, build_plant  # noqa: E402
from mambo_sim.plant.frames import mujoco_from_state, state_from_mujoco  # noqa: E402
from mambo_sim.plant.mjlib import timers_off  # noqa: E402
from mambo_sim.run import simulate as sim_module  # noqa: E402
from mambo_sim.run.simulate import simulate  # noqa: E402
from mambo_sim.scenario.spec import load_scenario  # noqa: E402

SCENARIO_FILE = ROOT / "scenarios" / "three_waypoint.yaml"
REALISTIC_FILE = ROOT / "scenarios" / "realistic_three_waypoint.yaml"
DOCS = ROOT / "docs" / "performance.md"
BEGIN, END = "<!-- BEGIN benchmarks/run.py -->", "<!-- END benchmarks/run.py -->"

#: --quick: the same vehicle and controller, 2 s, one waypoint.
QUICK_SCENARIO = """\
name: three_waypoint_quick
duration_s: 2
frame: paper
physics: {timestep_s: 0.001, integrator: RK4}
initial: {position_m: [0, 0, -0.8]}
reference:
  waypoints:
    - {t_s: 1, position_m: [-0.1, -0.1, -0.8]}
controller: {type: bounded_ude, gains: {preset: calibrated}}
"""

TARGETS = {
    "B >= 80% of A (compiled loop)": ("run_over_bare", ">=", 0.8),
    "Bpd >= 70% of A (a plug-in on the compiled loop)": ("plugin_compiled_over_bare", ">=", 0.7),
    "D under 1.5 s warm (--no-record)": ("cli_wall_s", "<", 1.5),
    "1000 variants <= 120 s on 2 cores": ("sweep_1000_s", "<=", 120.0),
    "B >= 50% of A": ("run_over_bare", ">=", 0.5),
    "C within 10% of B": ("recorded_over_run", ">=", 0.9),
    "--live: B slowed by less than 20 %": ("live_over_run", "<", 1.2),
    "--serve: B slowed by less than 20 %": ("serve_over_run", "<", 1.2),
    "D under 2 s (--no-record)": ("cli_wall_s", "<", 2.0),
    "D under 2 s (with recording)": ("cli_recorded_wall_s", "<", 2.0),
    "V: 25 s flight with camera, blur and front end in the loop under 20 s": (
        "vision_flight_wall_s",
        "<",
        20.0,
    ),
    "1000 variants under 5 min (wall, as measured)": ("sweep_1000_s", "<", 300.0),
    "1000 variants under 5 min (idle machine, from CPU time)": (
        "sweep_1000_cpu_projection_s",
        "<",
        300.0,
    ),
}


class Timer:
    """Wall and CPU time of one call; the benchmark keeps the smallest of each."""

    def __init__(self) -> None:
        self.wall: list[float] = []
        self.cpu: list[float] = []

    def __call__(self, fn):
        w0, c0 = time.perf_counter(), time.process_time()
        value = fn()
        self.cpu.append(time.process_time() - c0)
        self.wall.append(time.perf_counter() - w0)
        return value

    @property
    def best_wall(self) -> float:
        return min(self.wall)

    @property
    def best_cpu(self) -> float:
        return min(self.cpu)


def compiled_pd_class():
    """``examples/compiled_pd.py``'s ``CompiledPD`` (the examples are not a package)."""
    examples = str(ROOT / "examples")
    if examples not in sys.path:
        sys.path.insert(0, examples)
    from compiled_pd import CompiledPD

    return CompiledPD


def machine() -> dict:
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        cpu = platform.processor() or "unknown"
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "mujoco": mujoco.__version__,
        "numpy": np.__version__,
        "platform": platform.platform(),
        "load_average_at_start": [round(x, 2) for x in os.getloadavg()],
    }


# --- A, B, C -------------------------------------------------------------------------------


def bench_abc(scenario, repeat: int, tmp: Path) -> tuple[dict, object]:
    """A, B and C in interleaved rounds, so that other load on the machine hits all three."""
    n = scenario.n_steps
    plant = build_plant(scenario)
    m, d = plant.model, plant.data
    step = mujoco.mj_step

    def bare_clock():  # Aclk: mj_step in a Python loop on the scenario's plant, hover thrust
        mujoco.mj_resetData(m, d)
        d.ctrl[:] = plant.hover_thrust_N
        mujoco.mj_forward(m, d)
        for _ in range(n):
            step(m, d)

    def bare():  # A: the same with MuJoCo's profiling clock off, as simulate() flies
        with timers_off():
            bare_clock()

    ta, tb, tc, tw, tp, tk = Timer(), Timer(), Timer(), Timer(), Timer(), Timer()
    tpd = Timer()  # Bpd: the plug-in examples/compiled_pd.py on the compiled loop
    pd = compiled_pd_class()
    loops: list[float] = []
    loops_py: list[float] = []
    result = None
    simulate(scenario)  # the compiled loop's machine code loaded (D times the cold start)
    pd_loop = simulate(scenario, controller=pd).summary.loop  # and the plug-in's
    for k in range(repeat):
        ta(bare)
        tk(bare_clock)
        result = tb(lambda: simulate(scenario))
        loops.append(result.summary.wall_time_s)
        loops_py.append(tp(lambda: simulate(scenario, compiled=False)).summary.wall_time_s)
        tpd(lambda: simulate(scenario, controller=pd))
        # A new file each round, as `mambo-sim run -o NEW.rrd` writes: replacing the last
        # round's file would add the file system's cost of freeing 11 MB (~10 ms here).
        path = tmp / f"bench-{k}.rrd"

        def recorded(path=path):
            r = simulate(scenario)
            tw(lambda: recording.write_recording(path, [r], overwrite=False))

        tc(recorded)
        size = path.stat().st_size
        path.unlink()
    fig = {
        "bare_steps_per_s": n / ta.best_wall,
        "bare_cpu_steps_per_s": n / ta.best_cpu,
        "bare_clock_steps_per_s": n / tk.best_wall,
        "run_wall_s": tb.best_wall,
        "run_steps_per_s": n / tb.best_wall,
        "run_cpu_steps_per_s": n / tb.best_cpu,
        "run_loop_steps_per_s": n / min(loops),
        "recorded_wall_s": tc.best_wall,
        "recorded_steps_per_s": n / tc.best_wall,
        "recorded_cpu_steps_per_s": n / tc.best_cpu,
        "record_write_s": tw.best_wall,
        "record_write_first_s": tw.wall[0],  # includes `import rerun`
        "recording_bytes": size,
    }
    fig["run_loop"] = result.summary.loop
    fig["run_python_steps_per_s"] = n / tp.best_wall
    fig["run_python_loop_steps_per_s"] = n / min(loops_py)
    fig["run_python_over_bare"] = fig["run_python_steps_per_s"] / fig["bare_steps_per_s"]
    fig["plugin_loop"] = pd_loop
    fig["plugin_compiled_over_bare"] = ta.best_wall / tpd.best_wall
    fig["plugin_compiled_over_bare_cpu"] = ta.best_cpu / tpd.best_cpu
    fig["run_over_bare"] = fig["run_steps_per_s"] / fig["bare_steps_per_s"]
    fig["recorded_over_run"] = fig["recorded_steps_per_s"] / fig["run_steps_per_s"]
    fig["run_over_bare_cpu"] = fig["run_cpu_steps_per_s"] / fig["bare_cpu_steps_per_s"]
    fig["recorded_over_run_cpu"] = fig["recorded_cpu_steps_per_s"] / fig["run_cpu_steps_per_s"]
    # What a recording adds to a run: best C less best B. It can exceed record_write_s (the
    # write's own best, timed inside C's rounds): the bests come from different rounds.
    fig["record_overhead_s"] = fig["recorded_wall_s"] - fig["run_wall_s"]
    return fig, result


def bench_realistic(scenario_path: Path, repeat: int) -> dict:
    """R: the scenario on scenarios/realistic_three_waypoint.yaml's plant and sensors (motor
    lag, gyroscopic torque, a delayed noisy state with a 30 Hz pose), the compiled loop and
    the Python loop in interleaved rounds (the same bits: tests/test_fast.py)."""
    import yaml

    shipped = yaml.safe_load(REALISTIC_FILE.read_text(encoding="utf-8"))
    sc = load_scenario(
        scenario_path, overrides=[f"{k}={json.dumps(shipped[k])}" for k in ("plant", "sensors")]
    )
    simulate(sc)  # its machine code loaded
    fast, slow = Timer(), Timer()
    res = None
    for _ in range(repeat):
        res = fast(lambda: simulate(sc))
        slow(lambda: simulate(sc, compiled=False))
    n = sc.n_steps
    return {
        "realistic_loop": res.summary.loop,
        "realistic_steps_per_s": n / fast.best_wall,
        "realistic_python_steps_per_s": n / slow.best_wall,
        "realistic_compiled_over_python": slow.best_wall / fast.best_wall,
    }


def stop_group(proc: subprocess.Popen, timeout_s: float = 20.0) -> None:
    """SIGTERM to ``proc``'s process group (it leads one: ``start_new_session``), then
    SIGKILL to whatever is left of it after ``timeout_s``; returns once the group is gone."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGTERM)
    deadline = time.monotonic() + timeout_s
    killed = False
    while True:
        proc.poll()  # reaps the leader; its children are reaped by init
        try:
            os.killpg(proc.pid, 0)
        except ProcessLookupError:
            break
        if killed and time.monotonic() > deadline + 5.0:
            break  # only zombies left, for a parent that does not reap them
        if not killed and time.monotonic() > deadline:
            os.killpg(proc.pid, signal.SIGKILL)
            killed = True
        time.sleep(0.05)
    proc.wait()


def bench_live(scenario, repeat: int, tmp: Path) -> dict:
    """B against B streamed live (recording/live.py), in interleaved rounds: to a rerun
    receiver in another process (``rerun --port P --save``, as ``--live URL``) and to a
    gRPC server plus web viewer in this process (``--serve``); each includes the stream's
    set-up and its final flush."""
    import socket

    from mambo_sim.recording.live import LiveStream

    def free_port() -> int:
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            return s.getsockname()[1]

    exe = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    port = free_port()
    # In a session of its own, stopped as a group: the venv's ``rerun`` is a Python wrapper
    # (rerun_cli) whose child is the viewer binary, and a signal to the wrapper alone left
    # that child listening, and saving, after the benchmark.
    recv = subprocess.Popen(
        [exe, "--port", str(port), "--save", str(tmp / "live.rrd")],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env={**os.environ, "RERUN_ANALYTICS": "0"},
        start_new_session=True,
    )
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:  # until it listens
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                break
        time.sleep(0.05)
    tb, tl, ts = Timer(), Timer(), Timer()
    sent = {}

    def streamed(**sink):
        live = LiveStream(scenario, scenario.controller.type, **sink)
        try:
            simulate(scenario, live=live)
        finally:
            live.close()
        sent.update(rows=live.rows_sent, sends=live.sends, send_s=live.send_time_s)

    try:
        for _ in range(repeat):
            tb(lambda: simulate(scenario))
            tl(lambda: streamed(connect=f"rerun+http://127.0.0.1:{port}/proxy"))
            ts(lambda: streamed(serve=True, grpc_port=free_port(), web_port=free_port()))
    finally:
        stop_group(recv)
    return {
        "live_run_wall_s": tb.best_wall,
        "live_wall_s": tl.best_wall,
        "serve_wall_s": ts.best_wall,
        "live_over_run": tl.best_wall / tb.best_wall,
        "serve_over_run": ts.best_wall / tb.best_wall,
        "live_over_run_cpu": tl.best_cpu / tb.best_cpu,
        "serve_over_run_cpu": ts.best_cpu / tb.best_cpu,
        "live_rows_sent": sent.get("rows"),
        "live_sends": sent.get("sends"),
        "live_send_s": sent.get("send_s"),
    }


# --- controller and loop breakdown ----------------------------------------------------------


def bench_envs(scenario, repeat: int, steps: int, copies: int = 8) -> dict:
    """E: env steps per second of the Gymnasium env on the same scenario, ``action="attitude"``
    at 200 Hz (5 physics steps an env step) with a constant hover action: the single env, and
    ``copies`` copies vectorised (copy-steps per second), interleaved rounds."""
    import gymnasium

    from mambo_sim.envs import ENV_IDS, MamboEnv
    from mambo_sim.envs.vector import MamboSyncVectorEnv, MamboVectorEnv

    kw = {"scenario": scenario, "action": "attitude"}
    single = MamboEnv(**kw)
    a = np.zeros(4)  # hover: the actions are scaled about the hover thrust
    vec = gymnasium.make_vec(ENV_IDS["waypoint"], num_envs=copies, **kw)
    sync = MamboSyncVectorEnv([lambda: MamboEnv(**kw)] * copies)
    assert isinstance(vec, MamboVectorEnv), "the benchmark scenario should batch"
    steps = min(steps, single.max_episode_steps)
    A = np.tile(a, (copies, 1))

    def run(env, action, k):
        env.reset(seed=0)
        for _ in range(k):
            env.step(action)

    ts, tv, tsy = Timer(), Timer(), Timer()
    for _ in range(repeat):
        ts(lambda: run(single, a, steps))
        tv(lambda: run(vec, A, steps))
        tsy(lambda: run(sync, A, max(steps // 4, 1)))
    k = single.physics_per_step
    fig = {
        "env_control_rate_hz": single.control_rate_hz,
        "env_physics_per_step": k,
        "env_steps": steps,
        "env_copies": copies,
        "env_steps_per_s": steps / ts.best_wall,
        "env_vec_steps_per_s": copies * steps / tv.best_wall,
        "env_sync_steps_per_s": copies * max(steps // 4, 1) / tsy.best_wall,
        "env_steps_per_cpu_s": steps / ts.best_cpu,  # a loaded machine's fairer figure
        "env_vec_steps_per_cpu_s": copies * steps / tv.best_cpu,
        "env_sync_steps_per_cpu_s": copies * max(steps // 4, 1) / tsy.best_cpu,
    }
    fig["env_physics_steps_per_s"] = fig["env_steps_per_s"] * k
    fig["env_vec_over_single"] = fig["env_vec_steps_per_s"] / fig["env_steps_per_s"]
    vec.close()
    sync.close()
    return fig


def bench_breakdown(scenario, result, repeat: int) -> dict:
    """Time the pieces of a loop step on the recorded run of B (us per step).

    Every piece gets what it gets in the loop: Python floats (``tolist``), not numpy
    scalars, which would make the float arithmetic several times slower.
    """
    tr = result.trace
    n = len(tr.t)

    def rows_of(record_type, rec):
        return [record_type(*row) for row in zip(*(a.tolist() for a in rec), strict=True)]

    states = rows_of(State, tr.state)
    refs = rows_of(Reference, tr.reference)
    c, sig = tr.command, tr.command.signals
    heads = zip(
        *(
            a.tolist()
            for a in (c.F, c.tau_phi, c.tau_theta, c.tau_psi, c.phi_r, c.theta_r, c.psi_r)
        ),
        strict=True,
    )
    commands = [
        Command(*h, UDESignals(*s))
        for h, s in zip(heads, rows_of(UDESignals, [sig[k] for k in sig]), strict=True)
    ]
    cfg = scenario.controller
    dt = scenario.physics.timestep_s * scenario.control_decimation
    plant = build_plant(scenario)

    def controller():
        ctrl = CascadeUDE(
            name=result.controller,
            position=POSITION_MODE_OF[result.controller],
            gains=cfg.gains_values(),
            bounds=Bounds(math.radians(cfg.bounds.roll_deg), math.radians(cfg.bounds.pitch_deg)),
            nominal=cfg.nominal.model(),
            dt_s=dt,
            attitude_ref_rate=cfg.reference_rate == "closed_form",
            yaw_map=cfg.yaw_map,
        )
        ctrl.reset(0.0, states[0], refs[0])
        update, t = ctrl.update, tr.t.tolist()
        t0 = time.perf_counter()
        for i in range(n):
            update(t[i], states[i], refs[i])
        return time.perf_counter() - t0

    ctrl_s = min(controller() for _ in range(repeat))

    mj = [mujoco_from_state(s) for s in states]
    mj = [(list(q), list(v)) for q, v in mj]

    def convert():
        t0 = time.perf_counter()
        for q, v in mj:
            state_from_mujoco(q, v)
        return time.perf_counter() - t0

    conv_s = min(convert() for _ in range(repeat))
    mix = plant.mixer.mix
    thrusts = [0.0] * 4

    def mixer():
        t0 = time.perf_counter()
        for c in commands:
            mix(c.F, c.tau_phi, c.tau_theta, c.tau_psi, thrusts)
        return time.perf_counter() - t0

    mix_s = min(mixer() for _ in range(repeat))
    qpos_rows = tr.qpos.tolist()
    force = plant.data.actuator_force

    def rows():  # the loop's one packed row a step
        buf = sim_module.RowBuffer(n, dict(UDE_SIGNALS))
        pack, view, width = buf.ROW.pack_into, buf.view, buf.ROW.size
        t0 = time.perf_counter()
        for i in range(n):
            F, tp, tt, ts, phi_r, theta_r, psi_r, sg = commands[i]
            pack(
                view,
                i * width,
                *states[i],
                F,
                tp,
                tt,
                ts,
                phi_r,
                theta_r,
                psi_r,
                *sg,
                *thrusts,
                *force.tolist(),
                *qpos_rows[i],
                0,
            )
        return time.perf_counter() - t0

    rows_s = min(rows() for _ in range(repeat))
    return {
        "controller_us_per_step": 1e6 * ctrl_s / n,
        "state_conversion_us_per_step": 1e6 * conv_s / n,
        "mixer_us_per_step": 1e6 * mix_s / n,
        "row_writes_us_per_step": 1e6 * rows_s / n,
        "flight_mj_step_us": bench_flight_step(scenario, repeat),
        "free_controller_run_steps_per_s": bench_free_controller(
            scenario, commands[:: scenario.control_decimation], repeat
        ),
    }


class _Replay:
    """A controller that costs nothing: it hands back the recorded commands of B in order."""

    name = "replay"
    signals = UDE_SIGNALS  # the recorded commands carry the cascade's signals

    def __init__(self, commands: list) -> None:
        self._next = iter(commands).__next__

    def reset(self, t, state, reference) -> None:
        pass

    def update(self, t, state, reference):
        return self._next()


def bench_free_controller(scenario, commands: list, repeat: int) -> float:
    """B with the controller replaced by a replay of its commands: the loop's own floor.

    The replay flies the same trajectory bit for bit (same commands, same physics), so what
    is left is mj_step in flight plus the loop's bookkeeping and simulate()'s set-up.
    """
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        simulate(scenario, controller=_Replay(commands))
        best = min(best, time.perf_counter() - t0)
    return scenario.n_steps / best


def bench_flight_step(scenario, repeat: int) -> float:
    """mj_step as the loop meets it: timed inside simulate(), less the timer's own cost.

    A steps a vehicle that hovers at rest; in flight the same step costs more.
    """
    real = mujoco.mj_step
    clock = time.perf_counter
    spent = [0.0]

    def timed(m, d):
        t0 = clock()
        real(m, d)
        spent[0] += clock() - t0

    n = scenario.n_steps
    t0 = clock()
    for _ in range(n):
        clock()
        clock()
    pair = (clock() - t0) / n
    best = math.inf
    for _ in range(repeat):
        spent[0] = 0.0
        mujoco.mj_step = timed
        try:
            simulate(scenario, compiled=False)  # the Python loop: its mj_step calls are seen
        finally:
            mujoco.mj_step = real
        best = min(best, spent[0] / n - pair)
    return 1e6 * best


def profile_run(scenario, top: int = 12) -> list[dict]:
    """cProfile of one simulate(): the functions with the most own time."""
    prof = cProfile.Profile()
    prof.enable()
    simulate(scenario)
    prof.disable()
    st = pstats.Stats(prof, stream=io.StringIO())
    rows = []
    for (file, line, fn), (_cc, nc, tt, ct, _) in st.stats.items():  # type: ignore[attr-defined]
        rows.append(
            {
                "function": f"{Path(file).name}:{line}({fn})",
                "calls": nc,
                "tottime_s": tt,
                "cumtime_s": ct,
            }
        )
    rows.sort(key=lambda r: -r["tottime_s"])
    return rows[:top]


# --- D ---------------------------------------------------------------------------------------


def bench_vision(scenario_path: Path, repeat: int) -> dict:
    """V: the scenario with ``vision: {}``; B again in alternation for the ratio."""
    from mambo_sim.vision.frontend import FrontEnd  # OpenCV only for this figure
    from mambo_sim.vision.render import BlurCamera

    plain = load_scenario(scenario_path)
    vis = load_scenario(scenario_path, overrides=["vision={}"])
    walls, plain_walls, res = [], [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        res = simulate(vis)
        walls.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        simulate(plain)
        plain_walls.append(time.perf_counter() - t0)
    v = res.vision
    fe = FrontEnd(vis.vision)
    t0 = time.perf_counter()
    for img in v.images:
        fe.track(img)
    front_ms = (time.perf_counter() - t0) / max(len(v.images), 1) * 1e3
    cam = BlurCamera(build_plant(vis).model, vis.vision, dt=vis.physics.timestep_s, seed=0)
    try:
        for q in res.trace.qpos[:20].tolist():
            cam.push(q)
        t0 = time.perf_counter()
        for _ in range(50):
            cam.frame(1)
        render_ms = (time.perf_counter() - t0) / 50 * 1e3
    finally:
        cam.close()
    return {
        "vision_flight_wall_s": min(walls),
        "vision_plain_wall_s": min(plain_walls),
        "vision_over_plain": min(walls) / min(plain_walls),
        "vision_frames": len(v.t),
        "vision_mean_subframes": float(np.mean(v.subframes)),
        "vision_render_ms_per_subframe": render_ms,
        "vision_frontend_ms_per_frame": front_ms,
    }


def cli_command() -> list[str]:
    exe = shutil.which("mambo-sim", path=str(Path(sys.executable).parent))
    return [exe] if exe else [sys.executable, "-m", "mambo_sim.cli"]


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    return env


def _child(cmd: list[str], cwd: Path, extra_env: dict | None = None) -> tuple[float, float]:
    """Wall time and CPU time (user + system) of one child process."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(
        cmd,
        check=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        cwd=cwd,
        env={**_env(), **(extra_env or {})},
    )
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)


def bench_cli(scenario_path: Path, repeat: int, tmp: Path) -> dict:
    run = [*cli_command(), "run", str(scenario_path)]
    cases = {
        "cli": [*run, "--no-record"],
        "cli_recorded": [*run, "-o", str(tmp / "cli.rrd"), "--overwrite"],
        "python_startup": [sys.executable, "-c", "pass"],
        "import_sim": [sys.executable, "-c", "import mambo_sim.cli, mambo_sim.run.simulate"],
        "import_sim_recording": [
            sys.executable,
            "-c",
            "import mambo_sim.cli, mambo_sim.run.simulate, mambo_sim.recording, rerun",
        ],
    }
    walls: dict[str, list[float]] = {k: [] for k in cases}
    cpus: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(repeat):  # interleaved, like A, B, C
        for k, cmd in cases.items():
            w, c = _child(cmd, tmp)
            walls[k].append(w)
            cpus[k].append(c)
    out = {}
    for k in cases:
        out[f"{k}_wall_s" if k.startswith("cli") else f"{k}_s"] = min(walls[k])
        out[f"{k}_cpu_s"] = min(cpus[k])
    # Cold: an empty compile cache (first run after an install or an edit), once.
    cold_env = {"MAMBO_SIM_CACHE_DIR": str(tmp / "cold-cache")}
    out["cli_cold_wall_s"], out["cli_cold_cpu_s"] = _child(cases["cli"], tmp, cold_env)
    return out


# --- mujoco.batch ----------------------------------------------------------------------------


def bench_batch(scenario, sizes, threads, steps: int) -> list[dict]:
    """Raw Batch physics of the Mambo plant, hover thrust plus an altitude PD on (nsim,) arrays."""
    from mujoco.batch import Batch

    out = []
    plant = build_plant(scenario)
    hover = plant.hover_thrust_N
    for integrator in ("RK4", "implicitfast"):
        m = plant.model  # Batch simulates copies of it
        m.opt.integrator = INTEGRATORS[integrator]
        for nsim in sizes:
            for nthread in threads:
                b = Batch(m, nsim, nthread=nthread)
                qpos, qvel, ctrl = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl")
                qpos[:, 2] = 0.8 + 0.01 * np.linspace(-1, 1, nsim)  # every variant differs
                b.forward()
                with timers_off():  # as the batch path flies
                    t0 = time.perf_counter()
                    for _ in range(steps):
                        f = hover * (1.0 + 2.0 * (0.8 - qpos[:, 2]) - 0.5 * qvel[:, 2])
                        ctrl[:] = f[:, None]
                        b.step()
                    wall = time.perf_counter() - t0
                out.append(
                    {
                        "integrator": integrator,
                        "nsim": nsim,
                        "nthread": nthread,
                        "sim_steps_per_s": nsim * steps / wall,
                    }
                )
    return out


def bench_batch_cascade(scenario, sizes, threads, steps: int) -> list[dict]:
    """Batch (RK4) with a vectorised stand-in of the cascade, flying to a waypoint.

    Position PD with a tanh bound of 12 deg on the attitude references, attitude PD, the
    mixer's inverse and clipping, a crash flag and one streaming metric: about 45 numpy
    operations on (nsim,) arrays a step.  Not the paper's controller (no UDE filters): a
    lower bound of what a vectorised port would cost.
    """
    from mujoco.batch import Batch

    plant = build_plant(scenario)
    m = plant.model
    m.opt.integrator = INTEGRATORS["RK4"]
    inv_t = plant.mixer.inverse_matrix.T
    lo, hi = np.array(plant.mixer.thrust_min_N), np.array(plant.mixer.thrust_max_N)
    mass, g = plant.mass_kg, plant.gravity_mps2
    Ix, Iy, Iz = plant.inertia_kgm2
    bound = math.radians(12.0)
    out = []
    for nthread, nsim in itertools.product(threads, sizes):
        b = Batch(m, nsim, nthread=nthread)
        qpos, qvel, ctrl = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl")
        qpos[:, 2] = 0.8
        b.forward()
        rng = np.random.default_rng(0)
        ref = np.tile([-0.1, 0.1, 0.8], (nsim, 1)) + 0.01 * rng.normal(size=(nsim, 3))
        mx_phi = np.zeros(nsim)
        crashed = np.zeros(nsim, bool)
        t_ctrl = 0.0
        with timers_off():  # as the batch path flies
            t0 = time.perf_counter()
            for _ in range(steps):
                c0 = time.perf_counter()
                w, x, y, z = qpos[:, 3], qpos[:, 4], qpos[:, 5], qpos[:, 6]
                phi = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
                theta = np.arcsin(np.clip(2 * (w * y - z * x), -1, 1))
                psi = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
                p, q, r = qvel[:, 3], qvel[:, 4], qvel[:, 5]
                a = 2.0 * (ref - qpos[:, :3]) - 2.5 * qvel[:, :3]
                a[:, 2] = 4.0 * (ref[:, 2] - qpos[:, 2]) - 4.0 * qvel[:, 2]
                theta_r = bound * np.tanh(a[:, 0] / g / bound)
                phi_r = -bound * np.tanh(a[:, 1] / g / bound)
                cc = np.cos(phi) * np.cos(theta)
                F = mass * (g + a[:, 2]) / cc
                tx = Ix * (400 * (phi_r - phi) - 40 * p)
                ty = Iy * (400 * (theta_r - theta) - 40 * q)
                tz = Iz * (100 * (0 - psi) - 20 * r)
                wrench = np.stack([F, tx, -ty, -tz], 1)
                ctrl[:] = np.clip(wrench @ inv_t, lo, hi)
                crashed |= ~np.isfinite(F) | (cc < 0)
                np.maximum(mx_phi, np.abs(phi_r), out=mx_phi)
                t_ctrl += time.perf_counter() - c0
                b.step()
            wall = time.perf_counter() - t0
        err = np.linalg.norm(qpos[:, :3] - ref, axis=1)
        out.append(
            {
                "nsim": nsim,
                "nthread": nthread,
                "sim_steps_per_s": nsim * steps / wall,
                "controller_us_per_batch_step": 1e6 * t_ctrl / steps,
                "final_error_m_mean": float(err.mean()),
                "crashed": int(crashed.sum()),
            }
        )
    return out


# --- sweeps ----------------------------------------------------------------------------------


def bench_sweeps(
    scenario_path: Path,
    sizes,
    workers,
    tmp: Path,
    steps_per_run: int,
    executors=("process", "batch"),
) -> list[dict]:
    """`mambo-sim sweep` start to exit, payload ~ uniform(0, 10 g), for each executor."""
    out = []
    for ex, w, n in itertools.product(executors, workers, sizes):
        d = tmp / f"sweep-{ex}-{w}-{n}"
        t0 = time.perf_counter()
        proc = subprocess.run(
            [
                *cli_command(),
                "sweep",
                str(scenario_path),
                "--random",
                "plant.payload_kg=uniform(0,0.01)",
                "--n",
                str(n),
                "--workers",
                str(w),
                "--executor",
                ex,
                "-o",
                str(d),
                "--overwrite",
            ],
            stdout=subprocess.DEVNULL,
            cwd=tmp,
            env=_env(),
        )
        wall = time.perf_counter() - t0
        if proc.returncode not in (0, 1):  # 1: an expectation failed in some run
            raise RuntimeError(f"sweep exited with {proc.returncode}")
        summary = json.loads((d / "summary.json").read_text())
        out.append(
            {
                "executor": ex,
                "variants": n,
                "workers": w,
                "wall_s": wall,
                "run_wall_s": summary["run_wall_time_s"],
                "fixed_s": max(wall - summary["run_wall_time_s"], 0.0),
                "run_cpu_s_mean": summary["run_cpu_s_mean"],
                "run_wall_s_mean": summary["run_wall_s_mean"],
                "runs_per_s": n / wall,
                "sim_steps_per_s": n * steps_per_run / wall,
                "recordings": sum(1 for _ in d.glob("run-*.rrd")),
            }
        )
        shutil.rmtree(d)
    return out


def extrapolate_1000(sweeps: list[dict]) -> dict | None:
    """1000 variants on the most workers with the fastest executor: measured, or scaled.

    ``sweep_1000_s`` scales the largest campaign's wall time (start-up included, so a little
    pessimistic for the process pool; for Batch, whose fixed cost per chunk is larger, about
    right); ``cpu_projection_s`` is what an otherwise idle machine would take with the
    process pool: the campaign's fixed cost plus 1000 runs' CPU time over the workers.
    """
    if not sweeps:
        return None
    w = max(s["workers"] for s in sweeps)
    top = max(s["variants"] for s in sweeps if s["workers"] == w)
    big = min(
        (s for s in sweeps if s["workers"] == w and s["variants"] == top), key=lambda s: s["wall_s"]
    )
    return {
        "workers": w,
        "executor": big["executor"],
        "from_variants": big["variants"],
        "measured": big["variants"] == 1000,
        "sweep_1000_s": big["wall_s"] * 1000 / big["variants"],
        "cpu_projection_s": big["fixed_s"] + 1000 * big["run_cpu_s_mean"] / w,
        "run_cpu_s_mean": big["run_cpu_s_mean"],
        "run_wall_s_mean": big["run_wall_s_mean"],
        "fixed_s": big["fixed_s"],
    }


# --- report ----------------------------------------------------------------------------------


def check_targets(fig: dict) -> dict:
    out = {}
    for name, (key, rel, limit) in TARGETS.items():
        v = fig.get(key)
        if v is None:
            continue
        ok = v >= limit if rel == ">=" else (v <= limit if rel == "<=" else v < limit)
        out[name] = {"figure": key, "value": v, "limit": limit, "met": bool(ok)}
    return out


def markdown(fig: dict) -> str:
    m = fig["machine"]
    L = [
        f"Measured {fig['date']} by `python benchmarks/run.py{' --quick' if fig['quick'] else ''}"
        f"{' --sweep' if fig.get('sweeps') else ''}` (best of {fig['repeat']}).",
        "",
        f"Machine: {m['cpu']}, {m['cores']} cores; Python {m['python']}, MuJoCo {m['mujoco']}, "
        f"numpy {m['numpy']}; load average at start {m['load_average_at_start']}.",
        "",
        f"Scenario `{fig['scenario']}` ({fig['scenario_source']}): {fig['steps']} steps "
        f"({fig['steps'] / 1000:g} s at 1 ms), RK4, `{fig['controller']}`.",
        "",
        "| | figure | wall (best) | CPU (best) |",
        "|---|---|---|---|",
        f"| A | bare physics, mj_step loop (MuJoCo's profiling clock off, as runs fly) | "
        f"{fig['bare_steps_per_s']:,.0f} steps/s | {fig['bare_cpu_steps_per_s']:,.0f} steps/s |",
        *(
            [
                f"| Aclk | the same with the clock the mujoco bindings install (their default) | "
                f"{fig['bare_clock_steps_per_s']:,.0f} steps/s | |"
            ]
            if "bare_clock_steps_per_s" in fig
            else []
        ),
        f"| B | simulate(), no recording ({fig['run_loop']} loop) | "
        f"{fig['run_steps_per_s']:,.0f} steps/s "
        f"({fig['run_wall_s']:.3f} s) | {fig['run_cpu_steps_per_s']:,.0f} steps/s |",
        f"| Bpy | simulate(compiled=False): the Python loop | "
        f"{fig['run_python_steps_per_s']:,.0f} steps/s | |",
        f"| | B's step loop alone (summary wall time) | {fig['run_loop_steps_per_s']:,.0f} "
        "steps/s | |",
        f"| R | simulate() with the realistic plant and sensors (motor lag, gyroscopic, delayed "
        f"noisy state, 30 Hz pose; {fig['realistic_loop']} loop) | "
        f"{fig['realistic_steps_per_s']:,.0f} steps/s | |",
        f"| Rpy | the same, compiled=False: the Python loop | "
        f"{fig['realistic_python_steps_per_s']:,.0f} steps/s | |",
        f"| | Rpy time / R time (same rounds) | {fig['realistic_compiled_over_python']:.2f} | |",
        f"| C | simulate() + write_recording | {fig['recorded_steps_per_s']:,.0f} steps/s "
        f"({fig['recorded_wall_s']:.3f} s) | {fig['recorded_cpu_steps_per_s']:,.0f} steps/s |",
        f"| | C's write_recording alone ({fig['recording_bytes'] / 1e6:.1f} MB) | "
        f"{fig['record_write_s']:.3f} s (first, with `import rerun`: "
        f"{fig['record_write_first_s']:.3f} s) | |",
        f"| | C - B: what the recording adds to a run | {fig['record_overhead_s']:.3f} s | |",
        *(
            [
                f"| L | simulate() streamed live (`--live URL`: to a rerun receiver process; "
                f"{fig['live_rows_sent']} rows in {fig['live_sends']} sends) | "
                f"{fig['live_wall_s']:.3f} s, {fig['live_over_run']:.2f} x B "
                f"({fig['live_run_wall_s']:.3f} s in the same rounds) | "
                f"{fig['live_over_run_cpu']:.2f} x B |",
                f"| L | simulate() served (`--serve`: gRPC server and web viewer in the process) | "
                f"{fig['serve_wall_s']:.3f} s, {fig['serve_over_run']:.2f} x B | "
                f"{fig['serve_over_run_cpu']:.2f} x B |",
            ]
            if "live_wall_s" in fig
            else []
        ),
        f"| D | `mambo-sim run --no-record`, start to exit | {fig['cli_wall_s']:.2f} s | "
        f"{fig['cli_cpu_s']:.2f} s |",
        f"| D cold | the same, compile cache empty (first run after an install or edit) | "
        f"{fig['cli_cold_wall_s']:.2f} s | {fig['cli_cold_cpu_s']:.2f} s |",
        f"| D | `mambo-sim run -o FILE`, start to exit | {fig['cli_recorded_wall_s']:.2f} s | "
        f"{fig['cli_recorded_cpu_s']:.2f} s |",
        f"| | `python -c pass` | {fig['python_startup_s']:.2f} s | "
        f"{fig['python_startup_cpu_s']:.2f} s |",
        f"| | `import mambo_sim.cli, mambo_sim.run.simulate` | {fig['import_sim_s']:.2f} s | "
        f"{fig['import_sim_cpu_s']:.2f} s |",
        f"| | ... + `mambo_sim.recording, rerun` | {fig['import_sim_recording_s']:.2f} s | "
        f"{fig['import_sim_recording_cpu_s']:.2f} s |",
        f"| | B / A | {fig['run_over_bare']:.2f} | {fig['run_over_bare_cpu']:.2f} |",
        f"| | Bpy / A (the Python loop) | {fig['run_python_over_bare']:.2f} | |",
        f"| | Bpd / A (`examples/compiled_pd.py`, a plug-in, {fig['plugin_loop']} loop) | "
        f"{fig['plugin_compiled_over_bare']:.2f} | {fig['plugin_compiled_over_bare_cpu']:.2f} |",
        f"| | C / B | {fig['recorded_over_run']:.2f} | {fig['recorded_over_run_cpu']:.2f} |",
        f"| B0 | simulate() with a free controller (B's commands replayed; Python loop) | "
        f"{fig['free_controller_run_steps_per_s']:,.0f} steps/s | |",
        f"| | B0 / A: the most Bpy / A can be with the Python loop | "
        f"{fig['free_controller_run_steps_per_s'] / fig['bare_steps_per_s']:.2f} | |",
        f"| E | `MamboEnv.step` (attitude action, {fig['env_control_rate_hz']:g} Hz: "
        f"{fig['env_physics_per_step']} physics steps) | {fig['env_steps_per_s']:,.0f} env "
        f"steps/s ({fig['env_physics_steps_per_s']:,.0f} physics steps/s) | "
        f"{fig['env_steps_per_cpu_s']:,.0f} env steps/s |",
        f"| E | {fig['env_copies']} copies, `gymnasium.make_vec` (one compiled call a step) | "
        f"{fig['env_vec_steps_per_s']:,.0f} env steps/s (x{fig['env_vec_over_single']:.2f} "
        f"the single env) | {fig['env_vec_steps_per_cpu_s']:,.0f} env steps/s "
        f"(x{fig['env_vec_steps_per_cpu_s'] / fig['env_steps_per_cpu_s']:.2f}) |",
        f"| E | {fig['env_copies']} copies, SyncVectorEnv of MamboEnv | "
        f"{fig['env_sync_steps_per_s']:,.0f} env steps/s | "
        f"{fig['env_sync_steps_per_cpu_s']:,.0f} env steps/s |",
        "",
        "One step of the Python loop, us (`mambo_sim.run.simulate._loop`):",
        "",
        "| piece | us/step |",
        "|---|---|",
        f"| mj_step at rest (1e6 / A) | {1e6 / fig['bare_steps_per_s']:.1f} |",
        f"| mj_step in flight (timed inside B's loop) | {fig['flight_mj_step_us']:.1f} |",
        f"| controller update (`controller_us_per_step`) | {fig['controller_us_per_step']:.1f} |",
        f"| state conversion (state_from_mujoco) | {fig['state_conversion_us_per_step']:.1f} |",
        f"| mixer | {fig['mixer_us_per_step']:.1f} |",
        f"| row write (one packed row) | {fig['row_writes_us_per_step']:.1f} |",
        f"| rest of the loop (crash check, tolist, ctrl write; by difference) | "
        f"{fig['loop_other_us_per_step']:.1f} |",
        f"| whole loop step (1e6 / Bpy's loop rate) | "
        f"{1e6 / fig['run_python_loop_steps_per_s']:.1f} |",
        "",
        *(
            [
                "**The pieces add up to more than the whole loop step: they were timed while the "
                "machine was busier than during B. Run the benchmark again.**",
                "",
            ]
            if fig["loop_other_us_per_step"] < 0
            else []
        ),
        f"The controller update costs {fig['controller_over_flight_step']:.2f} of a physics "
        "step in flight (`controller_over_flight_step`): the issue's gloss on B >= 50 % of A, "
        '"the controller stack costs no more than the physics", read on the controller alone.',
        "",
        f"V: `vision: {{}}` (160 x 120 at 30 Hz, 20 ms exposure, ORB front end in the loop): "
        f"{fig['vision_flight_wall_s']:.2f} s wall for the flight ({fig['vision_frames']} "
        f"frames, {fig['vision_mean_subframes']:.2f} blur sub-frames a frame on average; "
        f"{fig['vision_over_plain']:.1f} x B's {fig['vision_plain_wall_s']:.2f} s, measured in "
        f"alternation); one sub-frame renders in {fig['vision_render_ms_per_subframe']:.2f} ms, "
        f"the front end takes {fig['vision_frontend_ms_per_frame']:.2f} ms a frame.",
        "",
        "Targets" + (" (--quick: a 2 s flight, not the targets' 25 s):" if fig["quick"] else ":"),
        "",
    ]
    for name, t in fig["targets"].items():
        L.append(
            f"- {name}: {t['value']:.3g} (limit {t['limit']:g}) "
            f"**{'met' if t['met'] else 'MISSED'}**"
        )
    L += [
        "",
        "Top of cProfile for one simulate() (own time; profiling slows it ~2x):",
        "",
        "| function | calls | own s | cum s |",
        "|---|---|---|---|",
    ]
    for p in fig["profile_top"]:
        L.append(
            f"| `{p['function']}` | {p['calls']} | {p['tottime_s']:.3f} | {p['cumtime_s']:.3f} |"
        )
    L += [
        "",
        f"`mujoco.batch.Batch`, raw physics, hover thrust + a vectorised altitude PD, "
        f"{fig['batch_steps']} steps:",
        "",
        "| integrator | nsim | threads | sim-steps/s |",
        "|---|---|---|---|",
    ]
    for b in fig["batch"]:
        L.append(
            f"| {b['integrator']} | {b['nsim']} | {b['nthread']} | {b['sim_steps_per_s']:,.0f} |"
        )
    L += [
        "",
        "`mujoco.batch.Batch` (RK4) with a vectorised stand-in of the cascade (position PD, "
        "tanh bound, attitude PD, mixer, clip, crash flag; about 45 numpy operations a step), "
        f"{fig['batch_cascade_steps']} steps:",
        "",
        "| nsim | threads | sim-steps/s | controller us per batch step | 1000 x 25 s flights |",
        "|---|---|---|---|---|",
    ]
    for b in fig["batch_cascade"]:
        L.append(
            f"| {b['nsim']} | {b['nthread']} | {b['sim_steps_per_s']:,.0f} | "
            f"{b['controller_us_per_batch_step']:.0f} | "
            f"{1000 * 25000 / b['sim_steps_per_s']:.0f} s |"
        )
    if fig.get("sweeps"):
        L += [
            "",
            "`mambo-sim sweep` of the scenario, start to exit (payload uniform(0, 10 g)); "
            "per run: its wall and CPU time in its worker (for `batch`, a chunk's time shared "
            "out over its variants):",
            "",
            "| executor | variants | workers | wall s | runs/s | sim-steps/s | run wall s | "
            "run CPU s |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for s in fig["sweeps"]:
            L.append(
                f"| {s.get('executor', 'process')} | {s['variants']} | {s['workers']} | "
                f"{s['wall_s']:.1f} | {s['runs_per_s']:.2f} | {s['sim_steps_per_s']:,.0f} | "
                f"{s['run_wall_s_mean']:.3f} | {s['run_cpu_s_mean']:.3f} |"
            )
        e = fig.get("sweep_1000")
        if e:
            how = "measured" if e["measured"] else f"scaled from {e['from_variants']} variants"
            L += [
                "",
                f"1000 variants on {e['workers']} workers, `--executor {e['executor']}`: "
                f"{e['sweep_1000_s']:.0f} s ({how}); the physics limit of "
                f"{e['workers']} cores (1000 x {fig['steps']} steps at {e['workers']} x A) is "
                f"{fig['sweep_1000_physics_limit_s']:.0f} s, so the campaign runs at "
                f"{fig['sweep_1000_fraction_of_limit']:.2f} of it.",
            ]
    return "\n".join(L)


def update_docs(text: str, path: Path = DOCS) -> None:
    block = f"{BEGIN}\n{text}\n{END}"
    old = path.read_text(encoding="utf-8") if path.exists() else "# Performance\n"
    if BEGIN in old and END in old:
        head, rest = old.split(BEGIN, 1)
        new = head + block + rest.split(END, 1)[1]
    else:
        new = old.rstrip("\n") + "\n\n" + block + "\n"
    path.write_text(new, encoding="utf-8")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", metavar="FILE", help="write every figure as JSON")
    ap.add_argument("--quick", action="store_true", help="2 s flight, tiny sizes: checks it runs")
    ap.add_argument("--repeat", type=int, default=None, help="best of N (default 3; quick 1)")
    ap.add_argument(
        "--sweep",
        action="store_true",
        help="also time sweep campaigns (16/64/256 variants, 1 and 2 workers)",
    )
    ap.add_argument("--sweep-sizes", default=None, help="comma-separated variant counts")
    ap.add_argument("--sweep-workers", default="1,2", help="comma-separated worker counts")
    ap.add_argument(
        "--sweep-executors",
        default="process,batch",
        help="comma-separated executors (process, batch)",
    )
    ap.add_argument(
        "--update-docs",
        action="store_true",
        help=f"rewrite the generated block of {DOCS.relative_to(ROOT)}",
    )
    args = ap.parse_args(argv)
    repeat = args.repeat or (1 if args.quick else 3)
    # The plug-in and replay controllers timed here have no expect block of their own:
    # the warning that says so is true and irrelevant to a timing, every round.
    warnings.filterwarnings("ignore", category=ExpectationWarning)

    with tempfile.TemporaryDirectory(prefix="mambo-bench-") as tmpdir:
        tmp = Path(tmpdir)
        if args.quick:
            scenario_path, source = tmp / "quick.yaml", "inline 2 s quick scenario"
            scenario_path.write_text(QUICK_SCENARIO, encoding="utf-8")
        else:
            scenario_path, source = SCENARIO_FILE, str(SCENARIO_FILE.relative_to(ROOT))
        scenario = load_scenario(scenario_path)
        n = scenario.n_steps
        fig: dict = {
            "machine": machine(),
            "date": time.strftime("%Y-%m-%d"),
            "quick": args.quick,
            "repeat": repeat,
            "scenario": scenario.name,
            "scenario_source": source,
            "steps": n,
            "controller": scenario.controller.type,
        }

        def say(msg):
            print(f"[bench] {msg}", file=sys.stderr, flush=True)

        say("A, B, C: bare physics, simulate(), simulate() + write_recording")
        abc, result = bench_abc(scenario, repeat, tmp)
        fig.update(abc)
        say("R: plant effects and sensors, compiled and Python loop")
        fig.update(bench_realistic(scenario_path, repeat))
        say("--live / --serve: B streamed to a viewer")
        fig.update(bench_live(scenario, repeat, tmp))
        say("D: mambo-sim run, start to exit")
        fig.update(bench_cli(scenario_path, repeat, tmp))
        say("controller and loop breakdown")
        fig.update(bench_breakdown(scenario, result, repeat))
        parts = (
            fig["flight_mj_step_us"]
            + fig["controller_us_per_step"]
            + fig["state_conversion_us_per_step"]
            + fig["mixer_us_per_step"]
            + fig["row_writes_us_per_step"]
        )
        fig["loop_other_us_per_step"] = 1e6 / fig["run_python_loop_steps_per_s"] - parts
        # The gloss on "B >= 50% of A": the controller stack costs no more than the
        # physics. This figure is that reading; the printed target stays B / A.
        fig["controller_over_flight_step"] = (
            fig["controller_us_per_step"] / fig["flight_mj_step_us"]
        )
        fig["profile_top"] = profile_run(scenario)
        say("E: the Gymnasium env, single and 8 copies")
        fig.update(bench_envs(scenario, repeat, 200 if args.quick else 2000))
        say("mujoco.batch.Batch raw physics")
        fig["batch_steps"] = 200 if args.quick else 2000
        fig["batch"] = bench_batch(
            scenario, (8,) if args.quick else (64, 256), (1, 2), fig["batch_steps"]
        )
        fig["batch_cascade_steps"] = 200 if args.quick else 3000
        fig["batch_cascade"] = bench_batch_cascade(
            scenario, (8,) if args.quick else (64, 256, 1000), (1, 2), fig["batch_cascade_steps"]
        )
        say("V: vision in the loop")
        fig.update(bench_vision(scenario_path, repeat))
        if args.sweep:
            sizes = [
                int(x)
                for x in (args.sweep_sizes or ("4" if args.quick else "16,64,256")).split(",")
            ]
            workers = [int(x) for x in args.sweep_workers.split(",")]
            say(f"sweeps {sizes} x workers {workers}")
            fig["sweeps"] = bench_sweeps(
                scenario_path, sizes, workers, tmp, n, tuple(args.sweep_executors.split(","))
            )
            fig["sweep_1000"] = extrapolate_1000(fig["sweeps"])
            if fig["sweep_1000"] is not None:
                fig["sweep_1000_s"] = fig["sweep_1000"]["sweep_1000_s"]
                fig["sweep_1000_cpu_projection_s"] = fig["sweep_1000"]["cpu_projection_s"]
                w = fig["sweep_1000"]["workers"]
                limit = 1000 * n / (w * fig["bare_steps_per_s"])
                fig["sweep_1000_physics_limit_s"] = limit
                fig["sweep_1000_fraction_of_limit"] = limit / fig["sweep_1000_s"]
        fig["targets"] = check_targets(fig)

    text = markdown(fig)
    print(text)
    if args.json:
        Path(args.json).write_text(json.dumps(fig, indent=2) + "\n", encoding="utf-8")
    if args.update_docs:
        update_docs(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
