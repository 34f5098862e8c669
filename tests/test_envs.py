"""The Gymnasium environments: API conformance, spaces against closed forms, determinism,
crashes, truncation, reward terms, and the paper's attitude loop flown through the env."""

from __future__ import annotations

import math
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import mambo_sim.envs as envs
from controllers import make_controller
from controllers.base import Bounds
from mambo_sim.errors import ScenarioError
from mambo_sim.resources import shipped_scenarios

# models/mambo.xml: rotor thrust range (ctrlrange), arm length, h_M / h_F
F_LO, F_HI = 0.00653277834648, 0.32664404342808
ARM_M = 0.0624
HM_OVER_HF = 1.1393e-10 / 4.72e-8


def make(action: str = "attitude", *, task: str = "waypoint", **kw) -> envs.MamboEnv:
    env = gymnasium.make(envs.ENV_IDS[task], action=action, **kw)
    return env.unwrapped


def hover_thrust_action(env: envs.MamboEnv) -> float:
    return env.scaling.thrust_action(env.plant.mass_kg * env.plant.gravity_mps2)


@pytest.mark.slow
@pytest.mark.render
@pytest.mark.parametrize("task", envs.TASKS)
@pytest.mark.parametrize("action", envs.ACTIONS)
def test_check_env_passes_with_a_render_mode(action: str, task: str) -> None:
    env = make(
        action,
        task=task,
        scenario="three_waypoint",
        render_mode="rgb_array",
        render_width=64,
        render_height=48,
    )
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*infinity.*")  # unbounded observations
        check_env(env)  # also renders (check_env's render check) and closes
    assert env.action_space.shape == (4,) and env.observation_space.shape == (22,)


def test_dt_is_the_env_step_and_the_time_limit_is_the_scenario_duration() -> None:
    for rate in (200, 100, 1000):
        env = make(scenario="three_waypoint", control_rate_hz=rate)
        assert env.dt == 1.0 / rate and env.physics_dt == 0.001
        assert env.physics_per_step == round(1000 / rate)
        assert env.metadata["render_fps"] == rate
        assert env.max_episode_steps == 25 * rate  # duration_s: 25
    spec = gymnasium.spec(envs.ENV_IDS["hover"])
    assert spec.max_episode_steps == 25 * 200  # three_waypoint at the default 200 Hz
    env = make(scenario="three_waypoint")
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.zeros(4))
    assert env.time_s == pytest.approx(3 * env.dt, rel=1e-12)


@pytest.mark.parametrize("action", envs.ACTIONS)
def test_a_zero_action_holds_hover(action: str) -> None:
    env = make(action, task="hover", scenario="three_waypoint")
    env.reset(seed=0)
    ret = 0.0
    for _ in range(400):  # 2 s
        _, r, term, _, info = env.step(np.zeros(4))
        ret += r
        assert not term
    s = env.true_state
    # a = 0 is the plant's hover thrust on every rotor and no torque: the start is an
    # equilibrium (three_waypoint has no disturbance)
    assert info["distance_m"] < 1e-9 and abs(s.phi) + abs(s.theta) + abs(s.psi) < 1e-12
    # held at the reference (d = 0), the return is alive's and near's peak: 2/s each for 2 s
    w = env.reward_weights
    assert ret == pytest.approx((w.alive + w.near) * 2.0, abs=1e-6)


def test_near_is_its_closed_form_in_the_distance() -> None:
    """near = w_near exp(-min(d, 2 m) / 0.1 m) dt_env at the step's end distance, on a
    flight that leaves the reference (a constant roll) and ends lost beyond 2 m."""
    env = make("attitude", task="hover", scenario="three_waypoint")
    env.reset(seed=0)
    a = np.array([0.5, 0.0, 0.0, hover_thrust_action(env)])
    ds = []
    while True:
        _, _, term, trunc, info = env.step(a)
        d, near = info["distance_m"], info["reward_terms"]["near"]
        if term or trunc:
            break
        expect = 2.0 * math.exp(-min(d, 2.0) / 0.1) * env.dt
        assert near == pytest.approx(expect, rel=1e-12, abs=1e-300)
        ds.append(d)
    assert term and info["reward_terms"]["near"] == 0.0  # lost: the crash forfeits it
    assert min(ds) < 0.01 and max(ds) > 0.3  # the flight spans the bonus' width
    assert envs.reward.NEAR_LENGTH_M == 0.1 and env.reward_weights.near == 2.0


def test_a_crash_forfeits_the_alive_term_and_flying_longer_pays() -> None:
    """The reward's ordering (reward.py): a flight that falls later returns more, and the
    crashing step has no alive term (against the first reward, where it returned less)."""
    env = make("thrust_torques", task="hover", scenario="three_waypoint")
    returns = []
    for hold in (0, 40):  # env steps at hover before the thrust is cut
        env.reset(seed=0)
        ret, k = 0.0, 0
        while True:
            a = np.zeros(4) if k < hold else np.array([-1.0, 0.0, 0.0, 0.0])
            _, r, term, trunc, info = env.step(a)
            ret, k = ret + r, k + 1
            if term or trunc:
                break
        assert term and info["reward_terms"]["alive"] == 0.0
        assert info["reward_terms"]["crash"] == -env.reward_weights.crash
        returns.append(ret)
    assert returns[1] > returns[0]


@pytest.mark.slow
@pytest.mark.render
def test_rgb_array_renders_the_two_cameras_and_human_needs_a_display(monkeypatch) -> None:
    env = make(
        scenario="three_waypoint", render_mode="rgb_array", render_width=96, render_height=64
    )
    env.reset(seed=0)
    img = env.render()
    assert img.shape == (64, 192, 3) and img.dtype == np.uint8
    left, right = img[:, :96].astype(float), img[:, 96:].astype(float)
    assert left.std() > 1.0 and right.std() > 1.0 and np.abs(left - right).mean() > 1.0
    env.close()
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(ValueError, match=r"render_mode='human': no display"):
        make(scenario="three_waypoint", render_mode="human")
    with pytest.raises(ValueError, match="render_mode: expected None or one of"):
        make(scenario="three_waypoint", render_mode="ansi")


def test_both_ids_are_registered_and_take_a_path(tmp_path) -> None:
    src = shipped_scenarios()["three_waypoint"]
    path = tmp_path / "mine.yaml"
    path.write_text(src.read_text())
    env = make("thrust_torques", task="hover", scenario=str(path))
    assert env.scenario.reference.waypoints == ()  # hover: the start is the reference
    assert env.scenario.physics == make(scenario="three_waypoint").scenario.physics


def test_action_scaling_closed_forms() -> None:
    s = make(scenario="three_waypoint").scaling
    assert s.thrust_min_N == pytest.approx((F_LO,) * 4, rel=1e-12)
    assert s.thrust_max_N == pytest.approx((F_HI,) * 4, rel=1e-12)
    assert (s.F_min_N, s.F_max_N) == pytest.approx((4 * F_LO, 4 * F_HI), rel=1e-12)
    # roll, pitch: one rotor at +arm at its maximum, the opposite one at its minimum
    assert s.tau_max_Nm[0] == pytest.approx(ARM_M * (F_HI - F_LO), rel=1e-9)
    assert s.tau_max_Nm[1] == pytest.approx(ARM_M * (F_HI - F_LO), rel=1e-9)
    # yaw: two rotors at max and two at min, each reaction torque h_M/h_F f
    assert s.tau_max_Nm[2] == pytest.approx(2 * HM_OVER_HF * (F_HI - F_LO), rel=1e-9)
    assert s.thrust(s.thrust_action(0.5)) == pytest.approx(0.5, rel=1e-15)
    # about hover: a = 0 is the weight, |a| = 1 the nearer limit (the top one for the Mambo)
    env = make(scenario="three_waypoint")
    weight = env.plant.mass_kg * env.plant.gravity_mps2
    assert s.thrust(0.0) == pytest.approx(weight, rel=1e-12)
    assert s.thrust(1.0) == pytest.approx(4 * F_HI, rel=1e-12)
    assert s.thrust(-1.0) == pytest.approx(2 * weight - 4 * F_HI, rel=1e-12)
    assert s.rotor_thrust(2, 0.0) == pytest.approx(weight / 4, rel=1e-12)
    assert s.rotor_thrust(2, 1.0) == pytest.approx(F_HI, rel=1e-12)


def test_thrust_torques_action_reaches_the_actuators_as_eqs_1_to_4() -> None:
    env = make("thrust_torques", scenario="three_waypoint")
    env.reset(seed=0)
    F = 0.7
    a = np.array([env.scaling.thrust_action(F), 0.1, -0.05, 0.2])
    env.step(a)
    tr = env.result().trace
    tx, ty, tz = env.scaling.tau_max_Nm
    want = (F, 0.1 * tx, -0.05 * ty, 0.2 * tz)
    # the thrusts sent, run forward through eqs (1)-(4) written out (FRD: rotor 1 front,
    # 2 right, 3 back, 4 left; the model's reaction torques + - + - about z up, so - + - +
    # about z_B down)
    f1, f2, f3, f4 = tr.thrust_cmd_N[0]
    got = (
        f1 + f2 + f3 + f4,
        ARM_M * (f4 - f2),
        ARM_M * (f1 - f3),
        HM_OVER_HF * (f2 - f1 + f4 - f3),
    )
    assert got == pytest.approx(want, rel=1e-6, abs=1e-12)


def test_rotor_thrusts_action_ends_are_symmetric_about_hover() -> None:
    env = make("rotor_thrusts", scenario="three_waypoint")
    env.reset(seed=0)
    env.step(np.array([-1.0, 1.0, -0.5, 0.0]))
    h = env.plant.mass_kg * env.plant.gravity_mps2 / 4  # F_HI - h < h - F_LO: the top decides
    want = [2 * h - F_HI, F_HI, h - 0.5 * (F_HI - h), h]
    assert env.result().trace.thrust_cmd_N[0] == pytest.approx(want, rel=1e-12)


def test_observation_is_the_state_the_waypoint_error_and_the_previous_action() -> None:
    env = make(
        "thrust_torques", scenario="three_waypoint", normalize_obs=False
    )  # paper frame, no sensors, physical units
    obs, _ = env.reset(seed=0)
    names = env.observation_names
    o = dict(zip(names, obs, strict=True))
    assert (o["x"], o["y"], o["z"]) == (0.0, 0.0, -0.8)  # the file's initial position, NED
    assert (o["ex"], o["ey"], o["ez"]) == (0.0, 0.0, 0.0)  # before t = 1 s: the start
    a = np.array([hover_thrust_action(env), 0.0, 0.0, 0.0])
    for _ in range(200):  # 1 s at 200 Hz: the first waypoint [-0.1, -0.1, -0.8] is given
        obs, *_ = env.step(a)
    o = dict(zip(names, obs, strict=True))
    s = env.true_state
    assert o["ex"] == pytest.approx(-0.1 - s.x) and o["ey"] == pytest.approx(-0.1 - s.y)
    assert [o[f"prev_{k}"] for k in env.action_labels] == a.tolist()
    assert env.time_s == pytest.approx(1.0)
    # normalised (the default): divided by the stated scales, roll and pitch by the bound
    norm = make("thrust_torques", scenario="three_waypoint")
    norm.reset(seed=0)
    for _ in range(200):
        got, *_ = norm.step(a)
    scale = dict(zip(names, norm.observation_scale, strict=True))
    assert (scale["x"], scale["vz"], scale["phi"], scale["theta"], scale["psi"]) == (
        1.0,
        1.0,
        math.radians(12.0),
        math.radians(12.0),
        math.pi,
    )
    assert (scale["p"], scale["psi_dot"], scale["ex"], scale["prev_F"]) == (
        math.pi,
        math.pi,
        0.5,
        1.0,
    )
    np.testing.assert_array_equal(got, obs / norm.observation_scale)


def _rollout(env: envs.MamboEnv, seed: int, actions: np.ndarray) -> np.ndarray:
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, r, term, trunc, _ = env.step(a)
        out.append(np.append(obs, r))
        if term or trunc:
            break
    return np.concatenate(out)


@pytest.mark.slow
def test_reset_with_a_seed_repeats_the_episode() -> None:
    # sensor noise, a held 30 Hz pose and motor lag: the seed decides the noise
    env = make("attitude", scenario="realistic_three_waypoint", task="hover")
    rng = np.random.default_rng(5)
    actions = rng.uniform(-0.05, 0.05, size=(60, 4))
    actions[:, 3] = hover_thrust_action(env)
    first = _rollout(env, 7, actions)
    again = _rollout(env, 7, actions)
    other = _rollout(env, 8, actions)
    assert np.array_equal(first, again)
    assert not np.array_equal(first, other)


def test_a_fall_terminates_with_the_crash_rule_at_the_free_fall_time() -> None:
    env = make("rotor_thrusts", scenario="three_waypoint")
    env.reset(seed=0)
    f_lo = 2 * env.plant.mass_kg * env.plant.gravity_mps2 / 4 - F_HI  # a = -1: h - (F_HI - h)
    steps = 0
    while True:
        _, _, term, trunc, info = env.step(-np.ones(4))  # every rotor at its minimum
        steps += 1
        if term or trunc:
            break
    assert term and not trunc
    assert info["crash_reason"].startswith("hit the floor")
    assert info["reward_terms"]["crash"] == -env.reward_weights.crash
    assert info["summary"]["crashed"] is True
    # free fall from 0.8 m at g - 4 f_lo / m down to the altitude the crash rule reports
    h = float(info["crash_reason"].split("altitude ")[1].split(" m")[0])
    a = env.plant.gravity_mps2 - 4 * f_lo / env.plant.mass_kg
    t_fall = math.sqrt(2 * (0.8 - h) / a)
    assert abs(info["summary"]["crash_time_s"] - t_fall) < 0.003
    with pytest.raises(RuntimeError, match="reset"):
        env.step(-np.ones(4))


def test_truncation_at_the_scenario_duration() -> None:
    env = make(
        "thrust_torques",
        task="hover",
        scenario="three_waypoint",
        control_rate_hz=100,
        overrides=["duration_s=0.5", "reference.waypoints=[]"],
    )
    env.reset(seed=0)
    a = np.array([hover_thrust_action(env), 0.0, 0.0, 0.0])
    for k in range(1, 51):
        _, _, term, trunc, info = env.step(a)
        assert not term and trunc == (k == 50)
    assert info["summary"]["steps"] == 500 and info["t_s"] == pytest.approx(0.5)


def test_reward_is_the_sum_of_its_terms_and_tilt_measures_the_bound() -> None:
    env = make("attitude", scenario="three_waypoint")
    env.reset(seed=0)
    a = np.array([20.0 / 30.0, 0.0, 0.0, hover_thrust_action(env)])  # phi_r = 20 deg > 12
    tilt = 0.0
    for _ in range(40):
        _, r, _, _, info = env.step(a)
        terms = info["reward_terms"]
        assert set(terms) == set(envs.TERMS)
        assert r == pytest.approx(sum(terms.values()), rel=1e-12, abs=1e-15)
        tilt += terms["tilt"]
    phi = env.result().trace.state.phi
    excess = np.maximum(np.abs(phi) - math.radians(12.0), 0.0).sum() * env.physics_dt  # theta 0
    assert excess > 0.0
    assert tilt == pytest.approx(-env.reward_weights.tilt * excess, rel=1e-9)


def test_bounded_ude_position_loop_flies_the_attitude_action_to_the_first_waypoint() -> None:
    env = make("attitude", scenario="three_waypoint")  # 200 Hz, the paper's inner loop
    cfg = env.scenario.controller
    bound = math.radians(cfg.bounds.roll_deg)
    policy = make_controller(
        "bounded_ude",
        gains=cfg.gains_values(),
        bounds=Bounds(bound, bound),
        nominal=cfg.nominal.model(),
        dt_s=1.0 / env.control_rate_hz,
        attitude_ref_rate=False,
    )
    env.reset(seed=0)
    policy.reset(0.0, env.seen_state, env.current_reference())
    tilt = env.scaling.max_tilt_rad
    penalty = 0.0
    for _ in range(int(4.0 * env.control_rate_hz)):  # 4 s: the first waypoint at 1 s
        c = policy.update(env.time_s, env.seen_state, env.current_reference())
        a = np.array(
            [
                c.phi_r / tilt,
                c.theta_r / tilt,
                env.yaw_action(c.psi_r),
                env.scaling.thrust_action(c.F),
            ]
        )
        _, _, term, _, info = env.step(a)
        assert not term
        penalty += info["reward_terms"]["tilt"]
    s = env.result().summary
    assert s.waypoint_reach_times_s[0] is not None and s.waypoint_reach_times_s[0] < 3.0
    assert s.waypoint_errors_m[0] < 0.01
    assert s.max_abs_roll_deg < 12.0 and s.max_abs_pitch_deg < 12.0 and penalty == 0.0


def test_bad_arguments_name_the_argument() -> None:
    with pytest.raises(ValueError, match="action: expected one of"):
        make("torques", scenario="three_waypoint")
    with pytest.raises(ValueError, match=r"control_rate_hz: .*1000 Hz"):
        make(scenario="three_waypoint", control_rate_hz=300)
    with pytest.raises(ScenarioError, match="did you mean 'three_waypoint'"):
        make(scenario="three_waypont")
    with pytest.raises(ValueError, match="reward_weights: unknown term 'tilted'"):
        make(scenario="three_waypoint", reward_weights={"tilted": 1.0})
    env = make(scenario="three_waypoint")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action: expected shape \(4,\)"):
        env.step(np.zeros(3))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([0.0, np.nan, 0.0, 0.0]))
    with pytest.raises(ValueError, match=r"action: expected shape \(4,\) .*got \(2, 2\)"):
        env.step(np.zeros((2, 2)))  # four numbers, but not the space's shape
    with pytest.raises(ValueError, match=r"action: expected real numbers .*complex128"):
        env.step(np.zeros(4) + 0.5j)
    with pytest.raises(ValueError, match="action: expected real numbers"):
        env.step(np.array(["0", "0", "0", "0"]))
    assert env.time_s == 0.0  # nothing was flown
    env.step([2.0, -3.0, 0.0, 0.0])  # outside [-1, 1]: clipped, as documented
    assert env.step(np.zeros(4, dtype=np.float32))[4]["t_s"] == pytest.approx(2 * env.dt)


@pytest.mark.slow
@pytest.mark.render
def test_a_vision_scenario_renders_and_tracks_inside_the_env() -> None:
    env = make(
        "thrust_torques",
        task="hover",
        scenario="three_waypoint",
        overrides=["vision={}", "duration_s=0.2", "reference.waypoints=[]"],
    )
    env.reset(seed=0)
    a = np.array([hover_thrust_action(env), 0.0, 0.0, 0.0])
    for _ in range(40):
        _, _, term, trunc, info = env.step(a)
    assert trunc and not term
    assert info["summary"]["tracking_frames"] == 7  # 30 Hz over 0.2 s: t = 0, 1/30, ..., 6/30
    env.close()
