"""Grid and Monte Carlo campaigns: many variants of one scenario, run in parallel.

A variant is the scenario with a few ``--set`` assignments.  ``--grid PATH=v1,v2,...`` gives
each PATH a list of values (YAML scalars); ``--random PATH=normal(mu,sigma)`` or
``uniform(lo,hi)`` draws values.  The combination rule:

* grid points are the Cartesian product of the ``--grid`` options, in the order given, the
  last one varying fastest (``itertools.product``);
* with ``--random`` every grid point gets ``--n N`` draws, so there are
  ``G * N`` runs (``N`` runs without ``--grid``; ``G`` runs without ``--random``);
* run ``i = g * N + j`` is grid point ``g``, draw ``j``;
* the draws: ``rng = numpy.random.default_rng(seed)``, then for each ``--random`` option in
  the order given, ``values = rng.normal(mu, sigma, G * N)`` (or ``rng.uniform(lo, hi,
  G * N)``); run ``i`` gets ``values[i]``.

Every variant is validated like a scenario file before anything runs or is written.  The
output folder gets:

* ``runs.csv``: one row per run: ``run``, the varied values, every summary metric (lists
  flattened as ``metric_1, metric_2, ...``), ``crashed`` (a vehicle crash, or the run raised),
  ``crash_reason``, ``error`` (the exception of a run that raised) and one
  ``pass:<expectation>`` column each.  No wall times: the same seed gives the same file,
  byte for byte, on any number of workers;
* ``summary.json``: per expectation its pass rate over all runs (a run that raised counts as
  not passed) and its worst run (``below``: the largest value, of a list its largest element;
  ``above``: the smallest; ``equals``: the first failing run; a missing value is the worst);
  per metric the worst case (the largest; for ``min_k_b`` the smallest) with its run; counts;
  wall time;
* ``run-NNNN.rrd``: the recording of the worst run of each failing expectation, re-run
  deterministically at the end (cheaper than recording every run: docs/performance.md).

Runs execute behind the small ``Executor`` interface (``campaigns.executors``, with the job
a worker runs): ``ProcessExecutor`` (worker processes
from a ``forkserver`` that has imported the simulator once), ``SerialExecutor`` (in this
process) or ``campaigns.batch_executor.BatchExecutor`` (``--executor batch``: each worker
flies a chunk of variants in one ``mujoco.batch.Batch``, with the same results).  A campaign that
outgrows one machine needs only another ``Executor``.
"""

from __future__ import annotations

import csv
import itertools
import json
import math
import os
import re
import shutil
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import yaml

from mambo_sim.campaigns.executors import (
    Executor,
    Job,
    ProcessExecutor,
    SerialExecutor,
    VariantRunner,
    WorkerDied,  # noqa: F401 - part of the sweep's interface (the error of a lost run)
)
from mambo_sim.errors import ScenarioError, SweepError
from mambo_sim.files import read_text_bounded
from mambo_sim.run.metrics import RUN_CONTEXT_FIELDS

EXIT_OK, EXIT_FAILED = 0, 1
RUNS_CSV, SUMMARY_JSON = "runs.csv", "summary.json"
RECORDING_GLOB = "run-*.rrd"

#: Summary fields that are not run outcomes: a run's context, and its controller's error.
_NOT_IN_CSV = RUN_CONTEXT_FIELDS | {"controller_error"}
#: Metrics whose smallest value is the worst case; for every other metric it is the largest.
LOWER_IS_WORSE = frozenset({"min_k_b", "min_tracking_inliers"})

T = TypeVar("T")
R = TypeVar("R")


# --- specification -------------------------------------------------------------------------

_NUM = r"[-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?"
_DIST_RE = re.compile(rf"^\s*(normal|uniform)\s*\(\s*({_NUM})\s*,\s*({_NUM})\s*\)\s*$")
_PATH_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z0-9_]+)*$")


@dataclass(frozen=True)
class Distribution:
    """``normal(mu, sigma)`` or ``uniform(lo, hi)``."""

    kind: str
    a: float
    b: float

    def draw(self, rng: np.random.Generator, size: int) -> np.ndarray:
        if self.kind == "normal":
            return rng.normal(self.a, self.b, size)
        return rng.uniform(self.a, self.b, size)

    def __str__(self) -> str:
        return f"{self.kind}({self.a!r}, {self.b!r})"


def parse_distribution(text: str, *, option: str = "--random") -> Distribution:
    """``normal(mu,sigma)`` / ``uniform(lo,hi)`` with numeric literals only (never eval'd)."""
    m = _DIST_RE.match(text)
    if m is None:
        raise SweepError(
            f"{option}: expected normal(mu,sigma) or uniform(lo,hi) with numbers, got {text!r}"
        )
    kind, a, b = m.group(1), float(m.group(2)), float(m.group(3))
    from mambo_sim.scenario.config import MAX_ABS_NUMBER

    if not (abs(a) <= MAX_ABS_NUMBER and abs(b) <= MAX_ABS_NUMBER):  # also inf, NaN
        raise SweepError(
            f"{option}: expected finite numbers within +-{MAX_ABS_NUMBER:g}, got {text!r}"
        )
    if kind == "normal" and b < 0:
        raise SweepError(f"{option}: normal(mu,sigma) needs sigma >= 0, got {text!r}")
    if kind == "uniform" and not a < b:
        raise SweepError(f"{option}: uniform(lo,hi) needs lo < hi, got {text!r}")
    return Distribution(kind, a, b)


def _split_assignment(text: str, option: str) -> tuple[str, str]:
    if "=" not in text:
        raise SweepError(f"{option}: expected PATH=..., got {text!r}")
    path, raw = text.split("=", 1)
    path = path.strip()
    if not _PATH_RE.match(path):
        raise SweepError(f"{option}: expected a dotted field path before '=', got {path!r}")
    return path, raw


def parse_grid(text: str) -> tuple[str, tuple[Any, ...]]:
    """``PATH=v1,v2,...`` -> (path, values); each value is a YAML scalar (``1e-2`` a number)."""
    path, raw = _split_assignment(text, "--grid")
    values = []
    for item in raw.split(","):
        item = item.strip()
        if not item:
            raise SweepError(f"--grid {path}: empty value in {raw!r}")
        try:
            value = yaml.safe_load(item)
        except yaml.YAMLError:
            raise SweepError(f"--grid {path}: {item!r} is not a YAML scalar") from None
        if isinstance(value, str) and re.fullmatch(_NUM, item):
            value = float(item)  # YAML 1.1 reads 1e-2 as a string; a number is meant
        if not isinstance(value, (bool, int, float, str)):
            raise SweepError(f"--grid {path}: {item!r} is not a scalar (number, bool, string)")
        values.append(value)
    if len(set(map(repr, values))) != len(values):
        raise SweepError(f"--grid {path}: repeated value in {raw!r}")
    return path, tuple(values)


def parse_random(text: str) -> tuple[str, Distribution]:
    """``PATH=normal(mu,sigma)`` or ``PATH=uniform(lo,hi)``."""
    path, raw = _split_assignment(text, "--random")
    return path, parse_distribution(raw, option=f"--random {path}")


def yaml_value(v: Any) -> str:
    """A value as YAML text that reads back as exactly ``v`` (floats round-trip bit for bit)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if math.isnan(v):
            return ".nan"
        if math.isinf(v):
            return ".inf" if v > 0 else "-.inf"
        text = repr(v)
        if "e" in text and "." not in text.split("e")[0]:  # PyYAML floats need a dot: 1.0e-05
            mant, exp = text.split("e")
            text = f"{mant}.0e{exp if exp[0] in '+-' else '+' + exp}"
        return text
    if isinstance(v, int):
        return str(v)
    return json.dumps(v)  # a string, quoted: YAML reads JSON strings


@dataclass(frozen=True)
class Variant:
    """One run of a campaign: its index and the values it sets."""

    run: int
    values: tuple[tuple[str, Any], ...]

    @property
    def assignments(self) -> tuple[str, ...]:
        return tuple(f"{p}={yaml_value(v)}" for p, v in self.values)


@dataclass(frozen=True)
class SweepSpec:
    """What a campaign varies; ``variants()`` applies the documented combination rule."""

    grid: tuple[tuple[str, tuple[Any, ...]], ...] = ()
    random: tuple[tuple[str, Distribution], ...] = ()
    n: int | None = None
    seed: int = 0

    @classmethod
    def parse(
        cls,
        grid: Sequence[str] = (),
        random: Sequence[str] = (),
        n: int | None = None,
        seed: int = 0,
    ) -> SweepSpec:
        g = tuple(parse_grid(s) for s in grid)
        r = tuple(parse_random(s) for s in random)
        paths = [p for p, _ in g] + [p for p, _ in r]
        dup = sorted({p for p in paths if paths.count(p) > 1})
        if dup:
            raise SweepError(f"{dup[0]} is varied twice (--grid/--random)")
        if not g and not r:
            raise SweepError("nothing to vary: give --grid PATH=v1,v2,... and/or --random")
        if r and n is None:
            raise SweepError("--random needs --n N (draws per grid point)")
        if n is not None and not r:
            raise SweepError("--n counts random draws; it needs --random")
        if n is not None and n < 1:
            raise SweepError(f"--n: expected at least 1, got {n}")
        if seed < 0:
            raise SweepError(f"--seed: expected a non-negative integer, got {seed}")
        return cls(grid=g, random=r, n=n, seed=seed)

    @property
    def draws_per_point(self) -> int:
        """Runs per grid point: ``n`` random draws (``parse`` requires n with --random)."""
        return self.n if self.random and self.n is not None else 1

    @property
    def paths(self) -> tuple[str, ...]:
        return tuple(p for p, _ in self.grid) + tuple(p for p, _ in self.random)

    def variants(self) -> list[Variant]:
        points = list(itertools.product(*(vals for _, vals in self.grid)))
        per = self.draws_per_point
        total = len(points) * per
        rng = np.random.default_rng(self.seed)
        draws = [(p, d.draw(rng, total)) for p, d in self.random]
        out = []
        for i in range(total):
            g = points[i // per]
            values = [(p, v) for (p, _), v in zip(self.grid, g, strict=True)]
            values += [(p, float(a[i])) for p, a in draws]
            out.append(Variant(i, tuple(values)))
        return out

    def to_json(self) -> dict[str, Any]:
        return {
            "grid": {p: list(v) for p, v in self.grid},
            "random": {p: str(d) for p, d in self.random},
            "n": self.n,
            "seed": self.seed,
            "rule": "product of --grid values (last fastest); N draws per grid point; "
            "run i = g*N + j; draws from numpy.random.default_rng(seed), one "
            "array of G*N per --random option in order",
        }


EXECUTORS = ("auto", "batch", "process", "ray")


def make_executor(
    workers: int | None,
    kind: str = "process",
    *,
    plan: Plan | None = None,
    batch_size: int | None = None,
    address: str | None = None,
) -> Executor:
    """The executor of ``--executor KIND`` with ``--workers`` processes (default: all cores).

    ``process``: ``SerialExecutor`` for one worker, else a ``ProcessExecutor``; ``batch``:
    a ``mambo_sim.campaigns.batch_executor.BatchExecutor`` (variants that cannot batch fall back to
    ``simulate()`` inside it), or the process executor when the controller has no vectorised
    port at all (a plug-in; ``run.eligibility.no_vector_port``); ``auto``: ``process`` (the
    faster, measured);
    ``ray``: a ``mambo_sim.campaigns.distributed.RayExecutor`` on the cluster at ``address``
    (HOST:PORT; None: Ray started on this machine), ``--workers`` CPUs of it (None: all).
    """
    if address is not None and kind != "ray":
        raise SweepError(f"--address is for --executor ray, got --executor {kind}")
    if kind == "ray":
        from mambo_sim.campaigns.distributed import RayExecutor

        return RayExecutor(address, workers=workers)
    n = workers if workers is not None else (os.cpu_count() or 1)
    if n < 1:
        raise SweepError(f"--workers: expected at least 1, got {n}")
    if kind not in EXECUTORS:
        raise SweepError(f"--executor: expected one of {', '.join(EXECUTORS)}, got {kind!r}")
    if batch_size is not None and batch_size < 1:
        raise SweepError(f"--batch-size: expected at least 1, got {batch_size}")
    if kind == "auto":
        # It batched large campaigns while the controller ran in CPython; since one variant
        # at a time flies the compiled loop (mambo_sim.fast) the Batch path is the slower,
        # with numba's JIT off too (docs/performance.md, "Sweeps"; benchmarks/run.py
        # --sweep measures both executors).
        kind = "process"
    if kind == "batch":
        from mambo_sim.campaigns.batch import DEFAULT_BATCH_SIZE
        from mambo_sim.campaigns.batch_executor import BatchExecutor
        from mambo_sim.run.eligibility import no_vector_port

        why = no_vector_port(plan.controller) if plan is not None else None
        if why is None:
            return BatchExecutor(n, batch_size=batch_size or DEFAULT_BATCH_SIZE)
        # no variant can batch (a plug-in, pid): the process executor, as ``main`` says
    return SerialExecutor() if n == 1 else ProcessExecutor(n)


# --- the campaign --------------------------------------------------------------------------


@dataclass
class SweepResult:
    """A finished campaign: its rows (as written to runs.csv) and summary.json's content."""

    out_dir: Path
    rows: list[dict[str, Any]]
    summary: dict[str, Any]
    failed: bool = field(default=False)


@dataclass(frozen=True)
class Plan:
    """A validated campaign, ready to run."""

    source: str
    text: str
    scenario: Any  # the base scenario (with --set)
    controller: str
    base_overrides: tuple[str, ...]
    spec: SweepSpec
    variants: tuple[Variant, ...]

    def job(self, v: Variant, record: str | None = None) -> Job:
        return Job(v.run, self.base_overrides + v.assignments, record)


def plan_sweep(
    scenario_path: str | Path,
    spec: SweepSpec,
    *,
    overrides: Sequence[str] = (),
    controller: str | None = None,
) -> Plan:
    """Read the scenario and validate every variant; ``ScenarioError``/``SweepError``."""
    from mambo_sim.run.controllers import load_factory
    from mambo_sim.run.metrics import unchecked_expectations
    from mambo_sim.scenario.spec import (
        check_design_settings,
        controller_overrides,
        load_scenario,
        parse_scenario,
    )

    if controller is not None:  # a plug-in must import here, not fail in every worker
        load_factory(controller, where="--controller")
    from mambo_sim.resources import find_scenario

    path = find_scenario(scenario_path)  # a path, or a shipped scenario's name
    # --controller X flies X as controller.type (its params, its expectations), as run does
    base = load_scenario(path, overrides=overrides, controller=controller)
    _check_plan_memory(spec, path)
    text = read_text_bounded(path, what="YAML scenario")  # load_scenario read it just now
    if controller is not None:
        overrides = controller_overrides(text, overrides, controller)
    check_design_settings(
        [a.split("=", 1)[0].strip() for a in overrides], [base.controller.type], where="--set"
    )
    check_design_settings(spec.paths, [base.controller.type], where="--grid/--random")
    source = str(path)
    variants = spec.variants()
    for v in variants:  # every variant valid before one flies
        try:
            parse_scenario(text, source=source, overrides=(*overrides, *v.assignments))
        except ScenarioError as exc:
            raise SweepError(f"run {v.run} ({', '.join(v.assignments)}): {exc}") from None
    name = controller or base.controller.type
    unchecked = unchecked_expectations(base, name)  # once here: the workers ignore it
    if unchecked is not None:
        import warnings

        from mambo_sim.errors import ExpectationWarning

        warnings.warn(unchecked, ExpectationWarning, stacklevel=2)
    return Plan(source, text, base, name, tuple(overrides), spec, tuple(variants))


def _check_plan_memory(spec: SweepSpec, source: Path) -> None:
    """Refuse a campaign whose plan alone (variants, outcomes, rows) would not fit, before
    a single variant is made (``--n 100000000`` would otherwise grow the planner for ever)."""
    from mambo_sim.run.memory import SWEEP_BYTES_PER_RUN, check

    points = math.prod(len(v) for _, v in spec.grid)
    runs = points * spec.draws_per_point
    check(
        runs * SWEEP_BYTES_PER_RUN,
        f"{source}: the campaign's {runs} runs (--grid x --n)",
        hint="fewer values or a smaller --n",
    )


def check_campaign_memory(plan: Plan, executor: Executor) -> None:
    """Refuse a campaign whose workers would not fit: each worker flies one variant at a time
    (process executor) or a chunk of variants in one Batch (batch executor)."""
    from mambo_sim.run.memory import (
        BATCH_BYTES_PER_STEP,
        RUN_BASE_BYTES,
        SWEEP_BYTES_PER_RUN,
        check,
        run_bytes,
    )

    per_worker = run_bytes(plan.scenario)
    size = getattr(executor, "batch_size", None)
    if size is not None:
        per_worker = max(
            per_worker,
            RUN_BASE_BYTES
            + min(size, len(plan.variants)) * plan.scenario.n_steps * BATCH_BYTES_PER_STEP,
        )
    needed = executor.workers * per_worker + len(plan.variants) * SWEEP_BYTES_PER_RUN
    check(
        needed,
        f"{plan.source}: the campaign on {executor.workers} worker(s)",
        hint="fewer --workers, a smaller --batch-size or a shorter duration_s",
    )


def prepare_output(out: Path, *, overwrite: bool) -> None:
    """Refuse a non-empty folder unless ``overwrite``; create it.  Old results stay until
    ``run_sweep`` has new ones to put in their place (``_publish``)."""
    if out.exists() and not out.is_dir():
        raise SweepError(f"{out}: exists and is not a folder")
    if out.is_dir():
        _remove_stale_staging(out)
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise SweepError(f"{out}: folder is not empty (use --overwrite to reuse it)")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SweepError(f"{out}: cannot create the folder ({exc.strerror})") from None


_STAGING = re.compile(r"^\.staging-(\d+)-\d+$")


def _remove_stale_staging(out: Path) -> None:
    """Remove the staging folders (``run_sweep``) of sweeps whose process is gone (killed
    with SIGKILL): they hold no result, and would make ``out`` look not empty."""
    from mambo_sim.files import pid_alive

    for p in out.iterdir():
        m = _STAGING.match(p.name)
        if m is not None and p.is_dir() and not p.is_symlink() and not pid_alive(int(m.group(1))):
            shutil.rmtree(p, ignore_errors=True)


def run_sweep(
    plan: Plan,
    out: Path,
    *,
    executor: Executor,
    progress: Callable[[float, int], None] | None = None,
) -> SweepResult:
    """Run every variant, write runs.csv, summary.json and the worst runs' recordings.

    Everything is written into a staging folder inside ``out`` and moved into place at the
    end, replacing the old results of the same names: an interrupted campaign (a signal,
    or a run that a signal stopped: ``KeyboardInterrupt``/``Terminated`` propagate) writes
    nothing and leaves the old results as they were.
    """
    staging = out / f".staging-{os.getpid()}-{time.monotonic_ns()}"
    staging.mkdir()
    try:
        res = _run_sweep(plan, out, staging, executor=executor, progress=progress)
        _publish(staging, out)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return res


def _publish(staging: Path, out: Path) -> None:
    """Move the new results over the old ones; old recordings not made again go."""
    from mambo_sim.signals import SIGNALS

    with SIGNALS.hold():
        new = {p.name for p in staging.iterdir()}
        for p in sorted(staging.glob(RECORDING_GLOB)):
            os.replace(p, out / p.name)
        for old in out.glob(RECORDING_GLOB):
            if old.name not in new:
                old.unlink()
        for name in (RUNS_CSV, SUMMARY_JSON):
            os.replace(staging / name, out / name)


def _run_sweep(
    plan: Plan,
    out: Path,
    staging: Path,
    *,
    executor: Executor,
    progress: Callable[[float, int], None] | None = None,
) -> SweepResult:
    start = time.perf_counter()
    runner = VariantRunner(plan.text, plan.source, plan.controller)
    outcomes: dict[int, dict[str, Any]] = {}
    total = len(plan.variants)
    if progress is not None:
        progress(0, total)
    jobs = [plan.job(v) for v in plan.variants]
    shown = [0.0]  # the progress never goes back while a chunk's results come in

    def report(done: float) -> None:
        assert progress is not None  # report is installed only with a progress hook
        shown[0] = max(shown[0], done)
        progress(round(shown[0], 1) if shown[0] % 1 else int(shown[0]), total)

    if progress is not None and hasattr(executor, "partial"):
        # runs in flight (a batch's steps) move the progress between finished variants
        executor.partial = lambda flown: report(len(outcomes) + flown)
    for job, res in executor.map(runner, jobs):
        if isinstance(res, BaseException):  # the executor lost the item (its process died)
            res = {
                "run": job.run,
                "summary": None,
                "error": f"{type(res).__name__}: {res}",
                "wall_s": math.nan,
            }
        if res.get("summary") is not None and res["summary"].get("interrupted"):
            # the run's own loop caught the signal (SerialExecutor): the campaign stops
            raise KeyboardInterrupt(f"run {job.run} was interrupted")
        outcomes[job.run] = res
        if progress is not None:
            report(len(outcomes))
    run_wall = time.perf_counter() - start
    ordered = [outcomes[v.run] for v in plan.variants]
    rows = [_row(v, o) for v, o in zip(plan.variants, ordered, strict=True)]
    expectations = _expectations(ordered)
    recordings, failed = _record_worst(plan, staging, executor, expectations)
    for st in expectations.values():  # said in summary.json and printed, never dropped
        if st["worst_run"] in failed:
            st["recording_error"] = failed[st["worst_run"]]
    summary = _summary(
        plan,
        ordered,
        rows,
        expectations,
        recordings,
        executor,
        run_wall,
        time.perf_counter() - start,
    )
    _write_csv(staging / RUNS_CSV, plan.spec.paths, rows)
    text = json.dumps(_json_value(summary), indent=2, allow_nan=False)  # NaN/inf -> null
    (staging / SUMMARY_JSON).write_text(text + "\n", encoding="utf-8")
    any_failed = summary["counts"]["errors"] > 0 or any(
        e["failed"] for e in summary["expectations"].values()
    )
    return SweepResult(out, rows, summary, any_failed)


def _flatten(summary: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in summary.items():
        if k in _NOT_IN_CSV:
            continue
        if isinstance(v, list):
            for i, x in enumerate(v, 1):
                out[f"{k}_{i}"] = x
        else:
            out[k] = v
    return out


def _row(v: Variant, outcome: dict[str, Any]) -> dict[str, Any]:
    row: dict[str, Any] = {"run": v.run}
    row.update(dict(v.values))
    s = outcome["summary"]
    if s is None:
        row["crashed"] = True
        row["error"] = outcome["error"]
        return row
    row.update(_flatten(s))
    row["error"] = None
    for e in s["expectations"]:
        row[f"pass:{e['name']}"] = e["passed"]
    return row


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)
    return str(v)


def _write_csv(path: Path, varied: Sequence[str], rows: list[dict[str, Any]]) -> None:
    columns: list[str] = ["run", *varied]
    seen = set(columns)
    for row in rows:  # union of columns, in order of first appearance
        for k in row:
            if k not in seen:
                seen.add(k)
                columns.append(k)
    # keep pass: columns last even if a run that raised came first
    columns = [c for c in columns if not c.startswith("pass:")] + [
        c for c in columns if c.startswith("pass:")
    ]
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(columns)
        for row in rows:
            w.writerow([_cell(row.get(c)) for c in columns])


def _severity(value: Any, relation: str) -> float:
    """How bad a measured value is for a condition: larger is worse."""
    vals = value if isinstance(value, list) else [value]
    if relation == "equals":
        return 0.0
    nums = [
        math.inf if (x is None or (isinstance(x, float) and math.isnan(x))) else float(x)
        for x in vals
    ] or [math.inf]
    return max(nums) if relation == "below" else -min(nums)


def _expectations(outcomes: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per expectation: pass counts and the worst run (the first of equals-failures)."""
    out: dict[str, dict[str, Any]] = {}
    n = len(outcomes)
    for o in outcomes:
        if o["summary"] is None:
            continue
        for e in o["summary"]["expectations"]:
            st = out.setdefault(
                e["name"],
                {
                    "metric": e["metric"],
                    "relation": e["relation"],
                    "limit": e["limit"],
                    "passed": 0,
                    "failed": 0,
                    "_worst": None,
                },
            )
            st["passed" if e["passed"] else "failed"] += 1
            if not e["passed"]:
                sev = _severity(e["value"], e["relation"])
                if st["_worst"] is None or sev > st["_worst"][0]:
                    st["_worst"] = (sev, o["run"], e["value"])
    for st in out.values():
        st["not_run"] = n - st["passed"] - st["failed"]  # runs that raised
        st["pass_rate"] = st["passed"] / n if n else None
        worst = st.pop("_worst")
        st["worst_run"] = worst[1] if worst else None
        st["worst_value"] = _json_value(worst[2]) if worst else None
    return out


def _record_worst(
    plan: Plan,
    out: Path,
    executor: Executor,
    expectations: dict[str, dict[str, Any]],
) -> tuple[dict[int, str | None], dict[int, str]]:
    """Re-run the worst run of each failing expectation with recording: run -> file (None:
    not written), and run -> why its recording could not be written."""
    runs = sorted({st["worst_run"] for st in expectations.values() if st["worst_run"] is not None})
    if not runs:
        return {}, {}
    by_run = {v.run: v for v in plan.variants}
    jobs = [plan.job(by_run[r], record=str(out / f"run-{r:04d}.rrd")) for r in runs]
    rec_exec = executor if len(jobs) > 1 else SerialExecutor()  # one job: no pool start-up
    runner = VariantRunner(plan.text, plan.source, plan.controller)
    done: dict[int, str | None] = {}
    failed: dict[int, str] = {}
    for job, res in rec_exec.map(runner, jobs):
        ok = isinstance(res, dict) and res["error"] is None
        if ok and res["summary"].get("interrupted"):
            raise KeyboardInterrupt(f"the recording of run {job.run} was interrupted")
        if ok and job.record:
            done[job.run] = Path(job.record).name
        else:
            why = res["error"] if isinstance(res, dict) else f"{type(res).__name__}: {res}"
            done[job.run] = None
            failed[job.run] = str(why)
    return done, failed


def _json_value(v: Any) -> Any:
    """``v`` with every non-finite float (in lists and dicts too) replaced by None."""
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, (list, tuple)):
        return [_json_value(x) for x in v]
    if isinstance(v, dict):
        return {k: _json_value(x) for k, x in v.items()}
    return v


def _metric_stats(rows: list[dict[str, Any]], metrics: Iterable[str]) -> dict[str, Any]:
    from mambo_sim.run.metrics import EXPECTABLE_METRICS

    out: dict[str, Any] = {}
    for col in metrics:
        base = re.sub(r"_\d+$", "", col)
        if base not in EXPECTABLE_METRICS or base in ("crashed", "failed"):  # flags, not values
            continue
        lower = base in LOWER_IS_WORSE
        vals = [(r["run"], r.get(col)) for r in rows if r.get("error") is None and col in r]
        if not vals:
            continue

        # missing (never reached) or NaN counts as the worst value
        def key(item, lower=lower):
            x = item[1]
            bad = x is None or (isinstance(x, float) and math.isnan(x))
            return (bad, (-x if lower else x) if not bad else 0.0, -item[0])

        worst_run, worst = max(vals, key=key)
        finite = [float(x) for _, x in vals if x is not None and math.isfinite(float(x))]
        out[col] = {
            "worst": _json_value(worst),
            "worst_run": worst_run,
            "worst_is": "min" if lower else "max",
            "min": min(finite) if finite else None,
            "max": max(finite) if finite else None,
            "mean": float(np.mean(finite)) if finite else None,
            "missing": len(vals) - len(finite),
        }
    return out


def _summary(
    plan: Plan, outcomes, rows, expectations, recordings, executor, run_wall: float, wall: float
) -> dict[str, Any]:
    n = len(rows)
    errors = [
        {"run": o["run"], "error": o["error"], "traceback": o.get("traceback")}
        for o in outcomes
        if o["summary"] is None
    ]
    vehicle = sum(1 for o in outcomes if o["summary"] is not None and o["summary"]["crashed"])
    all_pass = sum(
        1
        for o in outcomes
        if o["summary"] is not None and all(e["passed"] for e in o["summary"]["expectations"])
    )
    for st in expectations.values():
        st["recording"] = recordings.get(st["worst_run"]) if st["worst_run"] is not None else None
    columns: list[str] = []
    for r in rows:
        columns += [c for c in r if c not in columns]
    steps = sum(o["summary"]["steps"] for o in outcomes if o["summary"] is not None)
    cpu = [o["cpu_s"] for o in outcomes if "cpu_s" in o]
    run_walls = [o["wall_s"] for o in outcomes if math.isfinite(o.get("wall_s", math.nan))]
    return {
        "scenario": plan.scenario.name,
        "source": plan.source,
        "controller": plan.controller,
        "overrides": list(plan.base_overrides),
        "varied": plan.spec.to_json(),
        "counts": {
            "runs": n,
            "crashed": vehicle + len(errors),
            "vehicle_crashes": vehicle,
            "errors": len(errors),
            "all_expectations_passed": all_pass,
        },
        "expectations": expectations,
        "metrics": _metric_stats(rows, columns),
        "errors": errors,
        "executor": type(executor).__name__,
        "workers": executor.workers,
        "wall_time_s": wall,
        "run_wall_time_s": run_wall,
        "runs_per_s": n / run_wall if run_wall > 0 else None,
        # per run, measured in its worker: CPU time does not grow when other programs share
        # the cores, wall time does
        "run_cpu_s_total": sum(cpu),
        "run_cpu_s_mean": sum(cpu) / len(cpu) if cpu else None,
        "run_wall_s_mean": sum(run_walls) / len(run_walls) if run_walls else None,
        "sim_steps_per_s": steps / run_wall if run_wall > 0 else None,
    }


def format_report(res: SweepResult) -> str:
    """The few lines printed at the end of a sweep."""
    s = res.summary
    c = s["counts"]
    lines = [
        f"sweep {s['scenario']} with {s['controller']}: {c['runs']} runs on {s['workers']} "
        f"worker(s) in {s['wall_time_s']:.1f} s; {c['vehicle_crashes']} crashed, "
        f"{c['errors']} raised, {c['all_expectations_passed']} passed every expectation",
    ]
    for name, e in s["expectations"].items():
        rate = 100.0 * e["pass_rate"] if e["pass_rate"] is not None else 0.0
        line = (
            f"  {'PASS' if not e['failed'] else 'FAIL'} {e['passed']}/{c['runs']} "
            f"({rate:.1f}%) {name}"
        )
        if e["failed"]:
            line += f"; worst run {e['worst_run']} (measured {e['worst_value']})"
            if e["recording"]:
                line += f" -> {res.out_dir / e['recording']}"
            elif e.get("recording_error"):
                line += f"; its recording could not be written: {e['recording_error']}"
        lines.append(line)
    for err in s["errors"][:5]:
        lines.append(f"  run {err['run']} raised: {err['error']}")
    if len(s["errors"]) > 5:
        lines.append(f"  ... and {len(s['errors']) - 5} more (summary.json)")
    lines.append(f"runs: {res.out_dir / RUNS_CSV}  summary: {res.out_dir / SUMMARY_JSON}")
    return "\n".join(lines)


def main(args) -> int:
    """``mambo-sim sweep``: 0 all expectations held, 1 one failed (or a run raised)."""
    from mambo_sim.progress import Progress

    spec = SweepSpec.parse(args.grid, args.random, args.n, args.seed)
    plan = plan_sweep(args.scenario, spec, overrides=args.set, controller=args.controller)
    kind = getattr(args, "executor", "auto")
    executor = make_executor(
        args.workers,
        kind,
        plan=plan,
        batch_size=getattr(args, "batch_size", None),
        address=getattr(args, "address", None),
    )
    if kind == "batch":
        from mambo_sim.run.eligibility import no_vector_port

        why = no_vector_port(plan.controller)
        if why is not None:
            print(
                f"mambo-sim: --executor batch: {why}; the variants run on the process executor",
                file=sys.stderr,
            )
    check_campaign_memory(plan, executor)
    out = Path(args.output)
    prepare_output(out, overwrite=args.overwrite)
    progress = Progress(
        f"sweep {plan.scenario.name}",
        stream=sys.stderr,
        unit="runs",
        quiet=getattr(args, "quiet", False),
    )
    try:
        res = run_sweep(plan, out, executor=executor, progress=progress)
    finally:
        progress.close()
    print(format_report(res))
    return EXIT_FAILED if res.failed else EXIT_OK
