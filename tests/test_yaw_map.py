"""controller.yaw_map: the paper's eqs (36)-(37) against the yaw-rotated map (not the paper's).

The checks are closed forms of eqs (8)-(9), the exact identity at psi = 0, the structural
bound at any yaw, and short MuJoCo flights at 90 deg yaw.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from controllers import PRESETS, Bounds, NominalModel, Reference, State, make_controller
from controllers.cascade import STATE_FIELDS, CascadeUDE, body_from_world, k_b_world
from mambo_sim.errors import YawMapWarning
from mambo_sim.fast import jit
from mambo_sim.run.simulate import simulate
from tests.helpers import small_scenario

# .ci/run runs this module with NUMBA_DISABLE_JIT=1 too (-m nojit): the Python paths.
pytestmark = pytest.mark.nojit

NOM = NominalModel()
B = Bounds(math.radians(10.0), math.radians(8.0))
# K_x != K_y so that a swapped gain would show.
GAINS = dataclasses.replace(PRESETS["calibrated"], K_x=1.3, K_y=0.7)


def _first_command(name: str, yaw_map: str, psi: float, ref: Reference):
    c = make_controller(name, gains=GAINS, bounds=B, nominal=NOM, dt_s=1e-3, yaw_map=yaw_map)
    s = State(0.0, 0.0, -0.8, 0.0, 0.0, 0.0, 0.0, 0.0, psi, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    c.reset(0.0, s, ref)
    return c.update(0.0, s, ref)


def _accel_eqs_8_9(F: float, phi: float, theta: float, psi: float) -> np.ndarray:
    """Eqs (8)-(9) without disturbance: the NED horizontal acceleration of a tilt."""
    k = -F / NOM.m_kg
    return k * np.array(
        [
            math.cos(psi) * math.sin(theta) * math.cos(phi) + math.sin(psi) * math.sin(phi),
            math.sin(psi) * math.sin(theta) * math.cos(phi) - math.cos(psi) * math.sin(phi),
        ]
    )


@pytest.mark.parametrize("psi_deg", [0.0, 30.0, 45.0, 90.0, 135.0, -120.0, 180.0])
def test_rotated_references_give_the_acceleration_eq_35_asks_for(psi_deg):
    """Eq (15): xi'' = -B u_xi. With K the tilt per u_xi, eqs (8)-(9) at the rotated
    references give -(F/m) (u_xi1 / K_x, ...) in the K = 1 sense: check against the exact
    trigonometric eqs at a small offset (first order, so to 1e-3 relative)."""
    psi = math.radians(psi_deg)
    ref = Reference(0.002, -0.001, -0.8)  # small: the map is the small-tilt inverse
    cmd = _first_command("ude", "rotate", psi, ref)
    # Undo K per body axis: theta K_x is what u_xi's forward part asked for.
    a = _accel_eqs_8_9(cmd.F, cmd.phi_r * GAINS.K_y, cmd.theta_r * GAINS.K_x, psi)
    want = -cmd.F / NOM.m_kg * np.array([cmd.signals.u_xi1, cmd.signals.u_xi2])
    assert abs(cmd.signals.u_xi1) > 1e-4 and abs(cmd.signals.u_xi2) > 1e-4
    np.testing.assert_allclose(a, want, rtol=1e-3)
    # The paper's map does that only at psi = 0.
    paper = _first_command("ude", "paper", psi, ref)
    a_p = _accel_eqs_8_9(paper.F, paper.phi_r * GAINS.K_y, paper.theta_r * GAINS.K_x, psi)
    if psi_deg == 0.0:
        np.testing.assert_allclose(a_p, want, rtol=1e-3)
    else:
        assert np.linalg.norm(a_p - want) > 0.4 * np.linalg.norm(want)


def test_north_error_at_90_deg_yaw_rolls_left_and_accelerates_north():
    """Facing east (psi = 90 deg, FRD: body right is south), north is to the body's left:
    a north error must give a negative roll (left side down), no pitch, and x'' > 0."""
    cmd = _first_command("ude", "rotate", math.pi / 2, Reference(0.01, 0.0, -0.8))
    assert cmd.signals.u_xi1 < 0.0  # eq (15): x'' = -B u_xi1 > 0 wanted
    assert cmd.phi_r < 0.0
    assert abs(cmd.theta_r) < 1e-12 * abs(cmd.phi_r) + 1e-18
    assert _accel_eqs_8_9(cmd.F, cmd.phi_r, cmd.theta_r, math.pi / 2)[0] > 0.0
    # The paper's map pitches instead, which at this yaw pushes east or west, not north.
    paper = _first_command("ude", "paper", math.pi / 2, Reference(0.01, 0.0, -0.8))
    assert paper.phi_r == 0.0 and paper.theta_r != 0.0
    assert _accel_eqs_8_9(paper.F, paper.phi_r, paper.theta_r, math.pi / 2)[0] == pytest.approx(
        0.0, abs=1e-12
    )


def test_helpers_are_the_rotation_and_its_conjugate():
    psi = 0.7
    c, s = math.cos(psi), math.sin(psi)
    R = np.array([[c, -s], [s, c]])  # body (forward, right) -> NED (north, east) at yaw psi
    u = np.array([0.3, -1.1])
    np.testing.assert_allclose(body_from_world(c, s, *u), R.T @ u, rtol=0, atol=1e-15)
    K = R @ np.diag([0.2, 0.9]) @ R.T
    kxx, kxy, kyy = k_b_world(c, s, 0.2, 0.9)
    np.testing.assert_allclose([[kxx, kxy], [kxy, kyy]], K, rtol=0, atol=1e-15)


def _states(n: int, seed: int, *, psi: float | None):
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        v = rng.normal(0.0, 0.3, 15)
        v[2] -= 0.8
        if psi is not None:
            v[8] = psi
        far = i > n // 2
        ref = Reference(float(rng.uniform(-5, 5)) if far else 0.2, -0.3, -0.8, psi=float(v[8]))
        out.append((State(*map(float, v)), ref))
    return out


@pytest.mark.parametrize("position", ["bounded", "ude", "saturated"])
def test_rotate_at_zero_yaw_is_the_paper_bit_for_bit(position):
    kw = {
        "name": "c",
        "position": position,
        "gains": GAINS,
        "bounds": B,
        "nominal": NOM,
        "dt_s": 1e-3,
        "attitude_ref_rate": True,
    }
    paper, rot = CascadeUDE(**kw), CascadeUDE(**kw, yaw_map="rotate")
    samples = _states(600, seed=5, psi=0.0)
    for c in (paper, rot):
        c.reset(0.0, *samples[0])
    for i, (s, r) in enumerate(samples):
        assert paper.update(i * 1e-3, s, r) == rot.update(i * 1e-3, s, r), i


def test_bound_holds_at_any_yaw_and_differs_from_the_paper():
    """Random states at random yaw, far references (latch-up): |theta_r| <= 8 deg and
    |phi_r| <= 10 deg at every step, exactly; the integrators see the rotated u_xi."""
    kw = {
        "name": "c",
        "position": "bounded",
        "gains": GAINS,
        "bounds": B,
        "nominal": NOM,
        "dt_s": 1e-3,
        "yaw_map": "rotate",
    }
    c = CascadeUDE(**kw)
    samples = _states(1500, seed=2, psi=None)
    c.reset(0.0, *samples[0])
    for i, (s, r) in enumerate(samples):
        cmd = c.update(i * 1e-3, s, r)
        assert abs(cmd.theta_r) <= B.theta_max_rad and abs(cmd.phi_r) <= B.phi_max_rad
    sigma = c.controller_state[STATE_FIELDS.index("bx_sigma")]
    assert abs(sigma) > 3.0  # it did latch


@pytest.mark.slow
@pytest.mark.skipif(jit.jit_unavailable() is not None, reason="numba unavailable")
def test_compiled_cascade_rotates_like_cpython_bit_for_bit():
    """The compiled cascade_step (the compiled loop's and the batch's) is CascadeUDE's."""
    k = jit.kernels()
    base = {
        "name": "c",
        "gains": GAINS,
        "bounds": B,
        "nominal": NOM,
        "dt_s": 1e-3,
        "yaw_map": "rotate",
    }
    for position in ("bounded", "ude", "saturated"):
        c = CascadeUDE(**base, position=position)
        samples = _states(800, seed=9, psi=None)
        c.reset(0.0, *samples[0])
        C = k.cascade_reset(c.params, tuple(samples[0][0]), tuple(samples[0][1]))
        assert c.controller_state == C
        for i, (s, r) in enumerate(samples):
            a = c.update(i * 1e-3, s, r)
            C, b = k.cascade_step(c.params, C, tuple(s), tuple(r))
            assert tuple(map(float.hex, (*a[:-1], *a.signals))) == tuple(map(float.hex, b)), (
                position,
                i,
            )


def test_unknown_yaw_map_is_refused():
    with pytest.raises(ValueError, match="yaw_map"):
        make_controller("ude", gains=GAINS, bounds=B, nominal=NOM, dt_s=1e-3, yaw_map="turn")


def test_flight_at_90_deg_yaw_reaches_the_waypoint_only_when_rotated():
    """MuJoCo, 3 s: facing east, a 0.14 m step. The paper's map diverges; rotate arrives
    with the references inside the bounds."""
    runs = {}
    for yaw_map in ("paper", "rotate"):
        sc = small_scenario(duration=3.0)
        sc = dataclasses.replace(
            sc,
            initial=dataclasses.replace(sc.initial, yaw_deg=90.0),
            reference=dataclasses.replace(sc.reference, yaw_deg=90.0),
            controller=dataclasses.replace(sc.controller, yaw_map=yaw_map),
        )
        if yaw_map == "paper":
            with pytest.warns(YawMapWarning, match="yaw_map: rotate"):
                runs[yaw_map] = simulate(sc).summary
        else:
            runs[yaw_map] = simulate(sc).summary
    rot, pap = runs["rotate"], runs["paper"]
    assert rot.waypoint_errors_m[0] < 0.01
    assert rot.max_abs_roll_ref_deg < 12.0 and rot.max_abs_pitch_ref_deg < 12.0
    assert pap.waypoint_errors_m[0] > 0.3
