"""The vectorised env: each copy is the single env with its own seed; autoreset; fallback."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

import mambo_sim.envs as envs
from mambo_sim.envs.vector import MamboSyncVectorEnv, MamboVectorEnv


def hover_actions(env: envs.MamboEnv, nsim: int, rng: np.random.Generator, steps: int):
    """Small random actions around hover, (steps, nsim, 4)."""
    a = rng.uniform(-0.05, 0.05, size=(steps, nsim, 4))
    F = env.plant.mass_kg * env.plant.gravity_mps2
    if env.action_name == "rotor_thrusts":
        a += 2.0 * (F / 4 - env.scaling.thrust_min_N[0]) / (
            env.scaling.thrust_max_N[0] - env.scaling.thrust_min_N[0]) - 1.0  # fmt: skip
    else:
        a[..., 3 if env.action_name == "attitude" else 0] += env.scaling.thrust_action(F)
    return a


@pytest.mark.parametrize("action", envs.ACTIONS)
def test_each_copy_flies_the_single_env_episode_of_its_seed(action: str) -> None:
    # wind_gusts: gusts plus seeded turbulence, so the copies' seeds matter
    vec = gymnasium.make_vec("mambo_sim/Waypoint-v0", num_envs=3, scenario="wind_gusts",
                             action=action)  # fmt: skip
    assert isinstance(vec, MamboVectorEnv)
    single = gymnasium.make("mambo_sim/Waypoint-v0", scenario="wind_gusts", action=action)
    single = single.unwrapped
    A = hover_actions(single, 3, np.random.default_rng(1), 100)
    A[:, 2] = -1.0 if action == "rotor_thrusts" else A[:, 2]  # copy 2 falls and crashes
    obs, _ = vec.reset(seed=20)
    obs_v, R, T, reasons = [obs], [], [], {}
    for a in A:
        obs, r, term, trunc, info = vec.step(a)
        obs_v.append(obs), R.append(r), T.append(term)
        if term.any():
            assert info["_summary"][term].all()
            reasons.update({j: (info["crash_reason"][j], info["summary"]["crash_time_s"][j],
                                info["summary"]["max_abs_roll_deg"][j])
                            for j in np.flatnonzero(term)})  # fmt: skip
    obs_v, R, T = np.array(obs_v), np.array(R), np.array(T)
    for j in range(3):
        o, _ = single.reset(seed=20 + j)
        Os, Rs = [o], []
        for a in A[:, j]:
            o, r, term, trunc, info = single.step(a)
            Os.append(o), Rs.append(r)
            if term or trunc:
                break
        k = len(Rs)
        np.testing.assert_allclose(obs_v[: k + 1, j], np.array(Os), rtol=0, atol=1e-12)
        np.testing.assert_allclose(R[:k, j], Rs, rtol=1e-9, atol=1e-12)
        if term:
            s = info["summary"]
            assert T[k - 1, j] and info["crash_reason"] == reasons[j][0]
            assert reasons[j][1:] == pytest.approx((s["crash_time_s"], s["max_abs_roll_deg"]),
                                                   rel=1e-12)  # fmt: skip
    assert not np.allclose(obs_v[-1, 0, :6], obs_v[-1, 1, :6])  # other seeds, other turbulence
    if action == "rotor_thrusts":
        assert T[:, 2].any()


def test_autoreset_next_step_restarts_the_copy_that_ended() -> None:
    vec = gymnasium.make_vec("mambo_sim/Waypoint-v0", num_envs=2, scenario="three_waypoint",
                             action="rotor_thrusts")  # fmt: skip
    obs0, _ = vec.reset(seed=0)
    a = np.array([[-1.0] * 4, [0.0] * 4])  # copy 0 falls
    for _ in range(200):
        obs, r, term, _, info = vec.step(a)
        if term[0]:
            break
    assert term[0] and not term[1]
    assert info["summary"]["crashed"][0] and info["_summary"][0] and not info["_summary"][1]
    before = obs[1].copy()
    obs, r, term, _, info = vec.step(a)  # NEXT_STEP: copy 0 is reset, its action ignored
    assert np.array_equal(obs[0][:18], obs0[0][:18]) and r[0] == 0.0 and not term[0]
    assert not np.array_equal(obs[1], before)  # copy 1 flew on
    assert vec.unwrapped.episode_seeds[0] != 0  # a new episode seed drawn from copy 0's generator


def test_scenarios_that_do_not_batch_fall_back_to_sync_copies() -> None:
    vec = gymnasium.make_vec("mambo_sim/Hover-v0", num_envs=2, scenario="realistic_three_waypoint",
                             action="attitude")  # fmt: skip
    assert isinstance(vec, MamboSyncVectorEnv)
    vec.reset()  # unseeded first reset: copy j gets the scenario's seed + j
    seeds = [e.unwrapped.episode_seed for e in vec.envs]
    assert seeds == [vec.envs[0].unwrapped.scenario.seed + j for j in range(2)]
    with pytest.raises(ValueError, match="record_path"):
        gymnasium.make_vec("mambo_sim/Hover-v0", num_envs=2, record_path="x.rrd")
