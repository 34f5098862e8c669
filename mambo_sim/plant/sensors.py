"""The measured state the controller sees when a scenario has ``sensors:`` (docs/plant.md).

Model, per physics step i (time t_i = i dt), with N = delay_s / dt and j = max(i - N, 0):

- attitude (phi, theta, psi) and body rates (p, q, r): the true values of step j plus white
  Gaussian noise, at the physics rate (a gyro and its attitude filter);
- Euler-angle rates: from the measured attitude and rates (``frames``), as the flight
  software would compute them;
- position and velocity: a pose estimate refreshed at ``pose_rate_hz`` (the first physics
  step at or after each k / rate) from the true values of step j plus white noise, held in
  between; an update is lost with probability ``pose_dropout`` (the first one never is).

All noise is drawn before the loop from one ``numpy.random.Generator`` seeded from the
scenario seed (or ``sensors.seed``), in a fixed order, so a run is reproducible and one
channel's std does not change another channel's draws.  The per-step function touches plain
floats only.

One source for both loops: ``measure`` (the Python loop) and the compiled loop
(``mambo_sim.fast.kernels.step_chunk``) both call ``pose_sample`` and ``sensor_reading`` on
the arrays ``Sensors`` keeps (the noise, the pose updates); the compiled loop takes the
delayed true state from the rows it has written, ``measure`` from its own queue.
"""

from __future__ import annotations

import functools
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from controllers.base import State
from mambo_sim.errors import ScenarioError
from mambo_sim.plant.frames import euler_rates_from_body_rates

if TYPE_CHECKING:  # annotations only
    from mambo_sim.scenario.spec import Scenario

_new_tuple = tuple.__new__

SENSOR_STREAM = 0x5E4_5025  # SeedSequence spawn key: sensors draw apart from disturbances

MeasureFn = Callable[[int, State], State]


@dataclass(frozen=True)
class Sensors:
    """A built sensor model: the per-step function and what it decided before the loop.

    The per-step arrays are what ``measure`` reads (and what the compiled loop reads in its
    place, ``mambo_sim.fast``): at step i the sample of step j = max(i - delay_steps, 0)
    gets ``attitude_noise[j]`` and ``rate_noise[j]``; where ``refreshed[i]`` the held pose
    becomes that sample plus ``pose_noise[pose_count[i] - 1]``.
    """

    delay_steps: int
    pose_update: np.ndarray  # (n,) bool: the held pose is refreshed at this step
    seed: int
    pose_count: np.ndarray  # (n,) int64: pose updates due up to step i, lost ones included
    pose_noise: np.ndarray  # (updates due, 6): x, y, z, vx, vy, vz noise (paper frame)
    attitude_noise: np.ndarray  # (n, 3) rad: phi, theta, psi
    rate_noise: np.ndarray  # (n, 3) rad/s: p, q, r

    @functools.cached_property
    def measure(self) -> MeasureFn:
        """(step index, true state) -> measured state, for the Python loops: one function
        with its own memory of past states (built on first use, with the arrays as lists of
        floats, which the compiled loop does not need)."""
        return _measure_fn(
            self.delay_steps,
            self.pose_update.tolist(),
            self.pose_count.tolist(),
            self.pose_noise.tolist(),
            self.attitude_noise.tolist(),
            self.rate_noise.tolist(),
        )


def check_scenario(scenario: Scenario) -> None:
    """Cross-field checks of ``sensors:`` against the physics step; ``ScenarioError`` (with
    the field path) if one fails.  Meant for ``scenario.validation.validate``; ``build_sensors``
    runs the same checks in any case."""
    cfg = scenario.sensors
    if cfg is None:
        return
    dt = scenario.physics.timestep_s
    delay_steps(cfg.delay_s, dt)
    if cfg.pose_rate_hz is not None:
        update_steps(cfg.pose_rate_hz, 0, dt)


def delay_steps(delay_s: float, dt: float) -> int:
    """delay_s as a whole number of physics steps; ScenarioError if it is not one."""
    ratio = delay_s / dt
    k = round(ratio)
    if abs(ratio - k) > 1e-6:
        raise ScenarioError(
            f"expected a multiple of the physics step {dt:g} s, got {delay_s:g} s",
            path="sensors.delay_s",
        )
    return int(k)


def steps_at_rate(rate_hz: float, n: int, dt: float) -> np.ndarray:
    """Indices of the first physics step at or after each k / rate_hz (k = 0, 1, ...), below n."""
    k = np.arange(math.floor(n * dt * rate_hz) + 2)
    idx = np.unique(np.ceil(k / (rate_hz * dt) - 1e-9).astype(int))
    return idx[idx < n]


def update_steps(rate_hz: float | None, n: int, dt: float) -> np.ndarray:
    """(n,) bool: True at the first step at or after each k / rate_hz (every step if None)."""
    out = np.zeros(n, dtype=bool)
    if rate_hz is None:
        out[:] = True
        return out
    if rate_hz * dt > 1.0 + 1e-9:
        raise ScenarioError(
            f"expected at most the physics rate {1.0 / dt:g} Hz, got {rate_hz:g}",
            path="sensors.pose_rate_hz",
        )
    out[steps_at_rate(rate_hz, n, dt)] = True
    return out


def build_sensors(scenario: Scenario, n: int, dt: float) -> Sensors | None:
    """The sensor model of a scenario, or None when the controller gets the true state."""
    cfg = scenario.sensors
    if cfg is None:
        return None
    N = delay_steps(cfg.delay_s, dt)
    upd = update_steps(cfg.pose_rate_hz, n, dt)
    seed = cfg.seed if cfg.seed is not None else scenario.seed
    rng = np.random.default_rng(np.random.SeedSequence([seed, SENSOR_STREAM]))
    n_up = int(np.count_nonzero(upd))
    # Fixed draw order; each channel's draws do not depend on any std.
    pos = rng.standard_normal((n_up, 3)) * cfg.position_noise_m
    vel = rng.standard_normal((n_up, 3)) * cfg.velocity_noise_mps
    att = rng.standard_normal((n, 3)) * math.radians(cfg.attitude_noise_deg)
    rate = rng.standard_normal((n, 3)) * math.radians(cfg.rate_noise_degps)
    lost = rng.random(n_up) < cfg.pose_dropout
    if n_up:
        lost[0] = False
    refreshed = upd.copy()
    refreshed[np.flatnonzero(upd)[lost]] = False
    count = np.cumsum(upd, dtype=np.int64)
    pose_noise = np.ascontiguousarray(np.hstack([pos, vel]))
    return Sensors(
        delay_steps=N,
        pose_update=refreshed,
        seed=seed,
        pose_count=count,
        pose_noise=pose_noise,
        attitude_noise=att,
        rate_noise=rate,
    )


def pose_sample(
    m: tuple, e0: float, e1: float, e2: float, e3: float, e4: float, e5: float
) -> tuple:
    """The pose estimate from the true state ``m`` (a ``State`` tuple) plus its noise:
    (x, y, z, vx, vy, vz)."""
    x, y, z, vx, vy, vz, _, _, _, _, _, _, _, _, _ = m
    return (x + e0, y + e1, z + e2, vx + e3, vy + e4, vz + e5)


def sensor_reading(
    m: tuple, pose: tuple, a0: float, a1: float, a2: float, w0: float, w1: float, w2: float
) -> tuple:
    """The measured state (a ``State`` tuple): the held ``pose``, the attitude and body rates
    of the (delayed) true state ``m`` plus noise a and w, the Euler rates from those
    (``frames.euler_rates_from_body_rates``, as the flight software would).  The one source:
    ``measure`` calls it, ``mambo_sim.fast`` compiles it."""
    _, _, _, _, _, _, phi_t, theta_t, psi_t, _, _, _, p_t, q_t, r_t = m
    phi, theta, psi = phi_t + a0, theta_t + a1, psi_t + a2
    p, q, r = p_t + w0, q_t + w1, r_t + w2
    phi_dot, theta_dot, psi_dot = euler_rates_from_body_rates(phi, theta, p, q, r)
    x, y, z, vx, vy, vz = pose
    return (x, y, z, vx, vy, vz, phi, theta, psi, phi_dot, theta_dot, psi_dot, p, q, r)


def _measure_fn(
    N: int, refreshed: list, count: list, pose_noise: list, att: list, rate: list
) -> MeasureFn:
    past: deque = deque(maxlen=N + 1)  # true states of steps max(i - N, 0) .. i
    pose = (0.0,) * 6

    def measure(i: int, s: State) -> State:
        nonlocal pose
        past.append(s)
        m = past[0]  # the sample this step delivers: step max(i - N, 0)
        j = i - N if i >= N else 0
        if refreshed[i]:
            pose = pose_sample(m, *pose_noise[count[i] - 1])
        a, w = att[j], rate[j]
        return _new_tuple(State, sensor_reading(m, pose, a[0], a[1], a[2], w[0], w[1], w[2]))

    return measure
