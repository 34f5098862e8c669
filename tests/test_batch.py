"""The Batch path: its loop over variants against CascadeUDE, simulate_batch against
simulate(), the batch executor against the process pool, and the fallbacks."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from controllers import (
    POSITION_MODE_OF,
    PRESETS,
    Bounds,
    NominalModel,
    Reference,
    State,
    make_controller,
)
from controllers.cascade import STATE_FIELDS, remainder_2pi
from mambo_sim.campaigns import batch as batch_mod
from mambo_sim.campaigns.batch import simulate_batch, summarize_batch
from mambo_sim.campaigns.batch_executor import BatchExecutor, run_batch_jobs, split_jobs
from mambo_sim.campaigns.sweep import (
    EXECUTORS,
    Job,
    ProcessExecutor,
    SerialExecutor,
    SweepSpec,
    make_executor,
    plan_sweep,
    prepare_output,
    run_sweep,
)
from mambo_sim.plant.frames import state_from_mujoco, states_from_mujoco
from mambo_sim.run.eligibility import batch_ineligibility
from mambo_sim.run.simulate import simulate
from mambo_sim.scenario.spec import parse_scenario
from tests.helpers import (
    assert_same_summary,
    close,
    small_scenario,
    summary_metrics,
    variant,
)

CAL = PRESETS["calibrated"]
NSIM = 5
DT = 0.001


# --- the batch controller: cascade_step over variants, step for step ------------------------


def _variants_kernel(compiled: bool):
    from mambo_sim.fast import jit, kernels

    return jit.kernels().cascade_variants if compiled else kernels.cascade_variants


def _fly_both(
    name: str,
    gains: list,
    *,
    ref_rate: bool,
    scale: float,
    steps: int = 300,
    seed: int = 0,
    compiled: bool = True,
    rate_dps: float = math.inf,
    k_b_min: float = 0.0,
):
    """Feed the same random state sequence to NSIM CascadeUDEs and to the batch path's loop
    over variants (``kernels.cascade_variants``); every Command field equal to the bit."""
    rng = np.random.default_rng(seed)
    bounds = [
        Bounds(
            math.radians(8 + 2 * i),
            math.radians(12 - i),
            math.radians(rate_dps * (1 + 0.5 * i)),
            k_b_min,
        )
        for i in range(NSIM)
    ]
    nominal = [
        NominalModel(m_kg=0.073 + 0.002 * i, I_x_kgm2=5.8e-5 * (1 + 0.1 * i)) for i in range(NSIM)
    ]
    scalar = [
        make_controller(
            name,
            gains=gains[i],
            bounds=bounds[i],
            nominal=nominal[i],
            dt_s=DT,
            attitude_ref_rate=ref_rate,
        )
        for i in range(NSIM)
    ]
    S = rng.normal(0.0, 0.3, (15, NSIM)) * scale
    S[2] -= 0.8
    R = np.zeros(12)
    R[2] = -0.8
    for j, c in enumerate(scalar):
        c.reset(0.0, State(*S[:, j].tolist()), Reference(*R.tolist()))
    P = np.array([c.params for c in scalar])
    C = np.array([c.controller_state for c in scalar])
    out = np.zeros((25, NSIM))  # Command's F, torques, references, then its 18 signals
    active = np.ones(NSIM, dtype=bool)
    active[NSIM - 1] = False  # a finished variant: its column is left alone
    update = _variants_kernel(compiled)
    for i in range(steps):
        if i == 40:  # a waypoint step (and a yaw reference past pi: the wrap)
            R = np.array([-scale, scale, -0.8, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 3.5, 0.1, 0.01])
        S = S + rng.normal(0.0, 0.01, S.shape)
        update(P, C, S, np.broadcast_to(R[:, None], (12, NSIM)), out, active)
        for j, c in enumerate(scalar[: NSIM - 1]):
            cmd = c.update(i * DT, State(*S[:, j].tolist()), Reference(*R.tolist()))
            bits = tuple(map(float.hex, (*cmd[:-1], *cmd.signals)))
            assert bits == tuple(map(float.hex, out[:, j].tolist())), (i, j)
            assert tuple(C[j]) == c.controller_state
    assert np.all(out[:, NSIM - 1] == 0.0)
    return C


def _gains(**kw) -> list:
    return [dataclasses.replace(CAL, K_x=CAL.K_x * (1 + 0.1 * i), **kw) for i in range(NSIM)]


_KB = STATE_FIELDS.index("bx_k_b"), STATE_FIELDS.index("by_k_b")
_SIGMA = STATE_FIELDS.index("bx_sigma"), STATE_FIELDS.index("by_sigma")


@pytest.mark.parametrize("ref_rate", [True, False])
@pytest.mark.parametrize("name", ["bounded_ude", "ude", "saturated_ude"])
def test_batch_controller_equals_cascade_step_for_step(name, ref_rate):
    _fly_both(name, _gains(), ref_rate=ref_rate, scale=1.0)


@pytest.mark.nojit
def test_batch_controller_in_plain_python_equals_cascade_step():
    _fly_both("bounded_ude", _gains(), ref_rate=True, scale=1.0, steps=60, compiled=False)


def test_batch_controller_with_k_b_floor():
    C = _fly_both("bounded_ude", _gains(k_b_floor=0.05), ref_rate=True, scale=50.0)
    assert np.all(C[: NSIM - 1, list(_KB)] >= 0.05 - 1e-12)  # the floor held
    assert np.min(C[: NSIM - 1, list(_KB)]) < 0.06  # and was reached


@pytest.mark.parametrize("ref_rate", [True, False])
def test_batch_controller_rate_bounded(ref_rate):
    C = _fly_both(
        "rate_bounded_ude", _gains(), ref_rate=ref_rate, scale=50.0, rate_dps=60.0, k_b_min=0.05
    )
    assert np.all(C[: NSIM - 1, list(_KB)] >= 0.05 * (1 - 1e-9))  # the input clip held k_b


def test_batch_controller_latch_up_and_sub_steps():
    # 50 m steps latch the integrators (sigma far past 700: k_b = 2 exp(-|sigma|)).
    C = _fly_both("bounded_ude", _gains(), ref_rate=True, scale=50.0, seed=1)
    assert np.max(np.abs(C[: NSIM - 1, list(_SIGMA)])) > 700.0
    # c2 dt > 1: every step is split into ceil(c2 dt) sub-steps, different per variant.
    sub = [
        dataclasses.replace(g, c2_xi1=3000.0 + 700 * i, c2_xi2=1500.0)
        for i, g in enumerate(_gains())
    ]
    assert all(g.c2_xi1 * DT > 1.0 for g in sub)
    _fly_both("bounded_ude", sub, ref_rate=True, scale=5.0, seed=2)


@pytest.mark.parametrize("compiled", [False, True])
def test_remainder_is_ieee_remainder(compiled):
    from mambo_sim.fast import jit

    rem = jit.kernels().remainder_2pi if compiled else remainder_2pi
    edge = [math.pi, -math.pi, 3 * math.pi, -5 * math.pi, 0.0, -0.0, 1e9, math.nan]
    edge += [k * math.pi for k in range(-41, 42)]
    x = np.concatenate([np.random.default_rng(4).normal(0, 30, 1000), edge])
    want = [math.remainder(v, 2 * math.pi) for v in x.tolist()]
    got = [rem(v) for v in x.tolist()]
    assert [float.hex(v) for v in got] == [float.hex(v) for v in want]


def test_only_the_cascades_batch():
    assert set(POSITION_MODE_OF) == {"bounded_ude", "ude", "saturated_ude", "rate_bounded_ude"}
    sc = small_scenario()
    assert batch_ineligibility(sc, "pid") is not None
    assert batch_ineligibility(sc, "bounded_ude") is None


# --- the frame boundary ----------------------------------------------------------------------


def test_states_from_mujoco_mirrors_frames():
    rng = np.random.default_rng(5)
    n = 200
    qpos = rng.normal(0, 1, (n, 7))
    qpos[:, 3:] /= np.linalg.norm(qpos[:, 3:], axis=1, keepdims=True)
    qpos[:5, 3:] *= 1.01  # not quite unit: 2 (w y - z x) may leave [-1, 1] and is clipped
    qvel = rng.normal(0, 2, (n, 6))
    got = states_from_mujoco(qpos, qvel)
    for j in range(n):
        want = state_from_mujoco(qpos[j].tolist(), qvel[j].tolist())
        assert close(want, got[:, j], rel=1e-14), j


# --- simulate_batch against simulate() ----------------------------------------------------------

# 1 s with control at 200 Hz (decimation 5).
VARIANTS = (
    ("plant.payload_kg=0.0",),
    ("plant.payload_kg=0.004",),
    ("plant.payload_kg=0.009",),
    ("plant.gravity_mps2=100",),  # cannot hold itself up: hits the floor within 0.2 s
    # a roll loop far too fast for its 200 Hz sample: rolls over at 0.546 s
    ("controller.gains.lambda_eta1=3000", "controller.gains.k_eta1=3000"),
    ("controller.type=ude",),  # a group of its own
    ("plant.motor_tau_s=0.02",),  # rotor lag: MjData has act, another layout
    # world-frame disturbances: a wrench series through xfrc_applied
    (
        "disturbances=[{kind: force, vector: [0.03, 0.01, 0], shape: step, start_s: 0.3}, "
        "{kind: torque, vector: [0.00001, 0, 0.00002], shape: sine, period_s: 0.4}, "
        "{kind: accel_xi, vector: [0, 0, 0.5], shape: gust, start_s: 0.5, duration_s: 0.3}]",
    ),
    # the yaw-rotated map at 60 deg yaw: a group of its own
    ("controller.yaw_map=rotate", "initial.yaw_deg=60", "reference.yaw_deg=60"),
)


@pytest.mark.slow
@pytest.mark.nojit
def test_simulate_batch_gives_simulate_results():
    scenarios = [variant(v) for v in VARIANTS]
    got = dict(simulate_batch(scenarios))
    assert sorted(got) == list(range(len(VARIANTS)))
    reasons = []
    for i, sc in enumerate(scenarios):
        want = simulate(sc)
        res = got[i]
        assert not isinstance(res, BaseException), res
        assert_same_summary(summary_metrics(want.summary), summary_metrics(res.summary))
        wt, gt = want.trace, res.trace
        for field in ("t", "thrust_cmd_N", "thrust_N", "rotor_speed_radps", "qpos", "wrench_world"):
            assert getattr(wt, field).shape == getattr(gt, field).shape
            assert close(getattr(wt, field), getattr(gt, field), 1e-9), (i, field)
        for group in ("state", "reference", "command"):
            for f, a, b in zip(
                getattr(wt, group)._fields, getattr(wt, group), getattr(gt, group), strict=True
            ):
                if f == "signals":  # the controller's declared signals, by name
                    assert list(a) == list(b) and a.units == b.units
                    for k in a:
                        assert close(a[k], b[k], 1e-9), (i, k)
                else:
                    assert close(a, b, 1e-9), (i, group, f)
        for f in ("phi", "theta", "psi", "x", "y", "z"):
            assert close(getattr(wt.disturbance, f), getattr(gt.disturbance, f), 1e-9), (i, f)
        assert np.array_equal(wt.saturated, gt.saturated)
        assert gt.state.x.flags.c_contiguous  # Results own contiguous copies
        reasons.append(res.summary.crash_reason)
    assert "floor" in reasons[3]
    assert reasons[4].startswith(("flipped", "diverged")), reasons[4]
    assert [r is None for r in reasons] == [True, True, True, False, False, True, True, True, True]
    assert np.any(got[7].trace.wrench_world) and np.any(got[7].trace.disturbance.x)


def test_summarize_batch_and_the_fallback():
    scenarios = [
        variant(VARIANTS[1]),
        small_scenario("sensors: {delay_s: 0.005}"),
        small_scenario("disturbances: [{kind: force, frame: body, vector: [0.01, 0, 0]}]"),
        small_scenario("plant: {gyroscopic: true}"),
    ]
    assert batch_ineligibility(scenarios[0]) is None
    assert [batch_ineligibility(s) for s in scenarios[1:]] == [
        "sensors",
        "body-frame or accel_eta disturbances",
        "plant effects (gyroscopic, drag or ground effect)",
    ]
    assert "no vectorised port" in batch_ineligibility(scenarios[0], "pid")
    got = dict(summarize_batch(scenarios))
    for i, sc in enumerate(scenarios):  # the fallbacks are simulate() itself: exactly equal
        want = summary_metrics(simulate(sc).summary)
        if i == 0:
            assert_same_summary(want, summary_metrics(got[i]))
        else:
            assert want == summary_metrics(got[i])


def test_a_variant_that_raises_is_its_own_outcome(monkeypatch):
    real = batch_mod.build_plant

    def flaky(scenario):
        if scenario.plant.payload_kg == 0.002:
            raise RuntimeError("boom in the plant")
        return real(scenario)

    monkeypatch.setattr(batch_mod, "build_plant", flaky)
    text = textwrap.dedent(SHORT)
    jobs = [
        Job(0, ("plant.payload_kg=0.0",)),
        Job(1, ("plant.payload_kg=0.002",)),
        Job(2, ("plant.payload_kg=-1",)),
        Job(3, ("plant.payload_kg=0.004",)),
    ]
    out = run_batch_jobs(text, "short.yaml", None, jobs)
    assert [o["run"] for o in out] == [0, 1, 2, 3]
    assert out[1]["error"] == "RuntimeError: boom in the plant" and out[1]["summary"] is None
    assert "flaky" in out[1]["traceback"]
    assert out[2]["error"].startswith("ScenarioError") and "payload_kg" in out[2]["error"]
    assert out[0]["error"] is None and out[3]["error"] is None
    assert out[3]["summary"]["steps"] == 1500


def test_split_jobs_balances_workers():
    assert [len(c) for c in split_jobs(list(range(1000)), 2, 256)] == [250] * 4
    assert [len(c) for c in split_jobs(list(range(10)), 2, 256)] == [5, 5]
    assert [len(c) for c in split_jobs(list(range(3)), 4, 256)] == [1, 1, 1]
    assert split_jobs([], 2, 256) == []


# --- the sweep -----------------------------------------------------------------------------------

SHORT = """\
name: short
duration_s: 1.5
frame: paper
initial: {position_m: [0, 0, -0.8]}
reference:
  waypoints:
    - {t_s: 0.5, position_m: [-0.1, -0.1, -0.8]}
expect:
  bounded_ude:
    final_position_error_m: {below: 0.5}
    crashed: {equals: false}
"""


def _rows(path) -> list[dict]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def _unbatchable(plan) -> list[str]:
    """Why each of a plan's variants that cannot fly in a Batch cannot."""
    from mambo_sim.run.eligibility import batch_ineligibility

    out = []
    for v in plan.variants:
        sc = parse_scenario(plan.text, source=plan.source, overrides=plan.job(v).overrides)
        why = batch_ineligibility(sc, None)
        if why is not None:
            out.append(why)
    return out


@pytest.mark.slow
def test_batch_sweep_writes_the_process_pools_runs_csv(tmp_path):
    src = tmp_path / "short.yaml"
    src.write_text(SHORT)
    spec = SweepSpec.parse(
        ["plant.gravity_mps2=9.81,100"], ["plant.payload_kg=uniform(0,0.01)"], n=3, seed=4
    )
    plan = plan_sweep(src, spec)
    assert _unbatchable(plan) == []
    outs = {}
    for name, ex in (
        ("serial", SerialExecutor()),
        ("batch", BatchExecutor(1)),
        ("again", BatchExecutor(2, batch_size=2)),
    ):
        out = tmp_path / name
        prepare_output(out, overwrite=False)
        res = run_sweep(plan, out, executor=ex)
        outs[name] = out
        assert res.summary["executor"] == type(ex).__name__
    serial, batch = _rows(outs["serial"] / "runs.csv"), _rows(outs["batch"] / "runs.csv")
    assert [r["crashed"] for r in batch] == ["False"] * 3 + ["True"] * 3
    assert len(serial) == len(batch) == 6
    for a, b in zip(serial, batch, strict=True):
        assert a.keys() == b.keys()
        for k in a:
            try:
                x, y = float(a[k]), float(b[k])
            except ValueError:
                assert a[k] == b[k], k
            else:
                assert close(x, y, 1e-7), (k, x, y)
    # the same seed again, other chunks and workers: the same file, byte for byte
    assert (outs["again"] / "runs.csv").read_bytes() == (outs["batch"] / "runs.csv").read_bytes()
    # the crash recordings were re-run (and written) through the ordinary path
    assert sorted(p.name for p in outs["batch"].glob("*.rrd"))


@pytest.mark.slow
def test_batched_progress_moves_between_finished_chunks(tmp_path):
    """One chunk of 6 variants: the progress moves with the chunk's steps (runs' worth flown,
    fractions of a run), not only when the chunk ends, and never backwards."""
    src = tmp_path / "long.yaml"
    src.write_text(SHORT.replace("duration_s: 1.5", "duration_s: 8.0"))
    plan = plan_sweep(src, SweepSpec.parse(random=["plant.payload_kg=uniform(0,0.01)"], n=6))
    out = tmp_path / "out"
    prepare_output(out, overwrite=False)
    seen = []
    run_sweep(plan, out, executor=BatchExecutor(1), progress=lambda d, t: seen.append(d))
    assert seen[0] == 0 and seen[-1] == 6
    assert any(0 < d < 6 for d in seen), seen  # moved inside the one chunk
    assert seen == sorted(seen)


@pytest.mark.slow
@pytest.mark.subprocess
def test_cli_executor_options(tmp_path):
    src = tmp_path / "short.yaml"
    src.write_text(SHORT)
    args = [
        sys.executable,
        "-m",
        "mambo_sim.cli",
        "sweep",
        str(src),
        "--grid",
        "plant.payload_kg=0,0.005",
        "--workers",
        "1",
    ]
    ok = subprocess.run(
        [*args, "--executor", "batch", "--batch-size", "1", "-o", str(tmp_path / "b")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert ok.returncode == 0, ok.stderr
    s = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert (s["executor"], s["workers"], s["counts"]["runs"]) == ("BatchExecutor", 1, 2)
    bad = subprocess.run(
        [*args, "--batch-size", "0", "-o", str(tmp_path / "c")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert bad.returncode == 2 and bad.stderr.startswith("mambo-sim: error: --batch-size")
    assert not (tmp_path / "c").exists()


@pytest.mark.subprocess
def test_make_executor_auto_is_the_process_pool_and_batch_falls_back_inside(tmp_path):
    src = tmp_path / "short.yaml"
    src.write_text(SHORT)
    many = plan_sweep(src, SweepSpec.parse([], ["plant.payload_kg=uniform(0,0.01)"], n=48))
    few = plan_sweep(src, SweepSpec.parse([], ["plant.payload_kg=uniform(0,0.01)"], n=4))
    spec = SweepSpec.parse(
        ["plant.gyroscopic=false,true"], ["plant.payload_kg=uniform(0,0.01)"], n=24
    )
    mixed = plan_sweep(src, spec)
    assert isinstance(make_executor(2, "auto", plan=many), ProcessExecutor)
    assert isinstance(make_executor(2, "batch", plan=many), BatchExecutor)
    assert isinstance(make_executor(2, "auto", plan=few), ProcessExecutor)
    assert isinstance(make_executor(1, "auto", plan=few), SerialExecutor)
    why = _unbatchable(mixed)
    assert len(why) == 24 and "plant effects" in why[0]  # the gyroscopic half
    assert isinstance(make_executor(2, "auto", plan=mixed), ProcessExecutor)
    assert isinstance(make_executor(2, "batch", plan=mixed), BatchExecutor)  # falls back inside
    assert make_executor(2, "batch", batch_size=64).batch_size == 64
    assert EXECUTORS == ("auto", "batch", "process", "ray")
    from mambo_sim.errors import SweepError

    with pytest.raises(SweepError, match="--batch-size"):
        make_executor(2, "batch", batch_size=0)
    with pytest.raises(SweepError, match="--executor"):
        make_executor(2, "threads")


def test_the_batch_loop_and_its_executor_are_apart() -> None:
    """campaigns/batch.py is the loop; the pool is campaigns/batch_executor.py, which imports
    the loop and not the other way round (the old names still resolve from batch)."""
    import ast
    from pathlib import Path

    from mambo_sim.campaigns import batch_executor

    tree = ast.parse(Path(batch_mod.__file__).read_text())
    top = [n for n in tree.body if isinstance(n, ast.Import | ast.ImportFrom)]
    modules = {getattr(n, "module", None) for n in top} | {
        a.name for n in top if isinstance(n, ast.Import) for a in n.names
    }
    assert not any("batch_executor" in (m or "") or "executors" in (m or "") for m in modules)
    assert "multiprocessing" not in modules and "concurrent.futures" not in modules
    for name in ("BatchExecutor", "exact_numpy_env", "run_batch_jobs", "split_jobs"):
        assert getattr(batch_mod, name) is getattr(batch_executor, name)
