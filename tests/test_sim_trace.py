"""The Trace a run returns: every packed column lands in its own field, in its own units."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from mambo_sim.plant.frames import state_from_mujoco
from mambo_sim.run import simulate as sim
from mambo_sim.run.references import reference_steps
from mambo_sim.scenario.spec import parse_scenario
from tests.helpers import small_scenario

# .ci/run runs this module with NUMBA_DISABLE_JIT=1 too (-m nojit): the Python paths.
pytestmark = pytest.mark.nojit

_SMALL_MIN_JERK = """\
name: t
duration_s: 1.0
frame: paper
physics: {timestep_s: 0.001, integrator: RK4}
initial: {position_m: [0, 0, -0.8]}
reference:
  profile: min_jerk
  transition_s: 0.3
  waypoints:
    - {t_s: 0.2, position_m: [-0.1, 0.1, -0.8]}
controller: {type: bounded_ude, gains: {preset: calibrated}}
"""

_STEP_EDGES = """\
name: t
duration_s: 1.0
frame: paper
initial: {position_m: [0, 0, -0.8]}
reference:
  waypoints:
    - {t_s: 0.2, position_m: [-0.1, 0.1, -0.8]}
    - {t_s: 0.3000000000004, position_m: [0.1, 0.1, -0.8]}
    - {t_s: 0.4000000000000004, position_m: [0.1, -0.1, -0.8]}
    - {t_s: 0.5005, position_m: [0, 0, -0.8]}
controller: {type: bounded_ude, gains: {preset: calibrated}}
"""


@pytest.mark.parametrize("profile", ["step", "min_jerk"])
def test_reference_array_equals_the_references(profile: str) -> None:
    s = small_scenario() if profile == "step" else parse_scenario(_SMALL_MIN_JERK)
    t = np.arange(s.n_steps) * s.physics.timestep_s
    refs = reference_steps(s, t)
    for k in (0, 1, 150, len(refs)):
        got = sim._reference_rows(refs, slice(0, k))
        want = np.array(refs[:k], dtype=float).reshape(k, 12)
        assert got.shape == (k, 12) and np.array_equal(got, want)


def test_trace_fields_are_the_recorded_rows() -> None:
    s = small_scenario(duration=0.6)
    res = sim.simulate(s)
    tr = res.trace
    n = len(tr.t)
    assert n == s.n_steps
    # qpos rows and the state rows are the same pre-step plant state, in two frames
    assert np.array_equal(tr.state.x, tr.qpos[:, 0])
    assert np.array_equal(tr.state.y, -tr.qpos[:, 1])
    assert np.array_equal(tr.state.z, -tr.qpos[:, 2])
    i = n // 2
    st = state_from_mujoco(tr.qpos[i].tolist(), [0.0] * 6)
    assert (st.phi, st.theta, st.psi) == (tr.state.phi[i], tr.state.theta[i], tr.state.psi[i])
    # thrusts sent are the mixer's inverse of the held command, clipped; bits agree
    mixer = sim.build_plant(s).mixer
    for i in (0, 1, n // 3, n - 1):
        c = tr.command
        alloc = mixer.inverse(c.F[i], c.tau_phi[i], c.tau_theta[i], c.tau_psi[i])
        np.testing.assert_allclose(tr.thrust_cmd_N[i], alloc.thrust_N, rtol=1e-12, atol=1e-15)
        assert tuple(np.flatnonzero(tr.saturated[i]) + 1) == alloc.saturated
    # no motor lag: the force MuJoCo applied is the thrust sent
    assert np.array_equal(tr.thrust_N, tr.thrust_cmd_N)
    for a in (tr.thrust_N, tr.thrust_cmd_N, tr.qpos, tr.rotor_speed_radps):
        assert a.flags.c_contiguous
    assert math.isclose(res.summary.sim_time_s, n * s.physics.timestep_s)


def _step_references_by_definition(s, t):
    """Step k holds the last waypoint reached (t_k >= t_s - 1e-12), waypoints in order."""
    from controllers.base import Reference
    from mambo_sim.run.references import to_paper_vec, to_paper_yaw

    psi = to_paper_yaw(s.frame, s.reference.yaw_deg)
    current = Reference(*to_paper_vec(s.frame, s.initial.position_m), psi=psi)
    targets = [(w.t_s, to_paper_vec(s.frame, w.position_m)) for w in s.reference.waypoints]
    out, k = [], 0
    for tk in t:
        while k < len(targets) and tk >= targets[k][0] - 1e-12:
            current = Reference(*targets[k][1], psi=psi)
            k += 1
        out.append(current)
    return out


@pytest.mark.parametrize("name", ["three_waypoint", "long_steps_2m", "three_waypoint_yaw90_rotate"])
def test_step_references_are_the_waypoints_reached(name: str) -> None:
    from mambo_sim.scenario.spec import load_scenario

    path = Path(__file__).resolve().parents[1] / "scenarios" / f"{name}.yaml"
    s = load_scenario(path)
    # waypoints on a step time, a hair after one, and between steps
    extra = parse_scenario(_STEP_EDGES)
    for sc in (s, extra):
        t = np.arange(sc.n_steps) * sc.physics.timestep_s
        got, want = reference_steps(sc, t), _step_references_by_definition(sc, t)
        assert len(got) == len(want) and all(a == b for a, b in zip(got, want, strict=True))
        assert reference_steps(sc, t[:0]) == []
