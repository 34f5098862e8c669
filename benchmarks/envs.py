"""Throughput of the Gymnasium envs per copy-step, in CPU time: the single ``MamboEnv``, the
batched ``MamboVectorEnv`` (``gymnasium.make_vec``: one compiled call steps every copy), and
Gymnasium's own ``SyncVectorEnv`` and ``AsyncVectorEnv`` of ``MamboEnv`` beside it.

    python benchmarks/envs.py [--copies 8 32] [--steps 2000] [--repeat 3]

Every env flies three_waypoint's Waypoint task with the ``attitude`` action at 200 Hz (5
physics steps an env step) and small random actions about hover (seeded), no crash and no
``max_distance_m`` end (a copy that drifts flies on).  CPU time is the process's
(``time.process_time``) plus, for AsyncVectorEnv, its worker processes' (/proc/<pid>/stat,
Linux), so that an env that spreads over processes is not counted as
free; wall time is reported too.  The figure is the best of ``--repeat`` rounds, each
``--steps`` vector steps after a warm-up (the compiled kernel loaded, the episodes started).
The row "bare physics" is ``physics_per_step`` bare ``mujoco.mj_step`` calls an env step, on
the same model: the ceiling of any env of this plant per copy-step in CPU time.  The ratio
``x single`` is copy-steps per CPU second over the single env's env steps per CPU
second (each the best of its rounds; the rounds interleave the envs, so that a change of the
machine's load hits them alike).  A peer quadrotor env (PyFlyt, which needs numpy<2 and
so cannot be installed beside the project) is measured by benchmarks/peer_env.py in a venv
of its own.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

KW = {"scenario": "three_waypoint", "action": "attitude", "max_distance_m": None}


def _proc_cpu_s(pid: int) -> float:
    """User + system CPU seconds of a live process (fields 14, 15 of /proc/<pid>/stat)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _cpu(pids) -> float:
    return time.process_time() + sum(_proc_cpu_s(p) for p in pids)


def _time(env, nsim: int, steps: int, rng: np.random.Generator, procs=()) -> tuple[float, float]:
    """(CPU s, wall s) of ``steps`` steps of ``env`` (``nsim`` copies; 0: a single env)."""
    shape = (nsim, 4) if nsim else (4,)
    actions = rng.uniform(-0.05, 0.05, size=(steps, *shape)).astype(np.float32)
    c0, w0 = _cpu(procs), time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if not nsim and (term or trunc):
            env.reset()
    return _cpu(procs) - c0, time.perf_counter() - w0


class _BarePhysics:
    """``physics_per_step`` calls of ``mujoco.mj_step`` an env step on the env's own model,
    hover thrust, nothing else: what no env of this plant can beat per copy-step."""

    def __init__(self, env) -> None:
        import mujoco

        self._mujoco = mujoco
        self.m, self.d = env.plant.model, env.plant.data
        self.k = env.physics_per_step
        self.hover = env.plant.hover_ctrl_N

    def reset(self, seed=None):
        self._mujoco.mj_resetData(self.m, self.d)
        self.d.qpos[2], self.d.qpos[3] = 0.8, 1.0
        self.d.ctrl[:] = self.hover

    def step(self, action):
        from mambo_sim.plant.mjlib import timers_off

        with timers_off():  # as the envs step
            for _ in range(self.k):
                self._mujoco.mj_step(self.m, self.d)
        return None, 0.0, False, False, {}


class _BarePhysicsC:
    """``nsim`` copies' ``physics_per_step`` steps an env step in one C call
    (``mujoco.rollout``, one thread, hover thrust, each call resumed from the last state):
    the physics of the vector env's copy-steps with no Python and no env work at all."""

    def __init__(self, env, nsim: int) -> None:
        import mujoco
        from mujoco import rollout

        self._rollout = rollout.rollout
        self.m, self.k, self.nsim = env.plant.model, env.physics_per_step, nsim
        self.d = mujoco.MjData(self.m)
        spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self._spec = spec
        self._mujoco = mujoco
        self.ctrl = np.full((nsim, self.k, self.m.nu), env.plant.hover_ctrl_N)
        self.out = np.zeros((nsim, self.k, mujoco.mj_stateSize(self.m, spec)))
        self.sens = np.zeros((nsim, self.k, self.m.nsensordata))

    def reset(self, seed=None):
        mj = self._mujoco
        mj.mj_resetData(self.m, self.d)
        self.d.qpos[2], self.d.qpos[3] = 0.8, 1.0
        mj.mj_forward(self.m, self.d)
        s = np.zeros(mj.mj_stateSize(self.m, self._spec))
        mj.mj_getState(self.m, self.d, s, self._spec)
        self.state = np.tile(s, (self.nsim, 1))

    def step(self, action):
        from mambo_sim.plant.mjlib import timers_off

        with timers_off():
            self._rollout(
                [self.m] * self.nsim,
                [self.d],
                self.state,
                self.ctrl,
                skip_checks=True,
                nstep=self.k,
                control_spec=int(self._mujoco.mjtState.mjSTATE_CTRL),
                state=self.out,
                sensordata=self.sens,
            )
        self.state = self.out[:, -1]
        return None, 0.0, False, False, {}


def main(argv: list[str] | None = None) -> int:
    import gymnasium

    import mambo_sim.envs  # noqa: F401 - registers the ids
    from mambo_sim.envs import MamboEnv
    from mambo_sim.envs.vector import MamboVectorEnv

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--copies", type=int, nargs="+", default=[8, 32])
    ap.add_argument("--steps", type=int, default=2000, help="vector steps a round")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", type=Path, default=None, help="also write the figures here")
    a = ap.parse_args(argv)
    rng = np.random.default_rng(0)
    rows: dict[str, list[tuple[float, float, int]]] = {}

    def add(name, env, nsim, steps, procs=()):
        env.reset(seed=0)
        _time(env, nsim, 20, rng, procs)  # warm-up
        cpu, wall = _time(env, nsim, steps, rng, procs)
        rows.setdefault(name, []).append((cpu, wall, steps * max(nsim, 1)))

    single = MamboEnv(**KW)
    physics = _BarePhysics(single)
    envs = {}
    for nsim in a.copies:
        envs[f"MamboVectorEnv x{nsim}"] = (
            gymnasium.make_vec("mambo_sim/Waypoint-v0", num_envs=nsim, **KW),
            nsim,
            (),
        )
        envs[f"MamboVectorEnv x{nsim}, summaries=False"] = (
            gymnasium.make_vec("mambo_sim/Waypoint-v0", num_envs=nsim, summaries=False, **KW),
            nsim,
            (),
        )
        envs[f"SyncVectorEnv x{nsim}"] = (
            gymnasium.vector.SyncVectorEnv([lambda: MamboEnv(**KW)] * nsim),
            nsim,
            (),
        )
        envs[
            f"bare physics in C x{nsim}: mujoco.rollout, {single.physics_per_step} steps a "
            "copy-step"
        ] = (_BarePhysicsC(single, nsim), nsim, ())
        asy = gymnasium.vector.AsyncVectorEnv([lambda: MamboEnv(**KW)] * nsim)
        envs[f"AsyncVectorEnv x{nsim}"] = (asy, nsim, [p.pid for p in asy.processes])
    assert all(isinstance(e, MamboVectorEnv) for k, (e, _, _) in envs.items() if "MamboV" in k)
    for _ in range(a.repeat):
        add("MamboEnv (single)", single, 0, a.steps * 4)
        add(
            f"bare physics: {single.physics_per_step} mj_step a copy-step (the ceiling)",
            physics,
            0,
            a.steps * 4,
        )
        for name, (env, nsim, procs) in envs.items():
            add(name, env, nsim, max(a.steps // nsim * 4, 50), procs)
    best = {k: min(v, key=lambda r: r[0] / r[2]) for k, v in rows.items()}
    base = best["MamboEnv (single)"][2] / best["MamboEnv (single)"][0]
    print("| env | copy-steps / CPU s | copy-steps / wall s | x single (CPU) |")
    print("|---|---|---|---|")
    out = {}
    for name, (cpu, wall, n) in best.items():
        out[name] = {"per_cpu_s": n / cpu, "per_wall_s": n / wall, "x_single": n / cpu / base}
        print(f"| {name} | {n / cpu:,.0f} | {n / wall:,.0f} | {n / cpu / base:.2f} |")
    if a.json is not None:
        a.json.write_text(json.dumps(out, indent=1))
    for env, _, _ in envs.values():
        if hasattr(env, "close"):
            env.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
