"""``MamboEnv``: one scenario's plant, disturbances and sensors as a Gymnasium environment.

The step loop is ``mambo_sim.run.simulate``'s, with the controller replaced by the action:
per physics step i it reads the state (``frames.state_from_mujoco``), applies the testbed's
crash rule (``simulate.crash_reason``), measures (``plant.sensors``), applies the disturbance
(``simulate.disturbance_applier``) and plant effects (``plant.aero``), steps MuJoCo and
writes the row of the run's Trace (``simulate.RowBuffer``), so that an episode has the
``Summary`` (``run.metrics``) and the recording (``recording.write_recording``) of a run.
One env step is ``physics rate / control_rate_hz`` physics steps with the action's command
held.  Spaces, units, frames and reward terms: docs/envs.md.
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import gymnasium
import mujoco
import numpy as np
from gymnasium import spaces

from controllers.base import Reference, State
from mambo_sim.envs.actions import ACTIONS, Scaling, checked_actions, make_action_map
from mambo_sim.envs.render import (
    DEFAULT_RENDER_SIZE,
    RENDER_MODES,
    EnvRenderer,
    check_render_mode,
    no_display,
)
from mambo_sim.envs.reward import DISTANCE_CAP_M, TERMS, RewardWeights, reward_terms
from mambo_sim.envs.scenarios import resolve_scenario
from mambo_sim.pipeline.stages import crash_screen
from mambo_sim.plant.aero import plant_effects
from mambo_sim.plant.build import build_plant
from mambo_sim.plant.disturbances import disturbance_series
from mambo_sim.plant.frames import state_from_mujoco
from mambo_sim.plant.mjlib import timers_off
from mambo_sim.plant.sensors import build_sensors
from mambo_sim.run.metrics import summarize
from mambo_sim.run.references import reference_steps
from mambo_sim.run.simulate import (
    Result,
    RowBuffer,
    caught_mujoco_warnings,
    crash_reason,
    disturbance_applier,
    place_at_start,
)

if TYPE_CHECKING:  # annotations only (OpenGL and OpenCV are imported with a vision: block)
    from mambo_sim.run.metrics import Summary
    from mambo_sim.vision.session import VisionSession

TASKS = ("waypoint", "hover")
DEFAULT_CONTROL_RATE_HZ = 200.0  # the paper's loop (the Mambo's flight software)
DEFAULT_MAX_TILT_DEG = 30.0
DEFAULT_MAX_YAW_RATE_DPS = 90.0

#: Observation layout: the seen ``State`` (paper frame), the reference position minus the
#: seen position (NED, m), then the previous action (normalised).
STATE_OBS = State._fields
ERROR_OBS = ("ex", "ey", "ez")

#: The observation's scales (``normalize_obs=True`` divides by them), by quantity: what a
#: hovering or waypoint-flying Mambo reaches, so that the normalised values are O(1).
#: Roll and pitch are scaled by the scenario's bound (1 at the SLAM camera's limit).
POSITION_SCALE_M = 1.0  # the scenarios' room: waypoints within about 1 m of the start
VELOCITY_SCALE_MPS = 1.0  # the paper's flights stay below 1 m/s
YAW_SCALE_RAD = math.pi
RATE_SCALE_RADPS = math.pi  # Euler-angle and body rates
ERROR_SCALE_M = 0.5  # reference minus position: the paper's steps are 0.14-1 m

#: The signals the env records with the ``attitude`` action (the attitude loops' eps and
#: D-hat, ``controllers.cascade.UDESignals`` names); the other actions record none.
ATTITUDE_SIGNALS = {
    "eps_phi": "rad/s",
    "eps_theta": "rad/s",
    "eps_psi": "rad/s",
    "d_hat_phi": "rad/s^2",
    "d_hat_theta": "rad/s^2",
    "d_hat_psi": "rad/s^2",
}


def lost_reason(d_m: float, max_m: float) -> str:
    """The ``crash_reason`` of an episode ended by ``max_distance_m``."""
    return f"lost the reference ({d_m:.2f} m from it, max_distance_m {max_m:g})"


def observation_scales(names: tuple[str, ...], bound_rad: tuple[float, float]) -> np.ndarray:
    """The scale of each observation (docs/envs.md's table): obs = physical value / scale."""
    by_name = {
        "x": POSITION_SCALE_M,
        "y": POSITION_SCALE_M,
        "z": POSITION_SCALE_M,
        "vx": VELOCITY_SCALE_MPS,
        "vy": VELOCITY_SCALE_MPS,
        "vz": VELOCITY_SCALE_MPS,
        "phi": bound_rad[0],
        "theta": bound_rad[1],
        "psi": YAW_SCALE_RAD,
        "ex": ERROR_SCALE_M,
        "ey": ERROR_SCALE_M,
        "ez": ERROR_SCALE_M,
    }
    for k in ("phi_dot", "theta_dot", "psi_dot", "p", "q", "r"):
        by_name[k] = RATE_SCALE_RADPS
    return np.array([by_name.get(k, 1.0) for k in names])  # prev_*: already in [-1, 1]


def _check_rate(control_rate_hz: float, dt: float) -> int:
    """Physics steps per env step; ValueError naming the argument if the rate does not divide."""
    try:
        rate = float(control_rate_hz)
    except (TypeError, ValueError):
        raise ValueError(
            f"control_rate_hz: expected a number in Hz, got {control_rate_hz!r}"
        ) from None
    ratio = 1.0 / (dt * rate) if rate > 0 and math.isfinite(rate) else math.nan
    if not math.isfinite(ratio) or ratio < 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
        raise ValueError(
            f"control_rate_hz: expected a rate that divides the physics rate {1.0 / dt:g} Hz "
            f"evenly, got {control_rate_hz!r}"
        )
    return round(ratio)


class MamboEnv(gymnasium.Env):
    """Fly a scenario's waypoints (``task="waypoint"``) or hold its start (``"hover"``).

    The paper's 73 g Parrot Mambo (models/mambo.xml) in the scenario's world: its plant
    changes, disturbances, sensors and ``vision:``.  Tables and the weights' reasons are in
    docs/envs.md; all quantities are in the paper's frame (NED world, FRD body, Z-Y-X Euler).

    ## Action Space
    ``Box(-1, 1, (4,), float32)``, one of ``ACTIONS`` (``action=``): ``attitude`` (default:
    phi_r, theta_r = a max_tilt, a yaw rate a max_yaw_rate and the collective thrust; the UDE
    attitude loop, eq 30, makes the torques), ``thrust_torques`` (F, tau_phi, tau_theta,
    tau_psi) or ``rotor_thrusts`` (f1..f4).  Thrusts are scaled about hover (a = 0 is the
    plant's hover thrust, |a| = 1 the nearer rotor limit): a zero action holds hover.
    Values outside [-1, 1] are clipped; another shape, a complex dtype or NaN is refused.

    ## Observation Space
    ``Box(-inf, inf, (22,), float64)``: the state the controller would see (measured with
    ``sensors:``), the reference position minus the seen position, the previous action;
    names in ``observation_names``.  With ``normalize_obs`` (default) each is divided by
    ``observation_scale`` (positions 1 m, velocities 1 m/s, roll and pitch the scenario's
    bound, yaw pi, rates pi rad/s, position errors 0.5 m).

    ## Rewards
    The sum of ``TERMS`` (``info["reward_terms"]``): progress to the reference (10/m), its
    distance (-1/(m s)), the time over the roll/pitch bound (-100/(rad s)), the action's
    change (-0.01), a crash (-100), the time alive (2/s: a step within the 2 m cap is
    never worth less than 0) and a bonus near the reference (2/s exp(-d / 0.1 m));
    ``reward_weights=`` changes them.

    ## Starting State
    The scenario's initial state (three_waypoint: hovering at 0.8 m), exactly; the
    episode's seed (``reset(seed=)``) draws sensor noise and random disturbances.

    ## Episode End
    Terminated on the testbed's crash rule (a MuJoCo warning, a non-finite state, a flip
    past 90 deg, a floor contact), checked every physics step, or at the end of a step more
    than ``max_distance_m`` (2 m) from the reference (lost); truncated at the scenario's
    ``duration_s`` (``max_episode_steps`` = duration x ``control_rate_hz``).

    ## Arguments
    ``scenario``: a path, a shipped scenario's name (``three_waypoint``) or a ``Scenario``;
    ``overrides``: ``PATH=VALUE`` edits as ``mambo-sim run --set``; ``action``: one of
    ``ACTIONS``; ``control_rate_hz``: env steps per second, ``dt = 1 / control_rate_hz``
    (the physics rate must be a multiple); ``max_tilt_deg``: the attitude reference at
    |a| = 1; ``max_yaw_rate_dps``: the yaw reference's rate at |a| = 1; ``max_distance_m``:
    end the episode this far from the reference (None: never); ``reward_weights``:
    a dict or ``RewardWeights``; ``normalize_obs``; ``render_mode``: None, ``"rgb_array"``
    (the down and chase cameras side by side, ``render_width`` x ``render_height`` each) or
    ``"human"`` (a window; needs a display); ``record_path``: write each episode to a .rrd
    (``{episode}`` in the name is replaced by the episode number, else episodes after the
    first get ``-<n>`` before the suffix); an existing file is refused unless
    ``record_overwrite``.

    ## Version History
    * v0: the first version.
    """

    metadata: dict[str, Any] = {"render_modes": list(RENDER_MODES), "render_fps": 200}  # noqa: RUF012 - gymnasium's convention

    def __init__(
        self,
        scenario: Any = "three_waypoint",
        *,
        task: str = "waypoint",
        action: str = "attitude",
        control_rate_hz: float = DEFAULT_CONTROL_RATE_HZ,
        max_tilt_deg: float = DEFAULT_MAX_TILT_DEG,
        max_yaw_rate_dps: float = DEFAULT_MAX_YAW_RATE_DPS,
        max_distance_m: float | None = DISTANCE_CAP_M,
        reward_weights: RewardWeights | dict | None = None,
        overrides: tuple[str, ...] | list[str] = (),
        record_path: str | Path | None = None,
        record_overwrite: bool = False,
        normalize_obs: bool = True,
        render_mode: str | None = None,
        render_width: int = DEFAULT_RENDER_SIZE[0],
        render_height: int = DEFAULT_RENDER_SIZE[1],
    ) -> None:
        if task not in TASKS:
            raise ValueError(f"task: expected one of {', '.join(map(repr, TASKS))}, got {task!r}")
        if action not in ACTIONS:
            raise ValueError(
                f"action: expected one of {', '.join(map(repr, ACTIONS))}, got {action!r}"
            )
        check_render_mode(render_mode, render_width, render_height)
        if max_distance_m is not None and not (
            isinstance(max_distance_m, (int, float)) and 0.0 < max_distance_m < math.inf
        ):
            raise ValueError(
                f"max_distance_m: expected a distance > 0 in m or None, got {max_distance_m!r}"
            )
        self.max_distance_m = None if max_distance_m is None else float(max_distance_m)
        if not isinstance(normalize_obs, bool):
            raise ValueError(f"normalize_obs: expected True or False, got {normalize_obs!r}")
        if not (isinstance(max_tilt_deg, (int, float)) and 0.0 < max_tilt_deg < 90.0):
            raise ValueError(f"max_tilt_deg: expected a number in (0, 90), got {max_tilt_deg!r}")
        if not (isinstance(max_yaw_rate_dps, (int, float)) and 0.0 < max_yaw_rate_dps < 1e4):
            raise ValueError(
                f"max_yaw_rate_dps: expected a number in (0, 1e4), got {max_yaw_rate_dps!r}"
            )
        sc = resolve_scenario(scenario, overrides=overrides)
        if task == "hover":  # the same plant and disturbances, the reference held at the start
            sc = dataclasses.replace(sc, reference=dataclasses.replace(sc.reference, waypoints=()))
        if getattr(sc, "camera", None) is not None:
            sc = dataclasses.replace(sc, camera=None)  # images are the CLI's, not the env's
        self.scenario = sc
        self.task = task
        self.action_name = action
        self.render_mode = render_mode
        self.reward_weights = RewardWeights.of(reward_weights)
        self.physics_dt = sc.physics.timestep_s
        self.physics_per_step = _check_rate(control_rate_hz, self.physics_dt)
        self.control_rate_hz = 1.0 / (self.physics_dt * self.physics_per_step)
        self.dt = 1.0 / self.control_rate_hz  # the env step, s (Gymnasium's MuJoCo envs' dt)
        fps = round(self.control_rate_hz)
        self.metadata = {
            **self.metadata,  # "human" only where a window can be shown
            "render_modes": [m for m in RENDER_MODES if m != "human" or no_display() is None],
            "render_fps": fps if abs(fps - self.control_rate_hz) < 1e-9 else self.control_rate_hz,
        }
        self.n = sc.n_steps  # physics steps of an episode
        self.max_episode_steps = math.ceil(self.n / self.physics_per_step)

        self.plant = build_plant(sc)
        self.scaling = Scaling.of_mixer(
            self.plant.mixer,
            hover_rotor_N=self.plant.hover_ctrl_N,
            max_tilt_rad=math.radians(max_tilt_deg),
            max_yaw_rate_radps=math.radians(max_yaw_rate_dps),
        )
        cfg = sc.controller
        self._map = make_action_map(
            action,
            self.scaling,
            gains=cfg.gains_values(),
            nominal=cfg.nominal.model(),
            dt_s=self.physics_dt * self.physics_per_step,
        )
        self.action_labels = self._map.labels
        self.bound_rad = (math.radians(cfg.bounds.roll_deg), math.radians(cfg.bounds.pitch_deg))
        t = np.arange(self.n + 1) * self.physics_dt  # one more: the observation after the last step
        self._t = t[: self.n]
        self._refs = reference_steps(sc, t)
        self._effects = plant_effects(self.plant, sc.plant)
        self._random_dist = any(d.shape == "random" for d in sc.disturbances)
        self._dist = disturbance_series(sc, self._t, plant_mass_kg=self.plant.mass_kg)
        #: the signals recorded after the command (name -> unit)
        self.signal_units = ATTITUDE_SIGNALS if self._map.name == "attitude" else {}
        self._buf = RowBuffer(
            self.n,
            self.signal_units,
            measured=sc.sensors is not None,
            effects=self._effects is not None,
        )

        na = len(self.action_labels)
        prev = tuple(f"prev_{k}" for k in self.action_labels)
        self.observation_names = (*STATE_OBS, *ERROR_OBS, *prev)
        self.normalize_obs = normalize_obs
        #: obs = physical value / observation_scale (all 1 without ``normalize_obs``)
        self.observation_scale = (
            observation_scales(self.observation_names, self.bound_rad)
            if normalize_obs
            else np.ones(len(self.observation_names))
        )
        self._inv_scale = 1.0 / self.observation_scale
        self.action_space = spaces.Box(-1.0, 1.0, shape=(na,), dtype=np.float32)
        self.observation_space = spaces.Box(
            -np.inf, np.inf, shape=(len(self.observation_names),), dtype=np.float64
        )
        self.record_path = None if record_path is None else Path(record_path)
        self.record_overwrite = bool(record_overwrite)
        self.episode = -1  # number of the running episode (0 after the first reset)
        self.episode_seed: int | None = None
        self.last_summary: Summary | None = None  # of the last finished episode
        self._seeded = False
        self._vision: VisionSession | None = None  # with a vision: block
        self._i = 0
        self._done = True
        self._recorded = True
        self._renderer = (
            None
            if render_mode is None
            else EnvRenderer(
                render_mode,
                render_width,
                render_height,
                (cfg.bounds.roll_deg, cfg.bounds.pitch_deg),
                f"{sc.name} / policy ({action})",
            )
        )

    @staticmethod
    def episode_steps(
        scenario: Any = "three_waypoint",
        *,
        overrides: tuple[str, ...] = (),
        control_rate_hz: float = DEFAULT_CONTROL_RATE_HZ,
    ) -> int:
        """Env steps of an episode of ``scenario`` at ``control_rate_hz`` (the env's
        ``max_episode_steps``; for ``gymnasium.make(..., max_episode_steps=)``), no plant built."""
        sc = resolve_scenario(scenario, overrides=overrides)
        return math.ceil(sc.n_steps / _check_rate(control_rate_hz, sc.physics.timestep_s))

    # ------------------------------------------------------------------ episode
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode at the scenario's initial state.

        The episode's random things (sensor noise, random disturbances) take the scenario's
        seed replaced by ``seed``; without one, the first reset uses the scenario's own seed
        and later ones draw a seed from the env's generator (``np_random``).
        """
        if not self._recorded:  # an episode cut short by reset: keep its recording
            self._finish(interrupted=True)
        if seed is None and not self._seeded:
            seed = self.scenario.seed
            self._check_time_limit()
        super().reset(seed=seed)
        self._seeded = True
        ep_seed = int(seed) if seed is not None else int(self.np_random.integers(0, 2**31 - 1))
        self.episode_seed = ep_seed
        sc = dataclasses.replace(self.scenario, seed=ep_seed)
        self._episode_scenario = sc
        if self._random_dist:
            self._dist = disturbance_series(sc, self._t, plant_mass_kg=self.plant.mass_kg)
        self._sensors = build_sensors(sc, self.n + 1, self.physics_dt)
        self._measure = self._sensors.measure if self._sensors is not None else None
        self._close_vision()
        if sc.vision is not None:  # renders and tracks inside the loop
            from mambo_sim.vision.session import build_vision  # OpenGL, OpenCV only then

            self._vision = build_vision(self.plant, sc, self.n + 1, self.physics_dt)
        self._see = self._vision.step if self._vision is not None else None
        self._apply = (
            disturbance_applier(self.plant, self._dist, self._buf.wrench)
            if self._dist.active
            else None
        )

        p = self.plant
        m, d = p.model, p.data
        mujoco.mj_resetData(m, d)
        place_at_start(p, sc)
        mujoco.mj_forward(m, d)
        self._thrusts = [p.hover_ctrl_N] * 4
        self._buf.rows = 0
        self._i = 0
        self._crash_reason: str | None = None
        self._crash_time: float | None = None
        self._wall = 0.0
        self._read()
        self._map.reset(self._seen)
        self._prev = [0.0] * len(self.action_labels)
        self._done = False
        self._recorded = False
        self.episode += 1
        self.last_summary = None
        info = {"episode_seed": ep_seed, "t_s": 0.0}
        if self.render_mode == "human":
            self.render()
        return self._obs(), info

    def _check_time_limit(self) -> None:
        """Warn when gymnasium.make's TimeLimit (the registered ``max_episode_steps``, set for
        three_waypoint at the default rate) differs from this scenario's episode."""
        limit = getattr(self.spec, "max_episode_steps", None)
        if limit is not None and limit != self.max_episode_steps:
            gymnasium.logger.warn(
                f"max_episode_steps={limit} (gymnasium.make's TimeLimit) but this scenario's "
                f"episode is {self.max_episode_steps} steps ({self.scenario.duration_s:g} s at "
                f"{self.control_rate_hz:g} Hz): pass max_episode_steps={self.max_episode_steps}"
                " to gymnasium.make (the env truncates at the scenario's duration itself)"
            )

    def _read(self, warned: list | None = None) -> None:
        """The state at physics step ``_i``: crash rule, then the sensors' measurement.

        ``warned`` is the list ``caught_mujoco_warnings`` fills (None: check the counters)."""
        d = self.plant.data
        qpos = d.qpos.tolist()
        state = state_from_mujoco(qpos, d.qvel.tolist())
        reason = None
        # every loop's cheap screen first (reading the warning counters costs more than the
        # physics step): non-finite, body z below the horizon, a contact; or a caught warning
        if warned is None or crash_screen(state, qpos, d.ncon) or warned:
            reason = crash_reason(state, d)
        self._state, self._qpos = state, qpos
        if reason is not None:
            self._crash_reason = reason
            self._crash_time = float(self._i - 1) * self.physics_dt if self._i else 0.0
            self._seen = state
            return
        seen = state if self._measure is None else self._measure(self._i, state)
        self._seen = seen if self._see is None else self._see(self._i, qpos, state, seen)

    def _obs(self) -> np.ndarray:
        s = self._seen
        r = self._refs[min(self._i, self.n)]
        o = np.array((*s, r.x - s.x, r.y - s.y, r.z - s.z, *self._prev), dtype=np.float64)
        return o * self._inv_scale if self.normalize_obs else o

    def current_reference(self) -> Reference:
        """The reference (paper frame) of the physics step the next action starts at."""
        return self._refs[min(self._i, self.n)]

    @property
    def seen_state(self) -> State:
        """The state the observation holds (measured with sensors, else true; paper frame)."""
        return self._seen

    @property
    def true_state(self) -> State:
        """The true plant state at the current physics step (paper frame)."""
        return self._state

    @property
    def yaw_reference(self) -> float:
        """``attitude``: the yaw reference (rad, NED) the next action's a_2 moves from."""
        return self._map.yaw_reference if self._map.name == "attitude" else math.nan

    def yaw_action(self, psi_r: float) -> float:
        """``attitude``: the a_2 that moves the yaw reference towards ``psi_r`` (clipped)."""
        return self._map.yaw_action(psi_r)

    @property
    def time_s(self) -> float:
        return self._i * self.physics_dt

    # -------------------------------------------------------------------- step
    def step(self, action):
        if self._done:
            raise RuntimeError("step() after the episode ended: call reset() first")
        a = checked_actions(action, self.action_space.shape, self.action_labels).tolist()
        start = time.perf_counter()
        p = self.plant
        d = p.data
        w = self.reward_weights
        s0 = self._state
        crashed = self._crash_reason is not None
        tilt = 0.0
        if not crashed:
            thrusts = self._thrusts
            if self._map.name == "rotor_thrusts":
                thrusts[:] = self._map.thrusts(a)
                F, tp, tt, ts = p.mixer.forward(thrusts)
                head = (F, tp, tt, ts, math.nan, math.nan, math.nan)
                mask = 0
            else:
                head = self._map.command(a, self._seen)
                mask = p.mixer.mix(head[0], head[1], head[2], head[3], thrusts)
            cmd = (*head, *self._tail())
            d.ctrl[:] = thrusts
            # no stdout, no MUJOCO_LOG.TXT; MuJoCo's profiling clock off (plant/mjlib.py)
            with caught_mujoco_warnings() as warned, timers_off():
                tilt = self._physics(cmd, thrusts, mask, warned)
            crashed = self._crash_reason is not None
        self._wall += time.perf_counter() - start

        s = self._state
        r = self._refs[min(self._i, self.n)]
        d_end = math.dist((s.x, s.y, s.z), (r.x, r.y, r.z))
        d_start = math.dist((s0.x, s0.y, s0.z), (r.x, r.y, r.z))
        if not crashed and self.max_distance_m is not None and d_end > self.max_distance_m:
            self._crash_reason = lost_reason(d_end, self.max_distance_m)
            self._crash_time = (self._i - 1) * self.physics_dt
            crashed = True
        change = sum((x - y) ** 2 for x, y in zip(a, self._prev, strict=True))
        terms = reward_terms(
            w,
            d_start=d_start,
            d_end=d_end,
            dt_env=self.physics_per_step * self.physics_dt,
            tilt_excess_rad_s=tilt,
            action_change_sq=change,
            crashed=crashed,
        )
        self._prev = a
        terminated = crashed
        truncated = not crashed and self._i >= self.n
        info: dict[str, Any] = {
            "reward_terms": terms,
            "t_s": self._i * self.physics_dt,
            "distance_m": d_end,
            "tilt_over_bound_rad_s": tilt,
        }
        if terminated or truncated:
            self._done = True
            info["crash_reason"] = self._crash_reason
            info["summary"] = self._finish(interrupted=False).to_json()
        reward = float(sum(terms[k] for k in TERMS))
        if self.render_mode == "human":
            self.render()
        return self._obs(), reward, terminated, truncated, info

    def render(self) -> np.ndarray | None:
        """The down and chase cameras side by side at the current true pose, (render_height,
        2 render_width, 3) uint8 (``rgb_array``); ``human`` shows it in a window (None)."""
        if self.episode < 0:
            raise gymnasium.error.ResetNeeded("render() before reset(): no pose to draw yet")
        if self._renderer is None:
            gymnasium.logger.warn(
                "render() without a render_mode: pass render_mode='rgb_array' to gymnasium.make"
            )
            return None
        s = self._state
        image = self._renderer.frame(self._qpos, self.time_s, s.phi, s.theta)
        if self.render_mode == "human":
            self._renderer.show(image)
            return None
        return image

    def _tail(self) -> tuple:
        """The recorded signals after (F, tau, references): ``ATTITUDE_SIGNALS`` when the env
        flies the attitude loops, none otherwise."""
        if self._map.name != "attitude":
            return ()
        return (*self._map.eps, *self._map.d_hat)

    def _physics(self, cmd: tuple, thrusts: list, mask: int, warned: list) -> float:
        """Up to ``physics_per_step`` physics steps with ``cmd`` held, as simulate's loop;
        stops at a crash.  Returns sum max(|phi| - phi_max, |theta| - theta_max, 0) dt."""
        p = self.plant
        m, d = p.model, p.data
        buf = self._buf
        pack, width = buf.ROW.pack_into, buf.ROW.size
        view = cast(memoryview, buf.view)  # a row buffer's (None only by column)
        # None exactly when there are no effects (effects None) or sensors (b_meas None)
        b_meas, b_eff = buf.measured, cast(np.ndarray, buf.effects)
        apply, effects = self._apply, self._effects
        xfrc, bid = d.xfrc_applied, p.body
        act_force = d.actuator_force
        pmax, tmax = self.bound_rad
        step = mujoco.mj_step
        excess = 0.0
        stop = min(self._i + self.physics_per_step, self.n)
        while True:
            i = self._i
            state, qpos = self._state, self._qpos
            row = apply(i, d, state, xfrc, bid) if apply is not None else None
            if effects is not None:
                e = effects(qpos, d.qvel.tolist(), thrusts, d)
                b_eff[i] = e
                xfrc[bid] = e if row is None else tuple(x + y for x, y in zip(row, e, strict=True))
            step(m, d)
            pack(view, i * width, *state, *cmd, *thrusts, *act_force.tolist(), *qpos, mask)
            if b_meas is not None:
                b_meas[i] = self._seen
            ex = abs(state.phi) - pmax
            ey = abs(state.theta) - tmax
            over = ex if ex > ey else ey
            if over > 0.0:
                excess += over
            self._i = i + 1
            buf.rows = i + 1
            self._read(warned)
            if self._crash_reason is not None or self._i >= stop:
                return excess * self.physics_dt

    # ----------------------------------------------------------------- results
    def result(self, *, interrupted: bool = False) -> Result:
        """The episode so far as a run's ``Result`` (Trace and Summary)."""
        k = self._buf.rows
        sc = self._episode_scenario
        trace = self._buf.trace(k, self._t, self.plant, self._dist, self._refs, self._sensors)
        name = f"policy ({self.action_name})"
        frames = self._vision.frames() if self._vision is not None else None
        summary = summarize(
            scenario=sc,
            controller=name,
            trace=trace,
            wall_time_s=self._wall,
            crash_reason=self._crash_reason,
            crash_time_s=self._crash_time,
            interrupted=interrupted,
            vision=frames,
        )
        return Result(scenario=sc, controller=name, trace=trace, summary=summary, vision=frames)

    def _close_vision(self) -> None:
        if self._vision is not None:
            self._vision.close()
            self._vision = None

    def _finish(self, *, interrupted: bool):
        res = self.result(interrupted=interrupted)
        self.last_summary = res.summary
        self._recorded = True
        if self.record_path is not None:
            from mambo_sim.recording.writer import write_recording  # rerun only when recording

            write_recording(self.episode_path(self.episode), [res], overwrite=self.record_overwrite)
        return res.summary

    def episode_path(self, episode: int) -> Path:
        """Where episode ``episode`` is recorded (``record_path`` must be set)."""
        if self.record_path is None:
            raise ValueError("record_path: not set")
        name = self.record_path.name
        if "{episode}" in name:
            return self.record_path.with_name(name.replace("{episode}", str(episode)))
        if episode == 0:
            return self.record_path
        path = self.record_path
        return path.with_name(f"{path.stem}-{episode}{path.suffix}")

    def close(self) -> None:
        """Writes the recording of an episode still running (as interrupted)."""
        if not self._recorded and self.record_path is not None:
            self._finish(interrupted=True)
        self._recorded = True
        self._close_vision()
        if self._renderer is not None:
            self._renderer.close()
        super().close()
