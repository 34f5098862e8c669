"""rate_bounded_ude: the rate bound and the tilt bound at every step, the ramp's closed form,
the anti-latch input clip's fixed point, and bounded_ude to the bit with its limits off."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

import mambo_sim
from controllers import PRESETS, Bounds, NominalModel, Reference, State, make_controller
from controllers.bounded import BoundedIntegrator

U_MAX = math.radians(12.0)  # K_x = 1
C1, C2 = 100.0, 50.0
DT = 1e-3
SHIPPED = "scenarios/three_waypoint.yaml"


def _check_step(
    bi: BoundedIntegrator, u_b0: float, rate_max: float, dt: float, k_b_min: float
) -> None:
    a_sat = math.sqrt(1.0 - k_b_min**2) if k_b_min > 0.0 else 1.0
    assert abs(bi.u_b) <= a_sat * U_MAX * (1.0 + 1e-12)  # tilt bound (and the clip's)
    assert abs(bi.u_b - u_b0) <= rate_max * dt * (1.0 + 1e-9) + 1e-15  # rate bound
    assert (bi.u_b / U_MAX) ** 2 + bi.k_b**2 <= 1.0 + 1e-12  # on/in the ellipse
    assert bi.k_b >= k_b_min * (1.0 - 1e-9)
    assert abs(bi.u_b_dot) <= rate_max * (1.0 + 1e-12)


@pytest.mark.slow
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    segments=st.lists(st.tuples(st.integers(1, 400), st.floats(-1e6, 1e6)), min_size=1, max_size=8),
    dt=st.sampled_from([1e-4, 1e-3, 5e-3, 2e-2]),
    rate_dps=st.floats(5.0, 2000.0),
    k_b_min=st.sampled_from([0.0, 0.01, 0.05, 0.3]),
    c2=st.floats(1.0, 500.0),
)
def test_property_both_bounds_hold_at_every_step(segments, dt, rate_dps, k_b_min, c2) -> None:
    """Any input sequence (up to 1e6 u_max, sign flips): |u_b| <= u_max, |du_b| <= w dt."""
    rate_max = math.radians(rate_dps)
    bi = BoundedIntegrator(u_max=U_MAX, c1=C1, c2=c2, rate_max=rate_max, k_b_min=k_b_min)
    for n, frac in segments:
        for _ in range(n):
            u_b0 = bi.u_b
            bi.advance(frac * U_MAX, dt)
            _check_step(bi, u_b0, rate_max, dt, k_b_min)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    rate_dps=st.floats(10.0, 1000.0),
    scale=st.sampled_from([0.1, 1.0, 30.0]),
    ref_rate=st.booleans(),
)
def test_property_cascade_references_bounded_under_random_states(
    seed, rate_dps, scale, ref_rate
) -> None:
    """The whole cascade fed random states and waypoint jumps: |phi_r| <= phi_max,
    |theta_r| <= theta_max, |d phi_r|, |d theta_r| <= w_max dt at every control step."""
    rng = np.random.default_rng(seed)
    w = math.radians(rate_dps)
    b = Bounds(math.radians(10.0), math.radians(7.0), w, 0.05)
    c = make_controller(
        "rate_bounded_ude",
        gains=PRESETS["calibrated"],
        bounds=b,
        nominal=NominalModel(),
        dt_s=DT,
        attitude_ref_rate=ref_rate,
    )
    c.reset(0.0, State(*([0.0] * 15)), Reference(0.0, 0.0, -1.0))
    prev = (0.0, 0.0)
    for i in range(400):
        s = State(*(rng.normal(0.0, 0.3, 15) * scale).tolist())
        if i % 50 == 0:
            ref = Reference(*(rng.normal(0.0, 2.0, 3) * scale).tolist())
        cmd = c.update(i * DT, s, ref)
        assert abs(cmd.phi_r) <= b.phi_max_rad and abs(cmd.theta_r) <= b.theta_max_rad
        assert abs(cmd.phi_r - prev[0]) <= w * DT * (1 + 1e-9) + 1e-15
        assert abs(cmd.theta_r - prev[1]) <= w * DT * (1 + 1e-9) + 1e-15
        prev = (cmd.phi_r, cmd.theta_r)


@pytest.mark.slow
@pytest.mark.parametrize("rate_dps", [30.0, 60.0, 240.0])
def test_a_large_constant_demand_ramps_at_the_rate_then_holds_at_the_clip(rate_dps) -> None:
    """u_xi = 100 u_max from rest: u_b = n w dt exactly (u_b_dot = w) while eq (38) with the
    clipped input, on the ellipse c2 (1 - a^2) (a_sat u_max - u_b), exceeds w (the exact
    flow of the rate-bounded ODE); then eq (38) takes over and u_b settles at the clip's
    fixed point a_sat u_max = u_max sqrt(1 - k_b_min^2), k_b at k_b_min, never past it."""
    w = math.radians(rate_dps)
    k_b_min = 0.05
    a_sat = math.sqrt(1.0 - k_b_min**2)
    bi = BoundedIntegrator(u_max=U_MAX, c1=C1, c2=C2, rate_max=w, k_b_min=k_b_min)

    def eq38(u_b: float) -> float:  # on the ellipse, input clipped to a_sat u_max
        return C2 * (1.0 - (u_b / U_MAX) ** 2) * (a_sat * U_MAX - u_b)

    u_switch = brentq(lambda u: eq38(u) - w, 0.0, a_sat * U_MAX)  # the ramp ends here
    n_ramp = int(0.98 * u_switch / (w * DT))
    assert n_ramp > 10
    for n in range(1, n_ramp + 1):
        bi.advance(100.0 * U_MAX, DT)
        assert bi.u_b == pytest.approx(n * w * DT, rel=1e-12, abs=1e-15)
        assert bi.u_b_dot == w
    prev = bi.u_b
    for n in range(60000):
        bi.advance(100.0 * U_MAX, DT)
        if prev > 1.02 * u_switch:  # past the switch: eq 38 (clipped input) is below w
            assert bi.u_b - prev < w * DT
        assert prev <= bi.u_b <= a_sat * U_MAX * (1 + 1e-15)  # monotone, never past the clip
        prev = bi.u_b
        if n == 3000:
            assert bi.u_b >= 0.99 * a_sat * U_MAX
            gap0 = math.atanh(a_sat) - bi.sigma
    # The last per mille is slow: sigma' = c2 (a_sat - tanh sigma) is at least as contracting
    # as its linearisation at the fixed point, rate c2 k_b_min^2 = 0.125 /s.
    gap = math.atanh(a_sat) - bi.sigma
    assert 0.0 <= gap <= gap0 * math.exp(-C2 * k_b_min**2 * (60000 - 3001) * DT)
    assert bi.u_b == pytest.approx(a_sat * U_MAX, rel=1e-5)
    assert bi.k_b == pytest.approx(k_b_min, rel=1e-3)
    assert 0.0 <= bi.u_b_dot < 1e-6  # eq (38) with the clipped input: -> 0 at the fixed point


def _recovery_s(bi: BoundedIntegrator) -> float:
    """Time until u_b is within 5 % of u_max of a demand of 0.5 u_max."""
    for n in range(1, 100001):
        bi.advance(0.5 * U_MAX, DT)
        if abs(bi.u_b - 0.5 * U_MAX) < 0.05 * U_MAX:
            return n * DT
    return math.inf


def test_the_clip_caps_the_latch_memory_so_recovery_is_bounded() -> None:
    """However long a demand 100x beyond the bound lasts, sigma stays below atanh(a_sat), so
    the recovery never takes longer than from that fixed point itself (k_b = k_b_min on the
    ellipse); without the clip (the paper) half a second of saturation pins u_b for > 10 s."""
    w = math.radians(60.0)
    k_b_min = 0.05
    a_sat = math.sqrt(1.0 - k_b_min**2)
    worst = _recovery_s(
        BoundedIntegrator(
            u_max=U_MAX, c1=C1, c2=C2, rate_max=w, k_b_min=k_b_min, u_b0=a_sat * U_MAX, k_b0=k_b_min
        )
    )
    assert worst < 0.25
    times = []
    for sat_s in (0.5, 3.0, 30.0):
        bi = BoundedIntegrator(u_max=U_MAX, c1=C1, c2=C2, rate_max=w, k_b_min=k_b_min)
        for _ in range(round(sat_s / DT)):
            bi.advance(100.0 * U_MAX, DT)
        assert bi.sigma < math.atanh(a_sat)
        times.append(_recovery_s(bi))
    assert times == sorted(times) and times[-1] <= worst
    paper = BoundedIntegrator(u_max=U_MAX, c1=C1, c2=C2)
    for _ in range(500):
        paper.advance(100.0 * U_MAX, DT)
    assert _recovery_s(paper) > 10.0


def test_limits_off_is_the_papers_integrator_to_the_bit() -> None:
    rng = np.random.default_rng(3)
    a = BoundedIntegrator(u_max=U_MAX, c1=C1, c2=C2)
    b = BoundedIntegrator(u_max=U_MAX, c1=C1, c2=C2, rate_max=math.inf, k_b_min=0.0)
    for u in (rng.normal(0.0, 5.0, 3000) * U_MAX).tolist():
        a.advance(u, DT)
        b.advance(u, DT)
        assert (a.u_b, a.k_b, a.u_b_dot, a.sigma) == (b.u_b, b.k_b, b.u_b_dot, b.sigma)


def _fly(*overrides: str, controller: str, compiled: bool | None = None):
    sc = mambo_sim.load_scenario(SHIPPED, overrides=list(overrides))
    return mambo_sim.simulate(sc, controller=controller, compiled=compiled)


def _traces_equal(a, b) -> None:
    for group in ("state", "command"):
        for f, x, y in zip(
            getattr(a.trace, group)._fields,
            getattr(a.trace, group),
            getattr(b.trace, group),
            strict=True,
        ):
            if f == "signals":
                for k in x:
                    assert np.array_equal(x[k], y[k]), k
            else:
                assert np.array_equal(x, y, equal_nan=True), f
    assert np.array_equal(a.trace.qpos, b.trace.qpos)


@pytest.mark.slow
@pytest.mark.parametrize("ref_rate", ["zero", "closed_form"])
def test_with_its_limits_off_it_flies_bounded_ude_bit_for_bit(ref_rate) -> None:
    """The paper's three-waypoint flight (25 s), rate_dps null and k_b_min 0."""
    a = _fly(f"controller.reference_rate={ref_rate}", controller="bounded_ude")
    b = _fly(
        f"controller.reference_rate={ref_rate}",
        "controller.bounds.k_b_min=0",
        controller="rate_bounded_ude",
    )
    _traces_equal(a, b)
    # and the paper's design ignores the new bounds
    c = _fly(
        f"controller.reference_rate={ref_rate}",
        "controller.bounds.rate_dps=60",
        controller="bounded_ude",
    )
    _traces_equal(a, c)


def test_on_the_papers_flight_the_recorded_references_keep_both_bounds() -> None:
    """At 1 kHz control every row is a control step: |d theta_r| <= w dt row to row."""
    r = _fly("controller.bounds.rate_dps=60", controller="rate_bounded_ude")
    c = r.trace.command
    w = math.radians(60.0)
    for ref in (c.phi_r, c.theta_r):
        assert np.max(np.abs(ref)) <= math.radians(12.0)
        assert np.max(np.abs(np.diff(ref))) <= w * 1e-3 * (1 + 1e-9)
    assert r.summary.max_ref_rate_dps == pytest.approx(60.0, rel=1e-9)
    s = r.summary
    assert not s.crashed and s.final_position_error_m < 0.05


def test_it_flies_in_a_batch_like_simulate() -> None:
    """The batch path (mujoco.batch) flies it with the summary simulate() gives."""
    from mambo_sim.campaigns.batch import simulate_batch
    from mambo_sim.run.eligibility import batch_ineligibility
    from tests.helpers import assert_same_summary, summary_metrics, variant

    scs = [
        variant(("controller.type=rate_bounded_ude", f"controller.bounds.rate_dps={w}"))
        for w in (40, 200)
    ]
    assert batch_ineligibility(scs[0]) is None
    got = dict(simulate_batch(scs))
    for i, sc in enumerate(scs):
        want = simulate_checked(sc)
        assert got[i].summary.loop == "batch"
        assert_same_summary(summary_metrics(want.summary), summary_metrics(got[i].summary))
    assert got[0].summary.max_ref_rate_dps <= 40.0 * (1 + 1e-9)


def simulate_checked(sc):
    r = mambo_sim.simulate(sc)
    assert r.summary.loop == "compiled"
    return r
