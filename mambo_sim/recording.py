"""Rerun recordings (.rrd) of runs: write one from ``Result``s, read one back, inspect it.

One run puts its entities at the root (``/world/...``, ``/attitude/...``); a comparison
puts each run under ``/<controller>/...`` and keeps what they share (floor, waypoints,
bounds, unit ellipse) at the root, so the same views overlay every controller.  Every time
series goes in with one ``send_columns`` per entity (row-by-row logging costs 100-400 us a
step); the 3D drawing of the vehicle is decimated to ``VIEW_RATE_HZ``.  The file is written
next to the target under a temporary name and renamed, so an existing recording is never
half overwritten.  docs/recordings.md lists every entity, its unit and frame.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import tempfile
import uuid
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from mambo_sim.errors import RecordingError
from mambo_sim.frames import quat_wxyz_to_xyzw, vec_paper_to_mujoco

APP_ID = "mambo-sim"
FORMAT = "mambo-sim recording 1"
TIMELINE = "sim_time"
PROPERTY = "mambo_sim"  # recording property /__properties/mambo_sim: format, runs, series
VIEW_RATE_HZ = 100.0  # rate of the 3D vehicle pose, rotor colours, force arrow, phase point
FORCE_ARROW_M_PER_N = 10.0  # drawn length of the disturbance force arrow
FLOOR_MARGIN_M = 0.5

# The vehicle as drawn (body FLU, m), after models/mambo.xml: hull box, arms, four rotors
# (1 front, 2 right, 3 back, 4 left).
HULL_HALF_SIZE = (0.035, 0.03, 0.012)
ARM_M = 0.0624
ROTOR_Z_M = 0.015876
ROTOR_RADIUS_M = 0.033
ROTOR_CENTERS = ((ARM_M, 0.0, ROTOR_Z_M), (0.0, -ARM_M, ROTOR_Z_M), (-ARM_M, 0.0, ROTOR_Z_M),
                 (0.0, ARM_M, ROTOR_Z_M))  # fmt: skip

_RUN_COLORS = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (148, 103, 189), (140, 86, 75),
               (227, 119, 194))  # fmt: skip
_REF_COLOR = (110, 110, 110)
_BOUND_COLOR = (214, 39, 40)
_ROTOR_OK = (60, 60, 60, 200)
_ROTOR_SAT = (230, 30, 30, 255)
_CHANNEL_COLORS = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (148, 103, 189))


# --- paths -----------------------------------------------------------------------------------


def default_path(
    scenario_name: str, controller: str, *, now: datetime | None = None, root: Path = Path("runs")
) -> Path:
    """``root/<scenario>-<controller>-<UTC timestamp>.rrd``, made unique if it exists."""
    now = now or datetime.now(timezone.utc)
    if now.tzinfo is not None:
        now = now.astimezone(timezone.utc)
    stamp = now.strftime("%Y%m%dT%H%M%SZ")
    stem = f"{_safe(scenario_name)}-{_safe(controller)}-{stamp}"
    path = Path(root) / f"{stem}.rrd"
    k = 2
    while path.exists():
        path = Path(root) / f"{stem}-{k}.rrd"
        k += 1
    return path


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.+-]+", "_", name).strip("._") or "run"


def check_writable(path: Path, *, overwrite: bool) -> None:
    """Raise ``RecordingError`` unless a recording can be written to ``path``."""
    path = Path(path)
    if path.suffix != ".rrd":
        raise RecordingError(f"{path}: a recording file name must end in .rrd")
    if path.is_dir():
        raise RecordingError(f"{path}: is a directory")
    if path.exists() and not overwrite:
        raise RecordingError(f"{path} exists; pass --overwrite to replace it")
    parent = path.parent
    while not parent.exists() and parent != parent.parent:  # nearest existing ancestor
        parent = parent.parent
    if not parent.is_dir():
        raise RecordingError(f"{path}: cannot create its folder ({parent} is not a folder)")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise RecordingError(f"{path}: cannot write into {parent} (permission denied)")
    # os.access says yes to root everywhere; only creating a file proves it (before a run,
    # not after it).
    try:
        fd, probe = tempfile.mkstemp(prefix=".mambo-sim-probe-", dir=parent)
    except OSError as exc:
        raise RecordingError(f"{path}: cannot write into {parent} ({exc.strerror})") from None
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(probe)


# --- writing ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Group:
    """One scalar entity: k named series over the run's rows (or over ``t`` if given)."""

    entity: str
    unit: str
    keys: tuple[str, ...]  # series names, e.g. ("phi", "phi_r")
    values: np.ndarray  # (rows, k)
    colors: tuple[tuple[int, ...], ...]
    t: np.ndarray | None = None  # own time stamps (bounds: start and end only)
    tag: str = ""  # " <controller>" in a comparison: appended to the legend names

    @property
    def names(self) -> list[str]:
        return [k + self.tag for k in self.keys]


def write_recording(path: Path, results: Sequence[Any], *, overwrite: bool = False) -> Path:
    """Write ``results`` (one run, or several runs of one scenario) to ``path``; return it."""
    import rerun as rr

    path = Path(path)
    results = list(results)
    if not results:
        raise RecordingError(f"{path}: nothing to record (no runs)")
    check_writable(path, overwrite=overwrite)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RecordingError(f"{path}: cannot create its folder ({exc.strerror})") from None
    compare = len(results) > 1
    prefixes = [f"/{_safe(r.controller)}" if compare else "" for r in results]
    if len(set(prefixes)) != len(prefixes):
        prefixes = [f"{p}_{i + 1}" for i, p in enumerate(prefixes)]
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")
    rec = rr.RecordingStream(APP_ID, recording_id=str(uuid.uuid4()))
    try:
        try:
            rec.save(tmp, default_blueprint=_blueprint(results, prefixes))
        except RuntimeError as exc:  # rerun's file sink could not create the file
            raise RecordingError(f"{path}: cannot write ({exc})") from None
        layout = _write_all(rec, results, prefixes)
        runs = [
            {"controller": r.controller, "scenario": r.summary.scenario, "prefix": p,
             "summary": r.summary.to_json()}
            for r, p in zip(results, prefixes, strict=True)
        ]  # fmt: skip
        rec.send_property(PROPERTY, rr.AnyValues(
            format=FORMAT,
            runs=json.dumps(runs),
            series=json.dumps(layout),
        ))  # fmt: skip
        names = ", ".join(r.controller for r in results)
        rec.send_recording_name(f"{results[0].summary.scenario}: {names}")
        rec.flush()
        rec.disconnect()
        _commit(tmp, path, overwrite=overwrite)
    except BaseException:
        with contextlib.suppress(Exception):
            rec.disconnect()
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    return path


def _commit(tmp: Path, path: Path, *, overwrite: bool) -> None:
    """Move the finished temporary file onto ``path`` in one step."""
    try:
        if overwrite:
            os.replace(tmp, path)
            return
        try:
            os.link(tmp, path)  # fails if path exists: no clobbering a file made meanwhile
        except FileExistsError:
            raise RecordingError(f"{path} exists; pass --overwrite to replace it") from None
        except OSError:  # no hard links here (some file systems)
            if path.exists():
                raise RecordingError(f"{path} exists; pass --overwrite to replace it") from None
            os.replace(tmp, path)
            return
        tmp.unlink()
    except RecordingError:
        raise
    except OSError as exc:
        raise RecordingError(f"{path}: cannot write ({exc.strerror})") from None


def _write_all(rec, results, prefixes) -> dict[str, dict[str, Any]]:
    import rerun as rr

    first = results[0]
    scenario = first.scenario
    rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    _write_scene(rec, results)
    layout: dict[str, dict[str, Any]] = {}
    end = max(float(r.summary.sim_time_s) for r in results)
    roll_b = float(scenario.controller.bounds.roll_deg)
    pitch_b = float(scenario.controller.bounds.pitch_deg)
    shared = [
        _Group("/attitude/roll_bound", "deg", ("+phi_max", "-phi_max"),
               np.array([[roll_b, -roll_b], [roll_b, -roll_b]]), (_BOUND_COLOR,) * 2,
               t=np.array([0.0, end])),
        _Group("/attitude/pitch_bound", "deg", ("+theta_max", "-theta_max"),
               np.array([[pitch_b, -pitch_b], [pitch_b, -pitch_b]]), (_BOUND_COLOR,) * 2,
               t=np.array([0.0, end])),
    ]  # fmt: skip
    for g in shared:
        _send_group(rec, g, g.t, layout)
    _write_ellipse(rec)
    for i, (r, p) in enumerate(zip(results, prefixes, strict=True)):
        color = _RUN_COLORS[i % len(_RUN_COLORS)]
        tag = f" {r.controller}" if len(results) > 1 else ""
        t = np.asarray(r.trace.t, dtype=float)
        full_time = _time(t)  # one time column for every series that keeps all its rows
        for g in _scalar_groups(r, p, color, tag):
            _send_group(rec, g, t, layout, full_time)
        u1, u2 = _u_max(r)
        lim = np.array([[u1, -u1, u2, -u2]] * 2)
        _send_group(rec, _Group(f"{p}/bounded/u_max", "-", ("+u_max1", "-u_max1", "+u_max2",
                                "-u_max2"), lim, (_BOUND_COLOR,) * 4, tag=tag),
                    np.array([0.0, float(r.summary.sim_time_s)]), layout)  # fmt: skip
        _write_vehicle(rec, r, p, color)
        _write_phase(rec, r, p, color)
        _write_events(rec, r, p)
        write_camera(rec, r, p)
    return layout


def _time(t):
    """``sim_time`` column of times in s, rounded to whole ns (rerun would truncate)."""
    import rerun as rr

    ns = np.rint(np.asarray(t, dtype=float) * 1e9).astype(np.int64)
    return rr.TimeColumn(TIMELINE, duration=ns.astype("timedelta64[ns]"))


def kept_rows(values: np.ndarray) -> np.ndarray:
    """Rows to store so that linear interpolation between them gives every row exactly.

    A row is left out only when it equals both neighbours in every series of the entity
    (inside a constant run); NaN never equals anything, so it is always kept.
    """
    n = len(values)
    if n <= 2:
        return np.arange(n)
    change = values[1:, 0] != values[:-1, 0]
    for j in range(1, values.shape[1]):  # faster than np.any(..., axis=1)
        change |= values[1:, j] != values[:-1, j]
    keep = np.zeros(n, dtype=bool)
    keep[0] = keep[-1] = True
    keep[:-1] |= change
    keep[1:] |= change
    return np.flatnonzero(keep)


def _send_group(rec, g: _Group, t: np.ndarray, layout: dict, full_time=None) -> None:
    """Send one entity's series; ``full_time`` is ``_time(t)``, reused when every row is kept."""
    import rerun as rr

    k = g.values.shape[1]
    rec.log(g.entity, rr.SeriesLines(names=list(g.names), colors=list(g.colors),
                                     widths=[1.5] * k), static=True)  # fmt: skip
    layout[g.entity] = {"names": list(g.keys), "unit": g.unit}
    if len(g.values) == 0:
        return
    idx = kept_rows(g.values)
    every_row = len(idx) == len(g.values) == len(t)
    values = g.values if every_row else g.values[idx]
    t = t if every_row else t[idx]
    # n rows of k instances; the offsets given directly (rr.Scalars.columns + partition
    # computes them from float lengths: ~0.5 ms a series)
    flat = rr.components.ScalarBatch(np.ascontiguousarray(values, dtype=np.float64).ravel())
    offsets = np.arange(0, len(idx) * k + 1, k, dtype=np.int32)
    cols = [rr.ComponentColumn(rr.Scalars.descriptor_scalars(), flat, offsets=offsets)]
    index = full_time if full_time is not None and every_row else _time(t)
    rec.send_columns(g.entity, indexes=[index], columns=cols)


_DEG = 180.0 / math.pi
_UDE_GROUPS = (("attitude", ("phi", "theta", "psi"), "rad/s^2"),
               ("position", ("x", "y", "z"), "m/s^2"))  # fmt: skip


def _scalar_groups(r, p: str, color, tag: str) -> list[_Group]:
    """Every time series of one run, one entity per plot (see docs/recordings.md)."""
    tr = r.trace
    n = len(tr.t)
    s, ref, c, d = tr.state, tr.reference, tr.command, tr.disturbance
    ref_color = _REF_COLOR if tag else (255, 127, 14)
    # one run: a colour per channel; a comparison: shades of the run's colour, so that the
    # overlaid controllers stay apart
    chan = _shades(color, 4) if tag else _CHANNEL_COLORS
    dim = tuple(tuple(int(0.55 * v) for v in col) for col in chan)

    def g(entity, unit, keys, arrays, colors, scale=1.0):
        values = np.empty((n, len(keys)))
        for i, a in enumerate(arrays):
            values[:, i] = a
        if scale != 1.0:
            values *= scale
        return _Group(p + entity, unit, tuple(keys), values, tuple(colors), tag=tag)

    w = np.asarray(tr.rotor_speed_radps, dtype=float).reshape(n, 4)
    sat = np.asarray(tr.saturated, dtype=float).reshape(n, 4)
    groups = [
        g("/attitude/roll", "deg", ("phi", "phi_r"), (s.phi, c.phi_r), (color, ref_color), _DEG),
        g("/attitude/pitch", "deg", ("theta", "theta_r"), (s.theta, c.theta_r),
          (color, ref_color), _DEG),
        g("/attitude/yaw", "deg", ("psi",), (s.psi,), (color,), _DEG),
        g("/attitude/yaw_ref", "deg", ("psi_r",), (c.psi_r,), (ref_color,), _DEG),
        g("/position/x", "m", ("x",), (s.x,), (color,)),
        g("/position/x_ref", "m", ("x_r",), (ref.x,), (ref_color,)),
        g("/position/y", "m", ("y",), (s.y,), (color,)),
        g("/position/y_ref", "m", ("y_r",), (ref.y,), (ref_color,)),
        g("/position/z", "m", ("z",), (s.z,), (color,)),
        g("/position/z_ref", "m", ("z_r",), (ref.z,), (ref_color,)),
        g("/bounded/u", "-", ("u_b1", "u_xi1", "u_b2", "u_xi2"),
          (c.u_b1, c.u_xi1, c.u_b2, c.u_xi2), chan),
        g("/bounded/k_b", "-", ("k_b1", "k_b2"), (c.k_b1, c.k_b2), chan[:2]),
    ]  # fmt: skip
    for loop, chans, unit in _UDE_GROUPS:
        groups.append(g(f"/ude/{loop}/estimate", unit, tuple(f"d_hat_{ch}" for ch in chans),
                        tuple(getattr(c, f"d_hat_{ch}") for ch in chans), chan[:3]))
        groups.append(g(f"/ude/{loop}/injected", unit, tuple(f"d_{ch}" for ch in chans),
                        tuple(getattr(d, ch) for ch in chans), dim[:3]))
    groups += [
        g("/rotors/speed", "rad/s", ("w1", "w2", "w3", "w4"), w.T, chan),
        g("/rotors/saturated", "0/1", ("sat1", "sat2", "sat3", "sat4"), sat.T, chan),
        g("/wrench/thrust", "N", ("F",), (c.F,), (color,)),
        g("/wrench/torque", "N m", ("tau_phi", "tau_theta", "tau_psi"),
          (c.tau_phi, c.tau_theta, c.tau_psi), chan[:3]),
    ]  # fmt: skip
    return groups


def _shades(color, k: int) -> tuple[tuple[int, ...], ...]:
    """``k`` shades of ``color``, from itself towards white."""
    return tuple(tuple(int(v + (255 - v) * 0.6 * i / max(k - 1, 1)) for v in color)
                 for i in range(k))  # fmt: skip


def _view_rows(n: int, dt: float) -> np.ndarray:
    """Row indices drawn in 3D: every 1/VIEW_RATE_HZ, always with the last row."""
    if n == 0:
        return np.zeros(0, dtype=int)
    stride = max(1, round(1.0 / (VIEW_RATE_HZ * dt))) if dt > 0 else 1
    idx = np.arange(0, n, stride)
    if idx[-1] != n - 1:
        idx = np.append(idx, n - 1)
    return idx


def _dt(r) -> float:
    return float(r.scenario.physics.timestep_s)


def _waypoints_world(scenario) -> np.ndarray:
    """Start and waypoints in MuJoCo's z-up world (scenario files use either frame)."""
    from mambo_sim.references import to_paper_vec

    pts = [scenario.initial.position_m] + [w.position_m for w in scenario.reference.waypoints]
    paper = [to_paper_vec(scenario.frame, tuple(v)) for v in pts]
    return np.array([vec_paper_to_mujoco(*v) for v in paper], dtype=float).reshape(-1, 3)


def _write_scene(rec, results) -> None:
    import rerun as rr

    scenario = results[0].scenario
    pts = _waypoints_world(scenario)
    every = [pts] + [np.asarray(r.trace.qpos, dtype=float)[:, :3] for r in results]
    allp = np.concatenate([e for e in every if len(e)])
    finite = allp[np.all(np.isfinite(allp), axis=1)]
    lo = np.minimum(finite.min(axis=0), 0.0) - FLOOR_MARGIN_M
    hi = np.maximum(finite.max(axis=0), 0.0) + FLOOR_MARGIN_M
    lo, hi = np.maximum(lo, -50.0), np.minimum(hi, 50.0)
    rec.log("/world/floor", rr.Boxes3D(
        centers=[[(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, -0.001]],
        half_sizes=[[(hi[0] - lo[0]) / 2, (hi[1] - lo[1]) / 2, 0.001]],
        colors=[(200, 200, 200, 255)], fill_mode="solid",
    ), static=True)  # fmt: skip
    labels = ["start"] + [f"#{i + 1} t={w.t_s:g} s" for i, w in
                          enumerate(scenario.reference.waypoints)]  # fmt: skip
    rec.log("/world/waypoints", rr.Points3D(pts, radii=0.015, colors=[(20, 20, 20)],
                                            labels=labels), static=True)  # fmt: skip
    rec.log("/world/reference_path", rr.LineStrips3D([pts], radii=0.002, colors=[_REF_COLOR]),
            static=True)  # fmt: skip


def _write_vehicle(rec, r, p: str, color) -> None:
    import rerun as rr

    tr = r.trace
    qpos = np.asarray(tr.qpos, dtype=float).reshape(-1, 7)
    n = len(qpos)
    v = f"{p}/world/vehicle"
    hull = tuple(min(255, int(0.6 * c + 100)) for c in color)
    rec.log(f"{v}/body", rr.Boxes3D(half_sizes=[HULL_HALF_SIZE], colors=[hull],
                                   fill_mode="solid"), static=True)  # fmt: skip
    rec.log(f"{v}/nose", rr.Points3D([[HULL_HALF_SIZE[0], 0.0, 0.0]], radii=0.008,
                                    colors=[(250, 250, 250)]), static=True)  # fmt: skip
    arms = [[[-ARM_M, 0, 0], [ARM_M, 0, 0]], [[0, -ARM_M, 0], [0, ARM_M, 0]]]
    rec.log(f"{v}/arms", rr.LineStrips3D(arms, radii=0.003, colors=[(40, 40, 40)]), static=True)
    rec.log(f"{v}/rotors", rr.Cylinders3D(
        lengths=[0.0016] * 4, radii=[ROTOR_RADIUS_M] * 4, centers=ROTOR_CENTERS,
        labels=["1", "2", "3", "4"], fill_mode="solid",
    ), static=True)  # fmt: skip
    path = qpos[:, :3]
    path = path[np.all(np.isfinite(path), axis=1)]
    if len(path) >= 2:
        rec.log(f"{p}/world/path", rr.LineStrips3D([path], radii=0.003, colors=[color]),
                static=True)  # fmt: skip
    if n == 0:
        return
    idx = _view_rows(n, _dt(r))
    t = np.asarray(tr.t, dtype=float)[idx]
    time = [_time(t)]
    q = qpos[idx]
    rec.send_columns(v, indexes=time, columns=rr.Transform3D.columns(
        translation=q[:, :3], quaternion=quat_wxyz_to_xyzw(q[:, 3:7])))  # fmt: skip
    sat = np.asarray(tr.saturated, dtype=bool).reshape(-1, 4)[idx]
    colors = np.where(sat[..., None], np.array(_ROTOR_SAT, dtype=np.uint8),
                      np.array(_ROTOR_OK, dtype=np.uint8)).reshape(-1, 4)  # fmt: skip
    rec.send_columns(f"{v}/rotors", indexes=time,
                     columns=rr.Cylinders3D.columns(colors=colors).partition(np.full(len(idx), 4)))
    force = np.asarray(tr.wrench_world, dtype=float).reshape(-1, 6)[idx, :3]
    rec.send_columns(f"{p}/world/disturbance_force", indexes=time, columns=rr.Arrows3D.columns(
        origins=q[:, :3], vectors=force * FORCE_ARROW_M_PER_N))  # fmt: skip
    rec.log(f"{p}/world/disturbance_force", rr.Arrows3D.from_fields(
        colors=[(148, 0, 211)], radii=[0.004]), static=True)  # fmt: skip


def _u_max(r) -> tuple[float, float]:
    gains = r.scenario.controller.gains_values()
    b = r.scenario.controller.bounds
    return math.radians(b.pitch_deg) * gains.K_x, math.radians(b.roll_deg) * gains.K_y


def _write_ellipse(rec) -> None:
    import rerun as rr

    a = np.linspace(0.0, 2.0 * math.pi, 181)
    rec.log("/bounded/phase/ellipse", rr.LineStrips2D([np.column_stack([np.cos(a), -np.sin(a)])],
            radii=0.004, colors=[_BOUND_COLOR], labels=["(u_b/u_max)^2 + k_b^2 = 1"]),
            static=True)  # fmt: skip
    rec.log("/bounded/phase/axes", rr.LineStrips2D(
        [[[-1.3, 0.0], [1.3, 0.0]], [[0.0, 0.2], [0.0, -1.3]]], radii=0.002,
        colors=[(120, 120, 120)], labels=["u_b/u_max", "k_b (up)"],
    ), static=True)  # fmt: skip


def _write_phase(rec, r, p: str, color) -> None:
    """Fig. 3: (u_b/u_max, k_b) of both loops; drawn with y = -k_b (rerun's 2D y points down)."""
    import rerun as rr

    c = r.trace.command
    n = len(r.trace.t)
    if n == 0:
        return
    u1, u2 = _u_max(r)
    x1, x2 = np.asarray(c.u_b1) / u1, np.asarray(c.u_b2) / u2
    y1, y2 = -np.asarray(c.k_b1, dtype=float), -np.asarray(c.k_b2, dtype=float)
    loops = [np.column_stack([x1, y1]), np.column_stack([x2, y2])]
    loops = [pts[np.all(np.isfinite(pts), axis=1)] for pts in loops]
    rec.log(f"{p}/bounded/phase/trajectory", rr.LineStrips2D(
        loops, radii=0.003, colors=[color, tuple(int(0.55 * v) for v in color)],
        labels=["x loop (j=1)", "y loop (j=2)"],
    ), static=True)  # fmt: skip
    idx = _view_rows(n, _dt(r))
    pts = np.stack([np.column_stack([x1[idx], y1[idx]]), np.column_stack([x2[idx], y2[idx]])],
                   axis=1).reshape(-1, 2)  # fmt: skip
    rec.log(f"{p}/bounded/phase/current", rr.Points2D.from_fields(
        radii=[0.02], colors=[color, tuple(int(0.55 * v) for v in color)],
        labels=["j=1", "j=2"]), static=True)  # fmt: skip
    rec.send_columns(f"{p}/bounded/phase/current",
                     indexes=[_time(np.asarray(r.trace.t)[idx])],
                     columns=rr.Points2D.columns(positions=pts).partition(np.full(len(idx), 2)))


def _write_events(rec, r, p: str) -> None:
    """Summary document, and text events: start, crash (plus a 3D marker), interruption, end."""
    import rerun as rr

    s = r.summary
    rec.log(f"{p}/summary", rr.TextDocument(_summary_markdown(r), media_type="text/markdown"),
            static=True)  # fmt: skip
    events = [(0.0, "INFO", f"{s.scenario} with {s.controller}: start")]
    if s.crashed:
        tc = float(s.crash_time_s or 0.0)
        events.append((tc, "ERROR", f"CRASH at t = {tc:.3f} s: {s.crash_reason}"))
        qpos = np.asarray(r.trace.qpos, dtype=float).reshape(-1, 7)
        where = qpos[-1, :3] if len(qpos) else _waypoints_world(r.scenario)[0]
        rec.send_columns(f"{p}/world/crash",
                         indexes=[_time([tc])],
                         columns=rr.Points3D.columns(positions=[where], radii=[0.03],
                                                     colors=[_BOUND_COLOR],
                                                     labels=[f"crash: {s.crash_reason}"]))
    end = float(s.sim_time_s)
    if s.interrupted:
        events.append((end, "WARN", f"INTERRUPTED after {end:.3f} s of simulated time"))
    events.append((end, "INFO", f"end: {end:.3f} s simulated, {s.steps} steps"))
    events.sort(key=lambda e: e[0])
    times = [_time([e[0] for e in events])]
    rec.send_columns(f"{p}/events", indexes=times,
                     columns=rr.TextLog.columns(text=[e[2] for e in events],
                                                level=[e[1] for e in events]))  # fmt: skip


def _summary_markdown(r) -> str:
    s = r.summary
    status = "crashed" if s.crashed else ("interrupted" if s.interrupted else "completed")
    lines = [
        f"# {s.scenario} with {s.controller}",
        "",
        f"{status}: {s.sim_time_s:.3f} s simulated, {s.steps} steps, wall time "
        f"{s.wall_time_s:.2f} s",
        "",
        f"max |phi_r| {s.max_abs_roll_ref_deg:.2f} deg, max |theta_r| "
        f"{s.max_abs_pitch_ref_deg:.2f} deg (bounds {s.roll_bound_deg:g} / "
        f"{s.pitch_bound_deg:g} deg)",
        "",
        "```json",
        json.dumps(s.to_json(), indent=2),
        "```",
    ]
    if s.crashed:
        lines.insert(3, f"**CRASH at t = {s.crash_time_s:.3f} s: {s.crash_reason}**\n")
    return "\n".join(lines)


# --- blueprint -------------------------------------------------------------------------------


def _blueprint(results, prefixes):
    import rerun.blueprint as rrb

    def ts(name, *entities, shared=()):
        contents = [f"{p}{e}" for p in prefixes for e in entities] + list(shared)
        return rrb.TimeSeriesView(name=name, origin="/", contents=contents)

    fig5 = rrb.Vertical(
        ts("Roll phi, phi_r (Fig. 5a) deg", "/attitude/roll", shared=["/attitude/roll_bound"]),
        ts("Pitch theta, theta_r (Fig. 5b) deg", "/attitude/pitch",
           shared=["/attitude/pitch_bound"]),
        ts("Yaw psi, psi_r (Fig. 5c) deg", "/attitude/yaw", "/attitude/yaw_ref"),
        name="Fig. 5",
    )  # fmt: skip
    fig6 = rrb.Vertical(
        ts("x, x_r (Fig. 6a) m, NED", "/position/x", "/position/x_ref"),
        ts("y, y_r (Fig. 6b) m, NED", "/position/y", "/position/y_ref"),
        ts("z, z_r (Fig. 6c) m, NED: down", "/position/z", "/position/z_ref"),
        name="Fig. 6a-c",
    )
    world = rrb.Spatial3DView(name="3D path (Fig. 6d), z-up world", origin="/",
                              contents=["/world/**"] + [f"{p}/world/**" for p in prefixes if p],
                              line_grid=rrb.LineGrid3D(visible=True, spacing=0.1))  # fmt: skip
    paper = rrb.Horizontal(fig5, fig6, world, column_shares=[1, 1, 1.2], name="Paper figures")
    phase = rrb.Spatial2DView(
        name="(u_b/u_max, k_b) phase portrait (Fig. 3)", origin="/",
        contents=["/bounded/phase/**"] + [f"{p}/bounded/phase/**" for p in prefixes if p],
        visual_bounds=rrb.VisualBounds2D(x_range=[-1.4, 1.4], y_range=[-1.3, 0.3]),
    )
    bounded = rrb.Horizontal(
        rrb.Vertical(ts("u_b (eq 38), u_xi (eq 35), +-u_max", "/bounded/u", "/bounded/u_max"),
                     ts("k_b (eq 39)", "/bounded/k_b")),
        phase, name="Bounded design",
    )  # fmt: skip
    ude = rrb.Vertical(*[ts(f"UDE {loop} channels {', '.join(ch)}: D-hat (bright) and injected "
                            f"d (dark) {u}", f"/ude/{loop}/estimate", f"/ude/{loop}/injected")
                         for loop, ch, u in _UDE_GROUPS], name="UDE estimates")  # fmt: skip
    rotors = rrb.Grid(
        ts("Rotor speeds rad/s", "/rotors/speed"), ts("Rotor saturated (0/1)", "/rotors/saturated"),
        ts("Thrust F N", "/wrench/thrust"), ts("Torques N m (FRD body)", "/wrench/torque"),
        grid_columns=2, name="Rotors and wrench",
    )  # fmt: skip
    text = rrb.Horizontal(
        rrb.TextDocumentView(name="Summary", origin="/",
                             contents=[f"{p}/summary" for p in prefixes]),
        rrb.TextLogView(name="Events", origin="/", contents=[f"{p}/events" for p in prefixes]),
        name="Summary",
    )  # fmt: skip
    return rrb.Blueprint(
        rrb.Tabs(paper, bounded, ude, rotors, text, active_tab=0),
        rrb.TimePanel(timeline=TIMELINE),
        collapse_panels=False,
    )


# --- reading ---------------------------------------------------------------------------------


@dataclass
class Inspection:
    """What ``inspect_recording`` found.

    ``series`` maps ``<entity>[<name>]`` (e.g. ``/attitude/roll[phi]``) to its values and
    ``times`` to the matching ``sim_time`` in seconds; ``summary`` is the embedded summary
    (a dict for one run, a list of dicts for a comparison, as ``--summary-json`` writes).
    """

    path: Path
    entities: dict[str, list[str]]  # entity -> component columns (e.g. "Scalars:scalars")
    rows: dict[str, int]  # entity -> temporal rows
    series: dict[str, np.ndarray]
    times: dict[str, np.ndarray]
    units: dict[str, str]
    runs: list[dict[str, Any]]
    blueprint_views: list[str]  # display names of the default blueprint's views
    has_blueprint: bool
    columns: dict[tuple[str, str], Column] = field(default_factory=dict)
    static: dict[tuple[str, str], Any] = field(default_factory=dict)

    def resample(self, key: str, t: np.ndarray) -> np.ndarray:
        """Series ``key`` at the times ``t`` (s); exact at every step time of the run.

        Rows inside a constant run are not stored (``kept_rows``); linear interpolation
        between the stored rows restores them.
        """
        tq = np.rint(np.asarray(t, dtype=float) * 1e9) * 1e-9  # as stored: whole ns
        return np.interp(tq, self.times[key], self.series[key])

    @property
    def summaries(self) -> list[dict[str, Any]]:
        return [r["summary"] for r in self.runs]

    @property
    def summary(self) -> dict[str, Any] | list[dict[str, Any]] | None:
        s = self.summaries
        if not s:
            return None
        return s[0] if len(s) == 1 else s

    def time_span(self) -> tuple[float, float] | None:
        """First and last ``sim_time`` of any temporal data in the file."""
        spans = [(float(c.t[0]), float(c.t[-1])) for c in self.columns.values() if len(c)]
        if not spans:
            return None
        return min(a for a, _ in spans), max(b for _, b in spans)

    def format(self) -> str:
        size = self.path.stat().st_size if self.path.exists() else 0
        out = [f"recording: {self.path} ({size / 1e6:.2f} MB)"]
        span = self.time_span()
        if span is not None:
            out.append(f"timeline {TIMELINE}: {span[0]:.3f} .. {span[1]:.3f} s")
        if self.has_blueprint:
            out.append(f"default blueprint: {len(self.blueprint_views)} views")
        else:
            out.append("default blueprint: none")
        out.append(f"entities ({len(self.entities)}):")
        w = max((len(e) for e in self.entities), default=10)
        for e in sorted(self.entities):
            kinds = sorted({c.split(":")[0] for c in self.entities[e]})
            rows = self.rows.get(e, 0)
            out.append(f"  {e:<{w}}  {', '.join(kinds)}"
                       + (f"  ({rows} rows)" if rows else "  (static)"))  # fmt: skip
        out.append(f"scalar series ({len(self.series)}; count = stored points: rows inside a "
                   "constant run are not stored):")  # fmt: skip
        w = max((len(k) for k in self.series), default=10)
        out.append(f"  {'series':<{w}}  {'unit':>7} {'count':>7} {'min':>11} {'max':>11} "
                   f"{'final':>11}")  # fmt: skip
        for k in self.series:
            v = self.series[k]
            fin = v[np.isfinite(v)]
            lo, hi = (f"{fin.min():11.5g}", f"{fin.max():11.5g}") if len(fin) else ("-", "-")
            last = f"{v[-1]:11.5g}" if len(v) else "-"
            out.append(f"  {k:<{w}}  {self.units.get(k, ''):>7} {len(v):7d} {lo:>11} {hi:>11} "
                       f"{last:>11}")  # fmt: skip
        for run in self.runs:
            out.append(f"summary of {run.get('controller')} ({run.get('prefix') or '/'}):")
            for key, val in run["summary"].items():
                if key == "expectations":
                    for e in val:
                        out.append(f"  {'PASS' if e.get('passed') else 'FAIL'}: {e.get('name')} "
                                   f"(measured {_fmt(e.get('value'))})")  # fmt: skip
                    continue
                out.append(f"  {key}: {_fmt(val)}")
        if not self.runs:
            out.append("summary: none (not a mambo-sim recording?)")
        return "\n".join(out)


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return "none" if v is None else str(v)


def _load_store(path: Path):
    import rerun as rr

    path = Path(path)
    if not path.exists():
        raise RecordingError(f"{path}: no such file")
    if path.is_dir():
        raise RecordingError(f"{path}: is a directory, not a .rrd recording")
    try:
        with warnings.catch_warnings():  # a file without footer is still read (whole scan)
            warnings.simplefilter("ignore")
            reader = rr.chunk.RrdReader(path)
            recordings = reader.recordings()
            blueprints = reader.blueprints()
            if not recordings:
                raise RecordingError(f"{path}: holds no recording")
            store = reader.stream(store=recordings[0]).collect()
            views = _view_names(reader.stream(store=blueprints[0]).collect()) if blueprints else []
    except RecordingError:
        raise
    except Exception as exc:  # rerun raises several types for a bad file
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise RecordingError(f"{path}: not a readable .rrd recording ({msg})") from None
    return store, views if blueprints else None


def _view_names(store) -> list[str]:
    """Display names of the views of a blueprint store."""
    names = []
    for ch in store.stream():
        if not ch.entity_path.startswith("/view/"):
            continue
        rb = ch.to_record_batch()
        if "ViewBlueprint:display_name" in rb.schema.names:
            for row in rb.column("ViewBlueprint:display_name").to_pylist():
                names.extend(row or [])
    return sorted(names)


@dataclass(frozen=True)
class Column:
    """One temporal component of one entity, all its chunks in time order."""

    t: np.ndarray  # (rows,) sim_time, s
    chunks: tuple  # pyarrow arrays, one per chunk, each a list of instances per row
    order: np.ndarray  # row order that sorts the concatenated chunks by time

    def __len__(self) -> int:
        return len(self.t)

    def rows(self) -> list:
        """Each row as a Python list of instances (strings, numbers, or lists of numbers)."""
        flat = [v for c in self.chunks for v in c.to_pylist()]
        return [flat[i] for i in self.order]

    def numpy(self) -> np.ndarray:
        """Numbers as a (rows, instances) or (rows, instances, width) float array.

        Rows with fewer instances than the widest row are padded with NaN.
        """
        import pyarrow as pa
        import pyarrow.compute as pc

        mats = []
        for c in self.chunks:
            lengths = pc.list_value_length(c).fill_null(0).to_numpy(zero_copy_only=False)
            flat, width = c.flatten(), 1
            while pa.types.is_fixed_size_list(flat.type):
                width *= flat.type.list_size
                flat = flat.flatten()
            vals = flat.to_numpy(zero_copy_only=False).astype(float).reshape(-1, width)
            k = int(lengths.max()) if len(lengths) else 0
            m = np.full((len(lengths), k, width), np.nan)
            if len(lengths) and np.all(lengths == k):
                m[:] = vals.reshape(len(lengths), k, width)
            else:
                starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(int)
                for i, (s0, ln) in enumerate(zip(starts, lengths, strict=True)):
                    m[i, :ln] = vals[s0 : s0 + ln]
            mats.append(m)
        if not mats:
            return np.zeros((0, 0))
        k = max(m.shape[1] for m in mats)
        width = max(m.shape[2] for m in mats)
        full = np.concatenate([np.pad(m, ((0, 0), (0, k - m.shape[1]), (0, width - m.shape[2])),
                                      constant_values=np.nan) for m in mats])[self.order]
        return full[..., 0] if width == 1 else full


def read_columns(path: Path) -> tuple[dict[tuple[str, str], Column], dict, list[str] | None]:
    """Every temporal component on ``sim_time``: (entity, component) -> ``Column``.

    Also returns the static components, (entity, component) -> the instances of its last
    row, and the names of the blueprint's views (None: no blueprint in the file).  An entity
    may span several chunks.
    """
    import pyarrow as pa

    store, views = _load_store(path)
    temporal: dict[tuple[str, str], list[tuple[np.ndarray, Any]]] = {}
    static: dict[tuple[str, str], Any] = {}
    for ch in store.stream():
        entity = ch.entity_path
        rb = ch.to_record_batch()
        names = rb.schema.names
        if ch.is_static:
            for name, col in zip(names, rb.columns, strict=True):
                if not name.startswith("rerun.controls") and len(col):
                    static[(entity, name)] = col.to_pylist()[-1]
            continue
        if TIMELINE not in names:
            continue
        tcol = rb.column(names.index(TIMELINE))
        t = tcol.cast(pa.int64()).to_numpy(zero_copy_only=False).astype(float) * 1e-9
        for name, col in zip(names, rb.columns, strict=True):
            if name.startswith("rerun.controls") or not pa.types.is_list(col.type):
                continue  # row ids, timelines
            temporal.setdefault((entity, name), []).append((t, col))
    out: dict[tuple[str, str], Column] = {}
    for key, parts in temporal.items():
        t = np.concatenate([p[0] for p in parts])
        order = np.argsort(t, kind="stable")
        out[key] = Column(t=t[order], chunks=tuple(p[1] for p in parts), order=order)
    return out, static, views


def inspect_recording(path: Path) -> Inspection:
    """Read a recording back: entities, every scalar series, the embedded summaries."""
    path = Path(path)
    columns, static, views = read_columns(path)
    runs: list[dict[str, Any]] = []
    layout: dict[str, dict[str, Any]] = {}
    prop = f"/__properties/{PROPERTY}"
    try:
        if (prop, "runs") in static:
            runs = json.loads(_first(static[(prop, "runs")]))
        if (prop, "series") in static:
            layout = json.loads(_first(static[(prop, "series")]))
    except (TypeError, ValueError) as exc:
        raise RecordingError(f"{path}: its embedded summary is not valid JSON ({exc})") from None
    entities: dict[str, set[str]] = {}
    rows: dict[str, int] = {}
    for (e, comp), col in columns.items():
        entities.setdefault(e, set()).add(comp)
        rows[e] = max(rows.get(e, 0), len(col))
    for e, comp in static:
        if not e.startswith("/__properties"):
            entities.setdefault(e, set()).add(comp)
    series: dict[str, np.ndarray] = {}
    times: dict[str, np.ndarray] = {}
    units: dict[str, str] = {}
    for (e, comp), col in sorted(columns.items()):
        if comp != "Scalars:scalars":
            continue
        t = col.t
        m = col.numpy().reshape(len(t), -1)
        spec = layout.get(e, {})
        names = spec.get("names") or _first(static.get((e, "SeriesLines:names")), many=True) or []
        for i in range(m.shape[1]):
            name = names[i] if i < len(names) else str(i)
            key = f"{e}[{name}]"
            series[key] = m[:, i]
            times[key] = t
            units[key] = spec.get("unit", "")
    for e, spec in layout.items():  # series with no rows (n = 0) are still listed
        for name in spec.get("names", []):
            key = f"{e}[{name}]"
            if key not in series:
                series[key] = np.zeros(0)
                times[key] = np.zeros(0)
                units[key] = spec.get("unit", "")
    return Inspection(
        path=path,
        entities={e: sorted(c) for e, c in entities.items()},
        rows=rows,
        series=series,
        times=times,
        units=units,
        runs=runs,
        blueprint_views=views or [],
        has_blueprint=views is not None,
        columns=columns,
        static=static,
    )


def _first(v, *, many: bool = False):
    """A static cell is a list of instances; the property strings are its first."""
    if v is None:
        return None
    if isinstance(v, list):
        return v if many else (v[0] if v else None)
    return v


def write_camera(rec, r, p: str) -> None:
    """Log ``r.camera`` (mambo_sim.camera.CameraFrames; nothing when None) under ``{p}/camera``.

    ``image``: one rr.Image per frame (RGB uint8) by ``send_columns``; ``rate_degps`` the
    camera's angular rate (camera axes x right, y up, z back); ``flow_px`` the
    phase-correlation shift between frames (x right, y down); ``image_diff`` the mean
    absolute grey difference; ``flow_peak`` the correlation peak (1 a clean shift, near 0
    lost).
    """
    import rerun as rr

    cam = getattr(r, "camera", None)
    if cam is None or len(cam.t) == 0:
        return
    k, h, w, _ = cam.images.shape
    time = [_time(cam.t)]
    rec.log(f"{p}/camera/image", rr.Image.from_fields(format=rr.components.ImageFormat(
        width=w, height=h, color_model="RGB", channel_datatype="U8")), static=True)  # fmt: skip
    rec.send_columns(f"{p}/camera/image", indexes=time,
                     columns=rr.Image.columns(buffer=cam.images.reshape(k, -1)))  # fmt: skip
    series = (
        ("rate_degps", ("wx", "wy", "wz"), np.degrees(cam.rate_radps)),
        ("flow_px", ("dx", "dy"), cam.flow_px),
        ("image_diff", ("mean |dI|",), cam.image_diff[:, None]),
        ("flow_peak", ("peak",), cam.flow_peak[:, None]),
    )
    for name, names, values in series:
        entity = f"{p}/camera/{name}"
        rec.log(entity, rr.SeriesLines(names=list(names)), static=True)
        rec.send_columns(entity, indexes=time, columns=rr.Scalars.columns(
            scalars=np.ascontiguousarray(values, dtype=np.float64)))  # fmt: skip


__all__ = [
    "Column",
    "Inspection",
    "check_writable",
    "default_path",
    "inspect_recording",
    "read_columns",
    "write_camera",
    "write_recording",
]
