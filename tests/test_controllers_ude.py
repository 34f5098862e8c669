"""UDE terms and loops: integral form vs closed forms, literal eq (28) vs integral form,
designed error dynamics (eqs 23, 34), and D-hat convergence to injected disturbances.

Tolerances come from the discretisation: the plant is integrated with the command held
over each step (zero-order hold), which to first order delays the loop by dt/2, so errors
are O(dt) with a constant set by the loop rates; each test also checks first-order
convergence (ten times smaller dt gives about ten times smaller error).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers import PRESETS, Bounds, NominalModel, Reference, make_controller
from controllers.cascade import CascadeUDE
from controllers.ude import attitude_axis, position_axis, ude_start, ude_term
from tests.paper_model import PlantParams, rk4_step, simulate

# .ci/run runs this module with NUMBA_DISABLE_JIT=1 too (-m nojit): the Python paths.
pytestmark = pytest.mark.nojit

G = PRESETS["calibrated"]
BOUNDS = Bounds(math.radians(12.0), math.radians(12.0))
EXACT = PlantParams(g=10.0)  # plant = controller's nominal model (m, I, g)
ZERO6 = (0.0,) * 6


# ------------------------------------------------------------------------- the UDE term
def test_integral_form_matches_continuous_closed_form() -> None:
    """eps = sin(w t): eq (29) with G = 1/(Ts+1) is u_d = (1/T)[sin(w t) + k (1 - cos(w t))/w].

    The right-rectangle sum differs from the integral by (dt/2)(f(t_n) - f(0)) + O(dt^2)
    (Euler-Maclaurin, f = k eps); with that first-order term added, the remainder is below
    k dt^2 |f'(t_n) - f'(0)| / (12 T) <= k w dt^2 / (6 T).
    """
    T, k, w, dt = 0.05, 20.0, 3.0, 1e-3
    a, b = ude_start(0.0, 0.0)
    worst_raw = worst = 0.0
    for n in range(1, 3001):
        t = n * dt
        eps = math.sin(w * t)
        a, b, u_d = ude_term(0.0, a, b, eps, k * eps, dt, 1.0 / T)
        exact = (math.sin(w * t) + k * (1.0 - math.cos(w * t)) / w) / T
        worst_raw = max(worst_raw, abs(u_d - exact))
        worst = max(worst, abs(u_d - exact - k * dt / (2.0 * T) * math.sin(w * t)))
    assert worst_raw <= k * dt / (2.0 * T) * 1.001
    assert worst <= 1.01 * k * w * dt * dt / (6.0 * T)  # the bound is attained at cos(w t) = -1


def test_literal_filter_is_the_integral_form_times_the_discretisation_gain() -> None:
    """Same eps sequence: literal eq (28) (ZOH filter, backward-difference eps_dot, one-sample
    u_d) equals c * integral form, c = (1 - exp(-dt/T)) T / dt = 1 - dt/(2T) + ..."""
    rng = np.random.default_rng(7)
    for T, dt in ((0.05, 1e-3), (0.25, 1e-2), (0.01, 1e-4)):
        beta = -math.expm1(-dt / T)  # exact ZOH discretisation of 1/(T s + 1)
        c = beta * T / dt
        eps0 = float(rng.normal())
        sa, sb = ude_start(0.0, eps0), ude_start(1.0, eps0)
        for _ in range(2000):
            eps = float(rng.normal())
            k = float(rng.uniform(0.0, 30.0))  # time-varying, like k_b k
            *sa, ua = ude_term(0.0, *sa, eps, k * eps, dt, 1.0 / T)
            *sb, ub = ude_term(1.0, *sb, eps, k * eps, dt, beta)
            assert ub == pytest.approx(c * ua, rel=1e-9, abs=1e-9)
        assert abs(1.0 - c) <= dt / (2.0 * T)


def _step_flight(literal: bool, dt: float) -> dict[str, np.ndarray]:
    c = CascadeUDE(
        name="bounded_ude",
        position="bounded",
        gains=G,
        bounds=BOUNDS,
        nominal=NominalModel(),
        dt_s=dt,
        literal_ude=literal,
    )

    def ref(t: float) -> Reference:
        return Reference(0.0, 0.0, -0.8) if t < 0.2 else Reference(-0.5, 0.5, -0.8)

    return simulate(c, t_end=2.0, dt=dt, reference=ref)


@pytest.mark.slow
def test_literal_and_integral_forms_agree_in_closed_loop() -> None:
    """Closed loop on the paper model (bounded_ude, a 0.7 m diagonal step): the two forms
    differ by the O(dt/T) gain c only, so trajectories differ by O(dt) and converge."""
    diff = {}
    for dt in (1e-3, 1e-4):
        a, b = _step_flight(False, dt), _step_flight(True, dt)
        diff[dt] = {
            key: float(np.max(np.abs(a[key] - b[key])))
            for key in ("x", "y", "phi", "theta", "d_hat_x")
        }
    # 1 ms: under 1 mm in position, under 0.1 deg in attitude
    assert diff[1e-3]["x"] < 1e-3 and diff[1e-3]["y"] < 1e-3
    assert diff[1e-3]["phi"] < math.radians(0.1) and diff[1e-3]["theta"] < math.radians(0.1)
    for key, d in diff[1e-3].items():
        assert diff[1e-4][key] < d / 5.0, key  # first order in dt


# ----------------------------------------------------- designed error dynamics (23), (34)
def _attitude_alone(axis: int, dt: float, *, d: float = 0.0, t_d: float = 0.0, t_end: float = 0.3):
    """One attitude axis of eq (30) on the full model (5)-(10), hover thrust, other torques 0.

    Only this axis moves, so the coupling terms of eqs (12)-(14) vanish: D_eta = d exactly.
    """
    lam, k, T = [
        (G.lambda_eta1, G.k_eta1, G.T_eta1),
        (G.lambda_eta2, G.k_eta2, G.T_eta2),
        (G.lambda_eta3, G.k_eta3, G.T_eta3),
    ][axis]
    inertia = (EXACT.I_x, EXACT.I_y, EXACT.I_z)[axis]
    s = [0.0] * 12
    s[2] = -0.8
    if d == 0.0:
        s[6 + axis], s[9 + axis] = 0.2, -0.5  # initial error e = -0.2 rad, e_dot = 0.5 rad/s
    a, b = ude_start(0.0, lam * -s[6 + axis] + -s[9 + axis])  # eps(t0), eq (21)
    eps, dhat = [], []
    for n in range(round(t_end / dt)):
        t = n * dt
        a, b, e, u_d, tau = attitude_axis(
            0.0, a, b, lam, k, 1.0 / T, inertia, -s[6 + axis], -s[9 + axis], 0.0, dt
        )  # eta_r = 0
        eps.append(e)
        dhat.append(-u_d)
        u = [EXACT.m * EXACT.g, 0.0, 0.0, 0.0]
        u[1 + axis] = tau
        dist = [0.0] * 6
        if t >= t_d:
            dist[axis] = d
        s = rk4_step(EXACT, s, u, dist, dt)
    return np.arange(len(eps)) * dt, np.array(eps), np.array(dhat), k, lam, T


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_attitude_loop_follows_designed_error_dynamics(axis: int) -> None:
    """Exact model, no disturbance: eps(t) = eps(0) exp(-k t) (eq 23)."""
    err = {}
    for dt in (1e-3, 1e-4):
        t, eps, _, k, lam, T = _attitude_alone(axis, dt)
        err[dt] = np.max(np.abs(eps - eps[0] * np.exp(-k * t))) / abs(eps[0])
        assert err[dt] <= (k + lam + 1.0 / T) * dt / 2.0  # measured 0.9% at 1 ms
    assert 5.0 < err[1e-3] / err[1e-4] < 20.0


@pytest.mark.slow
def test_altitude_loop_follows_designed_error_dynamics() -> None:
    """Exact model (plant g = nominal g), level attitude: eps_z(t) = eps_z(0) exp(-k t) (34)."""
    err = {}
    for dt in (1e-3, 1e-4):
        c = make_controller("ude", gains=G, bounds=BOUNDS, nominal=NominalModel(), dt_s=dt)
        s0 = [0.0, 0.0, -0.7, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        o = simulate(
            c, t_end=2.0, dt=dt, plant=EXACT, reference=lambda t: Reference(0, 0, -0.8), s0=s0
        )
        t, eps = o["t"][:-1], o["eps_z"]
        err[dt] = np.max(np.abs(eps - eps[0] * np.exp(-G.k_xi3 * t))) / abs(eps[0])
        assert err[dt] <= (G.k_xi3 + G.lambda_xi3 + 1.0 / G.T_xi3) * dt / 2.0
        assert np.all(o["phi"] == 0.0) and np.all(o["theta"] == 0.0)
    assert 5.0 < err[1e-3] / err[1e-4] < 20.0


@pytest.mark.parametrize("axis", [1, 2])
def test_horizontal_loop_follows_designed_error_dynamics(axis: int) -> None:
    """Eq (15) with D = 0 (x'' = -(F/m) u_x), k_b = 1: eps(t) = eps(0) exp(-k t) (eq 34)."""
    lam, k, T = (G.lambda_xi1, G.k_xi1, G.T_xi1) if axis == 1 else (G.lambda_xi2, G.k_xi2, G.T_xi2)
    m = 0.073
    F = m * 10.0
    err = {}
    for dt in (1e-3, 1e-4):
        x, v = 0.3, -0.2
        eps0 = lam * -x + -v  # eq (33)
        a, b = ude_start(0.0, eps0)
        worst = 0.0
        for n in range(round(5.0 / dt)):
            eps = lam * -x + -v
            a, b, _, u = position_axis(
                0.0, a, b, lam, 1.0 / T, eps, k * eps, -v, 0.0, m / F, 0.0, dt
            )
            worst = max(worst, abs(eps - eps0 * math.exp(-k * n * dt)))
            acc = -(F / m) * u  # exact over the step for a held input
            x += v * dt + 0.5 * acc * dt * dt
            v += acc * dt
        err[dt] = worst / abs(eps0)
        assert err[dt] <= (k + lam + 1.0 / T) * dt / 2.0
    assert 5.0 < err[1e-3] / err[1e-4] < 20.0


# ------------------------------------------------------------------ D-hat convergence
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_attitude_d_hat_converges_to_injected_disturbance(axis: int) -> None:
    """A step d_eta (rad/s^2) at t_d: D_hat = G * D = d (1 - exp(-(t - t_d)/T)) (eqs 28, 46)."""
    d, t_d = 20.0, 0.1
    for dt in (1e-3, 1e-4):
        t, _, dhat, k, lam, T = _attitude_alone(axis, dt, d=d, t_d=t_d, t_end=t_d + 6 * G.T_eta3)
        expected = np.where(t >= t_d, d * (1.0 - np.exp(-(t - t_d) / T)), 0.0)
        assert np.max(np.abs(dhat - expected)) <= d * (k + lam + 1.0 / T) * dt / 2.0
        i5 = int(np.searchsorted(t, t_d + 5 * T))
        assert dhat[i5] == pytest.approx(d * (1.0 - math.exp(-5.0)), rel=0.02)  # within a few T


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ude", "bounded_ude"])
@pytest.mark.parametrize("channel", ["x", "y", "z"])
def test_position_d_hat_follows_the_true_lumped_uncertainty(name: str, channel: str) -> None:
    """A step d_xi (m/s^2) in the full cascade: D_hat tracks G * D_true, D_true from eqs
    (16)-(18) computed by the reference model; D_hat -> d within a few T."""
    d, t_d, dt = 0.5, 0.5, 1e-3
    j = "xyz".index(channel)
    T = (G.T_xi1, G.T_xi2, G.T_xi3)[j]

    def dist(t: float) -> tuple[float, ...]:
        out = [0.0] * 6
        if t >= t_d:
            out[3 + j] = d
        return tuple(out)

    c = make_controller(name, gains=G, bounds=BOUNDS, nominal=NominalModel(), dt_s=dt)
    o = simulate(
        c,
        t_end=t_d + 6 * T,
        dt=dt,
        plant=EXACT,
        reference=lambda t: Reference(0, 0, -0.8),
        disturbance=dist,
    )
    dhat, D = o["d_hat_" + channel], o["D_" + channel]
    a = math.exp(-dt / T)
    gd = np.empty_like(D)
    y = 0.0
    for i, val in enumerate(D):  # exact ZOH filter of the true D
        y = a * y + (1.0 - a) * val
        gd[i] = y
    # D_hat at t_n has seen D up to t_n: compare with the filter one sample earlier.
    assert np.max(np.abs(dhat[1:] - gd[:-1])) <= 5e-3 * d
    assert dhat[-1] == pytest.approx(D[-1], rel=0.01)
    assert dhat[-1] == pytest.approx(d, rel=0.02)
