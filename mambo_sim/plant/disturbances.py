"""Disturbances as precomputed time series, applied to the plant as an external wrench.

Everything that depends on time alone is computed once, before the loop, as arrays; in the
loop only the body-frame parts are rotated by the current attitude.  Kinds:

- ``force`` (N) and ``torque`` (N m) in the scenario's world or body frame;
- ``accel_xi`` (m/s^2): the paper's d_xi of eqs (8)-(10), applied exactly as the force
  m * d_xi in the world frame;
- ``accel_eta`` (rad/s^2): the paper's d_eta of eqs (5)-(7), added exactly to the Euler
  angle accelerations by the body torque I W(phi, theta)^-1 d_eta (W maps body rates to
  Euler rates), computed every step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from mambo_sim.plant.frames import vec_mujoco_to_paper

if TYPE_CHECKING:  # annotations only
    from mambo_sim.scenario.spec import Scenario


def shape_values(d, t: np.ndarray, *, seed: int) -> np.ndarray:
    """s(t) of one disturbance: (n,) for deterministic shapes, (n, 3) for ``random``."""
    start = d.start_s
    end = math.inf if d.end_s is None else d.end_s
    on = (t >= start) & (t < end)
    tau = t - start
    if d.shape in ("constant", "step"):
        return on.astype(float)
    if d.shape == "ramp":
        return np.where(on, np.clip(tau / d.duration_s, 0.0, 1.0), 0.0)
    if d.shape == "sine":
        return np.where(on, np.sin(2 * np.pi * tau / d.period_s + math.radians(d.phase_deg)), 0.0)
    if d.shape == "gust":  # 1 - cos gust, peak 1 at the middle of duration_s
        inside = on & (tau < d.duration_s)
        return np.where(inside, 0.5 * (1.0 - np.cos(2 * np.pi * tau / d.duration_s)), 0.0)
    if d.shape == "impulse":  # rectangle of width duration_s and area 1: vector is the impulse
        inside = on & (tau < d.duration_s)
        return np.where(inside, 1.0 / d.duration_s, 0.0)
    if d.shape == "random":
        return (
            band_limited_noise(
                len(t), float(t[1] - t[0]) if len(t) > 1 else 1.0, d.bandwidth_hz, seed=seed
            )
            * on[:, None]
        )
    raise ValueError(f"unknown disturbance shape {d.shape!r}")


def band_limited_noise(n: int, dt: float, bandwidth_hz: float, *, seed: int) -> np.ndarray:
    """(n, 3) Gaussian noise, low-passed (2nd-order Butterworth, zero phase) to ``bandwidth_hz``,
    scaled to unit standard deviation per axis over the run."""
    from scipy import signal  # only when used: scipy.signal's import costs seconds

    rng = np.random.default_rng(seed)
    white = rng.standard_normal((n, 3))
    nyq = 0.5 / dt
    if bandwidth_hz >= nyq or n < 16:
        out = white
    else:
        sos = signal.butter(2, bandwidth_hz / nyq, output="sos")
        out = signal.sosfiltfilt(sos, white, axis=0)
    std = out.std(axis=0)
    std[std == 0] = 1.0
    return out / std


@dataclass(frozen=True)
class DisturbanceSeries:
    """Per-step disturbance parts in MuJoCo's frames (world z-up, body FLU), or None when absent."""

    force_world: list | None  # (fx, fy, fz) N per step
    torque_world: list | None  # N m per step
    force_body: list | None  # N per step, FLU body
    torque_body: list | None  # N m per step, FLU body
    accel_eta: list | None  # (d_phi, d_theta, d_psi) rad/s^2 per step, paper frame

    @property
    def active(self) -> bool:
        return any(
            v is not None
            for v in (
                self.force_world,
                self.torque_world,
                self.force_body,
                self.torque_body,
                self.accel_eta,
            )
        )


def disturbance_series(
    scenario: Scenario, t: np.ndarray, *, plant_mass_kg: float
) -> DisturbanceSeries:
    """Sum every disturbance of a scenario into per-step arrays."""
    n = len(t)
    parts = {k: np.zeros((n, 3)) for k in ("fw", "tw", "fb", "tb", "eta")}
    used = set()
    for i, d in enumerate(scenario.disturbances):
        seed = d.seed if d.seed is not None else scenario.seed + 1000 + i
        s = shape_values(d, t, seed=seed)
        values = (s[:, None] if s.ndim == 1 else s) * np.asarray(d.vector, dtype=float)
        if d.kind == "accel_eta":
            parts["eta"] += values
            used.add("eta")
            continue
        if d.kind == "accel_xi":  # paper NED acceleration -> MuJoCo world force
            key, vec = "fw", values * plant_mass_kg
            paper = True
        else:
            key = ("f" if d.kind == "force" else "t") + ("w" if d.frame == "world" else "b")
            vec, paper = values, scenario.frame == "paper"
        if paper:  # NED/FRD -> z-up/FLU: (x, y, z) -> (x, -y, -z)
            vec = vec * np.array(vec_mujoco_to_paper(1.0, 1.0, 1.0))
        parts[key] += vec
        used.add(key)

    def rows(key):
        return [tuple(r) for r in parts[key].tolist()] if key in used else None

    return DisturbanceSeries(rows("fw"), rows("tw"), rows("fb"), rows("tb"), rows("eta"))
