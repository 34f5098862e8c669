"""The trace on disk (mambo_sim.run.storage): the same bits as in memory, nothing left behind.

Real MuJoCo runs of a second; ``BLOCK_ROWS`` and the writer's ``SEND_ROWS`` are made small so
that the block-by-block Trace and the chunked recording are exercised on a short run.
"""

from __future__ import annotations

import dataclasses
import gc
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mambo_sim.fast.jit import jit_unavailable
from mambo_sim.run import storage
from mambo_sim.run.simulate import simulate
from tests.helpers import small_scenario

# .ci/run runs this module with NUMBA_DISABLE_JIT=1 too (-m nojit): the Python paths.
pytestmark = pytest.mark.nojit

DISTURBED = """\
disturbances:
  - {kind: force, vector: [0.02, -0.01, 0.0], shape: gust, start_s: 0.3, duration_s: 0.4}
  - {kind: torque, frame: body, vector: [0.0005, 0, 0.0002], shape: sine, period_s: 0.3}
"""
# the plant effects' wrench (``RowBuffer.effects``) and the measured state
# (``RowBuffer.measured``): the compiled loop and the Python loop write both
EFFECTS = (
    DISTURBED
    + """\
plant: {motor_tau_s: 0.02, gyroscopic: true, body_drag_Ns_per_m: [0.01, 0.01, 0.02]}
"""
)
REALISTIC = (
    EFFECTS
    + """\
sensors: {delay_s: 0.005, pose_rate_hz: 30, position_noise_m: 0.005}
seed: 3
"""
)


def arrays_of(trace) -> dict[str, np.ndarray | None]:
    """Every array of a Trace by a dotted name (records, channels and signals opened up)."""
    out: dict[str, np.ndarray | None] = {}
    for f in dataclasses.fields(trace):
        v = getattr(trace, f.name)
        if v is None or isinstance(v, np.ndarray):
            out[f.name] = v
        elif hasattr(v, "_fields"):  # State, Reference, Command
            for k in v._fields:
                x = getattr(v, k)
                if k == "signals":
                    out.update({f"{f.name}.signals.{s}": x[s] for s in x})
                else:
                    out[f"{f.name}.{k}"] = x
        else:  # Channels
            out.update({f"{f.name}.{k}": x for k, x in vars(v).items()})
    return out


def assert_same_trace(a, b) -> None:
    fa, fb = arrays_of(a), arrays_of(b)
    assert fa.keys() == fb.keys()
    for name, x in fa.items():
        y = fb[name]
        if x is None or y is None:
            assert x is None and y is None, name
            continue
        assert x.dtype == y.dtype and x.shape == y.shape, name
        assert np.array_equal(x, y, equal_nan=True), name


def same_summary(a, b) -> bool:
    wall = {"wall_time_s": 0.0, "real_time_factor": 0.0}  # the clock: the one thing that differs
    return dataclasses.replace(a, **wall) == dataclasses.replace(b, **wall)


def trace_maps(directory: Path) -> list[str]:
    """This process's memory maps of trace files in ``directory`` (unlinked: "(deleted)")."""
    prefix = str(directory / storage.FILE_PREFIX)
    with open("/proc/self/maps", encoding="utf-8") as fh:
        return [line for line in fh if prefix in line]


@pytest.fixture
def small_blocks(monkeypatch):
    monkeypatch.setattr(storage, "BLOCK_ROWS", 300)  # a 1000-step run: 4 blocks, the last short


@pytest.mark.slow
@pytest.mark.parametrize(
    ("extra", "compiled", "loop"),
    [
        (DISTURBED, None, "compiled"),
        (DISTURBED, False, "python"),
        (EFFECTS, None, "compiled"),
        (EFFECTS, False, "python"),
        (REALISTIC, None, "compiled"),  # sensors and plant effects
        (REALISTIC, False, "python"),  # the same through _loop with sensors and effects
    ],
)
def test_a_trace_on_disk_is_bit_identical_to_the_trace_in_memory(
    tmp_path, small_blocks, extra, compiled, loop
):
    sc = small_scenario(extra, duration=1.0)
    if loop == "compiled" and jit_unavailable() is not None:
        pytest.skip(f"no compiled loop here: {jit_unavailable()}")
    a = simulate(sc, compiled=compiled, trace_on_disk=False)
    b = simulate(sc, compiled=compiled, trace_on_disk=True, trace_dir=tmp_path)
    assert a.summary.loop == b.summary.loop == loop
    assert_same_trace(a.trace, b.trace)
    assert same_summary(a.summary, b.summary)
    if extra is not DISTURBED:
        assert np.any(b.trace.plant_wrench_world != 0)
    if extra is REALISTIC:
        assert b.trace.measured is not None
        assert not np.array_equal(b.trace.measured.x, b.trace.state.x)  # the noise is there
    assert np.any(b.trace.disturbance.x != 0) and np.any(b.trace.disturbance.phi != 0)
    # the arrays are maps of files in tmp_path, already unlinked (nothing to see there)
    assert trace_maps(tmp_path) and all("(deleted)" in m for m in trace_maps(tmp_path))
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_the_trace_files_are_freed_with_the_result(tmp_path):
    sc = small_scenario(DISTURBED, duration=0.5)
    result = simulate(sc, trace_on_disk=True, trace_dir=tmp_path)
    x = result.trace.state.x.copy()
    assert len(trace_maps(tmp_path)) >= 5  # rows' transposed copy, thrusts, refs, time, ...
    del result
    gc.collect()
    assert trace_maps(tmp_path) == []  # unmapped: the filesystem has its space back
    assert list(tmp_path.iterdir()) == []
    assert len(x) == 500


@pytest.mark.slow
@pytest.mark.subprocess
def test_nothing_is_left_on_disk_by_a_process_killed_in_the_middle_of_a_run(tmp_path):
    code = f"""
import os, signal, sys
from mambo_sim.run.simulate import simulate
from tests.helpers import small_scenario

def progress(i, n):
    if i > n // 2:
        names = os.listdir({str(tmp_path)!r})
        print(len(names), flush=True)
        os.kill(os.getpid(), signal.SIGKILL)

simulate(small_scenario(duration=2.0), compiled=False, trace_on_disk=True,
         trace_dir={str(tmp_path)!r}, progress=progress)
"""
    root = Path(__file__).resolve().parents[1]
    r = subprocess.run(
        [sys.executable, "-c", code], cwd=root, capture_output=True, text=True, timeout=60
    )
    assert r.returncode == -9, r.stderr
    assert r.stdout.strip() == "0"  # unlinked while the run went on
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_the_recording_of_a_trace_on_disk_reads_back_identical(tmp_path, small_blocks, monkeypatch):
    from mambo_sim.recording import writer
    from mambo_sim.recording.reader import read_columns
    from mambo_sim.recording.tables import recording_tables

    sc = small_scenario(DISTURBED, duration=1.0)
    a = simulate(sc, trace_on_disk=False)
    (tmp_path / "traces").mkdir()
    b = simulate(sc, trace_on_disk=True, trace_dir=tmp_path / "traces")
    writer.write_recording(tmp_path / "memory.rrd", [a])
    monkeypatch.setattr(writer, "SEND_ROWS", 170)  # 1000 rows in 6 calls a series
    calls = []
    real = writer.send_scalar_rows

    def counted(rec, entity, values, index):
        calls.append((entity, len(values)))
        real(rec, entity, values, index)

    monkeypatch.setattr(writer, "send_scalar_rows", counted)
    writer.write_recording(tmp_path / "disk.rrd", [b])
    rows = [k for e, k in calls if e == "/attitude/roll"]
    assert len(rows) == 6 and max(rows) <= 170, rows
    ca, sa, _ = read_columns(tmp_path / "memory.rrd")
    cb, sb, _ = read_columns(tmp_path / "disk.rrd")
    assert ca.keys() == cb.keys()
    for key, col in ca.items():  # the same stored rows (kept_rows) and values, series by series
        assert np.array_equal(col.t, cb[key].t), key
        if "Scalars" in key[1] or "Transform3D" in key[1]:
            assert np.array_equal(col.numpy(), cb[key].numpy(), equal_nan=True), key
        else:  # text, colours, ...: as Python values
            assert col.rows() == cb[key].rows(), key
    assert sa.keys() == sb.keys()
    ta, tb = recording_tables(tmp_path / "memory.rrd"), recording_tables(tmp_path / "disk.rrd")
    (table_a,), (table_b,) = ta.values(), tb.values()
    assert table_a.equals(table_b)
    assert np.array_equal(
        table_a.column("attitude/roll/phi").to_numpy(), np.degrees(a.trace.state.phi)
    )


def test_a_disk_store_reserves_fresh_files_and_names_what_is_missing(tmp_path):
    from mambo_sim.errors import ResourceError

    (tmp_path / "mine.bin").write_bytes(b"keep")
    store = storage.TraceStore(tmp_path)
    a = store.zeros((1000, 7))
    a[:] = 1.5
    assert a.flags.c_contiguous and a.flags.writeable and a.dtype == np.float64
    assert store.disk_bytes == 1000 * 7 * 8
    assert [p.name for p in tmp_path.iterdir()] == ["mine.bin"]
    assert (tmp_path / "mine.bin").read_bytes() == b"keep"
    with pytest.raises(ResourceError, match="cannot create the trace's files there"):
        storage.TraceStore(tmp_path / "missing").zeros(10)


def test_the_disk_estimate_covers_what_a_run_writes(tmp_path, monkeypatch):
    """memory.footprint's disk bytes against what the run's store really reserved."""
    from mambo_sim.run import memory
    from mambo_sim.run import simulate as simulate_module

    stores = []
    real = simulate_module._trace_store

    def keep(*args, **kwargs):
        stores.append(real(*args, **kwargs))
        return stores[-1]

    monkeypatch.setattr(simulate_module, "_trace_store", keep)
    loops = [False, None] if jit_unavailable() is None else [False]  # Python, compiled
    for extra in (DISTURBED, REALISTIC):
        sc = small_scenario(extra, duration=0.3)
        for compiled in loops:
            res = simulate(sc, trace_on_disk=True, trace_dir=tmp_path, compiled=compiled)
            used = stores[-1].disk_bytes
            estimate = memory.footprint(sc, compiled=res.summary.loop == "compiled").disk_bytes
            assert used <= estimate <= 1.25 * used, (extra, res.summary.loop, used, estimate)
            # what a caller that cannot know the loop gets covers both
            assert memory.footprint(sc).disk_bytes >= used


def mambo(*args: str, cwd: Path, env: dict) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "mambo_sim.cli", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )


SHORT = """\
name: short
duration_s: 2
frame: paper
initial: {position_m: [0, 0, -0.8]}
reference:
  waypoints:
    - {t_s: 0.5, position_m: [-0.1, 0.1, -0.8]}
"""


@pytest.mark.slow
@pytest.mark.subprocess
def test_cli_puts_the_trace_on_disk_when_only_that_fits_and_says_so(tmp_path):
    (tmp_path / "s.yaml").write_text(SHORT)
    traces = tmp_path / "traces"
    traces.mkdir()
    env = dict(os.environ, MAMBO_SIM_TRACE_DIR=str(traces))
    env.pop("MAMBO_SIM_MEMORY_LIMIT", None)
    r = mambo(
        "run", "s.yaml", "--no-record", "--summary-json", "memory.json", cwd=tmp_path, env=env
    )
    assert r.returncode == 0, r.stderr
    assert "trace on disk" not in r.stderr
    # 2000 steps: about 67 MB in memory, 64.5 MB with the trace on disk (run/memory.py)
    limit = dict(env, MAMBO_SIM_MEMORY_LIMIT="66M")
    r = mambo(
        "run", "s.yaml", "--no-record", "--summary-json", "disk.json", cwd=tmp_path, env=limit
    )
    assert r.returncode == 0, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if "trace on disk" in ln]
    assert len(lines) == 1 and f"trace on disk: {traces}, about " in lines[0], r.stderr
    assert "more than" not in lines[0] and "of MAMBO_SIM_MEMORY_LIMIT" in lines[0]
    r = mambo(
        "run",
        "s.yaml",
        "--no-record",
        "--trace-on-disk",
        "--summary-json",
        "asked.json",
        cwd=tmp_path,
        env=env,
    )
    assert r.returncode == 0 and "(asked)" in r.stderr, r.stderr

    def summary(name):
        s = json.loads((tmp_path / name).read_text())
        s.pop("wall_time_s")
        s.pop("real_time_factor")
        return s

    assert summary("memory.json") == summary("disk.json") == summary("asked.json")
    assert list(traces.iterdir()) == []


@pytest.mark.slow
@pytest.mark.subprocess
def test_cli_compare_and_check_keep_their_traces_on_disk_when_asked(tmp_path):
    expect = "expect:\n  bounded_ude:\n    crashed: {equals: false}\n"
    (tmp_path / "s.yaml").write_text(SHORT + expect)
    traces = tmp_path / "traces"
    traces.mkdir()
    env = dict(os.environ, MAMBO_SIM_TRACE_DIR=str(traces))
    env.pop("MAMBO_SIM_MEMORY_LIMIT", None)
    r = mambo(
        "compare",
        "s.yaml",
        "--controllers",
        "bounded_ude,ude",
        "--no-record",
        "--trace-on-disk",
        "--summary-json",
        "c.json",
        cwd=tmp_path,
        env=env,
    )
    assert r.returncode == 0, r.stderr
    # both runs are kept together: one line for both traces' files
    line = [ln for ln in r.stderr.splitlines() if "trace on disk" in ln]
    assert len(line) == 1 and "(asked)" in line[0], r.stderr
    assert [s["controller"] for s in json.loads((tmp_path / "c.json").read_text())] == [
        "bounded_ude",
        "ude",
    ]
    r = mambo("check", "s.yaml", "--trace-on-disk", cwd=tmp_path, env=env)
    assert r.returncode == 0 and r.stderr.count("trace on disk") == 1, r.stderr
    assert list(traces.iterdir()) == []


@pytest.mark.slow
@pytest.mark.subprocess
def test_cli_refuses_a_run_that_fits_neither_in_memory_nor_on_disk(tmp_path):
    (tmp_path / "s.yaml").write_text(SHORT)
    env = dict(os.environ, MAMBO_SIM_MEMORY_LIMIT="1M", MAMBO_SIM_TRACE_DIR=str(tmp_path))
    r = mambo("run", "s.yaml", "-o", "x.rrd", cwd=tmp_path, env=env)
    assert r.returncode == 2, r.stderr
    line = r.stderr.strip()
    assert "\n" not in line, line
    assert "s.yaml: duration_s: a run of 2000 steps with its recording needs about" in line
    assert "of memory and" in line and "of disk with its trace on disk (or" in line, line
    assert "of memory with it in memory): there are 1.0 MB of MAMBO_SIM_MEMORY_LIMIT" in line
    assert f"free in {tmp_path}" in line, line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.yaml"]
    env = dict(os.environ, MAMBO_SIM_TRACE_DIR=str(tmp_path / "nowhere"))
    r = mambo("run", "s.yaml", "--no-record", "--trace-on-disk", cwd=tmp_path, env=env)
    assert (
        r.returncode == 2
        and "nowhere: the trace directory (MAMBO_SIM_TRACE_DIR) is not a writable directory"
        in r.stderr
    ), r.stderr
