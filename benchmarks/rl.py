"""A learning run people can repeat: PPO (stable-baselines3) on mambo_sim/Hover-v0 and
Waypoint-v0 (the paper's three-waypoint path), with seeds, learning curves and an evaluation
with mambo-sim's own metrics beside the bounded_ude and pid controllers.

Needs the optional extra ``rl`` (``pip install -e .[rl]``: stable-baselines3 and CPU torch).

    nice -n 10 python benchmarks/rl.py train --task hover --seed 0 --steps 1000000 --out runs/rl
    nice -n 10 python benchmarks/rl.py train --task waypoint --seed 0 --steps 1000000 --out runs/rl
    python benchmarks/rl.py eval runs/rl/waypoint-s0 --vision  # + 10 seeds on vision
    python benchmarks/rl.py report runs/rl  # docs/figures/rl_learning.png and the tables

``train`` writes, under ``--out``, ``<task>-s<seed>/``: ``curve.json`` (every finished
training episode: env steps so far, return, length, crash, time over the tilt bound, CPU and
wall time), ``model.zip`` and ``eval.json`` (the trained policy flown deterministically for
one episode of the scenario, seed 0, and the baselines in the same env: the run's
``Summary`` with waypoint errors and time outside the bound, and the position error over
the episode from its Trace).  ``eval --vision`` adds three_waypoint_vision flown on seeds
0..N-1 by every controller (with the tracking loss) and their distributions over the seeds.
``report`` gives the curves, the tables and, per task, every seed and their median and
range.  ``--max-minutes`` stops training at that wall time (the figures say where it
stopped).  One torch thread.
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

#: PPO's settings (stable-baselines3's defaults except where said): 8 copies of the env,
#: 512 steps each a rollout (4096 = 82 s of flight at 50 Hz), gamma 0.99 (a horizon of 100
#: steps, 2 s at 50 Hz: the time the position loop needs to close a waypoint step), a smaller
#: initial action noise (log std -2: std 0.135 instead of 1, whose thrust and tilt noise
#: crashes every first episode within 1.5 s) and 64x64 tanh networks (the defaults).
PPO_KW = {
    "n_steps": 512,
    "batch_size": 256,
    "n_epochs": 10,
    "gamma": 0.99,
    "gae_lambda": 0.95,
    "learning_rate": 3e-4,
    "clip_range": 0.2,
    "ent_coef": 0.0,
}
POLICY_KW = {"log_std_init": -2.0, "net_arch": [64, 64]}
#: The policy's rate: 50 Hz, a quarter of the attitude loop's 200 Hz (the env runs the UDE
#: attitude loop at its step; its roll step response at 50 Hz is that of 200 Hz within
#: 0.3 deg), so that gamma 0.99 reaches 2 s ahead instead of 0.5 s.
CONTROL_RATE_HZ = 50.0
N_ENVS = 8
TASK_IDS = {"hover": "mambo_sim/Hover-v0", "waypoint": "mambo_sim/Waypoint-v0"}


def _imports():
    try:
        import stable_baselines3
        import torch
    except ImportError as exc:
        raise SystemExit(
            f"benchmarks/rl.py needs the rl extra (pip install -e .[rl]): {exc}"
        ) from None
    torch.set_num_threads(1)  # the machine is shared: one core a run
    return stable_baselines3, torch


def make_env(task: str, scenario: str, overrides: tuple[str, ...] = ()):
    import gymnasium

    import mambo_sim.envs  # noqa: F401 - registers the ids
    from mambo_sim.envs import MamboEnv

    # the scenario's own episode length, not the registered three_waypoint one
    steps = MamboEnv.episode_steps(scenario, overrides=overrides, control_rate_hz=CONTROL_RATE_HZ)
    return gymnasium.make(
        TASK_IDS[task],
        scenario=scenario,
        overrides=overrides,
        action="attitude",
        control_rate_hz=CONTROL_RATE_HZ,
        max_episode_steps=steps,
    )


def train(
    task: str,
    seed: int,
    steps: int,
    out: Path,
    scenario: str,
    max_minutes: float | None,
    *,
    n_envs: int = N_ENVS,
    n_steps: int | None = None,
    overrides: tuple[str, ...] = (),
) -> Path:
    """PPO on ``task`` for ``steps`` env steps (all copies), then ``evaluate``; the run's
    folder.  ``n_envs`` copies, ``n_steps`` a rollout each (PPO_KW's by default)."""
    sb3, torch = _imports()
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    run_dir = out / f"{task}-s{seed}"
    run_dir.mkdir(parents=True, exist_ok=True)
    vec = DummyVecEnv([lambda: make_env(task, scenario, overrides)] * n_envs)
    vec.seed(seed)  # copy j's first episode seeded seed + j; later ones from its generator
    # running mean/std of the observations and of the discounted return: the -100 end and
    # the 2/s alive term are on scales PPO's value function otherwise chases (VecNormalize)
    vec = VecNormalize(vec, norm_obs=True, norm_reward=True, gamma=PPO_KW["gamma"])
    dt = vec.venv.envs[0].unwrapped.dt
    episodes: list[dict] = []
    start_wall, start_cpu = time.perf_counter(), time.process_time()

    class Curve(BaseCallback):
        """One row per finished training episode (return, crash, time over the tilt bound)."""

        def _on_training_start(self) -> None:
            self.ret = np.zeros(n_envs)
            self.length = np.zeros(n_envs, dtype=int)
            self.over = np.zeros(n_envs)

        def _on_step(self) -> bool:
            infos, dones = self.locals["infos"], self.locals["dones"]
            self.ret += vec.get_original_reward()  # the env's reward, not the normalised one
            self.length += 1
            for j, info in enumerate(infos):
                if info["tilt_over_bound_rad_s"] > 0.0:
                    self.over[j] += dt
                if dones[j]:
                    crashed = bool(info.get("crash_reason"))
                    episodes.append(
                        {
                            "steps": int(self.num_timesteps),
                            "return": float(self.ret[j]),
                            "length": int(self.length[j]),
                            "crashed": crashed,
                            "tilt_over_bound_s": float(self.over[j]),
                            "wall_s": time.perf_counter() - start_wall,
                            "cpu_s": time.process_time() - start_cpu,
                        }
                    )
                    self.ret[j], self.length[j], self.over[j] = 0.0, 0, 0.0
            late = max_minutes is not None and time.perf_counter() - start_wall > 60 * max_minutes
            return not late

        def _on_rollout_end(self) -> None:
            self.rollouts = getattr(self, "rollouts", 0) + 1
            if self.rollouts % 10 == 0:  # keep what is learnt so far if the run is stopped
                save(partial=True)

    kw = dict(PPO_KW)
    if n_steps is not None:
        kw["n_steps"] = n_steps
        kw["batch_size"] = min(kw["batch_size"], n_steps * n_envs)
    model = PPO("MlpPolicy", vec, seed=seed, device="cpu", verbose=0, policy_kwargs=POLICY_KW, **kw)

    def save(*, partial: bool) -> None:
        wall, cpu = time.perf_counter() - start_wall, time.process_time() - start_cpu
        model.save(run_dir / "model.zip")
        vec.save(str(run_dir / "vecnormalize.pkl"))  # the observation statistics it needs
        meta = {
            "task": task,
            "seed": seed,
            "scenario": scenario,
            "overrides": list(overrides),
            "steps_asked": steps,
            "steps_done": int(model.num_timesteps),
            "wall_s": wall,
            "cpu_s": cpu,
            "n_envs": n_envs,
            "ppo": kw,
            "policy": POLICY_KW,
            "control_rate_hz": CONTROL_RATE_HZ,
            "partial": partial,
            "versions": {"stable_baselines3": sb3.__version__, "torch": torch.__version__},
        }
        (run_dir / "curve.json").write_text(json.dumps({"meta": meta, "episodes": episodes}))

    model.learn(total_timesteps=steps, callback=Curve())
    save(partial=False)
    vec.close()
    evaluate(task, run_dir, scenario, model, overrides=overrides)
    return run_dir


def _fly(env, act, seed: int = 0) -> dict:
    """One episode (``seed``) with ``act(obs) -> action``; the Summary and position errors."""
    obs, _ = env.reset(seed=seed)
    while True:
        obs, _, term, trunc, _ = env.step(act(obs))
        if term or trunc:
            break
    res = env.unwrapped.result()
    tr = res.trace
    err = np.sqrt(
        (tr.state.x - tr.reference.x) ** 2
        + (tr.state.y - tr.reference.y) ** 2
        + (tr.state.z - tr.reference.z) ** 2
    )
    s = res.summary.to_json()
    keep = (
        "crashed",
        "crash_reason",
        "sim_time_s",
        "waypoint_errors_m",
        "waypoint_reach_times_s",
        "final_position_error_m",
        "max_position_error_after_s",
        "time_outside_bound_s",
        "max_abs_roll_deg",
        "max_abs_pitch_deg",
        "max_abs_roll_ref_deg",
        "max_abs_pitch_ref_deg",
        "rotor_saturation_s",
        "tracking_frames",
        "tracking_lost_frames",
        "tracking_lost_s",
    )
    out = {k: s.get(k) for k in keep}
    out["max_position_error_m"] = float(err.max())
    out["rms_position_error_m"] = float(np.sqrt(np.mean(err**2)))
    out["max_position_error_after_1s_m"] = float(err[tr.t >= 1.0].max())
    return out


#: The scenario of ``eval --vision`` and its seeds: flights through the camera are chaotic
#: (docs/reproduction.md), so the policy and the baselines are flown on every seed.
VISION_SCENARIO = "three_waypoint_vision"
VISION_SEEDS = 10
CONTROLLERS = ("ppo", "bounded_ude", "pid")


def _fly_all(task: str, run_dir: Path, model, sc: str, over: tuple[str, ...], seed: int) -> dict:
    """The policy (deterministic, the training's observation statistics frozen) and the
    baselines, one episode each of ``sc`` with ``over``, seeded ``seed``, in the same env."""
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from mambo_sim.envs import ControllerPolicy

    env = make_env(task, sc, over)
    norm = VecNormalize.load(
        str(run_dir / "vecnormalize.pkl"), DummyVecEnv([lambda: make_env(task, sc, over)])
    )
    norm.training = False

    def act(o):
        return model.predict(norm.normalize_obs(o), deterministic=True)[0]

    rows = {"ppo": _fly(env, act, seed)}
    for name in CONTROLLERS[1:]:
        policy = ControllerPolicy(env, name)
        env.reset(seed=seed)
        policy.reset()
        rows[name] = _fly(env, policy, seed)
    env.close()
    return rows


def evaluate(
    task: str,
    run_dir: Path,
    scenario: str,
    model=None,
    vision: bool = False,
    overrides: tuple[str, ...] = (),
    vision_seeds: int = VISION_SEEDS,
) -> dict:
    """The trained policy (deterministic) and the baselines, one episode each (seed 0), in
    the same env; ``vision``: also on three_waypoint_vision, every controller on seeds
    0..vision_seeds-1 (the scenario's ``seed`` and its ``ensemble.jitter`` of the initial
    state, as ``mambo-sim ensemble`` flies them), under ``<scenario> seeds`` (a list of
    rows a controller) and ``<scenario> ensemble`` (their distributions, ``_distribution``)."""
    _imports()
    if model is None:
        from stable_baselines3 import PPO

        model = PPO.load(run_dir / "model.zip", device="cpu")
    path = run_dir / "eval.json"
    result = json.loads(path.read_text()) if path.exists() else {}
    result[scenario] = _fly_all(task, run_dir, model, scenario, overrides, 0)
    if vision:
        from mambo_sim.campaigns.ensemble import Jitter
        from mambo_sim.envs.scenarios import resolve_scenario

        base = resolve_scenario(VISION_SCENARIO)
        cfg = getattr(getattr(base, "ensemble", None), "jitter", None)
        jitter = Jitter() if cfg is None else Jitter(cfg.position_m, cfg.velocity_mps, cfg.yaw_deg)
        per: dict[str, list[dict]] = {name: [] for name in CONTROLLERS}
        for s in range(vision_seeds):
            over = (f"seed={s}", *jitter.overrides(base, s))
            for name, row in _fly_all(task, run_dir, model, VISION_SCENARIO, over, s).items():
                per[name].append({"seed": s, **row})
            print(f"{VISION_SCENARIO} seed {s}: done", file=sys.stderr)
        result[f"{VISION_SCENARIO} seeds"] = per
        result[f"{VISION_SCENARIO} ensemble"] = {
            name: _distribution(rows) for name, rows in per.items()
        }
    path.write_text(json.dumps(result, indent=1))
    return result


#: A waypoint counts as reached when its error (the Summary's, when the next one is given
#: or at the end) is within this: issue 28's target.
REACH_M = 0.10


def _distribution(rows: list[dict]) -> dict:
    """Over seeds (``campaigns.ensemble``): the crash rate and the rate of flights that
    reach every waypoint within REACH_M (Wilson 95 %), and quantiles of the worst waypoint
    error, the time outside the bound and the tracking loss."""
    from mambo_sim.campaigns.ensemble import Rate, quantiles

    def worst(r: dict) -> float | None:
        errs = r["waypoint_errors_m"]
        return None if not errs or any(e is None for e in errs) else max(errs)

    return {
        "crashed": Rate.of(r["crashed"] for r in rows).to_json(),
        "all_within_10cm": Rate.of(
            not r["crashed"] and (w := worst(r)) is not None and w <= REACH_M for r in rows
        ).to_json(),
        "worst_waypoint_error_m": quantiles(worst(r) for r in rows).to_json(),
        "time_outside_bound_s": quantiles(r["time_outside_bound_s"] for r in rows).to_json(),
        "tracking_lost_s": quantiles(r["tracking_lost_s"] for r in rows).to_json(),
        "max_position_error_after_1s_m": quantiles(
            r["max_position_error_after_1s_m"] for r in rows
        ).to_json(),
    }


def _binned(steps: np.ndarray, values: np.ndarray, edges: np.ndarray) -> np.ndarray:
    idx = np.digitize(steps, edges) - 1
    return np.array(
        [values[idx == b].mean() if np.any(idx == b) else np.nan for b in range(len(edges) - 1)]
    )


def report(out: Path, figure: Path) -> str:
    """The learning-curve figure and the markdown table of every run under ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = sorted(p for p in out.iterdir() if (p / "curve.json").exists())
    rates: set[str] = set()
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    lines = [
        "| run | env steps | CPU / wall (min) | return (first -> last 10 %) | crash rate "
        "(first -> last 10 %) | time over bound per episode, s (last 10 %) |",
        "|---|---|---|---|---|---|",
    ]
    for run in runs:
        data = json.loads((run / "curve.json").read_text())
        meta, eps = data["meta"], data["episodes"]
        if not eps:
            continue
        rates.add(f"{meta.get('control_rate_hz', 200.0):g}")  # 200 Hz before it was recorded
        st = np.array([e["steps"] for e in eps], dtype=float)
        ret = np.array([e["return"] for e in eps])
        crash = np.array([e["crashed"] for e in eps], dtype=float)
        over = np.array([e["tilt_over_bound_s"] for e in eps])
        edges = np.linspace(0, max(st.max(), 1.0), 21)
        mid = 0.5 * (edges[1:] + edges[:-1])
        colour = {"hover": "tab:blue", "waypoint": "tab:orange"}.get(meta["task"], "tab:gray")
        dash = ("-", "--", ":", "-.")[int(meta["seed"]) % 4]
        for ax, v in zip(axes, (ret, crash, over), strict=True):
            ax.plot(
                mid, _binned(st, v, edges), dash, marker=".", color=colour, label=run.name, ms=4
            )
        k = max(1, len(eps) // 10)
        lines.append(
            f"| {run.name} | {meta['steps_done']:,} | {meta['cpu_s'] / 60:.1f} / "
            f"{meta['wall_s'] / 60:.1f} | {ret[:k].mean():.1f} -> {ret[-k:].mean():.1f} "
            f"| {crash[:k].mean():.2f} -> {crash[-k:].mean():.2f} | "
            f"{over[-k:].mean():.3f} |"
        )
    for ax, title in zip(
        axes,
        ("episode return", "crash rate (lost beyond 2 m included)", "time over the tilt bound (s)"),
        strict=True,
    ):
        ax.set_title(title)
        ax.set_xlabel("env steps")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(
        f"PPO (stable-baselines3) on mambo_sim envs, attitude action, "
        f"{'/'.join(sorted(rates)) or '?'} Hz; means over 5 % bins of training",
        fontsize=10,
    )
    fig.tight_layout()
    figure.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(figure, dpi=110)
    lines += [
        "",
        "| run (scenario) | controller | crashed | waypoint errors (m) | max / rms "
        "position error (m) | max after 1 s (m) | time outside bound (s) | max roll, pitch "
        "(deg) | tracking lost (s) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for run in runs:
        path = run / "eval.json"
        if not path.exists():
            continue
        for sc, rows in json.loads(path.read_text()).items():
            if sc.endswith((" seeds", " ensemble")):  # eval --vision's: the tables below
                continue
            for name, r in rows.items():
                wp = ", ".join("-" if e is None else f"{e:.3f}" for e in r["waypoint_errors_m"])
                lost = "-" if r["tracking_lost_s"] is None else f"{r['tracking_lost_s']:.2f}"
                lines.append(
                    f"| {run.name} ({sc}) | {name} | {r['crashed']} | {wp or '-'} | "
                    f"{r['max_position_error_m']:.3f} / {r['rms_position_error_m']:.3f} "
                    f"| {r['max_position_error_after_1s_m']:.3f} | "
                    f"{r['time_outside_bound_s']:.3f} | {r['max_abs_roll_deg']:.1f}, "
                    f"{r['max_abs_pitch_deg']:.1f} | "
                    f"{lost} |"
                )
    lines += ["", *_seed_table(runs)]
    for run in runs:
        path = run / "eval.json"
        ens = (
            json.loads(path.read_text()).get(f"{VISION_SCENARIO} ensemble")
            if path.exists()
            else None
        )
        if ens:
            lines += ["", *_vision_table(run.name, ens)]
    return "\n".join(lines)


def _q(d: dict, fmt: str = ".3f") -> str:
    """``median (min-max)`` of a ``Quantiles.to_json()``."""
    if d["median"] is None:
        return "-"
    return f"{d['median']:{fmt}} ({d['min']:{fmt}}-{d['max']:{fmt}})"


def _seed_table(runs: list[Path]) -> list[str]:
    """Per task, every seed's evaluation on its training scenario and their distribution
    (median and range over the seeds): the target's figures (hover: the position error over
    the episode; waypoint: every waypoint's error)."""
    from mambo_sim.campaigns.ensemble import Rate, quantiles

    lines = [
        "| task | seeds | crashed (of seeds) | worst waypoint error, m: median (range) | "
        "every waypoint within 10 cm | max position error after 1 s, m: median (range) | "
        "per seed: waypoint errors (m) or max error after 1 s (m) |",
        "|---|---|---|---|---|---|---|",
    ]
    by_task: dict[str, list[tuple[int, dict]]] = {}
    for run in runs:
        path = run / "eval.json"
        if not path.exists():
            continue
        meta = json.loads((run / "curve.json").read_text())["meta"]
        r = json.loads(path.read_text())[meta["scenario"]]["ppo"]
        by_task.setdefault(meta["task"], []).append((int(meta["seed"]), r))
    for task, rows in sorted(by_task.items()):
        rows.sort(key=lambda sr: sr[0])
        dist = _distribution([r for _, r in rows])
        crashed = Rate.of(r["crashed"] for _, r in rows)
        after = quantiles(r["max_position_error_after_1s_m"] for _, r in rows).to_json()
        if task == "waypoint":
            per = "; ".join(
                f"s{s}: "
                + ", ".join("-" if e is None else f"{e:.3f}" for e in r["waypoint_errors_m"])
                for s, r in rows
            )
            worst, within = _q(dist["worst_waypoint_error_m"]), dist["all_within_10cm"]
            within_s = f"{within['k']}/{within['n']}"
        else:
            per = "; ".join(f"s{s}: {r['max_position_error_after_1s_m']:.3f}" for s, r in rows)
            worst, within_s = "-", "-"
        lines.append(
            f"| {task} | {', '.join(str(s) for s, _ in rows)} | {crashed.k}/{crashed.n} | "
            f"{worst} | {within_s} | {_q(after)} | {per} |"
        )
    return lines


def _vision_table(name: str, ens: dict) -> list[str]:
    """``eval --vision``'s distributions over the seeds of three_waypoint_vision."""

    def rate(d: dict) -> str:
        return f"{d['k']}/{d['n']} [{d['ci95'][0]:.2f}, {d['ci95'][1]:.2f}]"

    lines = [
        f"| {name} on {VISION_SCENARIO} | crashed (Wilson 95 %) | every waypoint within 10 cm "
        "| worst waypoint error, m | max error after 1 s, m | time outside bound, s | "
        "tracking lost, s |",
        "|---|---|---|---|---|---|---|",
    ]
    for ctrl, d in ens.items():
        lines.append(
            f"| {ctrl} | {rate(d['crashed'])} | {rate(d['all_within_10cm'])} | "
            f"{_q(d['worst_waypoint_error_m'])} | {_q(d['max_position_error_after_1s_m'])} | "
            f"{_q(d['time_outside_bound_s'])} | {_q(d['tracking_lost_s'], '.2f')} |"
        )
    lines.append("(median (min-max) over the seeds; rates k/n [Wilson 95 %])")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    t = sub.add_parser("train", help="train PPO on one task and seed, then evaluate it")
    t.add_argument("--task", choices=sorted(TASK_IDS), required=True)
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--steps", type=int, default=1_000_000, help="env steps (all copies)")
    t.add_argument("--scenario", default="three_waypoint")
    t.add_argument("--out", type=Path, default=Path("runs/rl"))
    t.add_argument("--max-minutes", type=float, default=None, help="stop training after this")
    e = sub.add_parser("eval", help="evaluate a trained run again")
    e.add_argument("run_dir", type=Path)
    e.add_argument("--vision", action="store_true", help="also on three_waypoint_vision")
    e.add_argument("--vision-seeds", type=int, default=VISION_SEEDS, help="seeds 0..N-1 on vision")
    r = sub.add_parser("report", help="figure and table of the runs under a folder")
    r.add_argument("out", type=Path)
    r.add_argument("--figure", type=Path, default=ROOT / "docs/figures/rl_learning.png")
    a = ap.parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    if a.cmd == "train":
        run_dir = train(a.task, a.seed, a.steps, a.out, a.scenario, a.max_minutes)
        print(json.dumps(json.loads((run_dir / "eval.json").read_text()), indent=1))
    elif a.cmd == "eval":
        meta = json.loads((a.run_dir / "curve.json").read_text())["meta"]
        res = evaluate(
            meta["task"], a.run_dir, meta["scenario"], vision=a.vision, vision_seeds=a.vision_seeds
        )
        print(json.dumps(res, indent=1))
    else:
        print(report(a.out, a.figure))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
