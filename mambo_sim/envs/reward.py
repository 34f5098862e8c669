"""The env's reward: progress to the reference minus named penalties (docs/envs.md).

Each term is reported on its own in ``info["reward_terms"]``; the reward is their sum.  With
d the true distance (m) to the reference position of the step's end and the sums over the
step's physics steps (dt each), and D = min(d, DISTANCE_CAP_M):

    progress      =  w_progress    (D_start - D_end)                   [1/m]
    distance      = -w_distance    D_end dt_env                        [1/(m s)]
    tilt          = -w_tilt        sum max(|phi| - phi_max, |theta| - theta_max, 0) dt
                                                                       [1/(rad s)]
    action_rate   = -w_action_rate sum_k (a_k - a_prev,k)^2             [-]
    crash         = -w_crash       (1 on the step that crashes)        [-]
    alive         =  w_alive       dt_env (0 on the step that crashes)  [1/s]
    near          =  w_near        exp(-D_end / NEAR_LENGTH_M) dt_env
                                   (0 on the step that crashes)        [1/s]

``tilt`` is the SLAM camera's constraint (the scenario's ``controller.bounds``, the true
attitude): it is zero exactly when the bound holds at every physics step.

The cap keeps a crash the worst outcome of an episode: without it a policy that drifts
away pays without limit (a first PPO run flew 20-70 m off and its 25 s episodes returned
-500 to -720, against about -120 for crashing at once, so crashing paid); with it the
distance terms of an episode cost at most 2 m x 25 s + 10/m x 2 m = 70 < 100.

``alive`` pays for time in the air: w_alive = w_distance x DISTANCE_CAP_M (2/s), so that an
env step within the cap never has a negative alive + distance sum and every step survived
is worth more than the crash that ends it.  Without it (the first version) every reward
of a flight that does not hold its reference is negative, and a longer flight only adds
to the bill: a random policy's hover episodes returned -141 for 17 s in the air and -111
for 3.8 s, crashing early paid, and PPO learnt nothing in 749k steps (docs/envs.md).

``near`` is a bounded bonus for being at the reference: at most w_near (2/s, w_alive's) at
d = 0, e^-1 of it at NEAR_LENGTH_M (0.1 m, the waypoint tolerance PPO has to meet) and
nothing to speak of beyond 0.3 m.  Its slope at d is (w_near / L) exp(-d / L): 20/(m s) at
the reference, 7.4 at 0.1 m, 20 and 7.4 times the distance term's 1/(m s).  Without it a
PPO policy (482k steps) held the first waypoint 0.30 m off, drifting 0.27 m up over 6 s at
an almost constant thrust action: 0.3 m cost 0.3/s of distance against 2/s of alive, and
the returns had flattened (docs/envs.md).  It is >= 0, so a crash still forfeits more.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

TERMS = ("progress", "distance", "tilt", "action_rate", "crash", "alive", "near")

#: Beyond this distance (m) from the reference the distance terms stop growing: twice the
#: paper's largest waypoint step (1 m), so that no flight that still tracks is cut.
DISTANCE_CAP_M = 2.0

#: The length (m) of the ``near`` bonus, exp(-d / NEAR_LENGTH_M): issue 28's waypoint
#: tolerance, so that the bonus is e^-1 of its peak there and its slope largest inside it.
NEAR_LENGTH_M = 0.1


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the reward terms; a term with weight 0 is still reported (it is 0)."""

    progress: float = 10.0
    distance: float = 1.0
    tilt: float = 100.0
    action_rate: float = 0.01
    crash: float = 100.0
    alive: float = 2.0  # = distance x DISTANCE_CAP_M (the module docstring)
    near: float = 2.0  # = alive: holding the reference doubles the pay of a second aloft

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, (int, float)) and v >= 0.0 and v == v and v != float("inf")):
                raise ValueError(
                    f"reward_weights.{f.name}: expected a finite number >= 0, got {v!r}"
                )

    @classmethod
    def of(cls, value: RewardWeights | dict | None) -> RewardWeights:
        """From a ``RewardWeights``, a dict of some of its fields, or None (the defaults)."""
        if value is None:
            return cls()
        if isinstance(value, cls):
            return value
        if isinstance(value, dict):
            unknown = sorted(set(value) - set(TERMS))
            if unknown:
                raise ValueError(
                    f"reward_weights: unknown term {unknown[0]!r}; expected some of "
                    + ", ".join(TERMS)
                )
            return cls(**value)
        raise ValueError(f"reward_weights: expected a dict or RewardWeights, got {value!r}")


def reward_terms(
    w: RewardWeights,
    *,
    d_start: float,
    d_end: float,
    dt_env: float,
    tilt_excess_rad_s: float,
    action_change_sq: float,
    crashed: bool,
) -> dict[str, float]:
    """The named terms of one env step (their sum is the reward)."""
    cap = DISTANCE_CAP_M
    d_start, d_end = min(d_start, cap), min(d_end, cap)
    return {
        "progress": w.progress * (d_start - d_end),
        "distance": -w.distance * d_end * dt_env,
        "tilt": -w.tilt * tilt_excess_rad_s,
        "action_rate": -w.action_rate * action_change_sq,
        "crash": -w.crash if crashed else 0.0,
        "alive": 0.0 if crashed else w.alive * dt_env,
        "near": 0.0 if crashed else w.near * math.exp(-d_end / NEAR_LENGTH_M) * dt_env,
    }
