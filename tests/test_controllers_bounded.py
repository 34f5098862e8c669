"""The bounded integrator, eqs (38)-(39): bound, ellipse, fixed points, accuracy, latch-up.

References are independent of the implementation: eq (42)'s closed form for the ellipse
Lyapunov function, a Radau integration of eqs (38)-(39) (rewritten for ln k_b so that
tiny k_b are resolved), and the separable closed form of the flow on the ellipse.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from controllers.bounded import BoundedIntegrator

# .ci/run runs this module with NUMBA_DISABLE_JIT=1 too (-m nojit): the Python paths.
pytestmark = pytest.mark.nojit

U_MAX = math.radians(12.0)  # 12 deg bound, K_x = 1
C1, C2 = 100.0, 50.0  # Table I


def _bound_ok(bi: BoundedIntegrator, u_max: float) -> None:
    a = bi.u_b / u_max
    assert math.isfinite(bi.u_b) and math.isfinite(bi.k_b) and math.isfinite(bi.u_b_dot)
    assert abs(bi.u_b) <= u_max * (1.0 + 1e-12)
    assert a * a + bi.k_b * bi.k_b <= 1.0 + 1e-12
    assert -1e-15 <= bi.k_b <= 1.0 + 1e-12


# ---------------------------------------------------------------- ellipse / fixed points
@pytest.mark.slow
@pytest.mark.parametrize("frac", [-0.95, -0.5, 0.0, 0.3, 0.8, 0.99])
def test_inside_bound_u_b_tracks_u_xi(frac: float) -> None:
    """|u_xi| < u_max: the fixed point on the ellipse is u_b = u_xi, k_b = sqrt(1 - a_xi^2)."""
    bi = BoundedIntegrator(u_max=U_MAX, c1=C1, c2=C2)
    u_xi = frac * U_MAX
    for _ in range(30000):  # 30 s at 1 kHz; slowest linear rate c2 (1 - a^2) = 1 /s here
        bi.advance(u_xi, 1e-3)
        _bound_ok(bi, U_MAX)
    assert bi.u_b == pytest.approx(u_xi, abs=1e-9)
    assert bi.k_b == pytest.approx(math.sqrt(1.0 - frac * frac), abs=1e-9)


@pytest.mark.parametrize("mult", [-1e6, -30.0, -1.5, 1.05, 2.0, 48.0, 1e6])
def test_outside_bound_u_b_pins_and_k_b_decays(mult: float) -> None:
    """|u_xi| > u_max: u_b -> sign(u_xi) u_max and k_b -> 0 (eqs 38-39, 42)."""
    bi = BoundedIntegrator(u_max=U_MAX, c1=C1, c2=C2)
    k_prev = 1.0
    for _ in range(3000):
        bi.advance(mult * U_MAX, 1e-3)
        _bound_ok(bi, U_MAX)
        assert bi.k_b <= k_prev + 1e-15  # monotone decay towards the absorbing k_b = 0
        k_prev = bi.k_b
    assert bi.u_b == pytest.approx(math.copysign(U_MAX, mult), rel=1e-6)
    assert bi.k_b < 1e-3
    assert bi.sigma * mult > 0.0


@pytest.mark.parametrize(("u_b0", "k_b0"), [(0.0, 0.05), (0.5 * U_MAX, 0.3), (0.2 * U_MAX, 1.5)])
def test_lyapunov_function_follows_eq42_closed_form(u_b0: float, k_b0: float) -> None:
    """V = (u_b/u_max)^2 + k_b^2 obeys V' = -2 c1 V (V - 1) (eq 42) whatever u_xi does."""
    rng = np.random.default_rng(42)
    bi = BoundedIntegrator(u_max=U_MAX, c1=C1, c2=C2, u_b0=u_b0, k_b0=k_b0)
    V0 = (u_b0 / U_MAX) ** 2 + k_b0**2
    dt = 1e-3
    for n in range(1, 200):
        bi.advance(float(rng.normal(0.0, 3.0 * U_MAX)), dt)
        v_now = (bi.u_b / U_MAX) ** 2 + bi.k_b**2
        V_exact = V0 / (V0 + (1.0 - V0) * math.exp(-2.0 * C1 * n * dt))  # logistic solution
        assert v_now == pytest.approx(V_exact, rel=1e-12, abs=1e-14)
        assert bi.k_b >= 0.0
    assert v_now == pytest.approx(1.0, abs=1e-12)  # back on the ellipse C (eq 43)


def test_u_b_dot_is_the_derivative_of_u_b() -> None:
    """The returned u_b_dot (eq 38 at the new state) matches a central difference of u_b."""
    h = 1e-5
    bi = BoundedIntegrator(u_max=U_MAX, c1=C1, c2=C2)
    u_xi = 0.7 * U_MAX
    ub = []
    ubd = []
    for _ in range(3000):
        u_b, _, u_b_dot = bi.step(u_xi, h)
        ub.append(u_b)
        ubd.append(u_b_dot)
    ub_arr = np.array(ub)
    fd = (ub_arr[2:] - ub_arr[:-2]) / (2.0 * h)
    assert np.max(np.abs(fd - np.array(ubd[1:-1]))) <= 1e-4 * np.max(np.abs(ubd))


# ------------------------------------------------------------- the bound under hard input
@pytest.mark.parametrize("dt", [1e-4, 1e-3, 5e-3, 1e-2])
@pytest.mark.parametrize("u_xi", [10.0, -10.0, 1e3, 1e6 * U_MAX])
def test_one_metre_step_keeps_the_bound(dt: float, u_xi: float) -> None:
    """A 1 m step makes u_xi ~ 10 rad with lambda = 1, T = 0.01 (findings sec 3)."""
    bi = BoundedIntegrator(u_max=U_MAX, c1=C1, c2=C2)
    for n in range(round(0.5 / dt)):
        bi.advance(u_xi if n < round(0.3 / dt) else -0.5 * u_xi, dt)
        _bound_ok(bi, U_MAX)


def _sequence(segments: list[tuple[str, float, int]], u_max: float) -> list[float]:
    out: list[float] = []
    prev = 0.0
    for kind, value, n in segments:
        v = value * u_max
        if kind == "step":
            out += [v] * n
        elif kind == "ramp":
            out += [prev + (v - prev) * (i + 1) / n for i in range(n)]
        elif kind == "flip":
            out += [v if i % 2 == 0 else -v for i in range(n)]
        else:  # "huge"
            out += [math.copysign(1e6 * u_max, value if value != 0.0 else 1.0)] * n
        prev = out[-1]
    return out


_segment = st.tuples(
    st.sampled_from(["step", "ramp", "flip", "huge"]),
    st.floats(-1e6, 1e6, allow_nan=False) | st.floats(-3.0, 3.0, allow_nan=False),
    st.integers(1, 40),
)


@pytest.mark.slow
@settings(max_examples=2500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    segments=st.lists(_segment, min_size=1, max_size=8),
    dt=st.floats(1e-4, 1e-2),
    c1=st.floats(1e-2, 100.0) | st.floats(100.0, 1e4),
    c2=st.floats(1e-2, 50.0) | st.floats(50.0, 1e3),
    u_max=st.sampled_from([U_MAX, 1e-3, 0.5, 3.0]),
    floor=st.sampled_from([0.0, 0.0, 0.01, 0.3]),
    start=st.sampled_from(["ellipse", "inside"]),
    r0=st.floats(0.05, 1.0),
    ang=st.floats(0.05, math.pi - 0.05),
)
def test_property_bound_and_ellipse_for_any_input(
    segments, dt, c1, c2, u_max, floor, start, r0, ang
) -> None:
    """|u_b| <= u_max and (u_b/u_max)^2 + k_b^2 <= 1 (to 1e-12) for any input sequence."""
    if start == "ellipse":
        bi = BoundedIntegrator(u_max=u_max, c1=c1, c2=c2, k_b_floor=floor)
    else:
        bi = BoundedIntegrator(
            u_max=u_max,
            c1=c1,
            c2=c2,
            k_b_floor=floor,
            u_b0=u_max * r0 * math.cos(ang),
            k_b0=r0 * math.sin(ang),
        )
    for u_xi in _sequence(segments, u_max):
        bi.advance(u_xi, dt)
        _bound_ok(bi, u_max)
        if start == "ellipse" and floor > 0.0:
            assert bi.k_b >= floor * (1.0 - 1e-12)


# -------------------------------------------------------- accuracy against a Radau reference
def _radau_reference(segs: list[tuple[float, float]], dt: float) -> np.ndarray:
    """Eqs (38)-(39) in (u_b, L = ln k_b): eq (39) divided by k_b; samples every dt."""

    def rhs(_t, y, u_xi):
        ub, L = y
        kb2 = math.exp(min(2.0 * L, 50.0))  # guard Newton trial points of the solver
        W = ub * ub / U_MAX**2 + kb2 - 1.0
        return [-C1 * ub * W - C2 * kb2 * (ub - u_xi), -C1 * W + C2 * ub * (ub - u_xi) / U_MAX**2]

    y = [0.0, 0.0]  # u_b = 0, k_b = 1
    out = []
    for dur, u in segs:
        n = round(dur / dt)
        sol = solve_ivp(
            rhs,
            (0.0, n * dt),
            y,
            method="Radau",
            rtol=1e-10,
            atol=1e-12,
            args=(u,),
            t_eval=np.arange(1, n + 1) * dt,
        )
        assert sol.success
        out.append(sol.y.T)
        y = list(sol.y[:, -1])
    return np.vstack(out)


def _integrator_run(segs: list[tuple[float, float]], dt: float) -> np.ndarray:
    bi = BoundedIntegrator(u_max=U_MAX, c1=C1, c2=C2)
    rows = []
    for dur, u in segs:
        for _ in range(round(dur / dt)):
            bi.advance(u, dt)
            rows.append((bi.u_b, math.log(bi.k_b)))
    return np.array(rows)


MODERATE = [
    (0.3, 0.5 * U_MAX),
    (0.3, -0.9 * U_MAX),
    (0.3, 2.0 * U_MAX),
    (0.3, 0.3 * U_MAX),
    (0.2, -1.5 * U_MAX),
    (0.3, 0.0),
]
LARGE = [(0.05, 20.0 * U_MAX), (0.5, 0.5 * U_MAX), (0.3, -20.0 * U_MAX), (0.5, 0.0)]


@pytest.mark.slow
@pytest.mark.parametrize(("segs", "tol_1ms"), [(MODERATE, 1e-3), (LARGE, 5e-3)])
def test_accuracy_against_radau(segs, tol_1ms: float) -> None:
    """Second order: errors at 1 ms below tol_1ms (u_b in units of u_max, ln k_b absolute),
    and at least 30x smaller at 0.1 ms."""
    errs = {}
    for dt in (1e-3, 1e-4):
        ref = _radau_reference(segs, dt)
        got = _integrator_run(segs, dt)
        errs[dt] = (
            np.max(np.abs(got[:, 0] - ref[:, 0])) / U_MAX,
            np.max(np.abs(got[:, 1] - ref[:, 1])),
        )
    assert errs[1e-3][0] < tol_1ms and errs[1e-3][1] < tol_1ms
    assert errs[1e-4][0] < errs[1e-3][0] / 30.0
    assert errs[1e-4][1] < errs[1e-3][1] / 30.0


# ------------------------------------------------------------------------ latch-up (sec 7)
def _H(sigma: float, a: float) -> float:
    """Closed form of integral dsigma / (a - tanh sigma) on the ellipse (r = 1, |a| != 1).

    On the ellipse sigma = atanh(u_b/u_max) obeys sigma' = c2 (a_xi - tanh sigma), so the
    time to go from sigma0 to sigma1 at constant a_xi is (H(sigma1) - H(sigma0)) / c2.
    """
    s = abs(sigma)
    sign = 1.0 if sigma >= 0.0 else -1.0
    # ln|a cosh(sigma) - sinh(sigma)| without overflow
    inner = 0.5 * (a - sign) + 0.5 * (a + sign) * math.exp(-2.0 * s)
    log_term = s + math.log(abs(inner))
    return (a * sigma + log_term) / (a * a - 1.0)


A_SAT, A_AFTER, A_THR = 100.0, 0.5, 0.75  # u_xi = 100 u_max, then 0.5 u_max; recovered at 0.75


def _recovery_time_closed_form(duration: float, sigma_cap: float = math.inf) -> float:
    target = C2 * duration  # H_100(sigma) - H_100(0) = c2 t
    sigma_sat = brentq(lambda x: _H(x, A_SAT) - _H(0.0, A_SAT) - target, 0.0, target * A_SAT + 10.0)
    sigma_sat = min(sigma_sat, sigma_cap)
    return (_H(math.atanh(A_THR), A_AFTER) - _H(sigma_sat, A_AFTER)) / C2


def _recovery_time_simulated(duration: float, *, floor: float, dt: float = 1e-3) -> float:
    bi = BoundedIntegrator(u_max=U_MAX, c1=C1, c2=C2, k_b_floor=floor)
    for _ in range(round(duration / dt)):
        bi.advance(A_SAT * U_MAX, dt)
    n = 0
    while abs(bi.u_b) >= A_THR * U_MAX:
        bi.advance(A_AFTER * U_MAX, dt)
        n += 1
        assert n < 10**6
    return n * dt


def test_latch_up_recovery_grows_with_saturation_duration() -> None:
    """k_b = 0 is absorbing; in exact arithmetic recovery time grows ~linearly with duration.

    Measured: about 19.8 s, 39.6 s and 99 s to get back below 0.75 u_max after 0.1, 0.2 and
    0.5 s at 100 u_max (c2 (a_sat - 1) / (c2 (1 - a_after)) = 198 s per s of saturation).
    """
    times = []
    for duration in (0.1, 0.2, 0.5):
        t_sim = _recovery_time_simulated(duration, floor=0.0)
        t_ref = _recovery_time_closed_form(duration)
        assert t_sim == pytest.approx(t_ref, rel=2e-3, abs=3e-3)
        times.append(t_sim)
    assert times[0] < times[1] < times[2]
    assert times[2] / times[0] == pytest.approx(5.0, rel=0.02)
    assert times[0] > 10.0  # "stuck": far longer than any closed-loop time constant


def test_k_b_floor_bounds_the_recovery_time() -> None:
    """With k_b >= floor the memory of a saturation is capped: recovery is the same for every
    duration and matches the closed form from sigma_f = acosh(1 / floor)."""
    floor = 0.01
    sigma_f = math.acosh(1.0 / floor)
    t_bound = (_H(math.atanh(A_THR), A_AFTER) - _H(sigma_f, A_AFTER)) / C2  # about 0.18 s
    times = [_recovery_time_simulated(d, floor=floor) for d in (0.1, 0.2, 0.5, 5.0)]
    for t in times:
        assert t == pytest.approx(t_bound, abs=3e-3)
    assert max(times) < 0.25


def test_floor_keeps_k_b_and_is_off_by_default() -> None:
    bi = BoundedIntegrator(u_max=U_MAX, c1=C1, c2=C2, k_b_floor=0.05)
    for _ in range(1000):
        bi.advance(1e4, 1e-3)
        assert bi.k_b >= 0.05 * (1.0 - 1e-12)
    assert abs(bi.u_b) <= U_MAX * math.sqrt(1.0 - 0.05**2) * (1.0 + 1e-12)
    plain = BoundedIntegrator(u_max=U_MAX, c1=C1, c2=C2)
    for _ in range(1000):
        plain.advance(1e4, 1e-3)
    assert plain.k_b < 1e-300 or plain.k_b == 0.0  # the paper: no floor


@pytest.mark.parametrize(
    ("kwargs", "msg"),
    [
        ({"u_max": 0.0, "c1": 1.0, "c2": 1.0}, "u_max must be > 0"),
        ({"u_max": 1.0, "c1": -1.0, "c2": 1.0}, "c1 must be > 0"),
        ({"u_max": 1.0, "c1": 1.0, "c2": 0.0}, "c2 must be > 0"),
        ({"u_max": 1.0, "c1": 1.0, "c2": 1.0, "k_b_floor": 1.0}, "k_b_floor"),
        ({"u_max": 1.0, "c1": 1.0, "c2": 1.0, "k_b0": 0.0}, "k_b0 must be > 0"),
    ],
)
def test_invalid_parameters(kwargs, msg: str) -> None:
    with pytest.raises(ValueError, match=msg):
        BoundedIntegrator(**kwargs)


@pytest.mark.parametrize("floor", [0.0, 0.05])
def test_one_step_on_the_ellipse_equals_the_sub_stepped_loop(floor: float) -> None:
    """``advance``'s written-out step on the ellipse is the general loop's arithmetic.

    With dt c2 in (1, 2] the general loop takes two sub-steps of dt/2; two calls of dt/2
    (each dt/2 c2 <= 1: the written-out path) must give the same bits, inputs from inside
    the bound to deep latch-up and back.
    """
    c2, dt = 1500.0, 1e-3  # dt c2 = 1.5: two sub-steps
    loop = BoundedIntegrator(u_max=U_MAX, c1=C1, c2=c2, k_b_floor=floor)
    direct = BoundedIntegrator(u_max=U_MAX, c1=C1, c2=c2, k_b_floor=floor)
    rng = np.random.default_rng(7)
    inputs = [
        *(U_MAX * rng.uniform(-0.9, 0.9, 200)),
        *([20 * U_MAX] * 300),
        *(U_MAX * rng.uniform(-3, 3, 300)),
        *([0.0] * 200),
    ]
    deepest = 0.0
    for u in inputs:
        loop.advance(float(u), dt)
        direct.advance(float(u), dt / 2)
        direct.advance(float(u), dt / 2)
        got = (direct.u_b, direct.k_b, direct.u_b_dot, direct.sigma)
        want = (loop.u_b, loop.k_b, loop.u_b_dot, loop.sigma)
        assert [v.hex() for v in got] == [v.hex() for v in want]
        deepest = max(deepest, abs(loop.sigma))
    assert deepest > (3.0 if floor else 50.0)
