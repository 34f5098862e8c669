"""Memory of long runs, in memory and with the trace on disk (docs/performance.md, "Memory").

    python benchmarks/memory.py [--durations 60,180] [--record] [--hour] [--where W] [--json FILE]

Another commit's code, with this script: ``git worktree add /tmp/before COMMIT`` and
``PYTHONPATH=/tmp/before python benchmarks/memory.py ...`` (the child runs inherit it).

Each configuration is one `mambo-sim run scenarios/three_waypoint.yaml --set duration_s=D`
process (--no-record, or a recording to a temporary file with --record; --trace-on-disk for
the disk rows, the files in a temporary MAMBO_SIM_TRACE_DIR).  This process polls the child's
/proc/<pid>/status every 20 ms: VmHWM (the kernel's peak resident set, which counts the pages
of the mapped trace files the child has touched) and the peak of RssAnon (anonymous memory:
what the run needs in RAM; the mapped file pages are page cache the kernel writes back and
drops under memory pressure), and the peak disk the trace files take (the sizes of their
maps in /proc/<pid>/maps: they are unlinked, and reserved in full).  Per-step figures are
slopes between two durations, which removes the fixed cost (interpreter, MuJoCo, numba).

``--hour`` adds the one-hour flight (3.6 million steps) in memory and on disk, and on disk
with its recording (a 1.5 GB .rrd): about a minute each on a lightly loaded 2-core machine.
Not a test: nothing fails here.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "three_waypoint.yaml"


def status(pid: int) -> dict[str, int]:
    """VmHWM, RssAnon, RssFile, RssShmem of a process, bytes."""
    out = {}
    with open(f"/proc/{pid}/status", encoding="ascii") as fh:
        for line in fh:
            key, _, rest = line.partition(":")
            if key in ("VmHWM", "RssAnon", "RssFile", "RssShmem"):
                out[key] = int(rest.split()[0]) * 1024
    return out


def mapped_trace_bytes(pid: int, traces: Path) -> int:
    """Bytes of the trace files a process maps (they are unlinked: only the maps show them;
    each file is reserved in full when it is made, so this is the disk they take)."""
    total = 0
    with open(f"/proc/{pid}/maps", encoding="utf-8") as fh:
        for line in fh:
            if str(traces) in line:
                lo, hi = line.split()[0].split("-")
                total += int(hi, 16) - int(lo, 16)
    return total


def measure(duration_s: float, *, disk: bool, record: bool) -> dict:
    with tempfile.TemporaryDirectory(prefix="mambo-mem-") as tmp:
        traces = Path(tmp) / "traces"
        traces.mkdir()
        env = dict(os.environ, MAMBO_SIM_TRACE_DIR=str(traces))
        env.pop("MAMBO_SIM_MEMORY_LIMIT", None)
        args = [
            sys.executable,
            "-m",
            "mambo_sim.cli",
            "run",
            str(SCENARIO),
            "-q",
            "--set",
            f"duration_s={duration_s:g}",
        ]
        args += ["-o", str(Path(tmp) / "run.rrd")] if record else ["--no-record"]
        if disk:
            args.append("--trace-on-disk")
        start = time.perf_counter()
        proc = subprocess.Popen(
            args, env=env, cwd=tmp, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        peak = {"VmHWM": 0, "RssAnon": 0, "RssFile": 0, "RssShmem": 0, "disk_bytes": 0}
        while proc.poll() is None:
            try:
                s = status(proc.pid)
            except (OSError, ValueError):
                break
            for k, v in s.items():
                peak[k] = max(peak[k], v)
            with contextlib.suppress(OSError):
                peak["disk_bytes"] = max(peak["disk_bytes"], mapped_trace_bytes(proc.pid, traces))
            time.sleep(0.02)
        _, err = proc.communicate()
        wall = time.perf_counter() - start
        if proc.returncode not in (0, 1):
            raise RuntimeError(f"{args}: exit {proc.returncode}: {err.strip()}")
        rrd = (Path(tmp) / "run.rrd").stat().st_size if record else 0
    steps = round(duration_s * 1000)
    return {
        "duration_s": duration_s,
        "steps": steps,
        "disk": disk,
        "record": record,
        "wall_s": round(wall, 2),
        "rrd_bytes": rrd,
        **peak,
        "stderr": [ln for ln in err.splitlines() if "trace on disk" in ln],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--durations", default="60,180", help="two flight lengths, s (slopes)")
    ap.add_argument("--record", action="store_true", help="also with a recording")
    ap.add_argument("--hour", action="store_true", help="also the one-hour flight")
    ap.add_argument(
        "--where",
        choices=("both", "memory", "disk"),
        default="both",
        help="the trace in memory, on disk, or both (default); memory alone for "
        "code before --trace-on-disk (41d40cb)",
    )
    ap.add_argument("--json", help="write every row to this file")
    opts = ap.parse_args()
    d1, d2 = (float(v) for v in opts.durations.split(","))
    rows = []
    for record in (False, True) if opts.record else (False,):
        for disk in {"both": (False, True), "memory": (False,), "disk": (True,)}[opts.where]:
            a = measure(d1, disk=disk, record=record)
            b = measure(d2, disk=disk, record=record)
            rows += [a, b]
            ds = b["steps"] - a["steps"]
            where = "disk" if disk else "memory"
            print(
                f"trace in {where:6s} record={record!s:5s}: per step VmHWM "
                f"{(b['VmHWM'] - a['VmHWM']) / ds:6.0f} B, RssAnon "
                f"{(b['RssAnon'] - a['RssAnon']) / ds:6.0f} B, disk "
                f"{(b['disk_bytes'] - a['disk_bytes']) / ds:6.0f} B; at {d2:g} s: VmHWM "
                f"{b['VmHWM'] / 2**20:.0f} MB, RssAnon {b['RssAnon'] / 2**20:.0f} MB, "
                f"wall {b['wall_s']} s",
                flush=True,
            )
    if opts.hour:
        for disk, record in ((False, False), (True, False), (True, True)):
            h = measure(3600.0, disk=disk, record=record)
            rows.append(h)
            print(
                f"one hour, trace in {'disk' if disk else 'memory'}, record={record}: wall "
                f"{h['wall_s']} s, rrd {h['rrd_bytes'] / 2**30:.2f} GB, "
                f"VmHWM {h['VmHWM'] / 2**30:.2f} GB, RssAnon {h['RssAnon'] / 2**30:.2f} GB, "
                f"RssFile {h['RssFile'] / 2**30:.2f} GB, disk {h['disk_bytes'] / 2**30:.2f} GB "
                f"{h['stderr']}",
                flush=True,
            )
    if opts.json:
        Path(opts.json).write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
