"""A controller defined here, flown by the testbed: the generic Command and its signals."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest

from mambo_sim import (
    Command,
    ControllerContext,
    ControllerError,
    Reference,
    State,
    controller_context,
    parse_scenario,
    recording,
    simulate,
)
from tests.helpers import small_scenario

ROOT = Path(__file__).resolve().parent.parent
PLUGIN = "tests.test_plugins:HoverPD"  # this file, as the CLI imports it from the checkout
G_PLANT = 9.81  # models/mambo.xml; the nominal model the controller is given says 10


class HoverPD:
    """Attitude PD to level, altitude PD to the reference: hovers where it starts.

    Built by the testbed as ``HoverPD(context=..., **params)``: mass, inertia and g come
    from ``context.nominal``.  No attitude references (``phi_r`` ... None); two signals.
    """

    signals: ClassVar[dict[str, str]] = {"e_z": "m", "tilt": "rad"}

    def __init__(
        self,
        *,
        context: ControllerContext,
        k_att: float = 400.0,
        d_att: float = 40.0,
        k_z: float = 25.0,
        d_z: float = 10.0,
    ) -> None:
        if k_z <= 0.0:
            raise ValueError(f"k_z: expected > 0, got {k_z}")
        self.context = context
        self.k_att, self.d_att, self.k_z, self.d_z = k_att, d_att, k_z, d_z
        self.calls = 0

    def reset(self, t: float, state: State, reference: Reference) -> None:
        self.calls = 0

    def update(self, t: float, state: State, reference: Reference) -> Command:
        self.calls += 1
        nom = self.context.nominal
        e_z = reference.z - state.z  # NED: positive when too high
        # z'' = g - (F/m) cos(phi) cos(theta) (eq 10): F to make z'' = k e_z + d e_z_dot
        acc = self.k_z * e_z + self.d_z * (reference.vz - state.vz)
        F = nom.m_kg * (nom.g_mps2 - acc) / (math.cos(state.phi) * math.cos(state.theta))
        k, d = self.k_att, self.d_att
        tau_phi = nom.I_x_kgm2 * (-k * state.phi - d * state.phi_dot)
        tau_theta = nom.I_y_kgm2 * (-k * state.theta - d * state.theta_dot)
        tau_psi = nom.I_z_kgm2 * (
            -k * math.remainder(state.psi - reference.psi, 2 * math.pi) - d * state.psi_dot
        )
        tilt = math.acos(min(1.0, math.cos(state.phi) * math.cos(state.theta)))
        return Command(F, tau_phi, tau_theta, tau_psi, signals=(e_z, tilt))


class NotAController:
    """A class without update(): the loader must refuse it."""


HOVER_YAML = """\
name: hover
duration_s: 2.0
frame: paper
control_rate_hz: 200
initial: {position_m: [0, 0, -0.8]}
"""


@pytest.fixture(scope="module")
def hover():
    sc = parse_scenario(HOVER_YAML)
    ctrl = HoverPD(context=controller_context(sc))
    res = simulate(sc, controller=ctrl)
    return ctrl, res


def test_a_controller_object_flies_and_hovers(hover):
    ctrl, res = hover
    s = res.summary
    assert res.controller == f"{__name__}:HoverPD"  # no name attribute: module:Class
    assert not s.crashed and s.steps == 2000
    assert ctrl.calls == 400  # 200 Hz over 2 s
    assert ctrl.context.dt_s == 0.005 and ctrl.context.nominal.g_mps2 == 10.0
    # A PD on altitude with the nominal g = 10 against the plant's 9.81 settles where
    # k_z e_z = g_nominal - g_plant (eq 10 at rest): e_z = 0.19 / 25 = 7.6 mm above.
    offset = (10.0 - G_PLANT) / ctrl.k_z
    z = res.trace.state.z
    assert z[-1] == pytest.approx(-0.8 - offset, abs=2e-5)
    assert s.final_position_error_m == pytest.approx(offset, abs=2e-5)
    assert s.max_abs_roll_deg < 1e-6 and s.max_abs_pitch_deg < 1e-6


def test_the_testbed_builds_it_from_a_class_a_type_string_or_the_yaml():
    """The same controller from its class, its type string and the scenario file: one run."""
    sc = parse_scenario(HOVER_YAML)
    a = simulate(sc, controller=HoverPD, params={"k_z": 30.0})
    b = simulate(sc, controller=f"{__name__}:HoverPD", params={"k_z": 30.0})
    c = simulate(
        parse_scenario(
            HOVER_YAML + f"controller: {{type: '{__name__}:HoverPD', params: {{k_z: 30.0}}}}\n"
        )
    )
    assert a.controller == b.controller == c.controller == f"{__name__}:HoverPD"
    for r in (b, c):
        assert np.array_equal(r.trace.state.z, a.trace.state.z)
    assert a.summary.final_position_error_m == pytest.approx((10.0 - G_PLANT) / 30.0, abs=2e-5)


def test_the_context_is_the_nominal_model():
    sc = parse_scenario(
        HOVER_YAML + "controller: {nominal: {mass_kg: 0.08}, bounds: {roll_deg: 8}}\n"
    )
    ctx = controller_context(sc)
    assert ctx.dt_s == 0.005  # physics 1 ms, control 200 Hz
    assert ctx.nominal.m_kg == 0.08 and ctx.nominal.g_mps2 == 10.0
    assert ctx.bounds.phi_max_rad == pytest.approx(math.radians(8))
    assert ctx.arm_length_m == pytest.approx(0.0624)  # models/mambo.xml
    assert 0.0 <= ctx.thrust_min_N < ctx.thrust_max_N
    assert 4 * ctx.thrust_max_N > 0.073 * G_PLANT  # it can hover


def test_references_not_given_read_not_given(hover):
    _, res = hover
    s = res.summary
    c = res.trace.command
    assert c.phi_r is None and c.theta_r is None and c.psi_r is None
    assert s.max_abs_roll_ref_deg is None and s.max_abs_pitch_ref_deg is None
    assert all(v is None for v in s.leg_max_abs_roll_ref_deg)
    assert s.min_k_b is None  # no k_b signals
    js = json.loads(json.dumps(s.to_json()))
    assert js["max_abs_roll_ref_deg"] is None and js["max_abs_pitch_ref_deg"] is None
    assert js["min_k_b"] is None
    # the actual angles are still measured
    assert isinstance(s.max_abs_roll_deg, float)


def test_declared_signals_are_in_the_trace(hover):
    _, res = hover
    sig = res.trace.command.signals
    assert list(sig) == ["e_z", "tilt"] and sig.units == {"e_z": "m", "tilt": "rad"}
    tr = res.trace
    # e_z recomputed from the trace: the reference minus the state at each control step
    # (held for the 5 physics steps of a control period)
    k = np.arange(0, len(tr.t), 5)
    np.testing.assert_array_equal(sig.e_z[k], tr.reference.z[k] - tr.state.z[k])
    assert np.array_equal(sig["tilt"], sig.tilt)


def test_declared_signals_are_in_the_recording(hover, tmp_path):
    _, res = hover
    path = recording.write_recording(tmp_path / "pd.rrd", [res])
    ins = recording.inspect_recording(path)
    t = res.trace.t
    for name, unit in (("e_z", "m"), ("tilt", "rad")):
        key = f"/controller/{name}[{name}]"
        assert ins.units[key] == unit
        np.testing.assert_array_equal(ins.resample(key, t), res.trace.command.signals[name])
    assert "/attitude/roll[phi_r]" not in ins.series  # no reference: the actual angle alone
    assert "/attitude/roll[phi]" in ins.series
    assert not any(e.startswith("/bounded") for e in ins.entities)  # no UDE panels
    views = ins.blueprint_views
    assert not any("phase portrait" in v or v.startswith("UDE ") for v in views)
    assert "Controller signals [m]" in views and "Controller signals [rad]" in views
    assert ins.summary["max_abs_roll_ref_deg"] is None


def test_ude_signals_bring_the_ude_panels(tmp_path):
    res = simulate(small_scenario(duration=0.3))
    ins = recording.inspect_recording(recording.write_recording(tmp_path / "u.rrd", [res]))
    assert len(res.trace.command.signals) == 18
    views = ins.blueprint_views
    assert any("phase portrait" in v for v in views)
    assert any(v.startswith("UDE attitude") for v in views)
    assert "/bounded/u_max" in ins.entities


class _Bad:
    signals: ClassVar[dict[str, str]] = {"a": "-"}

    def __init__(self, out) -> None:
        self.out = out
        self.name = "bad"

    def update(self, t, state, reference):
        return self.out


@pytest.mark.parametrize(
    "out",
    [
        (1.0, 0.0, 0.0),  # not a Command
        Command(0.7, 0.0, 0.0, 0.0),  # declares one signal, gives none
        Command(0.7, 0.0, 0.0, 0.0, signals=("x",)),  # not a float
    ],
)
def test_a_bad_command_is_one_clear_error(out):
    with pytest.raises(ControllerError, match=r"must return a Command.*1 signals \(a\)"):
        simulate(small_scenario(duration=0.05, t_waypoint=0.01), controller=_Bad(out))


# ------------------------------------------------------------------- the CLI, module:Class
def mambo(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    """The installed ``mambo-sim`` script (not ``python -m``: the current folder is then not
    on sys.path by itself, as for a user's plug-in file)."""
    exe = Path(sys.executable).with_name("mambo-sim")
    return subprocess.run([str(exe), *args], cwd=cwd, capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def scenario_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("sc") / "hover.yaml"
    path.write_text(
        HOVER_YAML.replace("duration_s: 2.0", "duration_s: 1.0")
        + (
            "expect:\n"
            f"  '{PLUGIN}': {{max_abs_roll_deg: {{below: 0.001}}, crashed: {{equals: false}}}}\n"
            "  bounded_ude: {crashed: {equals: false}}\n"
        )
    )
    return path


@pytest.mark.slow
@pytest.mark.subprocess
def test_cli_run_and_compare_with_a_plugin(scenario_file, tmp_path):
    run = mambo(
        "run",
        str(scenario_file),
        "--controller",
        PLUGIN,
        "-o",
        str(tmp_path / "a.rrd"),
        "--summary-json",
        str(tmp_path / "a.json"),
    )
    assert run.returncode == 0, run.stderr
    assert "not given" in run.stdout  # no attitude reference: the bound metrics say so
    js = json.loads((tmp_path / "a.json").read_text())
    assert js["controller"] == PLUGIN and js["max_abs_roll_ref_deg"] is None
    ins = recording.inspect_recording(tmp_path / "a.rrd")
    assert ins.units["/controller/e_z[e_z]"] == "m" and len(ins.series["/controller/tilt[tilt]"])
    cmp = mambo(
        "compare",
        str(scenario_file),
        "--controllers",
        f"bounded_ude,{PLUGIN}",
        "-o",
        str(tmp_path / "c.rrd"),
    )
    assert cmp.returncode == 0, cmp.stderr
    assert "not given" in cmp.stdout and PLUGIN in cmp.stdout
    ins = recording.inspect_recording(tmp_path / "c.rrd")
    prefixes = {r["controller"]: r["prefix"] for r in ins.runs}
    p = prefixes[PLUGIN]
    assert f"{p}/controller/e_z[e_z]" in ins.series
    assert f"{prefixes['bounded_ude']}/controller/k_b1[k_b1]" in ins.series
    assert f"{p}/controller/k_b1[k_b1]" not in ins.series
    # the expectations name the plug-in by its type string
    chk = mambo("check", str(scenario_file))
    assert chk.returncode == 0, chk.stdout + chk.stderr
    assert f"PASS {scenario_file} {PLUGIN}: max_abs_roll_deg below 0.001" in chk.stdout


@pytest.mark.slow
@pytest.mark.subprocess
@pytest.mark.parametrize(
    ("args", "where", "words"),
    [
        (["--controller", "tests.no_such_module:X"], "--controller", "cannot import"),
        (["--controller", "tests.test_plugins:NotAController"], "--controller", "not a controller"),
        (["--controller", "tests.test_plugins:NoSuchClass"], "--controller", "has no"),
        (["--controller", "bounded-ude"], "--controller", "did you mean 'bounded_ude'"),
        (
            [
                "--set",
                "controller.type=tests.test_plugins:HoverPD",
                "--set",
                "controller.params={bogus: 1}",
            ],
            "controller.params",
            "bogus",
        ),
        (
            [
                "--set",
                "controller.type=tests.test_plugins:HoverPD",
                "--set",
                "controller.params={k_z: -1}",
            ],
            "controller.type",
            "k_z: expected > 0",
        ),
    ],
)
def test_cli_plugin_errors_exit_2_with_one_line(scenario_file, tmp_path, args, where, words):
    r = mambo("run", str(scenario_file), *args, "--no-record")
    assert r.returncode == 2, r.stdout + r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert where in lines[0] and words in lines[0], lines[0]


@pytest.mark.slow
@pytest.mark.subprocess
def test_sweep_rebuilds_a_plugin_in_its_workers(scenario_file, tmp_path):
    """Workers import the plug-in by its type string; --executor batch says it cannot."""
    args = [
        "sweep",
        str(scenario_file),
        "--set",
        f"controller.type={PLUGIN}",
        "--grid",
        "controller.params.k_z=40,60",
        "--workers",
        "2",
        "--executor",
        "batch",
    ]
    r = mambo(*args, "-o", str(tmp_path / "batch"))
    assert r.returncode == 0, r.stdout + r.stderr
    assert "has no vectorised port" in r.stderr and "process executor" in r.stderr
    p = mambo(*args[:-2], "--executor", "process", "-o", str(tmp_path / "proc"))
    assert p.returncode == 0, p.stderr
    csv = (tmp_path / "batch" / "runs.csv").read_text()
    assert csv == (tmp_path / "proc" / "runs.csv").read_text()
    rows = csv.splitlines()
    assert len(rows) == 3
    head = rows[0].split(",")
    err = head.index("final_position_error_m")
    for row, k_z in zip(rows[1:], (40.0, 60.0), strict=True):  # the closed form of each
        assert float(row.split(",")[err]) == pytest.approx((10.0 - G_PLANT) / k_z, abs=2e-4)
