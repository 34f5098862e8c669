"""Every shipped scenario's summary, for every built-in design, on every loop that flies it.

    python benchmarks/summaries.py write FILE.json [--only NAME,...] [--no-vision]
    python benchmarks/summaries.py compare BEFORE.json AFTER.json

Issue 27's constraint: a change of the step loops must leave every summary as it was.
``write`` flies each ``scenarios/*.yaml`` with each of ``controllers.BUILTIN_CONTROLLERS``
(the scenario's own ``controller.params`` only for its own design, as ``mambo-sim run
--controller`` does) on the compiled loop (where it can fly it), the Python loop
(``compiled=False``) and the Batch (``campaigns.batch.simulate_batch``, where the scenario
batches), and writes ``Summary.to_json()`` of each (without ``wall_time_s`` and
``real_time_factor``, which are timings) with a SHA-256 of the trace's arrays (state,
command, thrusts, qpos, wrench: the bits, not only the summary).  A controller that fails
records its error message.  ``compare`` says which entries differ, field by field, and
exits 1 if any does: equal means equal, to the last bit of every float.

It runs with numpy's SIMD transcendental functions off
(``campaigns.batch_executor.exact_numpy_env``, re-executing itself), as the Batch
executor's workers do, so that the Batch's summaries are ``simulate()``'s bit for bit and
any difference is a change.  Vision flights are
deterministic on one machine (rendering and OpenCV depend on the CPU), so compare files
written on the same machine.  Not a test: 300 flights take minutes.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:  # `python benchmarks/summaries.py` from a checkout
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from controllers import BUILTIN_CONTROLLERS  # noqa: E402
from mambo_sim import load_scenario, simulate  # noqa: E402
from mambo_sim.errors import MamboSimError  # noqa: E402

TIMINGS = ("wall_time_s", "real_time_factor")


def trace_digest(trace) -> str:
    """SHA-256 of the trace's per-step arrays, in a fixed order."""
    h = hashlib.sha256()
    arrays = [
        *trace.state,
        *(a for a in trace.command if isinstance(a, np.ndarray)),
        trace.thrust_cmd_N,
        trace.thrust_N,
        trace.qpos,
        trace.wrench_world,
    ]
    if trace.measured is not None:
        arrays.extend(trace.measured)
    if trace.plant_wrench_world is not None:
        arrays.append(trace.plant_wrench_world)
    for a in arrays:
        h.update(np.ascontiguousarray(a, dtype=float).tobytes())
    return h.hexdigest()


def entry(result=None, error: BaseException | None = None) -> dict:
    if error is not None:
        out = {"error": f"{type(error).__name__}: {error}"}
        result = getattr(error, "result", None)
        if result is None:
            return out
    else:
        out = {}
    summary = {k: v for k, v in result.summary.to_json().items() if k not in TIMINGS}
    out.update(summary=summary, trace_sha256=trace_digest(result.trace))
    return out


def fly(scenario, name: str, loop: str) -> dict:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            if loop == "batch":
                from mambo_sim.campaigns.batch import simulate_batch

                ((_, res),) = list(simulate_batch([scenario], controller=name))
                if isinstance(res, BaseException):
                    return entry(error=res)
                return entry(res)
            return entry(simulate(scenario, controller=name, compiled=loop == "compiled"))
        except MamboSimError as exc:
            return entry(error=exc)


def loops_of(scenario, name: str) -> list[str]:
    """The loops that fly this scenario with this design (never a silent fallback)."""
    from mambo_sim.run.controllers import build_controller, controller_context

    try:  # the one place (issue 27), or where the commit before it had them
        from mambo_sim.run.eligibility import batch_ineligibility
        from mambo_sim.run.eligibility import compiled_ineligibility as ineligibility
    except ImportError:
        from mambo_sim.campaigns.batch import batch_ineligibility
        from mambo_sim.fast.loop import ineligibility

    loops = []
    ctrl = build_controller(name, controller_context(scenario), {}, where="controller")
    if ineligibility(ctrl, vision=scenario.vision is not None) is None:
        loops.append("compiled")
    loops.append("python")
    if batch_ineligibility(scenario, name) is None:
        loops.append("batch")
    return loops


def write(path: Path, only: set[str] | None, vision: bool) -> None:
    out: dict[str, dict] = {}
    files = sorted((ROOT / "scenarios").glob("*.yaml"))
    partial = path.with_name(path.name + ".partial")  # what is flown so far, after each flight
    start = time.perf_counter()
    for f in files:
        if only and f.stem not in only:
            continue
        scenario = load_scenario(f)
        if scenario.vision is not None and not vision:
            continue
        for name in BUILTIN_CONTROLLERS:
            for loop in loops_of(scenario, name):
                key = f"{f.stem}|{name}|{loop}"
                t0 = time.perf_counter()
                out[key] = fly(scenario, name, loop)
                print(f"{key}: {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)
                partial.write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")
    path.write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")
    partial.unlink()
    print(f"{len(out)} flights in {time.perf_counter() - start:.0f} s -> {path}", file=sys.stderr)


def compare(before: Path, after: Path) -> int:
    a, b = json.loads(before.read_text()), json.loads(after.read_text())
    bad = 0
    for key in sorted(set(a) | set(b)):
        if key not in a or key not in b:
            print(f"{key}: only in {before if key in a else after}")
            bad += 1
            continue
        if a[key] == b[key]:
            continue
        bad += 1
        ea, eb = a[key], b[key]
        for field in sorted(set(ea) | set(eb)):
            if field == "summary" and field in ea and field in eb:
                for k in sorted(set(ea[field]) | set(eb[field])):
                    if ea[field].get(k) != eb[field].get(k):
                        print(f"{key}: summary.{k}: {ea[field].get(k)!r} != {eb[field].get(k)!r}")
            elif ea.get(field) != eb.get(field):
                print(f"{key}: {field}: {ea.get(field)!r} != {eb.get(field)!r}")
    print(f"{len(set(a) & set(b))} common entries, {bad} differ")
    return 1 if bad else 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    w = sub.add_parser("write", help="fly everything, write FILE")
    w.add_argument("file", type=Path)
    w.add_argument("--only", default=None, help="comma-separated scenario names")
    w.add_argument("--no-vision", action="store_true", help="leave the vision scenarios out")
    c = sub.add_parser("compare", help="exit 1 if two files differ")
    c.add_argument("before", type=Path)
    c.add_argument("after", type=Path)
    args = ap.parse_args(argv)
    if args.cmd == "write":
        only = set(args.only.split(",")) if args.only else None
        write(args.file, only, not args.no_vision)
        return 0
    return compare(args.before, args.after)


if __name__ == "__main__":
    if "NPY_DISABLE_CPU_FEATURES" not in os.environ:  # exact numpy, as the Batch's workers
        try:
            from mambo_sim.campaigns.batch_executor import exact_numpy_env
        except ImportError:  # a checkout from before the split (a baseline commit)
            from mambo_sim.campaigns.batch import exact_numpy_env

        os.execve(sys.executable, [sys.executable, *sys.argv], exact_numpy_env())
    sys.exit(main())
