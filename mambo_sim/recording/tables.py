"""Time series as tables: a recording's runs (or a Trace) as pyarrow Tables; CSV/Parquet/NPZ.

One table per run, one row per physics step.  The first column is ``sim_time`` (s); every
scalar series of the recording follows, named ``<entity>/<series>`` without the run's prefix
(``attitude/roll/phi``, ``rotors/speed/w1``), in the recording's units, which each Arrow
field carries as metadata (``unit``).  Series stored with their constant runs left out
(writer.kept_rows) are restored exactly by interpolation; series with their own times
(the camera's frames) have NaN between their samples.  pyarrow comes with rerun-sdk;
pandas is used only by ``to_pandas`` and only if installed.
"""

from __future__ import annotations

import contextlib
import json
import os
import uuid
from collections.abc import Sequence
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from mambo_sim.errors import RecordingError

TIME_COLUMN = "sim_time"
FORMATS = {".csv": "csv", ".parquet": "parquet", ".npz": "npz"}


def _column_name(entity: str, name: str, prefix: str) -> str:
    if prefix and entity.startswith(prefix + "/"):
        entity = entity[len(prefix) :]
    return f"{entity.strip('/')}/{name}"


def make_table(
    t: np.ndarray,
    columns: Sequence[tuple[str, str, np.ndarray]],
    *,
    metadata: dict[str, str] | None = None,
):
    """A pyarrow Table: ``sim_time`` then ``(name, unit, values)`` columns (float64)."""
    import pyarrow as pa

    fields = [pa.field(TIME_COLUMN, pa.float64(), metadata={"unit": "s"})]
    arrays = [pa.array(np.asarray(t, dtype=np.float64))]
    for name, unit, values in columns:
        fields.append(pa.field(name, pa.float64(), metadata={"unit": unit}))
        arrays.append(pa.array(np.asarray(values, dtype=np.float64)))
    return pa.Table.from_arrays(arrays, schema=pa.schema(fields, metadata=metadata))


def units(table) -> dict[str, str]:
    """Column name -> unit of a table made here."""
    return {f.name: (f.metadata or {}).get(b"unit", b"").decode() for f in table.schema}


def trace_table(trace):
    """A Trace (mambo_sim.run.simulate) as the table a recording of it exports (the same
    columns and values, without the bounds, which belong to the scenario)."""
    from mambo_sim.recording.writer import scalar_groups

    groups = scalar_groups(SimpleNamespace(trace=trace), "", (0, 0, 0), "")
    cols = [
        (_column_name(g.entity, key, ""), g.unit, g.values[:, i])
        for g in groups
        for i, key in enumerate(g.keys)
    ]
    return make_table(np.asarray(trace.t, dtype=float), cols)


def recording_tables(path: Path) -> dict[str, Any]:
    """Every run of a recording as a table, by controller name (in the recording's order)."""
    from mambo_sim.recording.reader import inspect_recording

    ins = inspect_recording(Path(path))
    if not ins.runs:
        raise RecordingError(f"{path}: no mambo-sim runs in it (no embedded summary)")
    layout = _layout(ins)
    layout_entities = set(layout)
    order = {e: i for i, e in enumerate(layout)}  # the writer's order: figures first
    prefixes = [r.get("prefix") or "" for r in ins.runs]
    tables: dict[str, Any] = {}
    for run, prefix in zip(ins.runs, prefixes, strict=True):
        others = [p for p in prefixes if p and p != prefix]
        keys = [k for k in ins.series if not any(k.startswith(p + "/") for p in others)]
        keys.sort(key=lambda k: order.get(k.split("[", 1)[0], len(order)))  # stable
        t = _step_times(ins, prefix)
        cols = []
        for k in keys:
            entity, name = k[:-1].split("[", 1)
            if entity in layout_entities:
                values = ins.resample(k, t) if len(ins.times[k]) else np.full(len(t), np.nan)
            else:  # own sample times: exact where they fall on a step, NaN elsewhere
                values = np.full(len(t), np.nan)
                ns_t = np.rint(t * 1e9).astype(np.int64)
                ns_k = np.rint(ins.times[k] * 1e9).astype(np.int64)
                idx = np.searchsorted(ns_t, ns_k)
                ok = (idx < len(t)) & (ns_t[np.minimum(idx, len(t) - 1)] == ns_k)
                values[idx[ok]] = ins.series[k][ok]
            cols.append((_column_name(entity, name, prefix), ins.units.get(k, ""), values))
        name = str(run.get("controller") or f"run{len(tables) + 1}")
        while name in tables:
            name += "_"
        tables[name] = make_table(
            t,
            cols,
            metadata={
                "scenario": str(run.get("scenario", "")),
                "controller": str(run.get("controller")),
                "source": str(path),
            },
        )
    return tables


def _layout(ins) -> dict[str, Any]:
    from mambo_sim.recording.entities import PROPERTY

    raw = ins.static.get((f"/__properties/{PROPERTY}", "series"))
    if isinstance(raw, list):
        raw = raw[0] if raw else None
    return json.loads(raw) if raw else {}


def _step_times(ins, prefix: str) -> np.ndarray:
    """The run's physics-step times: dt from the summary, the span of its series."""
    run = next(r for r in ins.runs if (r.get("prefix") or "") == prefix)
    steps = int(run["summary"].get("steps") or 0)
    sim_time = float(run["summary"].get("sim_time_s") or 0.0)
    dt = sim_time / steps if steps else 0.0
    t = np.arange(steps) * dt
    return np.rint(t * 1e9) * 1e-9  # whole ns, as stored


# --- files -------------------------------------------------------------------------------------


def export_paths(out: Path, names: Sequence[str]) -> dict[str, Path]:
    """Where each run goes: ``out`` itself for one run (or any number in one .npz);
    ``<stem>-<controller><suffix>`` per run of a comparison in CSV or Parquet."""
    out = Path(out)
    if out.suffix not in FORMATS:
        raise RecordingError(
            f"{out}: expected a file name ending in {', '.join(FORMATS)} (the format follows it)"
        )
    if len(names) == 1 or out.suffix == ".npz":
        return {n: out for n in names}
    return {n: out.with_name(f"{out.stem}-{n}{out.suffix}") for n in names}


def write_tables(tables: dict[str, Any], out: Path, *, overwrite: bool = False) -> list[Path]:
    """Write ``tables`` (name -> Table) to ``out`` in the format its suffix names; return the
    files written.  An existing file is only replaced with ``overwrite``; each file is
    written under a temporary name and renamed."""
    from mambo_sim.recording.writer import check_new_file

    paths = export_paths(out, list(tables))
    targets = sorted(set(paths.values()))
    for p in targets:
        check_new_file(p, suffixes=tuple(FORMATS), kind="table", overwrite=overwrite)
    try:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RecordingError(f"{out}: cannot create its folder ({exc.strerror})") from None
    fmt = FORMATS[Path(out).suffix]
    if fmt == "npz":
        _atomic(Path(out), lambda tmp: _write_npz(tables, tmp))
        return [Path(out)]
    for name, table in tables.items():
        writer = _write_csv if fmt == "csv" else _write_parquet
        _atomic(paths[name], lambda tmp, tb=table, w=writer: w(tb, tmp))
    return targets


def _atomic(path: Path, write) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        write(tmp)
        os.replace(tmp, path)
    except OSError as exc:
        raise RecordingError(f"{path}: cannot write ({exc.strerror or exc})") from None
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()


def _write_csv(table, path: Path) -> None:
    """CSV with the unit in each header, ``name [unit]``; full float64 precision."""
    import pyarrow.csv as pcsv

    u = units(table)
    header = table.rename_columns([f"{n} [{u[n]}]" if u[n] else n for n in table.column_names])
    pcsv.write_csv(header, str(path))


def _write_parquet(table, path: Path) -> None:
    import pyarrow.parquet as pq

    pq.write_table(table, str(path))


def _write_npz(tables: dict[str, Any], path: Path) -> None:
    """One array per column, keyed ``<column>`` (one run) or ``<controller>/<column>``; the
    key ``units`` holds a JSON object of key -> unit."""
    arrays: dict[str, np.ndarray] = {}
    unit_of: dict[str, str] = {}
    for name, table in tables.items():
        u = units(table)
        for col in table.column_names:
            key = col if len(tables) == 1 else f"{name}/{col}"
            arrays[key] = table.column(col).to_numpy()
            unit_of[key] = u[col]
    arrays["units"] = np.array(json.dumps(unit_of))
    with open(path, "wb") as f:
        # mypy matches **arrays against savez's allow_pickle: bool too (a stub limitation)
        np.savez(f, **arrays)  # type: ignore[arg-type]


def to_pandas(table):
    """``table.to_pandas()``, with a clear error when pandas is not installed."""
    try:
        import pandas  # noqa: F401
    except ImportError:
        raise RecordingError(
            "to_pandas needs pandas (pip install pandas); to_arrow does not"
        ) from None
    return table.to_pandas()
