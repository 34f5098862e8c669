"""What the viewer is told: read back with rerun's own reader (rr.chunk.RrdReader).

References, bounds and 0/1 flags are drawn as steps (StepAfter, MinMax aggregation), the
states as lines; in a comparison each design's reference has its own colour; each paper
figure's legend sits where no curve is under it.
"""

from __future__ import annotations

import numpy as np
import pytest

from mambo_sim.recording import write_recording
from mambo_sim.recording.legend import (
    PAD_FRACTION,
    ROW_FRACTION,
    WIDTH_FRACTION,
    place_legend,
)
from mambo_sim.run.simulate import simulate
from tests.helpers import small_scenario

STEPPED = (
    "/attitude/roll",
    "/attitude/pitch",
    "/attitude/yaw_ref",
    "/position/x_ref",
    "/position/y_ref",
    "/position/z_ref",
    "/attitude/roll_bound",
    "/attitude/pitch_bound",
    "/bounded/u_max",
    "/rotors/saturated",
)
LINES = ("/position/x", "/position/y", "/position/z", "/attitude/yaw", "/rotors/speed")


def _stores(path):
    import rerun as rr

    reader = rr.chunk.RrdReader(path)
    rec = reader.stream(store=reader.recordings()[0]).collect()
    bp = reader.stream(store=reader.blueprints()[0]).collect()
    return rec, bp


def _static(store) -> dict[tuple[str, str], list]:
    out = {}
    for ch in store.stream():
        if not ch.is_static:
            continue
        rb = ch.to_record_batch()
        for name in rb.schema.names:
            if name.startswith("SeriesLines:"):
                out[(ch.entity_path, name)] = rb.column(name).to_pylist()[-1]
    return out


def _views(bp) -> dict[str, dict[str, list]]:
    """Blueprint views by display name: their components (legend corner, axis range, contents)."""
    by_id: dict[str, dict[str, list]] = {}
    for ch in bp.stream():
        parts = ch.entity_path.split("/")
        if len(parts) < 3 or parts[1] != "view":
            continue
        rb = ch.to_record_batch()
        d = by_id.setdefault(parts[2], {})
        for name in rb.schema.names:
            if ":" in name:
                d[name] = rb.column(name).to_pylist()[-1]
        if len(parts) > 3 and parts[3] == "ViewContents":
            d["contents"] = rb.column("ViewContents:query").to_pylist()[-1]
    return {
        d["ViewBlueprint:display_name"][0]: d
        for d in by_id.values()
        if "ViewBlueprint:display_name" in d
    }


@pytest.fixture(scope="module")
def runs():
    sc = small_scenario(duration=1.0, t_waypoint=0.4)
    return sc, [simulate(sc, controller=c) for c in ("bounded_ude", "ude")]


def test_references_and_bounds_are_steps_and_states_are_lines(tmp_path, runs):
    import rerun as rr

    sc, (run, _) = runs
    rec, _ = _stores(write_recording(tmp_path / "one.rrd", [run]))
    st = _static(rec)
    step = rr.components.InterpolationMode.StepAfter.value
    minmax = rr.components.AggregationPolicy.MinMax.value
    for e in STEPPED:
        assert st[(e, "SeriesLines:interpolation_mode")] == [step], e
        assert st[(e, "SeriesLines:aggregation_policy")] == [minmax], e
    for e in LINES:  # the viewer's defaults: linear, averaged
        assert (e, "SeriesLines:interpolation_mode") not in st, e
        assert (e, "SeriesLines:names") in st, e
    # the stored step of y_r: held at 0 until the waypoint's time, then the new value; the
    # last row before the change and the first after it, 1 ms apart: StepAfter draws it
    # exactly (a vertical edge at t_waypoint), the default averaged them into a ramp
    cols = {}
    for ch in rec.stream():
        if ch.entity_path == "/position/y_ref" and not ch.is_static:
            rb = ch.to_record_batch()
            t = rb.column("sim_time").cast("int64").to_numpy() * 1e-9
            v = np.concatenate(rb.column("Scalars:scalars").to_numpy(zero_copy_only=False))
            cols = dict(zip(np.round(t, 6), v, strict=True))
    y_new = sc.reference.waypoints[0].position_m[1]
    t_w = sc.reference.waypoints[0].t_s
    changes = [t for t, v in cols.items() if v == y_new]
    assert min(changes) == pytest.approx(t_w, abs=1e-9)
    assert cols[round(t_w - 0.001, 6)] == 0.0  # the row before the edge holds the old value


def test_compare_gives_each_design_its_own_reference_colour(tmp_path, runs):
    _, results = runs
    rec, _ = _stores(write_recording(tmp_path / "cmp.rrd", results))
    st = _static(rec)
    colors = {}
    for p in ("/bounded_ude", "/ude"):
        actual = st[(f"{p}/position/x", "SeriesLines:colors")][0]
        ref = st[(f"{p}/position/x_ref", "SeriesLines:colors")][0]
        roll = st[(f"{p}/attitude/roll", "SeriesLines:colors")]
        assert roll == [actual, ref]  # phi in the run's colour, phi_r in its reference colour
        assert ref != actual
        colors[p] = ref
        names = st[(f"{p}/position/x_ref", "SeriesLines:names")]
        assert names == [f"x_r {p.strip('/')}"]
    assert colors["/bounded_ude"] != colors["/ude"]


def test_no_curve_under_a_paper_figure_legend(tmp_path, runs):
    """The legend's box (entries x ROW_FRACTION high, WIDTH_FRACTION wide, in its corner of
    the blueprint's y range, or of the data's when none is set) holds no sample of any curve
    the view shows: the same check made by hand on the samples read back from the file."""
    _, results = runs
    rec, bp = _stores(write_recording(tmp_path / "cmp.rrd", results))
    data: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    for ch in rec.stream():
        if ch.is_static or "Scalars:scalars" not in ch.to_record_batch().schema.names:
            continue
        rb = ch.to_record_batch()
        t = rb.column("sim_time").cast("int64").to_numpy() * 1e-9
        v = np.stack(rb.column("Scalars:scalars").to_numpy(zero_copy_only=False))
        data.setdefault(ch.entity_path, []).extend((t, v[:, k]) for k in range(v.shape[1]))
    corners = ["LeftTop", "RightTop", "LeftBottom", "RightBottom"]  # Corner2D 1..4
    views = _views(bp)
    checked = 0
    end = max(r.summary.sim_time_s for r in results)
    for name, d in views.items():
        if (
            "(Fig. 5" not in name
            and "(Fig. 6a" not in name
            and "(Fig. 6b" not in name
            and "(Fig. 6c" not in name
        ):
            continue
        entities = [q.removeprefix("+ ") for q in d["contents"]]
        series = [s for e in entities for s in data.get(e, [])]
        assert series, name
        corner = corners[d["PlotLegend:corner"][0] - 1]
        v_all = np.concatenate([s[1] for s in series])
        lo, hi = d["ScalarAxis:range"][0] if "ScalarAxis:range" in d else (v_all.min(), v_all.max())
        h = ROW_FRACTION * len(series) + PAD_FRACTION
        for t, v in series:
            x = t / end
            y = (v - lo) / (hi - lo)
            in_x = x >= 1 - WIDTH_FRACTION if corner.startswith("Right") else x <= WIDTH_FRACTION
            in_y = y > 1 - h + 1e-9 if corner.endswith("Top") else y < h - 1e-9
            assert not np.any(in_x & in_y), (name, corner)
        checked += 1
    assert checked == 6
    # with two designs, Fig. 6a's legend has four entries: x and x_r of each
    assert len(views["x, x_r (Fig. 6a) m, NED"]["contents"]) == 4


def test_legend_place_closed_forms():
    t = np.linspace(0.0, 10.0, 101)
    # a line at 1 across the top, a curve at 0 then 0.4: the box below 0.4 on the right is
    # free (h = 0.19 of the span), the top corners are not
    p = place_legend([(t, np.where(t < 5, 0.0, 0.4)), (t, np.ones_like(t))], 2, 10.0)
    assert p.corner == "RightBottom" and p.y_range is None
    p = place_legend([(t, np.where(t < 5, 1.0, 0.0))], 1, 10.0)  # high left, low right
    assert p.corner == "RightTop" and p.y_range is None
    p = place_legend([(t, np.where(t < 5, 0.0, 1.0))], 1, 10.0)  # low left, high right
    assert p.corner == "LeftTop" and p.y_range is None
    # a flat line across the whole width: room is made above it, by 1 / (1 - h) of the span
    h = ROW_FRACTION * 2 + PAD_FRACTION
    p = place_legend([(t, np.zeros_like(t)), (t, np.ones_like(t))], 2, 10.0)
    assert p.corner == "RightTop"
    assert p.y_range == pytest.approx((-PAD_FRACTION, 1 / (1 - h) + PAD_FRACTION))
