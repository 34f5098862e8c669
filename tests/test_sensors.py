"""Sensors: delay, noise, the held low-rate pose, dropouts, seeding, and what the controller
is given.  Expected values are closed forms of the configuration."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from controllers.base import State
from mambo_sim.errors import ScenarioError
from mambo_sim.plant.sensors import build_sensors, update_steps
from mambo_sim.run import simulate as simmod
from mambo_sim.run.controllers import build_controller, controller_context, scenario_params
from mambo_sim.scenario.spec import SensorsConfig
from tests.helpers import small_scenario

# .ci/run runs this module with NUMBA_DISABLE_JIT=1 too (-m nojit): the Python paths.
pytestmark = pytest.mark.nojit

DT = 0.001


def scenario(extra: str = "", duration: float = 1.5):
    return small_scenario(extra, duration=duration, t_waypoint=0.1)


def _sensors(n: int, seed: int = 0, **kw):
    return build_sensors(SimpleNamespace(sensors=SensorsConfig(**kw), seed=seed), n, DT)


STILL = State(1.0, -2.0, -0.8, 0.1, 0.2, -0.3, 0.05, -0.04, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def _measure_constant(sensors, n: int) -> np.ndarray:
    return np.array([sensors.measure(i, STILL) for i in range(n)])


def test_delay_shifts_every_channel_by_exactly_n_samples() -> None:
    res = simmod.simulate(scenario("sensors: {delay_s: 0.005}"))
    true = np.column_stack(res.trace.state)
    seen = np.column_stack(res.trace.measured)
    assert np.ptp(true[:, 0]) > 0.01  # the signal moves
    np.testing.assert_array_equal(seen[5:], true[:-5])
    np.testing.assert_array_equal(seen[:5], np.repeat(true[:1], 5, axis=0))


def test_delay_must_be_a_multiple_of_the_physics_step() -> None:
    with pytest.raises(ScenarioError, match=r"sensors\.delay_s"):
        simmod.simulate(scenario("sensors: {delay_s: 0.0025}"))


def test_the_controller_is_given_the_measured_state() -> None:
    seen = []

    class Spy:
        def __init__(self, inner) -> None:
            self.inner, self.name, self.signals = inner, inner.name, inner.signals

        def reset(self, t, state, ref):
            self.inner.reset(t, state, ref)

        def update(self, t, state, ref):
            seen.append(state)
            return self.inner.update(t, state, ref)

    s = scenario("sensors: {delay_s: 0.003, position_noise_m: 0.01, rate_noise_degps: 1}", 0.5)
    inner = build_controller(
        s.controller.type,
        controller_context(s),
        scenario_params(s, s.controller.type),
        where="test",
    )
    res = simmod.simulate(s, controller=Spy(inner))
    measured = np.column_stack(res.trace.measured)
    np.testing.assert_array_equal(np.array(seen), measured[::5])  # every 5th step at 200 Hz
    assert not np.array_equal(measured, np.column_stack(res.trace.state))


@pytest.mark.slow
@pytest.mark.parametrize(
    ("field", "cols", "std"),
    [
        ("attitude_noise_deg", (6, 7, 8), 0.5),
        ("rate_noise_degps", (12, 13, 14), 2.0),
    ],
)
def test_gyro_noise_has_the_configured_std(field, cols, std) -> None:
    n = 20000
    m = _measure_constant(_sensors(n, **{field: std}), n)
    err = m[:, cols] - np.array(STILL)[list(cols)]
    sigma = math.radians(std)
    # std of a sample std: sigma / sqrt(2 n) = 0.5 %; allow 4 of those
    np.testing.assert_allclose(err.std(axis=0), sigma, rtol=0.02)
    np.testing.assert_allclose(err.mean(axis=0), 0.0, atol=4 * sigma / math.sqrt(n))


@pytest.mark.slow
@pytest.mark.parametrize(
    ("field", "cols", "std"),
    [("position_noise_m", (0, 1, 2), 0.01), ("velocity_noise_mps", (3, 4, 5), 0.05)],
)
def test_pose_noise_has_the_configured_std(field, cols, std) -> None:
    n = 20000  # every step is an update here
    m = _measure_constant(_sensors(n, **{field: std}), n)
    err = m[:, cols] - np.array(STILL)[list(cols)]
    np.testing.assert_allclose(err.std(axis=0), std, rtol=0.02)
    np.testing.assert_allclose(err.mean(axis=0), 0.0, atol=4 * std / math.sqrt(n))


def test_euler_rates_come_from_the_measured_attitude_and_rates() -> None:
    from mambo_sim.plant.frames import euler_rates_from_body_rates

    m = _measure_constant(_sensors(50, attitude_noise_deg=2, rate_noise_degps=5), 50)
    for row in m:
        np.testing.assert_allclose(row[9:12], euler_rates_from_body_rates(*row[6:8], *row[12:15]))


@pytest.mark.slow
@pytest.mark.parametrize("rate", [30.0, 5.0, 200.0, 1000.0])
def test_held_pose_updates_exactly_at_the_configured_rate(rate) -> None:
    n = 3000
    s = _sensors(n, pose_rate_hz=rate, position_noise_m=0.01, velocity_noise_mps=0.01)
    expected = sorted(
        {math.ceil(k * (1.0 / rate) / DT - 1e-9) for k in range(int(n * DT * rate) + 2)}
    )
    expected = [i for i in expected if i < n]
    np.testing.assert_array_equal(np.flatnonzero(s.pose_update), expected)
    assert len(expected) == round(n * DT * rate)  # 3 s at `rate`
    m = _measure_constant(s, n)
    changes = np.flatnonzero(np.any(np.diff(m[:, :6], axis=0) != 0.0, axis=1)) + 1
    np.testing.assert_array_equal(changes, expected[1:])  # held in between
    # attitude noise is not held: the gyro runs at the physics rate
    s2 = _sensors(n, pose_rate_hz=rate, attitude_noise_deg=0.1)
    assert np.all(np.diff(_measure_constant(s2, n)[:, 6]) != 0.0)


def test_pose_rate_above_the_physics_rate_is_refused() -> None:
    with pytest.raises(ScenarioError, match="pose_rate_hz"):
        update_steps(2000.0, 100, DT)


def test_loading_checks_sensor_timing_and_names_the_field() -> None:
    from mambo_sim.errors import ScenarioError

    assert scenario("sensors: {delay_s: 0.005, pose_rate_hz: 30}").sensors.delay_s == 0.005
    with pytest.raises(ScenarioError) as err:
        scenario("sensors: {delay_s: 0.0015}")
    assert err.value.path == "sensors.delay_s" and err.value.line is not None
    with pytest.raises(ScenarioError) as err:
        scenario("sensors: {pose_rate_hz: 1500}")
    assert err.value.path == "sensors.pose_rate_hz"


@pytest.mark.slow
def test_dropouts_hold_the_last_pose_with_the_configured_probability() -> None:
    n = 100000
    s = _sensors(n, pose_rate_hz=100.0, pose_dropout=0.3, position_noise_m=0.01)
    updates = np.flatnonzero(update_steps(100.0, n, DT))
    kept = s.pose_update[updates]
    assert kept[0]  # the first update is never lost
    lost = 1.0 - kept.mean()
    sd = math.sqrt(0.3 * 0.7 / len(updates))
    assert abs(lost - 0.3) < 4 * sd
    m = _measure_constant(s, 5000)
    changes = np.flatnonzero(np.diff(m[:, 0]) != 0.0) + 1
    np.testing.assert_array_equal(changes, np.flatnonzero(s.pose_update[:5000])[1:])


def test_noise_is_reproducible_and_seeded() -> None:
    kw = dict(position_noise_m=0.01, attitude_noise_deg=0.5, pose_rate_hz=30.0)
    a = _measure_constant(_sensors(500, seed=4, **kw), 500)
    b = _measure_constant(_sensors(500, seed=4, **kw), 500)
    c = _measure_constant(_sensors(500, seed=5, **kw), 500)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    # one channel's std does not change another channel's draws
    d = _measure_constant(
        _sensors(500, seed=4, position_noise_m=0.01, attitude_noise_deg=0.9, pose_rate_hz=30.0), 500
    )
    np.testing.assert_array_equal(a[:, :3], d[:, :3])


def test_runs_with_sensors_are_reproducible() -> None:
    extra = "sensors: {position_noise_m: 0.005, rate_noise_degps: 0.5, pose_rate_hz: 30}"
    a = simmod.simulate(scenario(extra, 0.5))
    b = simmod.simulate(scenario(extra, 0.5))
    np.testing.assert_array_equal(a.trace.qpos, b.trace.qpos)
    np.testing.assert_array_equal(
        np.column_stack(a.trace.measured), np.column_stack(b.trace.measured)
    )
    np.testing.assert_array_equal(a.trace.pose_updated, b.trace.pose_updated)


def test_sensors_off_by_default() -> None:
    s = scenario()
    assert s.sensors is None
    assert build_sensors(s, 10, DT) is None
