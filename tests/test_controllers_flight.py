"""The paper's three-waypoint flight (Sec. IV-B) on the reference model eqs (5)-(10).

Plant g = 9.81 m/s^2, controller nominal g = 10 (as with the MuJoCo plant); 1 kHz, RK4,
controller every step; 12 deg bounds, K_x = K_y = 1.  Claims checked for the calibrated
gains (docs/gains.md), and the findings-sec-2 statement for Table I read literally.
Actual angles are reported by the docs, only sanity-checked here (findings sec 5).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers import PRESETS, Bounds, NominalModel, make_controller
from tests.paper_model import paper_waypoints, simulate

pytestmark = pytest.mark.slow

BOUND = math.radians(12.0)
B12 = Bounds(BOUND, BOUND)
WAYPOINTS = ((1.0, 7.0, (-0.1, -0.1)), (7.0, 16.0, (-0.1, 0.9)), (16.0, 25.0, (-1.1, 0.9)))


def _fly(name: str, preset: str, dt: float = 1e-3, t_end: float = 25.0):
    c = make_controller(name, gains=PRESETS[preset], bounds=B12, nominal=NominalModel(), dt_s=dt)
    return simulate(c, t_end=t_end, dt=dt)


@pytest.fixture(scope="module")
def calibrated():
    return {name: _fly(name, "calibrated") for name in ("bounded_ude", "ude", "saturated_ude")}


def _error_before(o, t_next: float, wp: tuple[float, float], dt: float = 1e-3) -> float:
    i = min(round(t_next / dt), len(o["t"]) - 1)  # state at t_next, before the next waypoint acts
    return math.hypot(o["x"][i] - wp[0], o["y"][i] - wp[1])


def _window(o, key: str, t0: float, t1: float) -> float:
    t = o["t"][: len(o[key])]
    return float(np.max(np.abs(o[key][(t >= t0) & (t < t1)])))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["bounded_ude", "saturated_ude", "ude"])
def test_calibrated_reaches_every_waypoint(calibrated, name: str) -> None:
    o = calibrated[name]
    for _, t_next, wp in WAYPOINTS:
        assert _error_before(o, t_next, wp) < 0.05
    assert np.max(np.abs(o["z"] + 0.8)) < 0.02  # altitude held within 2 cm


@pytest.mark.slow
def test_calibrated_bounded_keeps_references_inside_the_bound(calibrated) -> None:
    o = calibrated["bounded_ude"]
    assert np.max(np.abs(o["phi_r"])) < BOUND
    assert np.max(np.abs(o["theta_r"])) < BOUND
    assert np.max(np.abs(o["phi_r"])) > 0.99 * BOUND  # ... and it does use it
    # actual angles can overshoot the reference bound (findings sec 5): sanity only
    assert np.max(np.abs(o["phi"])) < math.radians(20.0)
    assert np.min(o["k_b1"]) > 0.0 and np.max(o["k_b1"]) <= 1.0


@pytest.mark.slow
def test_zero_reference_rate_keeps_actual_angles_inside() -> None:
    """Measured (docs/gains.md): with d(eta_r)/dt = 0 the attitude error decays monotonically
    at lambda_eta, so the actual angle does not overshoot the bounded reference."""
    c = make_controller(
        "bounded_ude",
        gains=PRESETS["calibrated"],
        bounds=B12,
        nominal=NominalModel(),
        dt_s=1e-3,
        attitude_ref_rate=False,
    )
    o = simulate(c, t_end=25.0)
    assert np.max(np.abs(o["phi"])) < BOUND and np.max(np.abs(o["theta"])) < BOUND
    for _, t_next, wp in WAYPOINTS:
        assert _error_before(o, t_next, wp) < 0.05


@pytest.mark.slow
def test_calibrated_traditional_violates_after_the_long_steps(calibrated) -> None:
    """Fig. 5: phi_r beyond 12 deg after the 7 s step, theta_r after the 16 s step."""
    o = calibrated["ude"]
    assert _window(o, "phi_r", 0.0, 7.0) < BOUND and _window(o, "theta_r", 0.0, 7.0) < BOUND
    assert _window(o, "phi_r", 7.0, 16.0) > 2.0 * BOUND
    assert _window(o, "theta_r", 16.0, 25.0) > 2.0 * BOUND
    # ... and still flies: no flip, attitude stays moderate
    assert np.max(np.abs(o["phi"])) < math.radians(35.0)
    assert np.max(np.abs(o["theta"])) < math.radians(35.0)


@pytest.mark.slow
def test_calibrated_saturated_clips(calibrated) -> None:
    o = calibrated["saturated_ude"]
    assert np.max(np.abs(o["phi_r"])) == pytest.approx(BOUND)
    assert np.max(np.abs(o["u_xi2"])) > 2.0 * BOUND


@pytest.mark.slow
def test_table1_literal_barely_moves() -> None:
    """Findings sec 2: with Table I as printed the position time constant is ~1/lambda = 100 s."""
    o = _fly("bounded_ude", "table1", t_end=7.0)
    i = round(6.9 / 1e-3)
    moved = math.hypot(o["x"][i], o["y"][i])
    assert moved < 0.01  # of the 0.14 m to the first waypoint
    u = _fly("ude", "table1", t_end=10.0)
    assert np.max(np.abs(u["phi_r"])) < BOUND  # no Fig. 5 violation either


@pytest.mark.parametrize("dt", [2e-3, 5e-3, 1e-2])
def test_bounded_flight_at_coarser_rates(dt: float) -> None:
    o = _fly("bounded_ude", "calibrated", dt=dt)
    assert np.max(np.abs(o["phi_r"])) <= BOUND and np.max(np.abs(o["theta_r"])) <= BOUND
    for _, t_next, wp in WAYPOINTS:
        assert _error_before(o, t_next, wp, dt) < 0.05


@pytest.mark.slow
def test_bounded_flight_at_10_khz_first_step() -> None:
    c = make_controller(
        "bounded_ude", gains=PRESETS["calibrated"], bounds=B12, nominal=NominalModel(), dt_s=1e-4
    )
    o = simulate(c, t_end=3.0, dt=1e-4, reference=paper_waypoints)
    assert np.max(np.abs(o["phi_r"])) < BOUND
    assert _error_before(o, 3.0, (-0.1, -0.1), 1e-4) < 0.05
