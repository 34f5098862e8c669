"""Gymnasium environments of the testbed (docs/envs.md).

Importing this package registers ``mambo_sim/Waypoint-v0`` and ``mambo_sim/Hover-v0``::

    import gymnasium
    import mambo_sim.envs  # noqa: F401 - registers the envs

    env = gymnasium.make("mambo_sim/Waypoint-v0", scenario="three_waypoint", action="attitude")
"""

from __future__ import annotations

import gymnasium

from mambo_sim.envs.actions import ACTIONS, Scaling
from mambo_sim.envs.baseline import ControllerPolicy
from mambo_sim.envs.core import DEFAULT_CONTROL_RATE_HZ, TASKS, MamboEnv
from mambo_sim.envs.reward import TERMS, RewardWeights
from mambo_sim.envs.scenarios import resolve_scenario

__all__ = [
    "ACTIONS",
    "DEFAULT_CONTROL_RATE_HZ",
    "ENV_IDS",
    "TASKS",
    "TERMS",
    "ControllerPolicy",
    "MamboEnv",
    "RewardWeights",
    "Scaling",
    "resolve_scenario",
]

ENV_IDS = {"waypoint": "mambo_sim/Waypoint-v0", "hover": "mambo_sim/Hover-v0"}


def default_episode_steps() -> int:
    """Env steps of an episode of the default scenario (three_waypoint) at the default rate:
    the ``max_episode_steps`` registered (gymnasium.make's TimeLimit; another scenario or
    rate passes its own, ``MamboEnv.max_episode_steps``, and the env warns when they differ)."""
    return MamboEnv.episode_steps("three_waypoint", control_rate_hz=DEFAULT_CONTROL_RATE_HZ)


for _task, _id in ENV_IDS.items():
    if _id not in gymnasium.registry:
        gymnasium.register(
            id=_id,
            entry_point="mambo_sim.envs.core:MamboEnv",
            vector_entry_point="mambo_sim.envs.vector:make_vector_env",
            max_episode_steps=default_episode_steps(),
            kwargs={"task": _task},
        )
