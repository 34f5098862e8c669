"""Many copies of ``MamboEnv`` at once: one ``mujoco.batch.Batch`` steps all their physics.

``make_vector_env`` is the envs' ``vector_entry_point`` (``gymnasium.make_vec``): with a
scenario that batches (``campaigns.batch.batch_ineligibility``: no sensors, no plant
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
from controllers.cascade import remainder_2pi
from mambo_sim.campaigns.batch import batch_ineligibility
from mambo_sim.envs.core import MamboEnv
from mambo_sim.envs.reward import TERMS
from mambo_sim.plant.disturbances import disturbance_series
from mambo_sim.plant.frames import mujoco_from_state, state_from_mujoco, states_from_mujoco
from mambo_sim.plant.mjlib import timers_off
from mambo_sim.run.metrics import summarize
from mambo_sim.run.simulate import (
    Result,
    RowBuffer,
    caught_mujoco_warnings,
    crash_reason,
    initial_state,
    warning_crash,
)

_NS = len(State._fields)


def _raw_columns(ncommand: int) -> dict[str, slice]:
    """Columns of the rows kept per physics step: the raw MuJoCo state (states are converted
    at the episode's end), then the command with the signals (``ncommand`` columns)."""
    out, at = {}, 0
    for name, w in (("qpos", 7), ("qvel", 6), ("thrust", 4), ("command", ncommand),
                    ("thrust_cmd", 4), ("sat", 1)):  # fmt: skip
        out[name] = slice(at, at + w)
        at += w
    return out


def make_vector_env(num_envs: int = 1, **kwargs: Any):
    """The envs' ``vector_entry_point``: ``MamboVectorEnv`` when the scenario batches, else
    a ``SyncVectorEnv`` of ``MamboEnv`` (same arguments as ``MamboEnv``)."""
    kwargs.pop("max_episode_steps", None)  # the scenario's duration decides
    if kwargs.get("record_path") is not None:
        raise ValueError("record_path: recording is for single envs (gymnasium.make)")
    summaries = kwargs.pop("summaries", True)
    probe = MamboEnv(**kwargs)
    if batch_ineligibility(probe.scenario, "bounded_ude") is None:  # controller part: n/a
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
    """``num_envs`` copies of ``MamboEnv(**kwargs)`` stepped by one ``mujoco.batch.Batch``."""

    metadata: dict[str, Any] = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}  # noqa: RUF012

    def __init__(self, num_envs: int, *, summaries: bool = True, _probe: MamboEnv | None = None,
                 **kwargs: Any) -> None:  # fmt: skip
        from mujoco.batch import Batch

        if not (isinstance(num_envs, int) and num_envs >= 1):
            raise ValueError(f"num_envs: expected an integer >= 1, got {num_envs!r}")
        env = _probe if _probe is not None else MamboEnv(**kwargs)
        why = batch_ineligibility(env.scenario, "bounded_ude")  # the controller part: n/a
        if why is not None:
            raise ValueError(f"scenario {env.scenario.name!r} does not batch ({why}); "
                             "gymnasium.make_vec falls back to SyncVectorEnv")  # fmt: skip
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
        self.action_labels = env.action_labels
        sc = env.scenario
        self.scenario = sc
        self.n = env.n
        self.dt = env.dt
        self.k = env.physics_per_step
        plant = env.plant
        self._plant = plant
        m = plant.model
        self._batch = b = Batch(m, nsim, nthread=1)  # two threads were slower on 2 cores
        self._qpos, self._qvel, self._ctrl = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl")
        self._ncon, self._force = b.bind("ncon"), b.bind("actuator_force")
        self._act = b.bind("act") if m.na else None
        self._xfrc = b.bind("xfrc_applied")
        self._warn_n = b.warning[:, :, 1]  # live MuJoCo warning counters, (nsim, mjNWARNING)
        self._refs = np.array(env._refs, dtype=float)  # (n + 1, 12)
        self._t = env._t
        self._random_dist = env._random_dist
        self._wrench_shared = None if self._random_dist else self._wrench_of(env._dist)
        self._wrench = np.zeros((nsim, self.n, 6)) if self._random_dist else None
        self._dists = [env._dist] * nsim
        # the mixer (mixer.Mixer.mix) as arrays; the attitude loop's gains
        self._inv = plant.mixer.inverse_matrix
        self._M = plant.mixer.matrix
        self._lo = np.array(plant.mixer.thrust_min_N)
        self._hi = np.array(plant.mixer.thrust_max_N)
        self._bits = np.array([1, 2, 4, 8])
        s = env.scaling
        self._tau_max = np.array(s.tau_max_Nm)
        if env.action_name == "attitude":
            g = sc.controller.gains_values()
            nom = sc.controller.nominal.model()
            self._lam = np.array([g.lambda_eta1, g.lambda_eta2, g.lambda_eta3])[:, None]
            self._kk = np.array([g.k_eta1, g.k_eta2, g.k_eta3])[:, None]
            self._iT = np.array([1.0 / g.T_eta1, 1.0 / g.T_eta2, 1.0 / g.T_eta3])[:, None]
            self._I = np.array([nom.I_x_kgm2, nom.I_y_kgm2, nom.I_z_kgm2])[:, None]
            self._eps0 = np.zeros((3, nsim))
            self._acc = np.zeros((3, nsim))
            self._eps = np.zeros((3, nsim))
            self._fresh = np.ones(nsim, dtype=bool)
        self._summaries = bool(summaries)
        # the Trace rows a finished episode is packed into (simulate's RowBuffer)
        self._scratch = RowBuffer(self.n, env.signal_units)
        ncmd = len(COMMAND_FIELDS) + len(env.signal_units)  # command then signals
        self._raw = _raw_columns(ncmd)
        width = self._raw["sat"].stop
        self._rows = np.zeros((nsim, self.n, width)) if summaries else None
        self._rngs: list[np.random.Generator] = [np.random.default_rng(sc.seed + j)
                                                 for j in range(nsim)]  # fmt: skip
        self._seeded = False
        self.episode_seeds = np.zeros(nsim, dtype=np.int64)
        self._idx = np.zeros(nsim, dtype=np.int64)  # physics step of each copy
        self._S = np.zeros((_NS, nsim))
        self._prev = np.zeros((nsim, len(self.action_labels)))
        self._crash_reason: list[str | None] = [None] * nsim
        self._autoreset = np.zeros(nsim, dtype=bool)
        self._blk = np.zeros((nsim, width))
        self._excess = np.zeros(nsim)
        self._quat = np.zeros((self.k, nsim, 4))  # attitude of each row of an env step
        self._valid = np.zeros((self.k, nsim), dtype=bool)
        self._cmd = np.full((ncmd, nsim), math.nan)  # references no action gives stay NaN
        self._sat = np.zeros(nsim, dtype=np.int64)
        self._ar = np.arange(nsim)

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
        b = self._batch
        b.reset(ids=[j], stage=mujoco.mjtStage.mjSTAGE_NONE)
        qpos0, qvel0 = mujoco_from_state(initial_state(sc))
        hover = self._plant.hover_ctrl_N
        self._qpos[j] = qpos0
        self._qvel[j] = qvel0
        self._ctrl[j] = hover
        if self._act is not None:
            self._act[j] = hover
        b.forward(ids=[j])
        self._idx[j] = 0
        self._prev[j] = 0.0
        self._crash_reason[j] = None
        if self.env.action_name == "attitude":
            self._fresh[j] = True

    def _read(self, ids: np.ndarray) -> None:
        """States of every copy; the crash rule for ``ids`` (simulate's screen, then its
        ``crash_reason``)."""
        S = states_from_mujoco(self._qpos, self._qvel, out=self._S)
        q = self._qpos
        screen = ~np.isfinite(S[0] + S[2] + S[5] + S[6] + S[12]) | (
            q[:, 4] * q[:, 4] + q[:, 5] * q[:, 5] > 0.5) | (self._ncon != 0)  # fmt: skip
        for j in ids[screen[ids]]:
            reason = crash_reason(State(*S[:, j].tolist()), self._contacts(j))
            if reason is not None:
                self._crash_reason[j] = reason

    def _contacts(self, j: int) -> SimpleNamespace:
        """What ``crash_reason`` reads of copy j's MjData; its warnings are checked after each
        physics step (``_physics``)."""
        return SimpleNamespace(ncon=int(self._ncon[j]), warning=())

    def _obs(self) -> np.ndarray:
        S = self._S
        r = self._refs[np.minimum(self._idx, self.n)]
        return np.concatenate([S.T, r[:, :3] - S[:3].T, self._prev], axis=1)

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
        self._read(self._ar)
        self._autoreset[:] = False
        info = {"episode_seed": self.episode_seeds.copy(),
                "_episode_seed": np.ones(self.num_envs, dtype=bool)}  # fmt: skip
        return self._obs(), info

    # --------------------------------------------------------------------- step
    def _commands(self, a: np.ndarray, live: np.ndarray) -> np.ndarray:
        """(4, nsim) rotor thrusts for the actions; fills the Command rows ``_cmd`` and the
        saturation bits ``_sat``.  The attitude loops of copies not ``live`` stay as they are."""
        env, s = self.env, self.env.scaling
        cmd = self._cmd
        if env.action_name == "rotor_thrusts":
            thr = self._lo[:, None] + 0.5 * (a.T + 1.0) * (self._hi - self._lo)[:, None]
            cmd[0:4] = self._M @ thr
            self._sat[:] = 0
            return thr
        F = s.F_min_N + 0.5 * (a[:, -1 if env.action_name == "attitude" else 0] + 1.0) * (
            s.F_max_N - s.F_min_N)  # fmt: skip
        cmd[0] = F
        if env.action_name == "thrust_torques":
            cmd[1:4] = a[:, 1:4].T * self._tau_max[:, None]
        else:  # the UDE attitude loop, eq (30), per axis as controllers.ude.attitude_axis
            S = self._S
            tilt = s.max_tilt_rad
            ref = np.stack([a[:, 0] * tilt, a[:, 1] * tilt, a[:, 2] * math.pi])
            e = ref - S[6:9]
            e[2] = [remainder_2pi(v) for v in e[2].tolist()]  # the cascade's own wrap
            e_dot = -S[9:12]
            lam, kk = self._lam, self._kk
            eps = lam * e + e_dot
            fresh = self._fresh & live
            if fresh.any():
                self._eps0[:, fresh] = eps[:, fresh]
                self._acc[:, fresh] = 0.0
                self._fresh[fresh] = False
            acc = np.where(live, self._acc + kk * eps * (self.dt * self.k), self._acc)
            self._acc = acc
            u_d = self._iT * (eps - self._eps0 + acc)
            cmd[1:4] = self._I * (kk * eps + lam * e_dot + 0.0 + u_d)
            cmd[4:7] = ref
            cmd[7:10] = eps  # the signals, in core.ATTITUDE_SIGNALS' order
            cmd[10:13] = -u_d
        A = self._inv  # eqs (1)-(4) inverted, in mixer.Mixer.mix's order
        req = A[:, 0:1] * cmd[0] + A[:, 1:2] * cmd[1] + A[:, 2:3] * cmd[2] + A[:, 3:4] * cmd[3]
        lo, hi = self._lo[:, None], self._hi[:, None]
        low, high = req < lo, req > hi
        self._sat[:] = ((low | high) * self._bits[:, None]).sum(axis=0)
        return np.where(low, lo, np.where(high, hi, req))

    def _physics(self, ids: np.ndarray, thr: np.ndarray, stop: np.ndarray) -> None:
        """Physics steps of copies ``ids`` up to ``stop`` (each), with the commands held.

        Per physics step only what cannot wait: the disturbance wrench, the crash screen
        (simulate's, on the raw qpos/qvel; ``crash_reason`` for the flagged copies), and one row
        [qpos | qvel | actuator force | command | thrusts | bits] a copy; the attitude for
        the tilt term is converted once an env step, the states once at its end (``_read``)
        and for the Trace (``result``).
        """
        b = self._batch
        qpos, qvel, ncon = self._qpos, self._qvel, self._ncon
        idx = self._idx
        rows, blk, raw = self._rows, self._blk, self._raw
        if rows is not None:
            blk[:, raw["command"]] = self._cmd.T
            blk[:, raw["thrust_cmd"]] = thr.T
            blk[:, raw["sat"]] = self._sat[:, None]
        bid = self._plant.body
        shared, own = self._wrench_shared, self._wrench
        quat, valid = self._quat, self._valid
        valid[:] = False
        nsim = self.num_envs
        full = len(ids) == nsim
        sel: np.ndarray | slice = slice(None) if full else ids  # views when all copies fly
        rid = self._ar if full else ids  # row index paired with ``at``
        step_ids = None if full else ids.astype(np.int32)
        j = 0
        while True:
            at = idx[sel]
            if shared is not None:
                self._xfrc[sel, bid, :] = shared[at]
            elif own is not None:
                self._xfrc[sel, bid, :] = own[rid, at]
            quat[j] = qpos[:, 3:7]  # the pre-step attitude of the row
            valid[j, sel] = True
            if rows is not None:
                blk[:, raw["qpos"]] = qpos
                blk[:, raw["qvel"]] = qvel
            b.step(step_ids)
            if rows is not None:
                blk[:, raw["thrust"]] = self._force
                rows[rid, at] = blk[sel]
            at += 1
            idx[sel] = at
            j += 1
            q = qpos[sel]
            screen = ~np.isfinite(q.sum(axis=1) + qvel[sel].sum(axis=1))
            screen |= q[:, 4] * q[:, 4] + q[:, 5] * q[:, 5] > 0.5
            screen |= ncon[sel] != 0
            gone = at >= stop[sel]
            warned = self._warn_n[sel].any(axis=1)
            if warned.any():  # simulate's rule: a MuJoCo warning is a crash, and comes first
                for pos in np.flatnonzero(warned):
                    c = pos if step_ids is None else ids[pos]
                    self._crash_reason[c] = warning_crash(self._batch.warning[c])
                    gone[pos] = True
                screen &= ~warned
            if screen.any():
                for pos in np.flatnonzero(screen):
                    c = pos if step_ids is None else ids[pos]
                    state = state_from_mujoco(qpos[c].tolist(), qvel[c].tolist())
                    reason = crash_reason(state, self._contacts(c))
                    if reason is not None:
                        self._crash_reason[c] = reason
                        gone[pos] = True
            if gone.any():
                ids = rid[~gone]
                if not len(ids):
                    break
                sel, rid, step_ids = ids, ids, ids.astype(np.int32)
        # tilt of every row of this env step, from the quaternion as frames.state_from_mujoco
        qq = quat[:j]
        w, x, y, z = qq[..., 0], qq[..., 1], -qq[..., 2], -qq[..., 3]
        phi = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
        theta = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
        pmax, tmax = self.env.bound_rad
        e = np.maximum(np.abs(phi) - pmax, np.abs(theta) - tmax)
        self._excess += np.where(valid[:j], np.maximum(e, 0.0), 0.0).sum(axis=0)

    def step(self, actions):
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (self.num_envs, len(self.action_labels)):
            raise ValueError(f"actions: expected shape {(self.num_envs, len(self.action_labels))}, "
                             f"got {a.shape}")  # fmt: skip
        if not np.all(np.isfinite(a)):
            raise ValueError("actions: expected finite values in [-1, 1]")
        a = np.clip(a, -1.0, 1.0)
        nsim, n, dt = self.num_envs, self.n, self.dt
        resetting = self._autoreset.copy()
        for j in np.flatnonzero(resetting):
            self._reset_copy(int(j), None)
        if resetting.any():
            self._read(np.flatnonzero(resetting))
        crashed0 = np.array([r is not None for r in self._crash_reason])
        live = ~resetting & ~crashed0
        S = self._S
        p_start = S[0:3].copy()
        thr = self._commands(a, live)
        self._ctrl[live] = thr.T[live]
        self._excess[:] = 0.0
        ids = np.flatnonzero(live)
        if len(ids):
            # the counters say it all (no stdout, no log file); MuJoCo's profiling clock off
            with caught_mujoco_warnings(), timers_off():
                self._physics(ids, thr, np.minimum(self._idx + self.k, n))
        self._read(self._ar[live])
        excess = self._excess * dt

        # rewards, as MamboEnv.step: distances to the reference of each copy's step end
        w = self.env.reward_weights
        r = self._refs[np.minimum(self._idx, n)][:, :3].T
        d_end = np.sqrt(((S[0:3] - r) ** 2).sum(axis=0))
        d_start = np.sqrt(((p_start - r) ** 2).sum(axis=0))
        change = ((a - self._prev) ** 2).sum(axis=1)
        crashed = np.array([c is not None for c in self._crash_reason]) & ~resetting
        terms = {
            "progress": w.progress * (d_start - d_end),
            "distance": -w.distance * d_end * (self.k * dt),
            "tilt": -w.tilt * excess,
            "action_rate": -w.action_rate * change,
            "crash": np.where(crashed, -w.crash, 0.0),
        }
        reward = sum(terms[k] for k in TERMS)
        truncated = ~crashed & (self._idx >= n) & ~resetting
        terminated = crashed
        for arr in terms.values():
            arr[resetting] = 0.0
        reward[resetting] = 0.0
        self._prev[~resetting] = a[~resetting]
        true = np.ones(nsim, dtype=bool)
        info: dict[str, Any] = {
            "reward_terms": {**terms, **{f"_{k}": true for k in TERMS}}, "_reward_terms": true,
            "t_s": self._idx * dt, "_t_s": true,
            "distance_m": d_end, "_distance_m": true,
            "tilt_over_bound_rad_s": excess, "_tilt_over_bound_rad_s": true,
        }  # fmt: skip
        ended = terminated | truncated
        for j in np.flatnonzero(ended):
            extra: dict[str, Any] = {"crash_reason": self._crash_reason[j]}
            if self._summaries:
                extra["summary"] = self.result(int(j)).summary.to_json()
            info = self._add_info(info, extra, int(j))
        self._autoreset = ended
        return self._obs(), reward, terminated, truncated, info

    # ------------------------------------------------------------------ results
    def result(self, j: int) -> Result:
        """Copy j's episode so far as a run's ``Result`` (needs ``summaries=True``)."""
        if self._rows is None:
            raise ValueError("summaries: the rows are kept only with summaries=True")
        k = int(self._idx[j])
        buf = self._scratch
        rows, col, out = self._rows[j, :k], self._raw, buf.COLUMNS
        packed = buf.packed
        packed[:k, out["state"]] = states_from_mujoco(rows[:, col["qpos"]], rows[:, col["qvel"]]).T
        packed[:k, out["command"].start : out["signals"].stop] = rows[:, col["command"]]
        for name in ("thrust_cmd", "thrust", "qpos", "sat"):
            packed[:k, out[name]] = rows[:, col[name]]
        w = self._wrench_shared if self._wrench is None else self._wrench[j]
        if w is not None:
            buf.wrench[:k] = w[:k]
        refs = [Reference(*r) for r in self._refs[:k].tolist()]
        sc = dataclasses.replace(self.scenario, seed=int(self.episode_seeds[j]))
        trace = buf.trace(k, self._t, self._plant, self._dists[j], refs)
        reason = self._crash_reason[j]
        name = f"policy ({self.env.action_name})"
        summary = summarize(scenario=sc, controller=name, trace=trace, wall_time_s=0.0,
                            crash_reason=reason,
                            crash_time_s=(((k - 1) * self.dt if k else 0.0)
                                          if reason is not None else None),
                            interrupted=False)  # fmt: skip
        return Result(scenario=sc, controller=name, trace=trace, summary=summary)

    def close_extras(self, **kwargs: Any) -> None:
        self.env.close()
