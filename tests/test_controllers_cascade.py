"""The public API, the Command record, the three position outputs and the traditional spike."""

from __future__ import annotations

import ast
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

import controllers
from controllers import (
    CONTROLLER_NAMES,
    PRESETS,
    Bounds,
    Command,
    Gains,
    NominalModel,
    Reference,
    State,
    gains_with,
    make_controller,
)
from controllers.cascade import STATE_FIELDS, CascadeUDE
from mambo_sim.fast import jit
from tests.paper_model import paper_waypoints, simulate

# .ci/run runs this module with NUMBA_DISABLE_JIT=1 too (-m nojit): the Python paths.
pytestmark = pytest.mark.nojit

B12 = Bounds(math.radians(12.0), math.radians(12.0))
NOM = NominalModel()
HOVER = State(0.0, 0.0, -0.8, *([0.0] * 12))


# ------------------------------------------------------------------------------ gains
def test_table1_is_exactly_as_printed() -> None:
    g = PRESETS["table1"]
    for i in (1, 2, 3):
        assert getattr(g, f"lambda_eta{i}") == 0.01
        assert getattr(g, f"lambda_xi{i}") == 0.01
        assert getattr(g, f"k_eta{i}") == 0.22
        assert getattr(g, f"k_xi{i}") == 0.02
    assert (g.T_eta1, g.T_eta2, g.T_eta3) == (0.01, 0.01, 0.02)
    assert (g.T_xi1, g.T_xi2, g.T_xi3) == (0.01, 0.01, 0.02)
    assert (g.c1_xi1, g.c1_xi2, g.c2_xi1, g.c2_xi2) == (100.0, 100.0, 50.0, 50.0)
    assert (g.K_x, g.K_y, g.k_b_floor) == (1.0, 1.0, 0.0)
    assert {"table1", "calibrated"} <= set(PRESETS)


def test_per_sample_hypothesis_is_table1_scaled_by_the_200_hz_period() -> None:
    t1, ps, ts = PRESETS["table1"], PRESETS["per_sample"], 0.005
    for f in dataclasses.fields(Gains):
        a, b = getattr(t1, f.name), getattr(ps, f.name)
        if f.name.startswith(("lambda_", "k_eta", "k_xi")):
            assert b == pytest.approx(a / ts)
        elif f.name.startswith("T_"):
            assert b == pytest.approx(ts / a)
        else:
            assert b == a


def test_gains_fields_are_flat_floats() -> None:
    names = [f.name for f in dataclasses.fields(Gains)]
    assert names[-1] == "k_b_floor"
    assert len(names) == 25
    for preset in PRESETS.values():
        for n in names:
            assert isinstance(getattr(preset, n), float)


def test_gains_with_overrides_and_errors() -> None:
    g = gains_with("calibrated", {"T_xi1": 0.5, "k_b_floor": 0.01})
    assert g.T_xi1 == 0.5 and g.k_b_floor == 0.01
    assert g.T_xi2 == PRESETS["calibrated"].T_xi2
    with pytest.raises(KeyError, match=r"calibratd.*did you mean 'calibrated'"):
        gains_with("calibratd", {})
    with pytest.raises(KeyError, match="T_xi4"):
        gains_with("table1", {"T_xi4": 1.0})
    with pytest.raises(ValueError, match="T_xi1 must be > 0, got -1"):
        gains_with("table1", {"T_xi1": -1})
    with pytest.raises(ValueError, match="k_b_floor must be in"):
        gains_with("table1", {"k_b_floor": 1.0})
    with pytest.raises(ValueError, match="lambda_eta1 must be finite"):
        gains_with("table1", {"lambda_eta1": math.inf})


# ------------------------------------------------------------------------ make_controller
def test_cascade_params_are_the_paper_symbols_by_name() -> None:
    """``P`` is a CascadeParams whose fields are the gains and bounds they are named after
    (closed forms of Table I / Sec. III-C), in PARAM_FIELDS order (the Batch's rows)."""
    from controllers.cascade import PARAM_FIELDS, cascade_params
    from controllers.stages import CascadeParams

    g, dt = PRESETS["calibrated"], 0.005
    b = Bounds(math.radians(10.0), math.radians(12.0))
    P = cascade_params("saturated", g, b, NOM, dt)
    assert type(P) is CascadeParams and P._fields == PARAM_FIELDS and len(P) == 48
    assert (P.m, P.g, P.dt) == (NOM.m_kg, NOM.g_mps2, dt)
    assert P.F_floor == 0.1 * NOM.m_kg * NOM.g_mps2
    assert (P.phi_max, P.theta_max) == (b.phi_max_rad, b.theta_max_rad)
    assert (P.bounded, P.clip, P.ref_rate, P.literal, P.rotate) == (0.0, 1.0, 0.0, 0.0, 0.0)
    for axis, i, inertia in (("phi", 1, NOM.I_x_kgm2), ("theta", 2, NOM.I_y_kgm2)):
        assert getattr(P, f"lam_{axis}") == getattr(g, f"lambda_eta{i}")
        assert getattr(P, f"k_{axis}") == getattr(g, f"k_eta{i}")
        assert getattr(P, f"c_{axis}") == 1.0 / getattr(g, f"T_eta{i}")
        assert getattr(P, "I_" + "xy"[i - 1]) == inertia
    assert (P.lam_psi, P.k_psi, P.I_z) == (g.lambda_eta3, g.k_eta3, NOM.I_z_kgm2)
    for axis, i in (("x", 1), ("y", 2), ("z", 3)):
        assert getattr(P, f"lam_{axis}") == getattr(g, f"lambda_xi{i}")
        assert getattr(P, f"k_{axis}") == getattr(g, f"k_xi{i}")
        assert getattr(P, f"c_{axis}") == 1.0 / getattr(g, f"T_xi{i}")
    # u_xi1max = theta_max K_x, u_xi2max = phi_max K_y (Sec. III-C)
    assert P.bx_u_max == b.theta_max_rad * g.K_x and P.by_u_max == b.phi_max_rad * g.K_y
    assert P.bx_inv_u_max == 1.0 / P.bx_u_max and (P.bx_c1, P.bx_c2) == (g.c1_xi1, g.c2_xi1)
    assert (P.bx_rate_max, P.bx_a_sat) == (math.inf, math.inf)
    lit = cascade_params("bounded", g, b, NOM, dt, literal=True, attitude_ref_rate=True)
    assert (lit.bounded, lit.ref_rate, lit.literal) == (1.0, 1.0, 1.0)
    assert lit.c_z == -math.expm1(-dt / g.T_xi3)  # 1 - exp(-dt/T), the ZOH filter


def test_make_controller_names_and_errors() -> None:
    assert CONTROLLER_NAMES == ("bounded_ude", "ude", "saturated_ude", "rate_bounded_ude")
    for name in CONTROLLER_NAMES:
        c = make_controller(name, gains=PRESETS["table1"], bounds=B12, nominal=NOM, dt_s=1e-3)
        assert c.name == name
    with pytest.raises(KeyError, match="did you mean 'bounded_ude'"):
        make_controller("bounded-ude", gains=PRESETS["table1"], bounds=B12, nominal=NOM, dt_s=1e-3)
    with pytest.raises(ValueError, match="dt_s"):
        make_controller("ude", gains=PRESETS["table1"], bounds=B12, nominal=NOM, dt_s=0.0)
    with pytest.raises(ValueError, match=r"nominal\.m_kg"):
        make_controller(
            "ude", gains=PRESETS["table1"], bounds=B12, nominal=NominalModel(m_kg=0.0), dt_s=1e-3
        )


def test_controllers_package_is_pure_python() -> None:
    """No mujoco, numpy or mambo_sim anywhere in controllers/: plain floats (numpy 3-vector
    math costs 10x more a call), pure functions that numba compiles as they are.

    One exception, asked for by issue 15: ``pid.py`` is written against the public API,
    ``import mambo_sim`` itself (whose import pulls in no MuJoCo: tests/test_api.py).
    """
    allowed = {
        "__future__",
        "math",
        "dataclasses",
        "typing",
        "collections",
        "difflib",
        "controllers",
    }
    for path in Path(controllers.__file__).parent.glob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                mods = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                mods = [node.module or ""]
            else:
                continue
            for mod in mods:
                if path.name == "pid.py" and mod == "mambo_sim":
                    continue  # the example plug-in: mambo_sim's public API, nothing deeper
                assert mod.split(".")[0] in allowed, f"{path.name} imports {mod}"


# ---------------------------------------------------------------------- Command record
@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_command_fields_hold_what_they_say(name: str) -> None:
    """Fields checked by name against values recomputed here from the equations."""
    g = PRESETS["calibrated"]
    c = make_controller(name, gains=g, bounds=B12, nominal=NOM, dt_s=1e-3)
    s = State(
        0.05, -0.03, -0.78, 0.1, -0.05, 0.02, 0.01, -0.02, 0.1, 0.2, -0.1, 0.05, 0.0, 0.0, 0.0
    )
    r = Reference(0.0, 0.0, -0.8, psi=0.2, psi_dot=0.1)
    c.reset(0.0, s, r)
    cmd = c.update(0.0, s, r)
    assert isinstance(cmd, Command)
    sg = cmd.signals
    assert sg._fields == tuple(c.signals)  # the declared names, in order
    assert sg.eps_x == pytest.approx(g.lambda_xi1 * (r.x - s.x) + (r.vx - s.vx))  # eq (33)
    assert sg.eps_y == pytest.approx(g.lambda_xi2 * (r.y - s.y) + (r.vy - s.vy))
    assert sg.eps_z == pytest.approx(g.lambda_xi3 * (r.z - s.z) + (r.vz - s.vz))
    assert sg.eps_psi == pytest.approx(g.lambda_eta3 * (r.psi - s.psi) + (r.psi_dot - s.psi_dot))
    assert cmd.psi_r == r.psi
    # First update at the reset state: u_d = (1/T)(eps - eps0 + k eps dt) = k eps dt / T.
    u_d_z = g.k_xi3 * sg.eps_z * 1e-3 / g.T_xi3
    assert sg.d_hat_z == pytest.approx(-u_d_z)
    thrust = NOM.m_kg * (NOM.g_mps2 - (g.k_xi3 * sg.eps_z + g.lambda_xi3 * (r.vz - s.vz) + u_d_z))
    assert pytest.approx(thrust) == cmd.F  # eq (40)
    if name in ("bounded_ude", "rate_bounded_ude"):
        assert abs(cmd.theta_r) < B12.theta_max_rad and abs(cmd.phi_r) < B12.phi_max_rad
        assert cmd.theta_r == pytest.approx(sg.u_b1 / g.K_x)  # eq (36)
        assert cmd.phi_r == pytest.approx(-sg.u_b2 / g.K_y)  # eq (37)
        assert 0.0 < sg.k_b1 <= 1.0 and 0.0 < sg.k_b2 <= 1.0
    else:
        assert (sg.u_b1, sg.u_b2, sg.k_b1, sg.k_b2) == (sg.u_xi1, sg.u_xi2, 1.0, 1.0)
        theta_r = sg.u_xi1 / g.K_x
        phi_r = -sg.u_xi2 / g.K_y
        if name == "saturated_ude":
            theta_r = max(-B12.theta_max_rad, min(B12.theta_max_rad, theta_r))
            phi_r = max(-B12.phi_max_rad, min(B12.phi_max_rad, phi_r))
        assert cmd.theta_r == pytest.approx(theta_r) and cmd.phi_r == pytest.approx(phi_r)
        # zero reference rate for the traditional designs (module docstring)
        assert sg.eps_phi == pytest.approx(g.lambda_eta1 * (cmd.phi_r - s.phi) - s.phi_dot)
        assert sg.eps_theta == pytest.approx(g.lambda_eta2 * (cmd.theta_r - s.theta) - s.theta_dot)


def test_reset_restarts_deterministically() -> None:
    c = make_controller(
        "bounded_ude", gains=PRESETS["calibrated"], bounds=B12, nominal=NOM, dt_s=1e-3
    )
    a = simulate(c, t_end=1.5, reference=lambda t: Reference(0.3 if t > 0.2 else 0.0, 0.0, -0.8))
    b = simulate(c, t_end=1.5, reference=lambda t: Reference(0.3 if t > 0.2 else 0.0, 0.0, -0.8))
    for key in ("x", "theta_r", "k_b1", "d_hat_x", "tau_theta"):
        assert (a[key] == b[key]).all()


# ------------------------------------------------------------------ the traditional spike
@pytest.mark.parametrize("preset", ["calibrated", "table1"])
@pytest.mark.parametrize("axis", ["x", "y"])
@pytest.mark.parametrize("K", [1.0, 2.0])
def test_traditional_spike_matches_findings_estimate(preset: str, axis: str, K: float) -> None:
    """A 1 m waypoint step from hover.  On the first sample e jumps by 1 m, e_dot = 0, so
    eps = lambda, and u_d = (1/T)(lambda + k lambda dt) (eq 29, right rectangle), giving
    exactly |u_xi| = (m/F) lambda (k + (1 + k dt)/T) (eq 35).  Findings sec 3 estimate:
    (m/F)(k + 1/T) lambda * step; the two must agree within 10%."""
    g = gains_with(preset, {"K_x": K, "K_y": K})
    dt, t_s, step = 1e-3, 0.3, 1.0
    lam, k, T = (
        (g.lambda_xi1, g.k_xi1, g.T_xi1) if axis == "x" else (g.lambda_xi2, g.k_xi2, g.T_xi2)
    )

    def ref(t: float) -> Reference:
        if t < t_s:
            return Reference(0.0, 0.0, -0.8)
        return Reference(step, 0.0, -0.8) if axis == "x" else Reference(0.0, step, -0.8)

    c = make_controller("ude", gains=g, bounds=B12, nominal=NOM, dt_s=dt)
    o = simulate(c, t_end=t_s + 0.01, dt=dt, reference=ref)
    i = round(t_s / dt)
    assert o["t"][i] == pytest.approx(t_s)
    before = o["theta_r" if axis == "x" else "phi_r"][i - 1]
    assert before == 0.0  # hovering on the previous waypoint: no horizontal error at all
    m_over_F = NOM.m_kg / o["F"][i]
    exact = m_over_F * lam * step * (k + (1.0 + k * dt) / T) / K
    estimate = m_over_F * (k + 1.0 / T) * lam * step / K
    # eq (36): u_x ~ sin(theta), a positive x error pitches nose down; eq (37) for y.
    spike = -o["theta_r"][i] if axis == "x" else o["phi_r"][i]
    assert spike == pytest.approx(exact, rel=1e-9)
    assert spike == pytest.approx(estimate, rel=0.10)
    if preset == "calibrated" and K == 1.0:
        assert spike > 2.0 * B12.theta_max_rad  # about 29 deg: the Fig. 5 violation


def test_saturated_and_bounded_on_the_same_step() -> None:
    g = PRESETS["calibrated"]

    def ref(t: float) -> Reference:
        return Reference(1.0 if t >= 0.3 else 0.0, 0.0, -0.8)

    i = 300
    sat = simulate(
        make_controller("saturated_ude", gains=g, bounds=B12, nominal=NOM, dt_s=1e-3),
        t_end=0.31,
        reference=ref,
    )
    assert sat["theta_r"][i] == -B12.theta_max_rad
    assert sat["u_xi1"][i] < -2.0 * B12.theta_max_rad  # the unclipped output is recorded
    bnd = simulate(
        make_controller("bounded_ude", gains=g, bounds=B12, nominal=NOM, dt_s=1e-3),
        t_end=0.5,
        reference=ref,
    )
    assert (abs(bnd["theta_r"]) < B12.theta_max_rad).all()
    assert bnd["theta_r"][i] < 0.0 and bnd["k_b1"][i] < 1.0
    assert bnd["theta_r"][i + 20] < -0.9 * B12.theta_max_rad  # pinned at the bound quickly


def test_attitude_ref_rate_option() -> None:
    """bounded: d(theta_r)/dt = u_b_dot / K_x (closed form, eq 38) enters eps_theta when asked;
    the default is 0, as the scenarios' ``reference_rate: zero``."""
    g = PRESETS["calibrated"]
    kw = {
        "name": "b",
        "position": "bounded",
        "gains": g,
        "bounds": B12,
        "nominal": NOM,
        "dt_s": 1e-3,
    }
    on = CascadeUDE(**kw, attitude_ref_rate=True)
    off = CascadeUDE(**kw)
    r = Reference(0.2, 0.0, -0.8)
    for c in (on, off):
        c.reset(0.0, HOVER, Reference(0.0, 0.0, -0.8))
    a, b = on.update(0.0, HOVER, r), off.update(0.0, HOVER, r)
    assert a.theta_r == b.theta_r
    assert b.signals.eps_theta == pytest.approx(g.lambda_eta2 * b.theta_r)
    assert a.signals.eps_theta != pytest.approx(b.signals.eps_theta)
    via_factory = make_controller("bounded_ude", gains=g, bounds=B12, nominal=NOM, dt_s=1e-3)
    via_factory.reset(0.0, HOVER, Reference(0.0, 0.0, -0.8))
    assert via_factory.update(0.0, HOVER, r) == b
    with pytest.raises(ValueError, match="position"):
        CascadeUDE(**{**kw, "position": "clipped"})


# ------------------------------------------------------------- fused == composed update
def _flight_states(n: int, seed: int) -> list[tuple[State, Reference]]:
    """States of a real closed-loop flight (waypoint steps), then random kicks around them."""
    ctrl = make_controller("ude", gains=PRESETS["calibrated"], bounds=B12, nominal=NOM, dt_s=1e-3)
    run = simulate(ctrl, t_end=n * 1e-3)
    fields = State._fields[:12]
    rows = [State(*(float(run[f][i]) for f in fields), 0.0, 0.0, 0.0) for i in range(n)]
    refs = [paper_waypoints(i * 1e-3) for i in range(n)]
    rng = np.random.default_rng(seed)
    kicked = [State(*(v + float(rng.normal(0.0, 0.3)) for v in s)) for s in rows[: n // 4]]
    far = [
        Reference(
            float(rng.uniform(-20, 20)),
            float(rng.uniform(-20, 20)),
            float(rng.uniform(-20, 0)),
            *rng.normal(0.0, 1.0, 9).tolist(),
        )
        for _ in kicked
    ]
    return list(zip(rows, refs, strict=True)) + list(zip(kicked, far, strict=True))


@pytest.mark.slow
@pytest.mark.parametrize(
    ("position", "ref_rate", "overrides"),
    [
        ("bounded", True, {}),
        ("bounded", False, {}),
        ("bounded", False, {"k_b_floor": 0.05}),
        ("bounded", True, {"c2_xi1": 2500.0, "c2_xi2": 1500.0}),  # sub-steps: dt c2 > 1
        ("ude", True, {}),
        ("saturated", True, {}),
    ],
)
@pytest.mark.parametrize("literal", [False, True])
def test_compiled_cascade_equals_cpython_bit_for_bit(
    position, ref_rate, overrides, literal
) -> None:
    """The one cascade_step, compiled by numba (the compiled loop's, the batch path's), returns
    exactly CascadeUDE's Command (the same function in CPython), the literal form too."""
    if jit.jit_unavailable() is not None:
        pytest.skip(jit.jit_unavailable())
    k = jit.kernels()
    gains = gains_with("calibrated", overrides)
    kw = {
        "name": "c",
        "position": position,
        "gains": gains,
        "bounds": B12,
        "nominal": NOM,
        "dt_s": 1e-3,
        "attitude_ref_rate": ref_rate,
        "literal_ude": literal,
    }
    py = CascadeUDE(**kw)
    samples = _flight_states(2000, seed=3)
    s0, r0 = samples[0]
    py.reset(0.0, s0, r0)
    C = k.cascade_reset(py.params, tuple(s0), tuple(r0))
    assert py.controller_state == C
    sigma = STATE_FIELDS.index("bx_sigma")
    latched = 0.0
    for i, (s, r) in enumerate(samples):
        a = py.update(i * 1e-3, s, r)
        C, b = k.cascade_step(py.params, C, tuple(s), tuple(r))
        assert _bits(a) == tuple(map(float.hex, b)), i
        latched = max(latched, abs(C[sigma]))
    if position == "bounded":
        assert latched > 3.0  # far references drive it into latch-up (or onto the floor)


def _bits(cmd: Command) -> tuple[str, ...]:
    """Every number of a Command, fields and signals, as exact hex."""
    return tuple(map(float.hex, (*cmd[:-1], *cmd.signals)))


def test_literal_ude_is_the_eq_28_filter() -> None:
    kw = {
        "name": "c",
        "position": "bounded",
        "gains": PRESETS["calibrated"],
        "bounds": B12,
        "nominal": NOM,
        "dt_s": 1e-3,
    }
    lit, ref = CascadeUDE(**kw, literal_ude=True), CascadeUDE(**kw)
    r = Reference(0.3, -0.2, -0.8)
    for c in (lit, ref):
        c.reset(0.0, HOVER, Reference(0.0, 0.0, -0.8))
        c.update(0.0, HOVER, r)
    a, b = lit.update(1e-3, HOVER, r), ref.update(1e-3, HOVER, r)
    assert a.tau_phi != b.tau_phi  # eq (28) differs from the integral form by a gain factor
    assert a.tau_phi == pytest.approx(b.tau_phi, rel=0.02)
