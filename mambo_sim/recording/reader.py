"""Reading a finished .rrd back: columns by entity and field, embedded summaries, ``inspect``."""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mambo_sim.errors import RecordingError
from mambo_sim.files import special_file
from mambo_sim.recording.entities import PROPERTY, TIMELINE
from mambo_sim.run.metrics import format_measured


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
            out.append(
                f"  {e:<{w}}  {', '.join(kinds)}" + (f"  ({rows} rows)" if rows else "  (static)")
            )
        out.append(
            f"scalar series ({len(self.series)}; count = stored points: rows inside a "
            "constant run are not stored):"
        )
        w = max((len(k) for k in self.series), default=10)
        out.append(
            f"  {'series':<{w}}  {'unit':>7} {'count':>7} {'min':>11} {'max':>11} {'final':>11}"
        )
        for k in self.series:
            v = self.series[k]
            fin = v[np.isfinite(v)]
            lo, hi = (f"{fin.min():11.5g}", f"{fin.max():11.5g}") if len(fin) else ("-", "-")
            last = f"{v[-1]:11.5g}" if len(v) else "-"
            out.append(
                f"  {k:<{w}}  {self.units.get(k, ''):>7} {len(v):7d} {lo:>11} {hi:>11} {last:>11}"
            )
        for run in self.runs:
            out.append(f"summary of {run.get('controller')} ({run.get('prefix') or '/'}):")
            for key, val in run["summary"].items():
                if key == "expectations":
                    for e in val:
                        measured = format_measured(e.get("value"), e.get("limit"))
                        out.append(
                            f"  {'PASS' if e.get('passed') else 'FAIL'}: {e.get('name')} "
                            f"(measured {measured})"
                        )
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
    kind = special_file(path)
    if kind is not None:  # a FIFO would block the open until a writer comes, for ever
        raise RecordingError(f"{path}: is {kind}, not a .rrd recording file")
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
    names: list[str] = []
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
        full = np.concatenate(
            [
                np.pad(
                    m,
                    ((0, 0), (0, k - m.shape[1]), (0, width - m.shape[2])),
                    constant_values=np.nan,
                )
                for m in mats
            ]
        )[self.order]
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
