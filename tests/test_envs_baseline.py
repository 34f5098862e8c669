"""A testbed controller flying the env (the baseline policy), and episode recordings."""

from __future__ import annotations

import math

import gymnasium
import numpy as np
import pytest

import mambo_sim.envs as envs
from mambo_sim.errors import ControllerError, RecordingError
from mambo_sim.recording.reader import inspect_recording
from mambo_sim.resources import find_scenario
from mambo_sim.run.simulate import simulate
from mambo_sim.scenario.spec import load_scenario

# the first 3 s of the paper's flight: the first waypoint (1 s) and the start of the second
SHORT = ["duration_s=3", "reference.waypoints=[{t_s: 1, position_m: [-0.1, -0.1, -0.8]}]"]


def fly(env, policy) -> dict:
    obs, _ = env.reset(seed=0)
    policy.reset(obs)
    while True:
        obs, _, term, trunc, info = env.step(policy(obs))
        if term or trunc:
            return info


@pytest.mark.slow
def test_bounded_ude_through_rotor_thrusts_flies_as_simulate() -> None:
    # at the physics rate the env with the controller's rotor thrusts is simulate()'s loop:
    # the same plant, steps and crash rule; only the normalisation of the thrusts rounds
    env = gymnasium.make(
        "mambo_sim/Waypoint-v0",
        scenario="three_waypoint",
        overrides=SHORT,
        action="rotor_thrusts",
        control_rate_hz=1000,
    ).unwrapped
    info = fly(env, envs.ControllerPolicy(env, "bounded_ude"))
    got = env.result().trace
    ref = simulate(
        load_scenario(find_scenario("three_waypoint"), overrides=SHORT), controller="bounded_ude"
    ).trace
    assert len(got.t) == len(ref.t) == 3000
    for f in ("x", "y", "z", "phi", "theta", "psi"):
        np.testing.assert_allclose(
            getattr(got.state, f), getattr(ref.state, f), rtol=0, atol=1e-9, err_msg=f
        )
    np.testing.assert_allclose(got.thrust_cmd_N, ref.thrust_cmd_N, rtol=1e-9, atol=1e-12)
    assert info["summary"]["waypoint_errors_m"][0] < 0.05


def test_baseline_flies_the_attitude_action_and_needs_attitude_references() -> None:
    env = gymnasium.make(
        "mambo_sim/Waypoint-v0", scenario="three_waypoint", overrides=SHORT, action="attitude"
    ).unwrapped
    info = fly(env, envs.ControllerPolicy(env))  # the scenario's controller: bounded_ude
    s = info["summary"]
    assert s["waypoint_errors_m"][0] < 0.05 and s["max_abs_roll_ref_deg"] <= 12.0 + 1e-9

    class TorquesOnly:  # a plug-in that gives no attitude references
        def reset(self, t, state, reference):
            pass

        def update(self, t, state, reference):
            from controllers.base import Command

            return Command(0.7, 0.0, 0.0, 0.0)

    policy = envs.ControllerPolicy(env, TorquesOnly())
    obs, _ = env.reset(seed=0)
    with pytest.raises(ValueError, match="no attitude references"):
        policy(obs)
    with pytest.raises(ControllerError, match="without update"):
        envs.ControllerPolicy(env, object())
    # the built-in pid (the public API's plug-in path) flies the rotor-thrust action
    env = gymnasium.make(
        "mambo_sim/Waypoint-v0", scenario="three_waypoint", overrides=SHORT, action="rotor_thrusts"
    ).unwrapped
    info = fly(env, envs.ControllerPolicy(env, "pid"))
    assert not info["summary"]["crashed"] and info["summary"]["waypoint_errors_m"][0] < 0.05


@pytest.mark.slow
def test_episodes_are_recorded_with_the_runs_blueprint(tmp_path) -> None:
    path = tmp_path / "ep.rrd"
    env = gymnasium.make(
        "mambo_sim/Hover-v0",
        scenario="three_waypoint",
        action="attitude",
        overrides=["duration_s=0.3", "reference.waypoints=[]"],
        record_path=path,
    ).unwrapped
    policy = envs.ControllerPolicy(env, "bounded_ude")
    fly(env, policy)
    fly(env, policy)  # the second episode goes next to the first, never over it
    assert path.exists() and (tmp_path / "ep-1.rrd").exists()
    info = inspect_recording(path)
    summary = info.summary
    assert summary["scenario"] == "three_waypoint" and summary["steps"] == 300
    assert summary["controller"] == "policy (attitude)"
    text = info.format()
    assert "/attitude/roll" in text and "/controller/eps_phi" in text
    again = gymnasium.make(
        "mambo_sim/Hover-v0",
        scenario="three_waypoint",
        action="attitude",
        overrides=["duration_s=0.3", "reference.waypoints=[]"],
        record_path=path,
    ).unwrapped
    with pytest.raises(RecordingError, match="exists"):
        fly(again, envs.ControllerPolicy(again))
    # a run cut short by close() is kept, marked interrupted
    cut = gymnasium.make(
        "mambo_sim/Hover-v0",
        scenario="three_waypoint",
        action="attitude",
        overrides=["duration_s=0.3", "reference.waypoints=[]"],
        record_path=tmp_path / "cut.rrd",
    ).unwrapped
    cut.reset(seed=0)
    cut.step(np.array([0.0, 0.0, 0.0, cut.scaling.thrust_action(0.72)]))
    cut.close()
    s = inspect_recording(tmp_path / "cut.rrd").summary
    assert s["interrupted"] is True and s["steps"] == 5 and not math.isnan(s["sim_time_s"])
