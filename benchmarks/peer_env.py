"""A peer quadrotor env for orientation beside the project's: PyFlyt's QuadX-Hover-v4
(pybullet) against the single ``MamboEnv``, env steps per CPU second, in the same rounds.

    python benchmarks/peer_env.py VENV [--steps 2000] [--repeat 3]

PyFlyt 0.29.0 requires numpy<2 and the project pins numpy 2, so PyFlyt cannot be installed
beside the project: the script makes a venv of its own at VENV (``python -m venv``, then
``pip install`` of the versions in ``PINS``) unless VENV already has them, and measures the
peer env in a subprocess of that venv.  Each round times, after a 20-step warm-up, ``--steps``
env steps of the single ``MamboEnv`` in this process (three_waypoint's Waypoint task, the
``attitude`` action at 200 Hz, 5 physics steps an env step, small random actions about
hover, as benchmarks/envs.py's row) and ``--steps`` env steps of QuadX-Hover-v4 in the
subprocess (its defaults: 40 Hz agent, 3 control steps an env step, pybullet at 240 Hz,
2 physics steps a control step; the action: small random body rates about 0 and a thrust
that holds the hover altitude, so that episodes fly their 10 s and end by truncation, with
the resets counted).  CPU time is each process's own ``time.process_time`` around the step
loop (imports and construction excluded); the figure is the best of ``--repeat`` rounds.
The env steps differ (5 ms here, 25 ms there): the last column is simulated time per CPU s.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: What the peer venv gets (pip's resolution of PyFlyt==0.29.0 with numpy<2, 2026-12-21).
PINS = (
    "PyFlyt==0.29.0",
    "pybullet==3.2.7",
    "numpy==1.26.4",
    "gymnasium==1.4.0",
    "pettingzoo==1.28.0",
    "scipy==1.17.1",
    "numba==0.68.1",
)
PEER_ID = "PyFlyt/QuadX-Hover-v4"


def _peer_round(steps: int, seed: int) -> dict:
    """Runs in the peer venv: ``steps`` env steps of QuadX-Hover-v4; CPU and wall time."""
    import warnings

    import gymnasium
    import numpy as np
    import PyFlyt.gym_envs  # noqa: F401 - registers the ids

    warnings.filterwarnings("ignore")
    env = gymnasium.make(PEER_ID).unwrapped  # no checker wrappers: the env's own step
    rng = np.random.default_rng(seed)
    rates = rng.uniform(-0.05, 0.05, size=(steps + 20, 3))
    env.reset(seed=seed)
    z_ref = float(env.env.state(0)[3][2])  # the start's altitude (m, z up)

    def action(k: int) -> np.ndarray:
        # PyFlyt's flight mode 0: body rates (rad/s) and a thrust in [0, 0.8]; the thrust
        # about 0.32 (its hover) with a PD hold of the altitude keeps the episode aloft
        state = env.env.state(0)  # rows: body rates, attitude, velocity, position
        vz, z = state[2][2], state[3][2]
        thrust = 0.32 + 0.1 * (z_ref - z) - 0.05 * vz
        # the rates level the attitude (roll, pitch, yaw to 0 at 2/s) plus the noise
        return np.array([*(rates[k] - 2.0 * state[1]), min(max(thrust, 0.0), 0.8)])

    truncated = terminated = 0
    for k in range(20):  # warm-up
        env.step(action(k))
    c0, w0 = time.process_time(), time.perf_counter()
    for k in range(20, steps + 20):
        _, _, term, trunc, _ = env.step(action(k))
        if term or trunc:
            terminated, truncated = terminated + bool(term), truncated + (not term)
            env.reset()
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    dt = env.env_step_ratio * env.env.step_period  # 3 x 1/120 s: 25 ms, the 40 Hz agent
    env.close()
    return {
        "dt_s": dt,
        "cpu_s": cpu,
        "wall_s": wall,
        "steps": steps,
        "truncated": truncated,
        "terminated": terminated,
    }


def _ensure_venv(venv: Path) -> Path:
    """VENV's python, after making the venv and installing ``PINS`` when it lacks them."""
    py = venv / "bin" / "python"
    check = [str(py), "-c", "import PyFlyt, pybullet, numpy; assert numpy.__version__ < '2'"]
    if py.exists() and subprocess.run(check, capture_output=True).returncode == 0:
        return py
    if venv.exists() and any(venv.iterdir()) and not py.exists():
        raise SystemExit(f"{venv}: exists and is not a venv; give an empty or new folder")
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    subprocess.run([str(py), "-m", "pip", "install", "-q", *PINS], check=True)
    return py


def _mambo_round(steps: int, seed: int) -> dict:
    import numpy as np

    sys.path.insert(0, str(ROOT / "benchmarks"))
    import envs as bench  # benchmarks/envs.py: the same env, actions and timing

    from mambo_sim.envs import MamboEnv

    env = MamboEnv(**bench.KW)
    rng = np.random.default_rng(seed)
    env.reset(seed=0)
    bench._time(env, 0, 20, rng)
    cpu, wall = bench._time(env, 0, steps, rng)
    return {"dt_s": env.dt, "cpu_s": cpu, "wall_s": wall, "steps": steps}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("venv", type=Path, help="the peer env's venv (made if missing)")
    ap.add_argument("--steps", type=int, default=2000, help="env steps a round")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--inner", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.inner:  # in the peer venv
        print(json.dumps(_peer_round(a.steps, 0)))
        return 0
    py = _ensure_venv(a.venv.resolve())
    env = dict(os.environ, PYTHONPATH="", OMP_NUM_THREADS="1")
    rows: dict[str, list[dict]] = {"MamboEnv (single)": [], PEER_ID: []}
    for _ in range(a.repeat):  # interleaved: a change of the machine's load hits both alike
        rows["MamboEnv (single)"].append(_mambo_round(a.steps, 0))
        out = subprocess.run(
            [str(py), __file__, str(a.venv), "--inner", "--steps", str(a.steps)],
            capture_output=True,
            text=True,
            env=env,
            check=True,
        ).stdout
        rows[PEER_ID].append(json.loads(out.strip().splitlines()[-1]))
    best = {k: min(v, key=lambda r: r["cpu_s"] / r["steps"]) for k, v in rows.items()}
    base = best["MamboEnv (single)"]["steps"] / best["MamboEnv (single)"]["cpu_s"]
    print(
        "| env | env step (ms) | env steps / CPU s | env steps / wall s | x the single "
        "MamboEnv (CPU) | simulated s / CPU s |"
    )
    print("|---|---|---|---|---|---|")
    for name, r in best.items():
        per = r["steps"] / r["cpu_s"]
        print(
            f"| {name} | {1000 * r['dt_s']:g} | {per:,.0f} | {r['steps'] / r['wall_s']:,.0f} "
            f"| {per / base:.2f} | {per * r['dt_s']:.1f} |"
        )
    peer = best[PEER_ID]
    print(
        f"(peer episodes ended in the best round: {peer['truncated']} by time, "
        f"{peer['terminated']} by a crash or the dome)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
