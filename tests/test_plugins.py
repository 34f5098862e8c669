"""A controller defined here, flown by the testbed: the generic Command and its signals."""

from __future__ import annotations

import json
import math
from typing import ClassVar

import numpy as np
import pytest

from controllers.base import Command, Reference, State
from mambo_sim import recording
from mambo_sim.errors import ControllerError
from mambo_sim.run.simulate import simulate
from mambo_sim.scenario.spec import parse_scenario
from tests.small_scenario import small_scenario

M_KG, G_MPS2 = 0.073, 9.81  # the plant's mass and gravity (models/mambo.xml)
I_X, I_Y, I_Z = 5.829e-5, 7.169e-5, 1.0e-4


class HoverPD:
    """Attitude PD to level, altitude PD to the reference: hovers where it starts.

    No attitude references (``phi_r`` ... None); two signals of its own.
    """

    signals: ClassVar[dict[str, str]] = {"e_z": "m", "tilt": "rad"}

    def __init__(self, *, k_att: float = 400.0, d_att: float = 40.0, k_z: float = 25.0,
                 d_z: float = 10.0) -> None:  # fmt: skip
        self.k_att, self.d_att, self.k_z, self.d_z = k_att, d_att, k_z, d_z
        self.calls = 0

    def reset(self, t: float, state: State, reference: Reference) -> None:
        self.calls = 0

    def update(self, t: float, state: State, reference: Reference) -> Command:
        self.calls += 1
        e_z = reference.z - state.z  # NED: positive when too high
        # z'' = g - (F/m) cos(phi) cos(theta) (eq 10): F to make z'' = k e_z + d e_z_dot
        acc = self.k_z * e_z + self.d_z * (reference.vz - state.vz)
        F = M_KG * (G_MPS2 - acc) / (math.cos(state.phi) * math.cos(state.theta))
        k, d = self.k_att, self.d_att
        tau_phi = I_X * (-k * state.phi - d * state.phi_dot)
        tau_theta = I_Y * (-k * state.theta - d * state.theta_dot)
        tau_psi = I_Z * (-k * math.remainder(state.psi - reference.psi, 2 * math.pi)
                         - d * state.psi_dot)  # fmt: skip
        tilt = math.acos(min(1.0, math.cos(state.phi) * math.cos(state.theta)))
        return Command(F, tau_phi, tau_theta, tau_psi, signals=(e_z, tilt))


HOVER_YAML = """\
name: hover
duration_s: 2.0
frame: paper
control_rate_hz: 200
initial: {position_m: [0, 0, -0.8]}
"""


@pytest.fixture(scope="module")
def hover():
    ctrl = HoverPD()
    res = simulate(parse_scenario(HOVER_YAML), controller=ctrl)
    return ctrl, res


def test_a_controller_object_flies_and_hovers(hover):
    ctrl, res = hover
    s = res.summary
    assert res.controller == f"{__name__}:HoverPD"  # no name attribute: module:Class
    assert not s.crashed and s.steps == 2000
    assert ctrl.calls == 400  # 200 Hz over 2 s
    # altitude PD against the plant's own g: it holds the start within a millimetre
    z = res.trace.state.z
    assert np.max(np.abs(z + 0.8)) < 1e-3
    assert s.final_position_error_m < 1e-3
    assert s.max_abs_roll_deg < 1e-6 and s.max_abs_pitch_deg < 1e-6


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

    def update(self, t, state, reference):
        return self.out


@pytest.mark.parametrize("out", [
    (1.0, 0.0, 0.0),  # not a Command
    Command(0.7, 0.0, 0.0, 0.0),  # declares one signal, gives none
    Command(0.7, 0.0, 0.0, 0.0, signals=("x",)),  # not a float
])  # fmt: skip
def test_a_bad_command_is_one_clear_error(out):
    with pytest.raises(ControllerError, match=r"must return a Command.*1 signals \(a\)"):
        simulate(small_scenario(duration=0.05, t_waypoint=0.01), controller=_Bad(out))
