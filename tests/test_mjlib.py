"""MuJoCo's profiling clock off while a run flies: the same physics bits, put back after."""

from __future__ import annotations

import threading
from pathlib import Path
from typing import ClassVar

import mujoco
import numpy as np
import pytest

from mambo_sim import Command, ControllerError, simulate
from mambo_sim.plant.mjlib import timer_installed, timers_off
from tests.helpers import small_scenario

# .ci/run runs this module with NUMBA_DISABLE_JIT=1 too (-m nojit): the Python paths.
pytestmark = pytest.mark.nojit

SCENE = Path(__file__).resolve().parent.parent / "models" / "scene.xml"


def test_the_bindings_install_a_clock_here():
    # The reason for timers_off (mujoco >= 3.3): without it the test below proves nothing.
    assert mujoco.get_mjcb_time() is None  # no Python callable ...
    assert timer_installed()  # ... yet a C clock is set, and set_mjcb_time(None) keeps it
    mujoco.set_mjcb_time(None)
    assert timer_installed()


def _fly(steps: int) -> tuple[np.ndarray, ...]:
    """A tumbling flight of the model into the floor, on random thrusts."""
    m = mujoco.MjModel.from_xml_path(str(SCENE))
    d = mujoco.MjData(m)
    d.qvel[3:6] = (3.0, -2.0, 1.5)
    rng = np.random.default_rng(7)
    lo, hi = m.actuator_ctrlrange.T
    spin = contacts = 0.0
    for _ in range(steps):
        d.ctrl[:] = rng.uniform(lo, hi)
        mujoco.mj_step(m, d)
        spin = max(spin, float(np.abs(d.qvel[3:6]).max()))
        contacts += d.ncon
    assert spin > 1.0 and contacts > 0  # it tumbled, and it hit the floor: every stage ran
    return d.qpos.copy(), d.qvel.copy(), d.qacc.copy(), d.actuator_force.copy(), d.timer


def test_the_physics_is_the_same_bits_with_the_clock_off():
    qpos, qvel, qacc, force, timer_on = _fly(1500)
    assert timer_on[mujoco.mjtTimer.mjTIMER_STEP].duration > 0.0  # the clock did run
    with timers_off():
        assert not timer_installed()
        qpos2, qvel2, qacc2, force2, timer_off = _fly(1500)
    assert timer_off[mujoco.mjtTimer.mjTIMER_STEP].duration == 0.0  # and here it did not
    for a, b in ((qpos, qpos2), (qvel, qvel2), (qacc, qacc2), (force, force2)):
        assert np.array_equal(a, b)


def test_blocks_nest_across_threads_and_the_last_puts_the_clock_back():
    assert timer_installed()
    inside = threading.Event()
    release = threading.Event()
    seen = []

    def other():
        with timers_off():
            inside.set()
            release.wait(10)
        seen.append(timer_installed())

    th = threading.Thread(target=other)
    with timers_off():
        th.start()
        assert inside.wait(10)
    assert not timer_installed()  # the other thread's block is still open
    release.set()
    th.join(10)
    assert seen == [True] and timer_installed()


def test_a_timer_set_from_python_is_left_alone():
    ticks = []

    def clock() -> float:
        ticks.append(1)
        return float(len(ticks))

    mujoco.set_mjcb_time(clock)
    try:
        with timers_off():
            assert timer_installed()
            m = mujoco.MjModel.from_xml_path(str(SCENE))
            d = mujoco.MjData(m)
            mujoco.mj_step(m, d)
        assert ticks  # the user's clock ran inside the block
    finally:
        mujoco.set_mjcb_time(None)
    assert timer_installed()  # and the bindings' own clock is there again


class _Watcher:
    """Hovers open loop; notes whether the clock is on at each step, raises at ``fail_at``."""

    signals: ClassVar[dict[str, str]] = {}

    def __init__(self, fail_at: int | None = None) -> None:
        self.fail_at, self.seen, self.calls = fail_at, set(), 0

    def update(self, t, state, reference) -> Command:
        self.calls += 1
        self.seen.add(timer_installed())
        if self.calls == self.fail_at:
            raise RuntimeError("controller failed")
        return Command(0.073 * 9.81, 0.0, 0.0, 0.0)


def test_simulate_flies_with_the_clock_off_and_puts_it_back():
    for compiled in (None, False):  # the compiled loop (cascade) and the Python loop
        res = simulate(small_scenario(duration=0.3), compiled=compiled)
        assert res.summary.crashed is False and timer_installed()
    w = _Watcher()
    simulate(small_scenario(duration=0.1, t_waypoint=0.05), controller=w)
    assert w.seen == {False} and timer_installed()
    with pytest.raises(ControllerError, match="raised RuntimeError: controller failed") as info:
        simulate(small_scenario(duration=0.1, t_waypoint=0.05), controller=_Watcher(fail_at=5))
    assert isinstance(info.value.cause, RuntimeError)  # the user's own exception, kept
    assert timer_installed()
