"""benchmarks/rl.py's training run, a few hundred steps: PPO learns on the env, the curve and
the evaluation (mambo-sim's metrics beside bounded_ude and pid) are written.  Needs the
optional extra ``rl`` (stable-baselines3, CPU torch); skipped without it."""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

pytest.importorskip("stable_baselines3", reason="the rl extra (pip install -e .[rl])")

ROOT = Path(__file__).resolve().parent.parent


def _rl():
    spec = importlib.util.spec_from_file_location("bench_rl", ROOT / "benchmarks" / "rl.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["bench_rl"] = mod
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.slow
def test_a_short_ppo_run_writes_its_curve_and_evaluation(tmp_path) -> None:
    rl = _rl()
    # 2 copies x 128 steps a rollout, 3 rollouts: 768 env steps of 1.5 s episodes (75 steps
    # at the policy's 50 Hz)
    short = ("duration_s=1.5", "reference.waypoints=[{t_s: 0.5, position_m: [-0.1, -0.1, -0.8]}]")
    run = rl.train(
        "waypoint", 3, 600, tmp_path, "three_waypoint", None, n_envs=2, n_steps=128, overrides=short
    )
    data = json.loads((run / "curve.json").read_text())
    meta, eps = data["meta"], data["episodes"]
    assert meta["steps_done"] == 768 and meta["n_envs"] == 2
    steps = round(1.5 * rl.CONTROL_RATE_HZ)
    # 384 steps a copy: each finished 5 episodes at least, of 75 steps unless it crashed
    assert len(eps) >= 10 and all(e["length"] <= steps and math.isfinite(e["return"]) for e in eps)
    assert all(e["length"] == steps for e in eps if not e["crashed"])
    ev = json.loads((run / "eval.json").read_text())["three_waypoint"]
    assert set(ev) == {"ppo", "bounded_ude", "pid"}
    b = ev["bounded_ude"]  # the paper's controller through the same env: one short waypoint
    assert not b["crashed"] and b["sim_time_s"] == pytest.approx(1.5)
    assert b["max_abs_roll_deg"] < 12.0 and b["time_outside_bound_s"] == 0.0
    assert (run / "model.zip").exists() and (run / "vecnormalize.pkl").exists()
    table = rl.report(tmp_path, tmp_path / "curves.png")
    assert "waypoint-s3" in table and (tmp_path / "curves.png").stat().st_size > 10_000
