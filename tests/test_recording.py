"""Recordings: what goes into the .rrd comes back out, for whole, partial and compared runs."""

from __future__ import annotations

import json
import math
from datetime import datetime, timedelta, timezone
from pathlib import Path

import numpy as np
import pytest

from mambo_sim import recording
from mambo_sim.errors import RecordingError
from mambo_sim.plant.frames import quat_wxyz_to_xyzw
from mambo_sim.recording import writer
from mambo_sim.run.simulate import simulate
from mambo_sim.scenario.spec import parse_scenario

SHORT = """
name: short
duration_s: {duration}
frame: paper
initial: {{position_m: [0, 0, {z}], velocity_mps: [0, 0, {vz}]}}
reference:
  waypoints: {waypoints}
disturbances:
  - {{kind: force, vector: [0.01, 0.005, 0], shape: gust, start_s: 0.8, duration_s: 0.5}}
  - {{kind: accel_eta, vector: [1, 0, 0], shape: step, start_s: 1.5}}
"""


def scenario(duration=2.0, z=-0.8, vz=0.0, waypoints="[{t_s: 0.3, position_m: [-0.1, 0.3, -0.8]}]"):
    return parse_scenario(SHORT.format(duration=duration, z=z, vz=vz, waypoints=waypoints))


# rerun only warns about bad input by default: here every warning is an error, and rerun
# raises on bad input (strict mode).
pytestmark = pytest.mark.filterwarnings("error")


@pytest.fixture(scope="module", autouse=True)
def strict_rerun():
    import rerun as rr

    previous = rr.strict_mode()
    rr.set_strict_mode(True)
    yield
    rr.set_strict_mode(previous)


@pytest.fixture(scope="module")
def run():
    return simulate(scenario())


@pytest.fixture(scope="module")
def written(run, tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "run.rrd"
    recording.write_recording(path, [run])
    return path, recording.inspect_recording(path)


def same_json(a, b) -> bool:
    """Equal as JSON documents (NaN equals NaN, as in the files)."""
    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def expected_series(result, p: str = "") -> dict[str, np.ndarray]:
    """Every scalar series of a run, computed here from the Result (not from the writer)."""
    tr = result.trace
    s, ref, c, d = tr.state, tr.reference, tr.command, tr.disturbance
    deg = np.degrees
    out = {
        "/attitude/roll[phi]": deg(s.phi),
        "/attitude/roll[phi_r]": deg(c.phi_r),
        "/attitude/pitch[theta]": deg(s.theta),
        "/attitude/pitch[theta_r]": deg(c.theta_r),
        "/attitude/yaw[psi]": deg(s.psi),
        "/attitude/yaw_ref[psi_r]": deg(c.psi_r),
        "/position/x[x]": s.x,
        "/position/x_ref[x_r]": ref.x,
        "/position/y[y]": s.y,
        "/position/y_ref[y_r]": ref.y,
        "/position/z[z]": s.z,
        "/position/z_ref[z_r]": ref.z,
        "/wrench/thrust[F]": c.F,
        "/wrench/torque[tau_phi]": c.tau_phi,
        "/wrench/torque[tau_theta]": c.tau_theta,
        "/wrench/torque[tau_psi]": c.tau_psi,
    }
    for name in c.signals:  # every declared signal (the UDE's 18), one entity each
        out[f"/controller/{name}[{name}]"] = c.signals[name]
    for ch in ("phi", "theta", "psi"):
        out[f"/disturbance/attitude[d_{ch}]"] = getattr(d, ch)
    for ch in "xyz":
        out[f"/disturbance/position[d_{ch}]"] = getattr(d, ch)
    for k in range(4):
        out[f"/rotors/speed[w{k + 1}]"] = tr.rotor_speed_radps[:, k]
        out[f"/rotors/saturated[sat{k + 1}]"] = tr.saturated[:, k].astype(float)
    return {p + k: np.asarray(v, dtype=float) for k, v in out.items()}


def check_series(ins, result, p: str = "") -> None:
    t = result.trace.t
    for key, want in expected_series(result, p).items():
        assert key in ins.series, key
        got_t = ins.times[key]
        assert len(got_t) == len(ins.series[key]) <= len(t)
        if len(t) == 0:
            assert len(got_t) == 0
            continue
        assert got_t[0] == pytest.approx(t[0], abs=1e-9), key
        assert got_t[-1] == pytest.approx(t[-1], abs=1e-9), key
        # dropped rows are inside constant runs: interpolation restores every step exactly
        np.testing.assert_array_equal(ins.resample(key, t), want, err_msg=key)


@pytest.mark.slow
def test_every_series_comes_back_exactly(run, written):
    _, ins = written
    assert len(run.trace.t) == 2000
    check_series(ins, run)
    # the disturbance was really injected, and the piecewise-constant series were thinned
    assert np.max(np.abs(ins.series["/disturbance/position[d_x]"])) > 0.1
    assert np.max(np.abs(ins.series["/disturbance/attitude[d_phi]"])) == pytest.approx(1.0)
    assert len(ins.series["/position/x_ref[x_r]"]) < 10
    assert len(ins.series["/attitude/roll[phi]"]) > 1000


@pytest.mark.slow
def test_bounds_and_u_max_span_the_run(run, written):
    _, ins = written
    b = run.scenario.controller.bounds.roll_deg
    assert list(ins.series["/attitude/roll_bound[+phi_max]"]) == [b, b]
    assert list(ins.series["/attitude/pitch_bound[-theta_max]"]) == [-b, -b]
    assert list(ins.times["/attitude/roll_bound[+phi_max]"]) == [0.0, run.summary.sim_time_s]
    g = run.scenario.controller.gains_values()
    assert ins.series["/bounded/u_max[+u_max1]"][0] == pytest.approx(math.radians(b) * g.K_x)


@pytest.mark.slow
def test_vehicle_pose_rotors_and_force_arrow(run, written):
    _, ins = written
    tr = run.trace
    dt = run.scenario.physics.timestep_s
    tcol = ins.columns[("/world/vehicle", "Transform3D:translation")]
    rows = np.rint(tcol.t / dt).astype(int)
    assert rows[0] == 0 and rows[-1] == len(tr.t) - 1  # decimated, but the last row is drawn
    assert np.all(np.diff(rows) <= round(1 / (writer.VIEW_RATE_HZ * dt)))
    trans = tcol.numpy().reshape(-1, 3)
    quat = ins.columns[("/world/vehicle", "Transform3D:quaternion")].numpy().reshape(-1, 4)
    np.testing.assert_allclose(trans, tr.qpos[rows, :3], rtol=1e-6, atol=1e-7)  # float32
    np.testing.assert_allclose(quat, quat_wxyz_to_xyzw(tr.qpos[rows, 3:]), atol=1e-7)
    arrows = ins.columns[("/world/disturbance_force", "Arrows3D:vectors")].numpy()
    np.testing.assert_allclose(
        arrows.reshape(-1, 3),
        tr.wrench_world[rows, :3] * writer.FORCE_ARROW_M_PER_N,
        rtol=1e-6,
        atol=1e-7,
    )
    colors = ins.columns[("/world/vehicle/rotors", "Cylinders3D:colors")].numpy()
    assert colors.shape == (len(rows), 4)
    path = np.array(ins.static[("/world/path", "LineStrips3D:strips")][0])
    np.testing.assert_allclose(path, tr.qpos[:, :3], rtol=1e-6, atol=1e-7)
    for e in ("/world/floor", "/world/vehicle/body", "/world/vehicle/arms", "/world/waypoints"):
        assert e in ins.entities


@pytest.mark.slow
def test_summary_blueprint_and_events(run, written):
    _, ins = written
    assert same_json(ins.summary, run.summary.to_json())
    assert ins.has_blueprint
    for view in (
        "Roll phi, phi_r (Fig. 5a) deg",
        "Pitch theta, theta_r (Fig. 5b) deg",
        "Yaw psi, psi_r (Fig. 5c) deg",
        "x, x_r (Fig. 6a) m, NED",
        "3D path (Fig. 6d), z-up world",
        "(u_b/u_max, k_b) phase portrait (Fig. 3)",
    ):
        assert view in ins.blueprint_views
    doc = ins.static[("/summary", "TextDocument:text")][0]
    assert '"controller": "bounded_ude"' in doc
    events = ins.columns[("/events", "TextLog:text")].rows()
    assert events[0][0].endswith("start") and events[-1][0].startswith("end")
    assert ins.time_span() == pytest.approx((0.0, run.summary.sim_time_s))
    text = ins.format()
    assert "/attitude/roll[phi]" in text and "summary of bounded_ude" in text
    assert f"steps: {run.summary.steps}" in text


@pytest.mark.slow
def test_compare_overlays_each_controller(tmp_path):
    sc = scenario(duration=0.6)
    results = [simulate(sc, controller=c) for c in ("bounded_ude", "ude")]
    path = recording.write_recording(tmp_path / "cmp.rrd", results)
    ins = recording.inspect_recording(path)
    assert [r["controller"] for r in ins.runs] == ["bounded_ude", "ude"]
    assert same_json(ins.summary, [r.summary.to_json() for r in results])
    for r in results:
        check_series(ins, r, f"/{r.controller}")
        assert f"/{r.controller}/world/vehicle" in ins.entities
    assert "/attitude/roll_bound" in ins.entities and "/world/floor" in ins.entities
    assert "/attitude/roll" not in ins.entities


@pytest.mark.slow
@pytest.mark.parametrize("case", ["n0", "n1", "crash", "interrupted"])
def test_partial_runs(case, tmp_path, monkeypatch):
    if case == "n0":  # starts on the floor: crashes before the first step
        result = simulate(scenario(duration=0.5, z=0.0, waypoints="[]"))
    elif case == "n1":
        result = simulate(scenario(duration=0.001, waypoints="[]"))
    elif case == "crash":  # falling fast from 10 cm
        result = simulate(scenario(duration=1.0, z=-0.1, vz=3.0, waypoints="[]"))
    else:
        calls = []

        def progress(i, n):
            calls.append(i)
            if len(calls) == 3:
                raise KeyboardInterrupt

        result = simulate(scenario(duration=2.0), progress=progress)
    n = len(result.trace.t)
    path = recording.write_recording(tmp_path / f"{case}.rrd", [result])
    ins = recording.inspect_recording(path)
    assert same_json(ins.summary, result.summary.to_json())
    check_series(ins, result)
    if case == "n0":
        assert n == 0 and result.summary.crashed
    if case == "n1":
        assert n == 1
    span = ins.time_span()
    assert span == pytest.approx((0.0, result.summary.sim_time_s))
    texts = [row[0] for row in ins.columns[("/events", "TextLog:text")].rows()]
    if result.summary.crashed:
        assert any(t.startswith("CRASH at") for t in texts)
        crash = ins.columns[("/world/crash", "Points3D:positions")]
        assert crash.t[0] == pytest.approx(result.summary.crash_time_s)
    if case == "interrupted":
        assert result.summary.interrupted and 0 < n < 2000
        assert any(t.startswith("INTERRUPTED") for t in texts)


def test_default_path(tmp_path):
    now = datetime(2026, 12, 14, 22, 30, 0, tzinfo=timezone.utc)
    p = recording.default_path("three waypoint", "bounded_ude", now=now, root=tmp_path)
    assert p == tmp_path / "three_waypoint-bounded_ude-20261214T223000Z.rrd"
    p.write_bytes(b"")
    p2 = recording.default_path("three waypoint", "bounded_ude", now=now, root=tmp_path)
    assert p2 != p and p2.suffix == ".rrd" and not p2.exists()
    local = now.astimezone(timezone(timedelta(hours=2)))
    assert (
        recording.default_path("s", "c", now=local, root=tmp_path).name
        == "s-c-20261214T223000Z.rrd"
    )


def test_check_writable(tmp_path):
    recording.check_writable(tmp_path / "new" / "deeper" / "x.rrd", overwrite=False)
    existing = tmp_path / "x.rrd"
    existing.write_bytes(b"old")
    with pytest.raises(RecordingError, match=r"x\.rrd exists; pass --overwrite"):
        recording.check_writable(existing, overwrite=False)
    recording.check_writable(existing, overwrite=True)
    with pytest.raises(RecordingError, match=r"\.rrd"):
        recording.check_writable(tmp_path / "x.txt", overwrite=True)
    blocker = tmp_path / "file"
    blocker.write_bytes(b"")
    with pytest.raises(RecordingError, match="not a folder"):
        recording.check_writable(blocker / "x.rrd", overwrite=False)


@pytest.mark.slow
def test_overwrite_is_refused_and_atomic(run, tmp_path, monkeypatch):
    path = tmp_path / "r.rrd"
    path.write_bytes(b"precious")
    with pytest.raises(RecordingError, match="pass --overwrite"):
        recording.write_recording(path, [run])
    assert path.read_bytes() == b"precious"

    def broken(*args, **kwargs):
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(writer, "_write_vehicle", broken)
    with pytest.raises(RuntimeError):
        recording.write_recording(path, [run], overwrite=True)
    assert path.read_bytes() == b"precious"  # a failed write leaves the old file alone
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.rrd"]  # and no temporary file
    monkeypatch.undo()
    recording.write_recording(path, [run], overwrite=True)
    assert same_json(recording.inspect_recording(path).summary, run.summary.to_json())


def test_unreadable_files(tmp_path):
    with pytest.raises(RecordingError, match="no such file"):
        recording.inspect_recording(tmp_path / "missing.rrd")
    bad = tmp_path / "bad.rrd"
    bad.write_text("not a recording\n")
    with pytest.raises(RecordingError, match=r"not a readable \.rrd"):
        recording.inspect_recording(bad)
    with pytest.raises(RecordingError, match="directory"):
        recording.inspect_recording(tmp_path)


def test_kept_rows_restore_every_row():
    rng = np.random.default_rng(1)
    v = np.repeat(rng.integers(0, 3, size=(40, 2)).astype(float), rng.integers(1, 5, 40), axis=0)
    v[5, 1] = np.nan
    t = np.arange(len(v)) * 0.001
    idx = writer.kept_rows(v)
    assert idx[0] == 0 and idx[-1] == len(v) - 1 and len(idx) < len(v)
    for j in range(2):
        ok = ~np.isnan(v[:, j])
        back = np.interp(t, t[idx], v[idx, j])
        np.testing.assert_array_equal(
            back[ok & (np.abs(t - t[5]) > 0.0015)], v[ok & (np.abs(t - t[5]) > 0.0015), j]
        )


@pytest.mark.slow
def test_docs_list_every_entity_and_series(written):
    """docs/recordings.md names every entity and every series this file holds."""
    _, ins = written
    text = (Path(__file__).resolve().parent.parent / "docs" / "recordings.md").read_text()
    for entity in ins.entities:
        if entity != "/":
            assert f"`{entity}`" in text, entity
    for key in ins.series:
        name = key[key.index("[") + 1 : -1]
        assert f"`{name}`" in text or name[-1].isdigit(), key
