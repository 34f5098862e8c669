"""Rerun recordings (.rrd) of runs: write one from ``Result``s, read one back, inspect it.

One run puts its entities at the root (``/world/...``, ``/attitude/...``); a comparison
puts each run under ``/<controller>/...`` and keeps what they share (floor, waypoints,
bounds, unit ellipse) at the root, so the same views overlay every controller.  Every time
series goes in with one ``send_columns`` per entity (row-by-row logging would cost more
than the step itself); the 3D drawing of the vehicle is decimated to ``VIEW_RATE_HZ``.
The file is written next to the target under a temporary name and renamed, so an existing
recording is never half overwritten.  docs/recordings.md lists every entity, its unit and frame.
"""

from __future__ import annotations

import contextlib
import functools
import json
import math
import re
import uuid
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mambo_sim.errors import RecordingError
from mambo_sim.files import check_new_file as check_path
from mambo_sim.files import commit, commit_unique, temporary_beside
from mambo_sim.plant.frames import quat_wxyz_to_xyzw, vec_paper_to_mujoco
from mambo_sim.recording.blueprint import blueprint
from mambo_sim.recording.entities import (
    APP_ID,
    BOUNDED_SIGNALS,
    FORMAT,
    PROPERTY,
    SIGNALS_ROOT,
    TIMELINE,
    UDE_GROUPS,
)

if TYPE_CHECKING:  # annotations only
    from mambo_sim.scenario.spec import Scenario

VIEW_RATE_HZ = 100.0  # rate of the 3D vehicle pose, rotor colours, force arrow, phase point
FORCE_ARROW_M_PER_N = 10.0  # drawn length of the disturbance force arrow
FLOOR_MARGIN_M = 0.5

# The vehicle as drawn (body FLU, m), after models/mambo.xml: hull box, arms, four rotors
# (1 front, 2 right, 3 back, 4 left).
HULL_HALF_SIZE = (0.035, 0.03, 0.012)
ARM_M = 0.0624
ROTOR_Z_M = 0.015876
ROTOR_RADIUS_M = 0.033
ROTOR_CENTERS = (
    (ARM_M, 0.0, ROTOR_Z_M),
    (0.0, -ARM_M, ROTOR_Z_M),
    (-ARM_M, 0.0, ROTOR_Z_M),
    (0.0, ARM_M, ROTOR_Z_M),
)

RUN_COLORS = (
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
)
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


def check_new_file(path: Path, *, suffixes: tuple[str, ...], kind: str, overwrite: bool) -> None:
    """``RecordingError`` unless ``path`` ends in one of ``suffixes`` and is free (or
    ``overwrite``): the check of every file mambo-sim writes from a recording."""
    path = Path(path)
    if path.suffix.lower() not in suffixes:
        raise RecordingError(f"{path}: expected a {kind} file name ending in {', '.join(suffixes)}")
    check_path(path, overwrite=overwrite)  # exists, folder, permission (mambo_sim/files.py)


def check_writable(path: Path, *, overwrite: bool) -> None:
    """Raise ``RecordingError`` unless a recording can be written to ``path``."""
    path = Path(path)
    if path.suffix != ".rrd":
        raise RecordingError(f"{path}: a recording file name must end in .rrd")
    check_path(path, overwrite=overwrite)


# --- writing ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Group:
    """One scalar entity: k named series over the run's rows (or over ``t`` if given).

    The series are kept as the run's own (rows,) arrays and turned into (rows, k) values a
    slice at a time (``rows``): a long run's recording is sent in chunks of ``SEND_ROWS``
    without ever holding all its values at once (its trace may be on disk).
    """

    entity: str
    unit: str
    keys: tuple[str, ...]  # series names, e.g. ("phi", "phi_r")
    columns: tuple[np.ndarray, ...]  # k (rows,) series
    colors: tuple[tuple[int, ...], ...]
    t: np.ndarray | None = None  # own time stamps (bounds: start and end only)
    tag: str = ""  # " <controller>" in a comparison: appended to the legend names
    scale: float = 1.0  # the series' unit from the trace's (rad -> deg)
    step: bool = False  # drawn as steps (references, bounds, 0/1 flags): see series_style

    @property
    def names(self) -> list[str]:
        return [k + self.tag for k in self.keys]

    def __post_init__(self) -> None:
        if not isinstance(self.columns, tuple):
            raise TypeError(f"{self.entity}: columns must be a tuple of (rows,) arrays")

    def __len__(self) -> int:
        return len(self.columns[0]) if self.columns else 0

    def rows(self, s: slice = slice(None)) -> np.ndarray:
        """The (rows, k) values of the rows ``s``, in the entity's unit."""
        part = [a[s] for a in self.columns]
        values = np.empty((len(part[0]) if part else 0, len(part)))
        for i, a in enumerate(part):
            values[:, i] = a
        if self.scale != 1.0:
            values *= self.scale
        return values

    @functools.cached_property
    def values(self) -> np.ndarray:
        """Every row's (rows, k) values."""
        return self.rows()


#: Rows a ``send_columns`` call of a scalar entity carries: a run up to this long goes in one
#: call; a longer one in chunks, which the viewer reads as the same rows.
SEND_ROWS = 100_000


def _columns(values) -> tuple[np.ndarray, ...]:
    """The columns of a (rows, k) array, as _Group keeps them."""
    return tuple(np.asarray(values, dtype=float).T)


def write_recording(
    path: Path, results: Sequence[Any], *, overwrite: bool = False, unique: bool = False
) -> Path:
    """Write ``results`` (one run, or several runs of one scenario) to ``path``; return it.

    ``unique``: ``path`` is a default name (``default_path``); if another process wrote it
    meanwhile, the next free ``-2``, ``-3``, ... is taken (and returned) instead of failing.
    """
    import rerun as rr

    path = Path(path)
    results = list(results)
    if not results:
        raise RecordingError(f"{path}: nothing to record (no runs)")
    check_writable(path, overwrite=overwrite or unique)
    compare = len(results) > 1
    prefixes = [f"/{_safe(r.controller)}" if compare else "" for r in results]
    if len(set(prefixes)) != len(prefixes):
        prefixes = [f"{p}_{i + 1}" for i, p in enumerate(prefixes)]
    tmp = temporary_beside(path)
    rec = _SafeStream(rr.RecordingStream(APP_ID, recording_id=str(uuid.uuid4())), tmp, path)
    try:
        try:
            rec.save(
                tmp, default_blueprint=blueprint(results, prefixes, *_view_data(results, prefixes))
            )
        except RuntimeError as exc:  # rerun's file sink could not create the file
            raise rec.failure(str(exc)) from None
        layout = _write_all(rec, results, prefixes)
        runs = [
            {
                "controller": r.controller,
                "scenario": r.summary.scenario,
                "prefix": p,
                "summary": r.summary.to_json(),
            }
            for r, p in zip(results, prefixes, strict=True)
        ]
        rec.send_property(
            PROPERTY,
            rr.AnyValues(
                format=FORMAT,
                runs=json.dumps(runs),
                series=json.dumps(layout),
            ),
        )
        names = ", ".join(r.controller for r in results)
        rec.send_recording_name(f"{results[0].summary.scenario}: {names}")
        rec.flush()
        rec.disconnect()
        rec.check_complete()
        if unique and not overwrite:
            path = commit_unique(tmp, path)
        else:
            commit(tmp, path, overwrite=overwrite)
    except BaseException:
        rec.close_quietly()
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    return path


#: rerun's file sink, once its writer thread has died (a full disk), can block a flush or a
#: disconnect for ever (seen with rerun-sdk 0.41: the sink's flush waits on a channel no one
#: answers, and SIGINT is not seen while it waits).  So every flush is a wait in slices, and
#: a file that stopped growing for STALL_S with data queued is given up.
FLUSH_SLICE_S = 0.5
STALL_S = 20.0
LOW_SPACE_BYTES = 1 << 20  # "no space left" when less is free after a failed write

#: Streams given up on: never dropped (a drop flushes) nor disconnected (it may block).
_ABANDONED: list[Any] = []


class _SafeStream:
    """A ``RecordingStream`` writing ``tmp`` (for ``path``) whose flushes cannot hang and
    whose failures are ``RecordingError``s naming the file and the cause."""

    def __init__(self, rec, tmp: Path, path: Path) -> None:
        self._rec, self._tmp, self._path = rec, tmp, path
        self._broken = False
        self._drain: Any = None  # a recording.drain.Drain while the sink is piped

    def save(self, tmp: Path, *, default_blueprint) -> None:
        """rerun's file sink, through a pipe to ``tmp`` where possible (recording/drain.py)."""
        from mambo_sim.recording import drain

        if not drain.available():
            self._rec.save(tmp, default_blueprint=default_blueprint)
            return
        self._drain = drain.Drain(tmp)
        self._rec.save(self._drain.sink_path, default_blueprint=default_blueprint)

    def __getattr__(self, name: str):
        return getattr(self._rec, name)

    def failure(self, detail: str) -> RecordingError:
        self._broken = True
        _abandon(self._rec)
        free = _free_bytes(self._path.parent)
        if free is not None and free < LOW_SPACE_BYTES:
            detail = f"no space left on the device ({free // 1024} KiB free in {self._path.parent})"
        return RecordingError(
            f"{self._path}: cannot write the recording: {detail}; "
            f"nothing was written under this name"
        )

    def flush(self) -> None:
        last, still = -1, 0.0
        while True:
            try:
                self._rec.flush(timeout_sec=FLUSH_SLICE_S)
                return
            except RuntimeError as exc:
                if "timed out" not in str(exc).lower():
                    raise self.failure(str(exc)) from None
            try:
                size = self._tmp.stat().st_size
            except OSError as exc:
                raise self.failure(exc.strerror or str(exc)) from None
            free = _free_bytes(self._path.parent)
            still = still + FLUSH_SLICE_S if size == last else 0.0
            last = size
            if still >= STALL_S or (still > 0 and free is not None and free < LOW_SPACE_BYTES):
                raise self.failure("rerun's file writer stopped writing") from None

    def disconnect(self) -> None:
        if not self._broken:
            self._rec.disconnect()
        if self._drain is not None:
            why, self._drain = self._drain.finish(), None
            if why is not None:
                raise self.failure(why)

    def check_complete(self) -> None:
        """``RecordingError`` unless the file ends with rerun's footer (a write that failed at
        the end leaves a file without one, which rerun only logs)."""
        import warnings

        import rerun as rr

        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                rr.chunk.RrdReader(self._tmp).recordings()
            except Exception as exc:
                raise self.failure(f"the file came out unreadable ({exc})") from None
        if any("footer" in str(w.message) for w in caught):
            raise self.failure("the file came out incomplete (no footer)")

    def close_quietly(self) -> None:
        if not self._broken:
            with contextlib.suppress(Exception):
                self._rec.disconnect()
        if self._drain is not None:
            self._drain.kill()
            self._drain = None


def _free_bytes(folder: Path) -> int | None:
    import os

    try:
        st = os.statvfs(folder)
    except OSError:
        return None
    return st.f_bavail * st.f_frsize


def _abandon(rec) -> None:
    """Keep a broken stream from ever being disconnected: rerun disconnects a stream when its
    last reference goes (``RecordingStream.__del__``, also at interpreter exit) and flushes
    every stream in its exit handler, and either waits for ever on a dead file writer.  So
    the stream gets one reference that is never given back (it is never freed), and the exit
    handler is unregistered (mambo-sim disconnects each stream it makes itself)."""
    import ctypes

    import rerun as rr

    if any(r is rec for r in _ABANDONED):
        return
    _ABANDONED.append(rec)
    ctypes.pythonapi.Py_IncRef(ctypes.py_object(rec))
    with contextlib.suppress(Exception):
        rr.unregister_shutdown()


#: Rows per series the blueprint's legend placement looks at (a sample of a long run).
_VIEW_SAMPLE = 4000


def _view_data(results, prefixes) -> tuple[dict[str, list], float]:
    """Each scalar entity's series as (t, v) pairs, sampled, and the longest run's end (s):
    what ``blueprint`` places the legends by."""
    end = max(float(r.summary.sim_time_s) for r in results)
    data: dict[str, list] = {}
    for g in bound_groups(results[0].scenario, end):
        data[g.entity] = [(g.t, col) for col in g.values.T]
    for i, (r, p) in enumerate(zip(results, prefixes, strict=True)):
        t = np.asarray(r.trace.t, dtype=float)
        every = slice(None, None, max(1, len(t) // _VIEW_SAMPLE))
        tag = f" {r.controller}" if len(results) > 1 else ""
        for g in scalar_groups(r, p, RUN_COLORS[i % len(RUN_COLORS)], tag):
            if len(g) == len(t):
                data[g.entity] = [(t[every], col) for col in g.rows(every).T]
    return data, end


def _write_all(rec, results, prefixes) -> dict[str, dict[str, Any]]:
    import rerun as rr

    first = results[0]
    scenario = first.scenario
    rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    _write_scene(rec, results)
    layout: dict[str, dict[str, Any]] = {}
    end = max(float(r.summary.sim_time_s) for r in results)
    shared = bound_groups(scenario, end)
    for g in shared:
        assert g.t is not None  # bound lines carry their own start and end times
        _send_group(rec, g, g.t, layout)
    if any(has_signals(r.trace.command.signals, BOUNDED_SIGNALS) for r in results):
        _write_ellipse(rec)
    for i, (r, p) in enumerate(zip(results, prefixes, strict=True)):
        color = RUN_COLORS[i % len(RUN_COLORS)]
        tag = f" {r.controller}" if len(results) > 1 else ""
        t = np.asarray(r.trace.t, dtype=float)
        full_time = time_column(t)  # one time column for every series that keeps all its rows
        for g in scalar_groups(r, p, color, tag):
            _send_group(rec, g, t, layout, full_time)
        bounded = has_signals(r.trace.command.signals, BOUNDED_SIGNALS)
        if bounded:  # the bounded design's own views (Fig. 3): only with its signals
            u1, u2 = _u_max(r)
            lim = _columns([[u1, -u1, u2, -u2]] * 2)
            _send_group(
                rec,
                _Group(
                    f"{p}/bounded/u_max",
                    "-",
                    ("+u_max1", "-u_max1", "+u_max2", "-u_max2"),
                    lim,
                    (_BOUND_COLOR,) * 4,
                    tag=tag,
                    step=True,
                ),
                np.array([0.0, float(r.summary.sim_time_s)]),
                layout,
            )
        _write_vehicle(rec, r, p, color)
        if bounded:
            _write_phase(rec, r, p, color)
        _write_events(rec, r, p)
        write_camera(rec, r, p)
        write_slam(rec, r, p, color, tag, layout)
    return layout


def bound_groups(scenario: Scenario, end: float) -> list[_Group]:
    """The +-phi_max, +-theta_max lines (the scenario's bounds, deg) from 0 to ``end`` s."""
    roll_b = float(scenario.controller.bounds.roll_deg)
    pitch_b = float(scenario.controller.bounds.pitch_deg)
    t = np.array([0.0, end])
    return [
        _Group(
            "/attitude/roll_bound",
            "deg",
            ("+phi_max", "-phi_max"),
            _columns([[roll_b, -roll_b], [roll_b, -roll_b]]),
            (_BOUND_COLOR,) * 2,
            t=t,
            step=True,
        ),
        _Group(
            "/attitude/pitch_bound",
            "deg",
            ("+theta_max", "-theta_max"),
            _columns([[pitch_b, -pitch_b], [pitch_b, -pitch_b]]),
            (_BOUND_COLOR,) * 2,
            t=t,
            step=True,
        ),
    ]


def series_style(g: _Group):
    """The ``SeriesLines`` of ``g``: legend names, colours, and how the viewer joins points.

    A reference, a bound or a 0/1 flag holds its value until its next row (``kept_rows``
    keeps the last row before a change and the first after it, 1 ms apart): drawn
    ``StepAfter`` with ``MinMax`` aggregation, a step stays a vertical edge when many rows
    share one pixel column; the viewer's default (linear, ``Average``) merges the two rows
    into their midpoint and draws a ramp across the whole leg.  An entity that holds a
    reference with its actual value (roll: phi, phi_r) is drawn as steps too: at 1 ms a
    row, the held value between rows is what the sampled loop did.
    """
    import rerun as rr

    step: dict[str, Any] = (
        dict(
            interpolation_mode=rr.components.InterpolationMode.StepAfter,
            aggregation_policy=rr.components.AggregationPolicy.MinMax,
        )
        if g.step
        else {}
    )
    return rr.SeriesLines(
        names=list(g.names), colors=list(g.colors), widths=[1.5] * len(g.keys), **step
    )


def time_column(t) -> Any:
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
    """Send one entity's series; ``full_time`` is ``time_column(t)``, kept when every row is.

    More than ``SEND_ROWS`` rows go in chunks of that many; which rows are kept is decided
    with each chunk's neighbouring rows, so the chunks keep exactly the rows one call keeps.
    """

    rec.log(g.entity, series_style(g), static=True)
    layout[g.entity] = {"names": list(g.keys), "unit": g.unit}
    n = len(g)
    if n == 0:
        return
    if n <= SEND_ROWS:
        values = g.rows()
        idx = kept_rows(values)
        every_row = len(idx) == n == len(t)
        values = values if every_row else values[idx]
        t = t if every_row else t[idx]
        index = full_time if full_time is not None and every_row else time_column(t)
        send_scalar_rows(rec, g.entity, values, index)
        return
    for a in range(0, n, SEND_ROWS):
        b = min(a + SEND_ROWS, n)
        lo, hi = max(a - 1, 0), min(b + 1, n)  # with the neighbours kept_rows compares
        values = g.rows(slice(lo, hi))
        idx = kept_rows(values) + lo
        idx = idx[(idx >= a) & (idx < b)]
        if len(idx):
            send_scalar_rows(rec, g.entity, values[idx - lo], time_column(t[idx]))
        # rerun's file sink queues what it has not written yet without a bound: a long run
        # sent faster than it is written would hold much of its recording in memory
        rec.flush()


def send_scalar_rows(rec, entity: str, values: np.ndarray, index) -> None:
    """``values`` (rows, k) as k scalars a row on the time column ``index``."""
    import rerun as rr

    n, k = values.shape
    # n rows of k instances; the offsets given directly (rr.Scalars.columns + partition
    # computes them from float lengths, in Python, for every series)
    flat = rr.components.ScalarBatch(np.ascontiguousarray(values, dtype=np.float64).ravel())
    offsets = np.arange(0, n * k + 1, k, dtype=np.int32)
    cols = [rr.ComponentColumn(rr.Scalars.descriptor_scalars(), flat, offsets=offsets)]
    rec.send_columns(entity, indexes=[index], columns=cols)


_DEG = 180.0 / math.pi


def scalar_groups(r, p: str, color, tag: str) -> list[_Group]:
    """Every time series of one run, one entity per plot (see docs/recordings.md)."""
    tr = r.trace
    n = len(tr.t)
    s, ref, c, d = tr.state, tr.reference, tr.command, tr.disturbance
    # one run: the reference orange; a comparison: a light shade of the run's own colour,
    # so that each design's reference is told apart from the others' (and its actual value)
    ref_color = reference_color(color) if tag else (255, 127, 14)
    # one run: a colour per channel; a comparison: shades of the run's colour, so that the
    # overlaid controllers stay apart
    chan = _shades(color, 4) if tag else _CHANNEL_COLORS
    dim = tuple(tuple(int(0.55 * v) for v in col) for col in chan)

    def g(entity, unit, keys, arrays, colors, scale=1.0, step=False):
        columns = tuple(np.asarray(a) for a in arrays)  # as they are: rows() converts a slice
        return _Group(
            p + entity, unit, tuple(keys), columns, tuple(colors), tag=tag, scale=scale, step=step
        )

    w = np.asarray(tr.rotor_speed_radps, dtype=float).reshape(n, 4)
    sat = np.asarray(tr.saturated).reshape(n, 4)  # bool; 0/1 as float a slice at a time
    groups = []
    for entity, key, actual, ref_key, ref_arr in (
        ("/attitude/roll", "phi", s.phi, "phi_r", c.phi_r),
        ("/attitude/pitch", "theta", s.theta, "theta_r", c.theta_r),
    ):
        if ref_arr is None:  # the controller gives no reference: the actual angle alone
            groups.append(g(entity, "deg", (key,), (actual,), (color,), _DEG))
        else:
            groups.append(
                g(
                    entity,
                    "deg",
                    (key, ref_key),
                    (actual, ref_arr),
                    (color, ref_color),
                    _DEG,
                    step=True,
                )
            )
    groups.append(g("/attitude/yaw", "deg", ("psi",), (s.psi,), (color,), _DEG))
    if c.psi_r is not None:
        groups.append(
            g("/attitude/yaw_ref", "deg", ("psi_r",), (c.psi_r,), (ref_color,), _DEG, step=True)
        )
    groups += [
        g("/position/x", "m", ("x",), (s.x,), (color,)),
        g("/position/x_ref", "m", ("x_r",), (ref.x,), (ref_color,), step=True),
        g("/position/y", "m", ("y",), (s.y,), (color,)),
        g("/position/y_ref", "m", ("y_r",), (ref.y,), (ref_color,), step=True),
        g("/position/z", "m", ("z",), (s.z,), (color,)),
        g("/position/z_ref", "m", ("z_r",), (ref.z,), (ref_color,), step=True),
    ]
    # The controller's declared signals, one entity each, in its unit.
    sig = c.signals
    for k, name in enumerate(sig):
        groups.append(
            g(
                f"{SIGNALS_ROOT}/{name}",
                sig.units[name],
                (name,),
                (sig[name],),
                (chan[k % len(chan)],),
            )
        )
    for loop, chans, unit in UDE_GROUPS:
        groups.append(
            g(
                f"/disturbance/{loop}",
                unit,
                tuple(f"d_{ch}" for ch in chans),
                tuple(getattr(d, ch) for ch in chans),
                dim[:3],
            )
        )
    groups += [
        g("/rotors/speed", "rad/s", ("w1", "w2", "w3", "w4"), w.T, chan),
        g("/rotors/saturated", "0/1", ("sat1", "sat2", "sat3", "sat4"), sat.T, chan, step=True),
        g("/wrench/thrust", "N", ("F",), (c.F,), (color,)),
        g(
            "/wrench/torque",
            "N m",
            ("tau_phi", "tau_theta", "tau_psi"),
            (c.tau_phi, c.tau_theta, c.tau_psi),
            chan[:3],
        ),
    ]
    return groups


def reference_color(color) -> tuple[int, ...]:
    """A design's reference colour in a comparison: its run colour, lightened halfway to
    white (still its hue, apart from the actual value drawn in the run colour itself)."""
    return tuple(int(v + (255 - v) * 0.5) for v in color)


def _shades(color, k: int) -> tuple[tuple[int, ...], ...]:
    """``k`` shades of ``color``, from itself towards white."""
    return tuple(
        tuple(int(v + (255 - v) * 0.6 * i / max(k - 1, 1)) for v in color) for i in range(k)
    )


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


def _waypoints_world(scenario: Scenario) -> np.ndarray:
    """Start and waypoints in MuJoCo's z-up world (scenario files use either frame)."""
    from mambo_sim.run.references import to_paper_vec

    pts = [scenario.initial.position_m] + [w.position_m for w in scenario.reference.waypoints]
    paper = [to_paper_vec(scenario.frame, (v[0], v[1], v[2])) for v in pts]
    return np.array([vec_paper_to_mujoco(*v) for v in paper], dtype=float).reshape(-1, 3)


def _write_scene(rec, results) -> None:
    paths = [np.asarray(r.trace.qpos, dtype=float)[:, :3] for r in results]
    _write_scene_of(rec, results[0].scenario, paths)


def write_live_scene(rec, scenario: Scenario) -> None:
    """The static scene and vehicle of a run not flown yet (recording/live.py)."""
    _write_scene_of(rec, scenario, [])
    _write_vehicle_static(rec, "/world/vehicle", RUN_COLORS[0])


def _write_scene_of(rec, scenario: Scenario, paths: list) -> None:
    """Floor (around the waypoints and ``paths``), waypoints and the reference path."""
    import rerun as rr

    pts = _waypoints_world(scenario)
    every = [pts, *paths]
    allp = np.concatenate([e for e in every if len(e)])
    finite = allp[np.all(np.isfinite(allp), axis=1)]
    lo = np.minimum(finite.min(axis=0), 0.0) - FLOOR_MARGIN_M
    hi = np.maximum(finite.max(axis=0), 0.0) + FLOOR_MARGIN_M
    lo, hi = np.maximum(lo, -50.0), np.minimum(hi, 50.0)
    rec.log(
        "/world/floor",
        rr.Boxes3D(
            centers=[[(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, -0.001]],
            half_sizes=[[(hi[0] - lo[0]) / 2, (hi[1] - lo[1]) / 2, 0.001]],
            colors=[(200, 200, 200, 255)],
            fill_mode="solid",
        ),
        static=True,
    )
    labels = ["start"] + [
        f"#{i + 1} t={w.t_s:g} s" for i, w in enumerate(scenario.reference.waypoints)
    ]
    rec.log(
        "/world/waypoints",
        rr.Points3D(pts, radii=0.015, colors=[(20, 20, 20)], labels=labels),
        static=True,
    )
    rec.log(
        "/world/reference_path",
        rr.LineStrips3D([pts], radii=0.002, colors=[_REF_COLOR]),
        static=True,
    )


def _write_vehicle_static(rec, v: str, color) -> None:
    """The vehicle's drawing (hull, nose, arms, rotors) under entity ``v``, body FLU."""
    import rerun as rr

    hull = tuple(min(255, int(0.6 * c + 100)) for c in color)
    rec.log(
        f"{v}/body",
        rr.Boxes3D(half_sizes=[HULL_HALF_SIZE], colors=[hull], fill_mode="solid"),
        static=True,
    )
    rec.log(
        f"{v}/nose",
        rr.Points3D([[HULL_HALF_SIZE[0], 0.0, 0.0]], radii=0.008, colors=[(250, 250, 250)]),
        static=True,
    )
    arms = [[[-ARM_M, 0, 0], [ARM_M, 0, 0]], [[0, -ARM_M, 0], [0, ARM_M, 0]]]
    rec.log(f"{v}/arms", rr.LineStrips3D(arms, radii=0.003, colors=[(40, 40, 40)]), static=True)
    rec.log(
        f"{v}/rotors",
        rr.Cylinders3D(
            lengths=[0.0016] * 4,
            radii=[ROTOR_RADIUS_M] * 4,
            centers=ROTOR_CENTERS,
            labels=["1", "2", "3", "4"],
            fill_mode="solid",
        ),
        static=True,
    )


def _write_vehicle(rec, r, p: str, color) -> None:
    import rerun as rr

    tr = r.trace
    qpos = np.asarray(tr.qpos, dtype=float).reshape(-1, 7)
    n = len(qpos)
    v = f"{p}/world/vehicle"
    _write_vehicle_static(rec, v, color)
    path = qpos[:, :3]
    path = path[np.all(np.isfinite(path), axis=1)]
    if len(path) >= 2:
        rec.log(
            f"{p}/world/path", rr.LineStrips3D([path], radii=0.003, colors=[color]), static=True
        )
    if n == 0:
        return
    idx = _view_rows(n, _dt(r))
    t = np.asarray(tr.t, dtype=float)[idx]
    time = [time_column(t)]
    q = qpos[idx]
    rec.send_columns(
        v,
        indexes=time,
        columns=rr.Transform3D.columns(
            translation=q[:, :3], quaternion=quat_wxyz_to_xyzw(q[:, 3:7])
        ),
    )
    sat = np.asarray(tr.saturated, dtype=bool).reshape(-1, 4)[idx]
    colors = np.where(
        sat[..., None], np.array(_ROTOR_SAT, dtype=np.uint8), np.array(_ROTOR_OK, dtype=np.uint8)
    ).reshape(-1, 4)
    rec.send_columns(
        f"{v}/rotors",
        indexes=time,
        columns=rr.Cylinders3D.columns(colors=colors).partition(np.full(len(idx), 4)),
    )
    force = np.asarray(tr.wrench_world, dtype=float).reshape(-1, 6)[idx, :3]
    rec.send_columns(
        f"{p}/world/disturbance_force",
        indexes=time,
        columns=rr.Arrows3D.columns(origins=q[:, :3], vectors=force * FORCE_ARROW_M_PER_N),
    )
    rec.log(
        f"{p}/world/disturbance_force",
        rr.Arrows3D.from_fields(colors=[(148, 0, 211)], radii=[0.004]),
        static=True,
    )


def _u_max(r) -> tuple[float, float]:
    gains = r.scenario.controller.gains_values()
    b = r.scenario.controller.bounds
    return math.radians(b.pitch_deg) * gains.K_x, math.radians(b.roll_deg) * gains.K_y


def has_signals(signals, names) -> bool:
    """Every one of ``names`` is among the run's declared signals."""
    return all(k in signals for k in names)


def _write_ellipse(rec) -> None:
    import rerun as rr

    a = np.linspace(0.0, 2.0 * math.pi, 181)
    rec.log(
        "/bounded/phase/ellipse",
        rr.LineStrips2D(
            [np.column_stack([np.cos(a), -np.sin(a)])],
            radii=0.004,
            colors=[_BOUND_COLOR],
            labels=["(u_b/u_max)^2 + k_b^2 = 1"],
        ),
        static=True,
    )
    rec.log(
        "/bounded/phase/axes",
        rr.LineStrips2D(
            [[[-1.3, 0.0], [1.3, 0.0]], [[0.0, 0.2], [0.0, -1.3]]],
            radii=0.002,
            colors=[(120, 120, 120)],
            labels=["u_b/u_max", "k_b (up)"],
        ),
        static=True,
    )


def _write_phase(rec, r, p: str, color) -> None:
    """Fig. 3: (u_b/u_max, k_b) of both loops; drawn with y = -k_b (rerun's 2D y points down)."""
    import rerun as rr

    c = r.trace.command.signals
    n = len(r.trace.t)
    if n == 0:
        return
    u1, u2 = _u_max(r)
    x1, x2 = np.asarray(c["u_b1"]) / u1, np.asarray(c["u_b2"]) / u2
    y1, y2 = -np.asarray(c["k_b1"], dtype=float), -np.asarray(c["k_b2"], dtype=float)
    loops = [np.column_stack([x1, y1]), np.column_stack([x2, y2])]
    loops = [pts[np.all(np.isfinite(pts), axis=1)] for pts in loops]
    rec.log(
        f"{p}/bounded/phase/trajectory",
        rr.LineStrips2D(
            loops,
            radii=0.003,
            colors=[color, tuple(int(0.55 * v) for v in color)],
            labels=["x loop (j=1)", "y loop (j=2)"],
        ),
        static=True,
    )
    idx = _view_rows(n, _dt(r))
    pts = np.stack(
        [np.column_stack([x1[idx], y1[idx]]), np.column_stack([x2[idx], y2[idx]])], axis=1
    ).reshape(-1, 2)
    rec.log(
        f"{p}/bounded/phase/current",
        rr.Points2D.from_fields(
            radii=[0.02], colors=[color, tuple(int(0.55 * v) for v in color)], labels=["j=1", "j=2"]
        ),
        static=True,
    )
    rec.send_columns(
        f"{p}/bounded/phase/current",
        indexes=[time_column(np.asarray(r.trace.t)[idx])],
        columns=rr.Points2D.columns(positions=pts).partition(np.full(len(idx), 2)),
    )


def _write_events(rec, r, p: str) -> None:
    """Summary document, and text events: start, crash (plus a 3D marker), interruption, end."""
    import rerun as rr

    s = r.summary
    rec.log(
        f"{p}/summary",
        rr.TextDocument(_summary_markdown(r), media_type="text/markdown"),
        static=True,
    )
    events = [(0.0, "INFO", f"{s.scenario} with {s.controller}: start")]
    if s.crashed:
        tc = float(s.crash_time_s or 0.0)
        events.append((tc, "ERROR", f"CRASH at t = {tc:.3f} s: {s.crash_reason}"))
        qpos = np.asarray(r.trace.qpos, dtype=float).reshape(-1, 7)
        where = qpos[-1, :3] if len(qpos) else _waypoints_world(r.scenario)[0]
        rec.send_columns(
            f"{p}/world/crash",
            indexes=[time_column([tc])],
            columns=rr.Points3D.columns(
                positions=[where],
                radii=[0.03],
                colors=[_BOUND_COLOR],
                labels=[f"crash: {s.crash_reason}"],
            ),
        )
    end = float(s.sim_time_s)
    if s.interrupted:
        events.append((end, "WARN", f"INTERRUPTED after {end:.3f} s of simulated time"))
    if s.controller_error is not None:
        events.append((end, "ERROR", f"CONTROLLER FAILED: {s.controller_error}"))
    events.append((end, "INFO", f"end: {end:.3f} s simulated, {s.steps} steps"))
    events.sort(key=lambda e: e[0])
    times = [time_column([e[0] for e in events])]
    rec.send_columns(
        f"{p}/events",
        indexes=times,
        columns=rr.TextLog.columns(text=[e[2] for e in events], level=[e[1] for e in events]),
    )


def _deg(v: float | None) -> str:
    return "not given" if v is None else f"{v:.2f} deg"


def _summary_markdown(r) -> str:
    s = r.summary
    status = "crashed" if s.crashed else ("interrupted" if s.interrupted else "completed")
    if s.controller_error is not None:
        status = "controller failed"
    lines = [
        f"# {s.scenario} with {s.controller}",
        "",
        f"{status}: {s.sim_time_s:.3f} s simulated, {s.steps} steps, wall time "
        f"{s.wall_time_s:.2f} s",
        "",
        f"max |phi_r| {_deg(s.max_abs_roll_ref_deg)}, max |theta_r| "
        f"{_deg(s.max_abs_pitch_ref_deg)} (bounds {s.roll_bound_deg:g} / "
        f"{s.pitch_bound_deg:g} deg); actual max |phi| {s.max_abs_roll_deg:.2f} deg, "
        f"max |theta| {s.max_abs_pitch_deg:.2f} deg",
        "",
        "```json",
        json.dumps(s.to_json(), indent=2),
        "```",
    ]
    if s.crashed:
        lines.insert(3, f"**CRASH at t = {s.crash_time_s:.3f} s: {s.crash_reason}**\n")
    return "\n".join(lines)


def write_camera(rec, r, p: str) -> None:
    """Log ``r.camera`` (``plant.camera.CameraFrames``; nothing when None) under ``{p}/camera``.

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
    time = [time_column(cam.t)]
    rec.log(
        f"{p}/camera/image",
        rr.Image.from_fields(
            format=rr.components.ImageFormat(
                width=w, height=h, color_model="RGB", channel_datatype="U8"
            )
        ),
        static=True,
    )
    rec.send_columns(
        f"{p}/camera/image",
        indexes=time,
        columns=rr.Image.columns(buffer=cam.images.reshape(k, -1)),
    )
    series = (
        ("rate_degps", ("wx", "wy", "wz"), np.degrees(cam.rate_radps)),
        ("flow_px", ("dx", "dy"), cam.flow_px),
        ("image_diff", ("mean |dI|",), cam.image_diff[:, None]),
        ("flow_peak", ("peak",), cam.flow_peak[:, None]),
    )
    for name, names, values in series:
        entity = f"{p}/camera/{name}"
        rec.log(entity, rr.SeriesLines(names=list(names)), static=True)
        rec.send_columns(
            entity,
            indexes=time,
            columns=rr.Scalars.columns(scalars=np.ascontiguousarray(values, dtype=np.float64)),
        )


_INLIER_COLOR = (44, 160, 44)
_KEYPOINT_COLOR = (255, 200, 40)


def write_slam(rec, r, p: str, color, tag: str, layout: dict) -> None:
    """Log ``r.vision`` (``vision.session.VisionFrames``; nothing when None) under ``{p}/slam``:
    the grey frames the front end saw with its keypoints and inliers drawn, per-frame series
    (inliers, lost, body rate, tilt, VO error, blur sub-frames) and tracking events."""
    import rerun as rr

    v = getattr(r, "vision", None)
    if v is None or len(v.t) == 0:
        return
    k, h, w = v.images.shape
    time = [time_column(v.t)]
    rec.log(
        f"{p}/slam/image",
        rr.Image.from_fields(
            format=rr.components.ImageFormat(
                width=w, height=h, color_model="L", channel_datatype="U8"
            )
        ),
        static=True,
    )
    rec.send_columns(
        f"{p}/slam/image", indexes=time, columns=rr.Image.columns(buffer=v.images.reshape(k, -1))
    )
    for name, pts, off, col, radius in (
        ("keypoints", v.keypoints, v.kp_offsets, _KEYPOINT_COLOR, 0.8),
        ("inliers", v.inlier_points, v.inlier_offsets, _INLIER_COLOR, 1.3),
    ):
        entity = f"{p}/slam/image/{name}"
        rec.log(entity, rr.Points2D.from_fields(colors=[col], radii=[radius]), static=True)
        rec.send_columns(
            entity, indexes=time, columns=rr.Points2D.columns(positions=pts).partition(np.diff(off))
        )
    # Scatter plots (static): inliers against body rate, and against tilt (x = 10 x tilt so
    # that 0-50 deg spans like 0-500 deg/s); y = -inliers (rerun's 2D y points down); lost
    # frames red.
    cols = np.where(v.lost[:, None], np.array([_BOUND_COLOR]), np.array([color]))
    for name, x in (("inliers_vs_rate", v.rate_degps), ("inliers_vs_tilt", 10.0 * v.tilt_deg)):
        rec.log(
            f"{p}/slam/{name}",
            rr.Points2D(np.column_stack([x, -v.inliers.astype(float)]), colors=cols, radii=2.0),
            static=True,
        )
    groups = (
        _Group(
            f"{p}/slam/inliers",
            "-",
            ("inliers", "matches"),
            (v.inliers.astype(float), v.matches.astype(float)),
            (_INLIER_COLOR, _shades(color, 2)[1]),
            tag=tag,
        ),
        _Group(
            f"{p}/slam/lost",
            "0/1",
            ("lost",),
            (v.lost.astype(float),),
            (_BOUND_COLOR,),
            tag=tag,
            step=True,
        ),
        _Group(f"{p}/slam/rate", "deg/s", ("body_rate",), (v.rate_degps,), (color,), tag=tag),
        _Group(f"{p}/slam/tilt", "deg", ("tilt",), (v.tilt_deg,), (color,), tag=tag),
        _Group(f"{p}/slam/vo_error", "m", ("vo_error",), (v.vo_error_m,), (color,), tag=tag),
        _Group(
            f"{p}/slam/subframes",
            "-",
            ("subframes",),
            (v.subframes.astype(float),),
            (color,),
            tag=tag,
        ),
    )
    for g in groups:
        _send_group(rec, g, np.asarray(v.t, dtype=float), layout)
    events = []
    lost = v.lost.tolist()
    for j, now in enumerate(lost):
        before = lost[j - 1] if j else False
        if now and not before:
            events.append(
                (
                    v.t[j],
                    "WARN",
                    f"tracking LOST at t = {v.t[j]:.3f} s "
                    f"({v.features[j]} features, body rate "
                    f"{v.rate_degps[j]:.0f} deg/s)",
                )
            )
        elif before and not now:
            events.append((v.t[j], "INFO", f"tracking regained at t = {v.t[j]:.3f} s"))
    out = np.flatnonzero(v.outside)
    if len(out):
        events.append((v.t[out[0]], "ERROR", f"LEFT THE TEXTURED FLOOR at t = {v.t[out[0]]:.3f} s"))
    if events:
        events.sort(key=lambda e: e[0])
        rec.send_columns(
            f"{p}/slam/events",
            indexes=[time_column([e[0] for e in events])],
            columns=rr.TextLog.columns(text=[e[2] for e in events], level=[e[1] for e in events]),
        )
