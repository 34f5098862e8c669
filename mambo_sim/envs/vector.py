"""Many copies of ``MamboEnv`` at once: one ``mujoco.batch.Batch`` steps all their physics.

``make_vector_env`` is the envs' ``vector_entry_point`` (``gymnasium.make_vec``): with a
scenario that batches (``run.eligibility.batch_ineligibility``: no sensors, no plant
effects, world-frame disturbances only) it returns ``MamboVectorEnv``; otherwise a
``gymnasium.vector.SyncVectorEnv`` of ``MamboEnv`` copies, which has the same spaces,
seeding and autoreset.  Copy j of ``reset(seed=s)`` is seeded ``s + j``, as Gymnasium's own
vector envs do, and flies exactly the episode ``MamboEnv.reset(seed=s + j)`` flies (to the
last bits of numpy's transcendental functions: tests/test_envs_vector.py).

The per-step work is ``MamboEnv``'s on (nsim, ...) arrays: the state conversion
(``frames.states_from_mujoco``), the crash rule (``simulate.crash_reason`` for the copies the
cheap screen flags), the action maps and the mixer (eqs 1-4, clipped per rotor), the
disturbance wrench and the reward terms.  Autoreset is Gymnasium's default ``NEXT_STEP``:
the step after a copy's episode ends resets it (its action is ignored, reward 0).
``summaries=True`` keeps every copy's rows, (nsim, physics steps, row width) floats (about
0.5 kB a physics step a copy), for the ``info["summary"]`` of each finished episode.
"""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace
from typing import Any

import gymnasium
import mujoco
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from controllers.base import COMMAND_FIELDS, Reference, State
from mambo_sim.envs.actions import ACTIONS, checked_actions
from mambo_sim.envs.core import MamboEnv, lost_reason
from mambo_sim.envs.reward import DISTANCE_CAP_M, NEAR_LENGTH_M, TERMS
from mambo_sim.fast.kernels import DONE, WARNING
from mambo_sim.plant.disturbances import disturbance_series
from mambo_sim.plant.frames import state_from_mujoco, states_from_mujoco
from mambo_sim.plant.mjlib import timers_off
from mambo_sim.run.eligibility import batch_ineligibility
from mambo_sim.run.metrics import summarize
from mambo_sim.run.simulate import (
    Result,
    RowBuffer,
    caught_mujoco_warnings,
    crash_reason,
    place_at_start,
    warning_crash,
    warning_stats,
)

_NS = len(State._fields)


def _raw_columns(ncommand: int) -> dict[str, slice]:
    """Columns of the rows kept per physics step: the raw MuJoCo state (states are converted
    at the episode's end), then the command with the signals (``ncommand`` columns)."""
    out, at = {}, 0
    for name, w in (
        ("qpos", 7),
        ("qvel", 6),
        ("thrust", 4),
        ("command", ncommand),
        ("thrust_cmd", 4),
        ("sat", 1),
    ):
        out[name] = slice(at, at + w)
        at += w
    return out


def _addresses(d: mujoco.MjData) -> list[int]:
    """The addresses of ``envkernel.ADDRESSES`` in ``d`` (valid while ``d`` lives)."""
    from mambo_sim.fast.envkernel import ADDRESSES
    from mambo_sim.fast.loop import ncon_view

    views = {"ncon": ncon_view(d), "warning": np.asarray(d.warning.number)}
    out = []
    for name in ADDRESSES:
        v = views[name] if name in views else getattr(d, name)
        if name != "warning" and not v.flags["C_CONTIGUOUS"]:
            raise RuntimeError(f"MjData.{name} is not contiguous here")
        out.append(v.ctypes.data)
    if views["warning"].strides != (8,):  # mjWarningStat {int lastinfo; int number;}
        raise RuntimeError("MjData.warning is not int pairs here: unknown MuJoCo layout")
    return out


def vector_ineligibility(scenario) -> str | None:
    """Why ``MamboVectorEnv`` cannot fly this scenario (None: it can): what the batch
    executor cannot (``run.eligibility.batch_ineligibility``: sensors, plant effects,
    vision, body-frame disturbances), or no compiled kernels (``fast.jit``)."""
    from mambo_sim.fast.jit import jit_unavailable
    from mambo_sim.fast.loop import ncon_offset

    why = batch_ineligibility(scenario, "bounded_ude")  # the controller part: n/a
    if why is not None:
        return why
    why = jit_unavailable()
    if why is not None:
        return why
    try:
        ncon_offset()
    except RuntimeError as exc:
        return str(exc)
    return None


def make_vector_env(num_envs: int = 1, **kwargs: Any):
    """The envs' ``vector_entry_point``: ``MamboVectorEnv`` when the scenario batches, else
    a ``SyncVectorEnv`` of ``MamboEnv`` (same arguments as ``MamboEnv``)."""
    kwargs.pop("max_episode_steps", None)  # the scenario's duration decides
    if kwargs.get("record_path") is not None:
        raise ValueError("record_path: recording is for single envs (gymnasium.make)")
    summaries = kwargs.pop("summaries", True)
    probe = MamboEnv(**kwargs)
    if vector_ineligibility(probe.scenario) is None:
        return MamboVectorEnv(num_envs, summaries=summaries, _probe=probe, **kwargs)
    first = [probe]

    def one() -> MamboEnv:
        return first.pop() if first else MamboEnv(**kwargs)

    return MamboSyncVectorEnv([one] * num_envs)


class MamboSyncVectorEnv(gymnasium.vector.SyncVectorEnv):
    """``SyncVectorEnv`` of ``MamboEnv`` whose first unseeded reset seeds copy j with the
    scenario's seed + j, as ``MamboVectorEnv`` does (not every copy with the same seed)."""

    _seeded = False

    def reset(self, *, seed=None, options=None):
        if seed is None and not self._seeded:
            seed = self.envs[0].unwrapped.scenario.seed
        self._seeded = True
        return super().reset(seed=seed, options=options)


class MamboVectorEnv(VectorEnv):
    """``num_envs`` copies of ``MamboEnv(**kwargs)``, each on its own MjData, all stepped by
    one compiled call an env step (``fast.envkernel.env_step``)."""

    metadata: dict[str, Any] = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}  # noqa: RUF012

    def __init__(
        self,
        num_envs: int,
        *,
        summaries: bool = True,
        _probe: MamboEnv | None = None,
        **kwargs: Any,
    ) -> None:
        from mambo_sim.fast.jit import kernels, mj_step_address

        if not (isinstance(num_envs, int) and num_envs >= 1):
            raise ValueError(f"num_envs: expected an integer >= 1, got {num_envs!r}")
        env = _probe if _probe is not None else MamboEnv(**kwargs)
        why = vector_ineligibility(env.scenario)
        if why is not None:
            raise ValueError(
                f"scenario {env.scenario.name!r} does not batch ({why}); "
                "gymnasium.make_vec falls back to SyncVectorEnv"
            )
        if env.record_path is not None:
            raise ValueError("record_path: recording is for single envs (MamboEnv)")
        self.env = env  # the template: scenario, plant, spaces, scaling
        self.num_envs = nsim = num_envs
        self.single_action_space = env.action_space
        self.single_observation_space = env.observation_space
        self.action_space = batch_space(env.action_space, nsim)
        self.observation_space = batch_space(env.observation_space, nsim)
        self.render_mode = None
        self.observation_names = env.observation_names
        self.observation_scale = env.observation_scale
        self._inv_scale = 1.0 / env.observation_scale
        self.metadata = {**self.metadata, "render_fps": env.metadata["render_fps"]}
        self.action_labels = env.action_labels
        sc = env.scenario
        self.scenario = sc
        self.n = env.n
        self.dt = env.dt  # the env step, s
        self.physics_dt = env.physics_dt
        self.k = env.physics_per_step
        plant = env.plant
        self._plant = plant
        m = plant.model
        self._kernel = kernels().env_step
        # one MjData a copy, and the views the kernel reads and writes through
        self._datas = [mujoco.MjData(m) for _ in range(nsim)]
        self._d_addrs = np.array([d._address for d in self._datas], dtype=np.int64)
        self._addr = np.array([_addresses(d) for d in self._datas], dtype=np.int64)
        self._sizes = np.array(
            [m.nq, m.nv, m.nu, m.nbody, len(self._datas[0].warning)], dtype=np.int64
        )
        self._fn, self._m_addr = mj_step_address(), m._address
        self._refs = np.array(env._refs, dtype=float)  # (n + 1, 12)
        self._t = env._t
        self._random_dist = env._random_dist
        self._dists = [env._dist] * nsim
        shared = self._wrench_of(env._dist)
        if self._random_dist:  # each copy its own series
            self._wrench = np.zeros((nsim, self.n, 6))
            self._wrench_idx = np.full(nsim, -1, dtype=np.int64)
        else:
            self._wrench = np.zeros((1, 0, 6)) if shared is None else shared[None]
            self._wrench_idx = np.full(nsim, -1 if shared is None else 0, dtype=np.int64)
        s = env.scaling
        self._kind = ACTIONS.index(env.action_name)
        dt_env = env.physics_dt * env.physics_per_step  # as the single env's action map
        self._scale = np.array(
            [
                s.hover_rotor_N,
                *s.rotor_span_N,
                s.F_hover_N,
                s.F_span_N,
                *s.tau_max_Nm,
                s.max_tilt_rad,
                s.max_yaw_rate_radps * dt_env,
                dt_env,
                env.physics_dt,
            ]
        )
        mixer = plant.mixer
        self._M = np.ascontiguousarray(mixer.matrix, dtype=float)
        self._inv = np.ascontiguousarray(mixer.inverse_matrix, dtype=float)
        self._lo = np.array(mixer.thrust_min_N, dtype=float)
        self._hi = np.array(mixer.thrust_max_N, dtype=float)
        g = sc.controller.gains_values()
        nom = sc.controller.nominal.model()
        self._axes = np.array(
            [
                [g.lambda_eta1, g.k_eta1, 1.0 / g.T_eta1, nom.I_x_kgm2],
                [g.lambda_eta2, g.k_eta2, 1.0 / g.T_eta2, nom.I_y_kgm2],
                [g.lambda_eta3, g.k_eta3, 1.0 / g.T_eta3, nom.I_z_kgm2],
            ]
        )
        self._ude = np.zeros((nsim, 3, 2))
        self._fresh = np.ones(nsim, dtype=bool)
        self._psi_r = np.zeros(nsim)  # the yaw references (actions.Attitude.yaw_reference)
        self._bound = np.array(env.bound_rad, dtype=float)
        self._summaries = bool(summaries)
        # the Trace rows a finished episode is packed into (simulate's RowBuffer)
        self._scratch = RowBuffer(self.n, env.signal_units)
        ncmd = len(COMMAND_FIELDS) + len(env.signal_units)  # command then signals
        self._raw = _raw_columns(ncmd)
        width = self._raw["sat"].stop
        self._rows = np.zeros((nsim, self.n, width)) if summaries else np.zeros((nsim, 0, width))
        self._rngs: list[np.random.Generator] = [
            np.random.default_rng(sc.seed + j) for j in range(nsim)
        ]
        self._seeded = False
        self.episode_seeds = np.zeros(nsim, dtype=np.int64)
        self._idx = np.zeros(nsim, dtype=np.int64)  # physics step of each copy
        self._stop = np.zeros(nsim, dtype=np.int64)
        self._S = np.zeros((_NS, nsim))
        self._prev = np.zeros((nsim, len(self.action_labels)))
        self._crash_reason: list[str | None] = [None] * nsim
        self._crashed = np.zeros(nsim, dtype=bool)
        self._autoreset = np.zeros(nsim, dtype=bool)
        self._excess = np.zeros(nsim)
        self._cmd = np.full((nsim, ncmd), math.nan)  # references no action gives stay NaN
        self._thr = np.zeros((nsim, 4))
        self._sat = np.zeros(nsim, dtype=np.int64)
        self._status = np.zeros(nsim, dtype=np.int64)
        self._true = np.ones(nsim, dtype=bool)
        self._never = np.zeros(nsim, dtype=bool)
        self._ar = np.arange(nsim)
        self._outcome = kernels().env_outcome
        w = env.reward_weights
        self._weights = np.array(
            [w.progress, w.distance, w.tilt, w.action_rate, w.crash, self.dt, w.alive, w.near]
        )
        self._p_start = np.zeros((3, nsim))
        self._terms = np.zeros((len(TERMS), nsim))
        self._d_end = np.zeros(nsim)
        self._lost = np.zeros(nsim, dtype=bool)
        self._obs_buf = np.zeros((nsim, len(self.observation_names)))
        self._tilt = np.zeros(nsim)
        self._reward = np.zeros(nsim)
        self._term = np.zeros(nsim, dtype=bool)
        self._trunc = np.zeros(nsim, dtype=bool)

    # ------------------------------------------------------------------ helpers
    def _wrench_of(self, dist) -> np.ndarray | None:
        """(n, 6) world wrench (z-up) of a DisturbanceSeries, None when it has none."""
        if not dist.active:
            return None
        w = np.zeros((self.n, 6))
        if dist.force_world is not None:
            w[:, :3] = dist.force_world
        if dist.torque_world is not None:
            w[:, 3:] = dist.torque_world
        return w

    def _reset_copy(self, j: int, seed: int | None) -> None:
        """Copy j at the scenario's initial state; its episode seed as ``MamboEnv.reset``."""
        if seed is not None:
            self._rngs[j] = np.random.default_rng(seed)
            ep = int(seed)
        else:
            ep = int(self._rngs[j].integers(0, 2**31 - 1))
        self.episode_seeds[j] = ep
        sc = dataclasses.replace(self.scenario, seed=ep)
        if self._random_dist:
            dist = disturbance_series(sc, self._t, plant_mass_kg=self._plant.mass_kg)
            self._dists[j] = dist
            w = self._wrench_of(dist)
            self._wrench[j] = 0.0 if w is None else w
            self._wrench_idx[j] = -1 if w is None else j
        m, d = self._plant.model, self._datas[j]
        mujoco.mj_resetData(m, d)
        # the copy's model and data under the Plant's names (place_at_start reads these)
        copy_plant: Any = SimpleNamespace(model=m, data=d, hover_ctrl_N=self._plant.hover_ctrl_N)
        state0 = place_at_start(copy_plant, sc)
        mujoco.mj_forward(m, d)
        self._S[:, j] = state_from_mujoco(d.qpos.tolist(), d.qvel.tolist())
        self._idx[j] = 0
        self._prev[j] = 0.0
        self._crash_reason[j] = None
        self._crashed[j] = False
        self._fresh[j] = True
        self._psi_r[j] = state0.psi
        reason = crash_reason(State(*self._S[:, j].tolist()), d)  # a start on the floor
        if reason is not None:
            self._crash(j, reason)

    def _crash(self, j: int, reason: str) -> None:
        self._crash_reason[j] = reason
        self._crashed[j] = True

    def _obs(self) -> np.ndarray:
        S = self._S
        r = self._refs[np.minimum(self._idx, self.n)]
        return np.concatenate([S.T, r[:, :3] - S[:3].T, self._prev], axis=1) * self._inv_scale

    # -------------------------------------------------------------------- reset
    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        """Every copy at the initial state; copy j seeded ``seed + j`` (or ``seed[j]``)."""
        if seed is None and not self._seeded:
            seed = self.scenario.seed
        if seed is None:
            seeds: list[int | None] = [None] * self.num_envs
        elif isinstance(seed, int):
            seeds = [seed + j for j in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed: expected {self.num_envs} seeds, got {len(seeds)}")
        self._seeded = True
        for j, s in enumerate(seeds):
            self._reset_copy(j, s)
        self._autoreset[:] = False
        info = {
            "episode_seed": self.episode_seeds.copy(),
            "_episode_seed": np.ones(self.num_envs, dtype=bool),
        }
        return self._obs(), info

    # --------------------------------------------------------------------- step
    def _physics(self, a: np.ndarray, live: np.ndarray) -> None:
        """One env step of the ``live`` copies in the compiled kernel; the screen's copies
        are named by ``crash_reason`` (and fly on with the held command when it finds none)."""
        np.minimum(self._idx + self.k, self.n, out=self._stop)
        run, fresh = live, self._true
        while True:
            if not self._kernel(
                self._kind,
                run,
                fresh,
                a,
                self._idx,
                self._stop,
                self._fn,
                self._m_addr,
                self._d_addrs,
                self._addr,
                self._sizes,
                self._plant.body,
                self._wrench,
                self._wrench_idx,
                self._scale,
                self._M,
                self._inv,
                self._lo,
                self._hi,
                self._axes,
                self._ude,
                self._fresh,
                self._psi_r,
                self._bound,
                self._cmd,
                self._thr,
                self._sat,
                self._S,
                self._excess,
                self._status,
                self._rows,
            ):
                return  # every copy reached its stop
            flagged = np.flatnonzero(run & (self._status != DONE))
            again = np.zeros(self.num_envs, dtype=bool)
            for j in flagged:  # the end of an episode: rare, one by one
                d = self._datas[j]
                if self._status[j] == WARNING:
                    reason = warning_crash(warning_stats(d))
                else:
                    reason = crash_reason(State(*self._S[:, j].tolist()), d)
                if reason is not None:
                    self._crash(int(j), reason)
                elif self._idx[j] < self._stop[j]:
                    again[j] = True  # the screen's false alarm: fly on
            if not again.any():
                return
            run, fresh = again, self._never

    def step(self, actions):
        a = checked_actions(
            actions, (self.num_envs, len(self.action_labels)), self.action_labels, "actions"
        )
        n = self.n
        resetting = self._autoreset
        if resetting.any():
            for j in np.flatnonzero(resetting):
                self._reset_copy(int(j), None)
        live = ~resetting & ~self._crashed
        np.copyto(self._p_start, self._S[0:3])
        self._excess[:] = 0.0
        # the counters say it all (no stdout, no log file); MuJoCo's profiling clock off
        with caught_mujoco_warnings(), timers_off():
            self._physics(a, live)
        # rewards, lost copies, observations and the ends, as MamboEnv.step, in one compiled call
        maxd = self.env.max_distance_m
        terms, d_end, lost, obs = self._terms, self._d_end, self._lost, self._obs_buf
        tilt, reward = self._tilt, self._reward
        terminated, truncated = self._term, self._trunc
        nlost, nend = self._outcome(
            self._idx,
            n,
            self._S,
            self._p_start,
            self._refs,
            self._prev,
            a,
            resetting,
            self._crashed,
            self._excess,
            self.physics_dt,
            self._weights,
            DISTANCE_CAP_M,
            NEAR_LENGTH_M,
            -1.0 if maxd is None else maxd,
            self._inv_scale,
            terms,
            d_end,
            lost,
            obs,
            tilt,
            reward,
            terminated,
            truncated,
        )
        if nlost:  # the end of an episode: rare, one by one
            for j in np.flatnonzero(lost):
                self._crash(int(j), lost_reason(float(d_end[j]), maxd))
        true = self._true
        named = dict(zip(TERMS, terms.copy(), strict=True))  # rows of one copy
        info: dict[str, Any] = {
            "reward_terms": {**named, **{f"_{k}": true for k in TERMS}},
            "_reward_terms": true,
            "t_s": self._idx * self.physics_dt,
            "_t_s": true,
            "distance_m": d_end.copy(),
            "_distance_m": true,
            "tilt_over_bound_rad_s": tilt.copy(),
            "_tilt_over_bound_rad_s": true,
        }
        terminated, truncated, reward = terminated.copy(), truncated.copy(), reward.copy()
        ended = terminated | truncated
        if nend:
            for j in np.flatnonzero(ended):
                extra: dict[str, Any] = {"crash_reason": self._crash_reason[j]}
                if self._summaries:
                    extra["summary"] = self.result(int(j)).summary.to_json()
                info = self._add_info(info, extra, int(j))
        self._autoreset = ended
        return obs.copy(), reward, terminated, truncated, info

    # ------------------------------------------------------------------ results
    def result(self, j: int) -> Result:
        """Copy j's episode so far as a run's ``Result`` (needs ``summaries=True``)."""
        if not self._summaries:
            raise ValueError("summaries: the rows are kept only with summaries=True")
        k = int(self._idx[j])
        buf = self._scratch
        rows, col, out = self._rows[j, :k], self._raw, buf.COLUMNS
        packed = buf.packed
        packed[:k, out["state"]] = states_from_mujoco(rows[:, col["qpos"]], rows[:, col["qvel"]]).T
        packed[:k, out["command"].start : out["signals"].stop] = rows[:, col["command"]]
        for name in ("thrust_cmd", "thrust", "qpos", "sat"):
            packed[:k, out[name]] = rows[:, col[name]]
        w = self._wrench[self._wrench_idx[j]] if self._wrench_idx[j] >= 0 else None
        if w is not None:
            buf.wrench[:k] = w[:k]
        refs = [Reference(*r) for r in self._refs[:k].tolist()]
        sc = dataclasses.replace(self.scenario, seed=int(self.episode_seeds[j]))
        trace = buf.trace(k, self._t, self._plant, self._dists[j], refs)
        reason = self._crash_reason[j]
        name = f"policy ({self.env.action_name})"
        summary = summarize(
            scenario=sc,
            controller=name,
            trace=trace,
            wall_time_s=0.0,
            crash_reason=reason,
            crash_time_s=(
                ((k - 1) * self.physics_dt if k else 0.0) if reason is not None else None
            ),
            interrupted=False,
        )
        return Result(scenario=sc, controller=name, trace=trace, summary=summary)

    def close_extras(self, **kwargs: Any) -> None:
        self.env.close()
