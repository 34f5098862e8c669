"""The position and yaw reference of a scenario, precomputed for every physics step.

The paper gives its waypoints as steps; ``min_jerk`` moves the reference smoothly over
``transition_s`` with p(s) = p0 + (p1 - p0)(10 s^3 - 15 s^4 + 6 s^5), s = (t - t_i) / T.
A waypoint given while a transition is still running starts its own transition from where
the reference is (its velocity then jumps).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from controllers.base import Reference
from mambo_sim.plant.frames import vec_mujoco_to_paper

if TYPE_CHECKING:  # annotations only
    from mambo_sim.scenario.spec import Scenario


def to_paper_vec(frame: str, v: tuple[float, float, float]) -> tuple[float, float, float]:
    """A world vector of a scenario file in the paper's NED frame."""
    return vec_mujoco_to_paper(*v) if frame == "mujoco" else (v[0], v[1], v[2])


def to_paper_yaw(frame: str, yaw_deg: float) -> float:
    """A yaw angle of a scenario file in the paper's frame, rad (yaw changes sign)."""
    return math.radians(-yaw_deg if frame == "mujoco" else yaw_deg)


class HeldReferences(list):
    """A step profile's references, one a step: a list (``refs[i]`` at list speed in the
    Python loop) that also says which objects it repeats: ``refs[i] is held[held_index[i]]``."""

    def __init__(self, held: list[Reference], index: np.ndarray) -> None:
        super().__init__(map(held.__getitem__, index.tolist()))
        self.held = held
        self.held_index = index

    def table(self, s: slice) -> np.ndarray:
        """References ``s`` as a (rows, 12) float array."""
        rows = np.array(self.held, dtype=float).reshape(len(self.held), len(Reference._fields))
        return rows[self.held_index[s]]


def reference_steps(scenario: Scenario, times: np.ndarray) -> list[Reference]:
    """One ``Reference`` (paper frame) per time in ``times``; shared objects between changes
    (a ``HeldReferences`` for the step profile)."""
    frame = scenario.frame
    ref = scenario.reference
    start = to_paper_vec(frame, scenario.initial.position_m)
    psi = to_paper_yaw(frame, ref.yaw_deg)
    targets = [(w.t_s, to_paper_vec(frame, w.position_m)) for w in ref.waypoints]
    out: list[Reference] = []
    if ref.profile == "step":
        # Step k holds the last waypoint reached, t >= t_k - 1e-12, one at a time in order
        # (a waypoint is not reached before the one before it): found by bisection, not a
        # Python loop over every step (several times faster).
        held = [Reference(*start, psi=psi)] + [Reference(*p, psi=psi) for _, p in targets]
        times = np.asarray(times, dtype=float)
        first = np.searchsorted(times, [tk - 1e-12 for tk, _ in targets], side="left")
        first = np.maximum.accumulate(first) if len(first) else first
        reached = np.searchsorted(first, np.arange(len(times)), side="right")
        return HeldReferences(held, reached)
    T = ref.transition_s
    origin, goal, t0 = start, start, -math.inf
    k = 0
    for t in times:
        while k < len(targets) and t >= targets[k][0] - 1e-12:
            # The new transition starts from wherever the reference is now.
            origin = _min_jerk(origin, goal, t0, T, targets[k][0])[0]
            goal, t0 = targets[k][1], targets[k][0]
            k += 1
        p, v, a = _min_jerk(origin, goal, t0, T, t)
        out.append(Reference(p[0], p[1], p[2], v[0], v[1], v[2], a[0], a[1], a[2], psi))
    return out


def _min_jerk(p0, p1, t0: float, T: float, t: float):
    s = (t - t0) / T
    if s >= 1.0 or s <= 0.0:
        p = p1 if s >= 1.0 else p0
        return tuple(p), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    b = 10 * s**3 - 15 * s**4 + 6 * s**5
    db = (30 * s**2 - 60 * s**3 + 30 * s**4) / T
    ddb = (60 * s - 180 * s**2 + 120 * s**3) / T**2
    d = [p1[i] - p0[i] for i in range(3)]
    return (
        tuple(p0[i] + d[i] * b for i in range(3)),
        tuple(d[i] * db for i in range(3)),
        tuple(d[i] * ddb for i in range(3)),
    )
