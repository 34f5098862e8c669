"""Instruction counts of one flight, for comparing two trees when the machine's load moves
wall-clock ratios by more than the effect (docs/performance.md, issue 27's pipeline).

    python benchmarks/instructions.py [--flight b|bpy|rpy|pd] [--runs 1] [--tree DIR]

Runs a child process under valgrind's callgrind (``valgrind`` and ``callgrind_control`` on
PATH; exit 2 without them) with counting off; the child imports the tree (``--tree``,
default this checkout, put first on PYTHONPATH), flies the flight twice to warm up (numba's
code loaded from a cache of its own, built for ``haswell`` so that two machines compile the
same code), then says READY; counting is switched on from outside for ``--runs`` flights
and off again, and the counts are dumped.  Printed: the instructions of those flights, and
the part spent inside ``mj_step`` (the physics: the same in two trees that fly the same
flight, so the rest is the loop's own).

Flights: ``b`` three_waypoint with the compiled loop (B in benchmarks/run.py), ``bpy`` the
same with ``compiled=False`` (Bpy), ``rpy`` realistic_three_waypoint with ``compiled=False``
(Rpy), ``pd`` three_waypoint flown by examples/compiled_pd.py on the compiled loop (Bpd).
Minutes under valgrind: the warm-up imports dominate.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FLIGHTS = ("b", "bpy", "rpy", "pd")


def _child(tree: Path, flight: str, runs: int, go: Path) -> int:
    """Inside valgrind: warm up, wait for ``go``, fly ``runs`` times, wait for go to vanish."""
    import warnings

    sys.path.insert(0, str(tree))
    from mambo_sim.run.simulate import simulate
    from mambo_sim.scenario.spec import load_scenario

    warnings.simplefilter("ignore")  # a plug-in without an expect block says so each run
    name = "realistic_three_waypoint.yaml" if flight == "rpy" else "three_waypoint.yaml"
    scenario = load_scenario(tree / "scenarios" / name)
    kw: dict = {"compiled": False} if flight in ("bpy", "rpy") else {}
    if flight == "pd":
        sys.path.insert(0, str(tree / "examples"))
        from compiled_pd import CompiledPD

        kw = {"controller": CompiledPD}
    for _ in range(2):
        simulate(scenario, **kw)
    print("READY", flush=True)
    while not go.exists():
        time.sleep(0.1)
    for _ in range(runs):
        result = simulate(scenario, **kw)
    print("DONE", result.summary.loop, flush=True)
    while go.exists():
        time.sleep(0.1)
    return 0


def _wait_for(proc: subprocess.Popen, word: str) -> str:
    assert proc.stdout is not None
    while True:
        line = proc.stdout.readline()
        if not line:
            raise SystemExit(f"the child under valgrind ended before {word} (rc {proc.wait()})")
        if line.startswith(word):
            return line.strip()


def _counts(path: Path) -> tuple[int, int | None]:
    """(total instructions, inclusive instructions of mj_step) of one callgrind dump, as
    callgrind_annotate reads it."""
    ann = subprocess.run(
        ["callgrind_annotate", "--inclusive=yes", str(path)],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    total, mj = None, None
    for line in ann.splitlines():
        m = re.match(r"\s*([\d,]+)\s", line)
        if m is None:
            continue
        n = int(m.group(1).replace(",", ""))
        if "PROGRAM TOTALS" in line:
            total = n
        elif mj is None and re.search(r"\bmj_step\b", line):
            mj = n
    if total is None:
        raise SystemExit(f"callgrind_annotate gave no PROGRAM TOTALS for {path}")
    return total, mj


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--flight", choices=FLIGHTS, default="b")
    ap.add_argument("--runs", type=int, default=1, help="flights counted")
    ap.add_argument("--tree", type=Path, default=ROOT, help="the checkout to count")
    ap.add_argument("--child", metavar="GO", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    tree = args.tree.resolve()
    if args.child:
        return _child(tree, args.flight, args.runs, Path(args.child))
    if not (shutil.which("valgrind") and shutil.which("callgrind_control")):
        print(
            "benchmarks/instructions.py: needs valgrind and callgrind_control on PATH",
            file=sys.stderr,
        )
        return 2
    with tempfile.TemporaryDirectory(prefix="mambo-instr-") as tmp:
        go, out = Path(tmp) / "go", Path(tmp) / "cg.out"
        env = dict(
            os.environ,
            NUMBA_CPU_NAME="haswell",
            MAMBO_SIM_CACHE_DIR=str(Path(tmp) / "cache"),
            PYTHONPATH=str(tree),
        )
        cmd = [
            "valgrind",
            "--tool=callgrind",
            "--instr-atstart=no",
            f"--callgrind-out-file={out}",
            sys.executable,
            str(Path(__file__).resolve()),
            "--flight",
            args.flight,
            "--runs",
            str(args.runs),
            "--tree",
            str(tree),
            "--child",
            str(go),
        ]
        proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, text=True)
        try:
            _wait_for(proc, "READY")
            pid = str(proc.pid)
            subprocess.run(["callgrind_control", "-i", "on", pid], check=True, capture_output=True)
            go.touch()
            done = _wait_for(proc, "DONE")
            subprocess.run(["callgrind_control", "-i", "off", pid], check=True, capture_output=True)
            subprocess.run(["callgrind_control", "-d", pid], check=True, capture_output=True)
            go.unlink()
            proc.wait()
        finally:
            if proc.poll() is None:
                proc.kill()
        dumps = sorted(Path(tmp).glob("cg.out.*"))
        if not dumps:
            raise SystemExit("callgrind wrote no dump")
        total, mj = _counts(dumps[0])
    loop = done.split(" ", 1)[1] if " " in done else "?"
    print(f"flight {args.flight} ({args.runs} run(s), loop {loop}), tree {tree}:")
    print(f"  instructions: {total:,}")
    if mj is not None:
        print(f"  inside mj_step: {mj:,}; the rest: {total - mj:,}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
