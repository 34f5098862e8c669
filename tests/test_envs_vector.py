"""The vectorised env: each copy is the single env with its own seed; autoreset; fallback."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

import mambo_sim.envs as envs
from mambo_sim.envs.vector import MamboSyncVectorEnv, MamboVectorEnv


def hover_actions(env: envs.MamboEnv, nsim: int, rng: np.random.Generator, steps: int):
    """Small random actions around hover (a = 0), (steps, nsim, 4)."""
    return rng.uniform(-0.05, 0.05, size=(steps, nsim, 4))


@pytest.mark.slow
@pytest.mark.parametrize("action", envs.ACTIONS)
def test_each_copy_flies_the_single_env_episode_of_its_seed(action: str) -> None:
    # wind_gusts: gusts plus seeded turbulence, so the copies' seeds matter
    vec = gymnasium.make_vec(
        "mambo_sim/Waypoint-v0", num_envs=3, scenario="wind_gusts", action=action
    )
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
            reasons.update(
                {
                    j: (
                        info["crash_reason"][j],
                        info["summary"]["crash_time_s"][j],
                        info["summary"]["max_abs_roll_deg"][j],
                    )
                    for j in np.flatnonzero(term)
                }
            )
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
            assert reasons[j][1:] == pytest.approx(
                (s["crash_time_s"], s["max_abs_roll_deg"]), rel=1e-12
            )
    assert not np.allclose(obs_v[-1, 0, :6], obs_v[-1, 1, :6])  # other seeds, other turbulence
    if action == "rotor_thrusts":
        assert T[:, 2].any()


@pytest.mark.slow
def test_autoreset_next_step_restarts_the_copy_that_ended() -> None:
    vec = gymnasium.make_vec(
        "mambo_sim/Waypoint-v0", num_envs=2, scenario="three_waypoint", action="rotor_thrusts"
    )
    obs0, _ = vec.reset(seed=0)
    a = np.array([[-1.0] * 4, [0.05] * 4])  # copy 0 falls, copy 1 climbs slowly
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


@pytest.mark.slow
def test_scenarios_that_do_not_batch_fall_back_to_sync_copies() -> None:
    vec = gymnasium.make_vec(
        "mambo_sim/Hover-v0", num_envs=2, scenario="realistic_three_waypoint", action="attitude"
    )
    assert isinstance(vec, MamboSyncVectorEnv)
    vec.reset()  # unseeded first reset: copy j gets the scenario's seed + j
    seeds = [e.unwrapped.episode_seed for e in vec.envs]
    assert seeds == [vec.envs[0].unwrapped.scenario.seed + j for j in range(2)]
    with pytest.raises(ValueError, match="record_path"):
        gymnasium.make_vec("mambo_sim/Hover-v0", num_envs=2, record_path="x.rrd")


def test_the_vector_env_refuses_what_its_space_does_not_contain() -> None:
    vec = gymnasium.make_vec("mambo_sim/Hover-v0", num_envs=2, scenario="three_waypoint")
    vec.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions: expected shape \(2, 4\)"):
        vec.step(np.zeros(8))
    with pytest.raises(ValueError, match="actions: expected real numbers"):
        vec.step(np.zeros((2, 4)) + 1j)
    with pytest.raises(ValueError, match="actions: expected finite"):
        vec.step(np.full((2, 4), np.nan))
    obs, *_ = vec.step(np.zeros((2, 4)))  # a zero action holds hover, here too
    assert vec.unwrapped.dt == 1 / 200
    np.testing.assert_array_equal(obs[:, 15:18], 0.0)


def test_a_copy_lost_beyond_max_distance_ends_as_in_the_single_env() -> None:
    kw = {"scenario": "three_waypoint", "action": "attitude", "max_distance_m": 0.05}
    vec = gymnasium.make_vec("mambo_sim/Hover-v0", num_envs=2, **kw)
    single = gymnasium.make("mambo_sim/Hover-v0", **kw).unwrapped
    a = np.array([[0.0, 0.0, 0.0, 0.3], [0.0] * 4])  # copy 0 climbs away, copy 1 hovers
    vec.reset(seed=0)
    single.reset(seed=0)
    steps, term1 = 0, False
    while not term1 and steps < 400:
        _, r, term, _, info = vec.step(a)
        _, r1, term1, _, info1 = single.step(a[0])
        steps += 1
        assert term[0] == term1 and r[0] == pytest.approx(r1, rel=1e-12) and not term[1]
    assert info1["crash_reason"].startswith("lost the reference") and info1["distance_m"] > 0.05
    assert info["crash_reason"][0] == info1["crash_reason"]
    assert info1["reward_terms"]["crash"] == -100.0 and info1["summary"]["crashed"] is True
    assert info["summary"]["crash_time_s"][0] == info1["summary"]["crash_time_s"]
    # a climb at (F_h + 0.3 dF) / m - g: 0.05 m after t = sqrt(2 0.05 / acc), to a step
    e = single
    acc = 0.3 * e.scaling.F_span_N / e.plant.mass_kg
    assert abs(steps * e.dt - np.sqrt(2 * 0.05 / acc)) <= 2 * e.dt


def test_envs_import_nothing_from_campaigns() -> None:
    """envs/ asks run.eligibility which loop can fly, never campaigns/ (no layer upwards)."""
    import ast
    from pathlib import Path

    for path in sorted(Path(envs.__file__).parent.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            for name in names:
                assert not name.startswith("mambo_sim.campaigns"), (path.name, name)
