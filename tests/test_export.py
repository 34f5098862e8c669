"""Export: a recording's series as CSV / Parquet / NPZ tables, and Trace.to_arrow()."""

from __future__ import annotations

import json
import math

import numpy as np
import pyarrow.csv as pcsv
import pyarrow.parquet as pq
import pytest

from mambo_sim.errors import RecordingError
from mambo_sim.recording import tables, write_recording
from mambo_sim.run.simulate import simulate
from tests.helpers import mambo, small_scenario

DIST = """
disturbances:
  - {kind: force, vector: [0.01, 0.005, 0], shape: gust, start_s: 0.3, duration_s: 0.3}
"""


@pytest.fixture(scope="module")
def runs():
    sc = small_scenario(DIST, duration=0.8)
    return [simulate(sc, controller=c) for c in ("bounded_ude", "ude")]


def _expected(r) -> dict[str, tuple[str, np.ndarray]]:
    """Columns computed here from the Trace and the scenario, not by the exporter."""
    tr, s, c = r.trace, r.trace.state, r.trace.command
    deg = 180.0 / math.pi
    b = r.scenario.controller.bounds
    n = len(tr.t)
    return {
        "attitude/roll/phi": ("deg", s.phi * deg),
        "attitude/roll/phi_r": ("deg", c.phi_r * deg),
        "attitude/pitch/theta": ("deg", s.theta * deg),
        "position/x/x": ("m", s.x),
        "position/z_ref/z_r": ("m", tr.reference.z),
        "rotors/speed/w3": ("rad/s", tr.rotor_speed_radps[:, 2]),
        "rotors/saturated/sat1": ("0/1", tr.saturated[:, 0].astype(float)),
        "disturbance/position/d_x": ("m/s^2", tr.disturbance.x),
        "controller/k_b1/k_b1": ("-", c.signals.k_b1),
        "controller/d_hat_x/d_hat_x": ("m/s^2", c.signals.d_hat_x),
        "wrench/thrust/F": ("N", c.F),
        "attitude/roll_bound/+phi_max": ("deg", np.full(n, b.roll_deg)),
        "attitude/pitch_bound/-theta_max": ("deg", np.full(n, -b.pitch_deg)),
    }


def test_trace_to_arrow_has_named_columns_with_units(runs):
    r = runs[0]
    t = r.trace.to_arrow()
    assert t.column_names[0] == "sim_time" and t.num_rows == len(r.trace.t)
    u = tables.units(t)
    assert u["sim_time"] == "s"
    np.testing.assert_array_equal(t.column("sim_time").to_numpy(), r.trace.t)
    for name, (unit, values) in _expected(r).items():
        if "_bound/" in name:
            assert name not in u  # the bounds belong to the scenario, not the trace
            continue
        assert u[name] == unit, name
        np.testing.assert_array_equal(t.column(name).to_numpy(), values, err_msg=name)
    assert len(set(t.column_names)) == t.num_columns


@pytest.mark.slow
@pytest.mark.subprocess
def test_export_of_one_run_in_every_format(runs, tmp_path):
    r = runs[0]
    rrd = write_recording(tmp_path / "one.rrd", [r])
    exp = _expected(r)
    t_ns = np.rint(r.trace.t * 1e9) * 1e-9
    for suffix in (".csv", ".parquet", ".npz"):
        res = mambo("export", str(rrd), "-o", f"trace{suffix}", cwd=tmp_path)
        assert res.returncode == 0, res.stderr
        out = tmp_path / f"trace{suffix}"
        if suffix == ".csv":
            tb = pcsv.read_csv(out)
            cols = {
                n.rsplit(" [", 1)[0]: (n.rsplit(" [", 1)[1][:-1], tb.column(n).to_numpy())
                for n in tb.column_names
            }
        elif suffix == ".parquet":
            tb = pq.read_table(out)
            u = tables.units(tb)
            cols = {n: (u[n], tb.column(n).to_numpy()) for n in tb.column_names}
        else:
            z = np.load(out, allow_pickle=False)
            u = json.loads(str(z["units"]))
            cols = {k: (u[k], z[k]) for k in z.files if k != "units"}
        assert cols["sim_time"][0] == "s"
        np.testing.assert_array_equal(cols["sim_time"][1], t_ns)
        for name, (unit, values) in exp.items():
            assert cols[name][0] == unit, (suffix, name)
            np.testing.assert_array_equal(cols[name][1], values, err_msg=f"{suffix} {name}")
        assert set(cols) >= set(r.trace.to_arrow().column_names)


def test_export_of_a_comparison_gives_one_table_per_run(runs, tmp_path):
    rrd = write_recording(tmp_path / "cmp.rrd", runs)
    found = tables.recording_tables(rrd)
    assert list(found) == ["bounded_ude", "ude"]
    for r, (name, tb) in zip(runs, found.items(), strict=True):
        assert tb.schema.metadata[b"controller"].decode() == name == r.controller
        own = r.trace.to_arrow()
        for col in own.column_names:  # every series of the run, that run's values
            np.testing.assert_array_equal(
                tb.column(col).to_numpy(),
                own.column(col).to_numpy()
                if col != "sim_time"
                else np.rint(r.trace.t * 1e9) * 1e-9,
                err_msg=col,
            )
    written = tables.write_tables(found, tmp_path / "cmp.csv")
    assert [p.name for p in written] == ["cmp-bounded_ude.csv", "cmp-ude.csv"]
    z_path = tables.write_tables(found, tmp_path / "cmp.npz")[0]
    z = np.load(z_path)
    np.testing.assert_array_equal(
        z["ude/attitude/roll/phi"], runs[1].trace.state.phi * (180 / np.pi)
    )


@pytest.mark.slow
@pytest.mark.subprocess
def test_export_never_overwrites_and_names_bad_output(runs, tmp_path):
    rrd = write_recording(tmp_path / "one.rrd", [runs[0]])
    (tmp_path / "trace.csv").write_text("mine\n")
    r = mambo("export", str(rrd), "-o", "trace.csv", cwd=tmp_path)
    assert r.returncode == 2 and "exists; pass --overwrite" in r.stderr
    assert (tmp_path / "trace.csv").read_text() == "mine\n"
    r = mambo("export", str(rrd), "-o", "trace.xlsx", cwd=tmp_path)
    assert r.returncode == 2 and "trace.xlsx" in r.stderr and ".parquet" in r.stderr
    r = mambo("export", "missing.rrd", "-o", "t.csv", cwd=tmp_path)
    assert r.returncode == 2 and "missing.rrd: no such file" in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["one.rrd", "trace.csv"]


def test_to_pandas_needs_pandas_only_when_called(runs):
    try:
        import pandas  # noqa: F401
    except ImportError:
        with pytest.raises(RecordingError, match="needs pandas"):
            runs[0].trace.to_pandas()
    else:
        trace = runs[0].trace
        df = trace.to_pandas()
        table = trace.to_arrow()
        assert list(df.columns) == table.column_names and len(df) == len(trace.t)
        for name in table.column_names:  # every column, value for value
            np.testing.assert_array_equal(df[name].to_numpy(), table[name].to_numpy())
        np.testing.assert_array_equal(df["position/x/x"].to_numpy(), trace.state.x)
