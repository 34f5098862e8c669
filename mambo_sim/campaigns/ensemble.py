"""Seed ensembles: one scenario flown on many seeds, and the statistics that judge it.

A flight through the camera is chaotic (docs/reproduction.md): one seed's verdict is a coin
flip, a distribution over seeds is the evidence.  This module is that evidence:

* ``parse_seeds``: ``"N"`` is seeds 0..N-1, ``"A-B"`` seeds A..B inclusive;
* ``fly_ensemble``: one scenario, one controller, every seed (the scenario's ``seed`` set to
  it, plus any initial-state ``Jitter`` drawn for that seed), in parallel on the campaign
  executors (``ProcessExecutor``; ``RayExecutor`` with ``executor="ray"``), a callback per
  finished flight; returns an ``Ensemble`` of per-seed ``SeedRun`` rows, in seed order;
* ``wilson_interval`` / ``Rate``: a rate with its 95 % Wilson score interval;
* ``quantiles`` / ``Quantiles``: median, p05, p95, min and max of a metric over the seeds;
* ``mcnemar_exact`` and ``wilcoxon_paired``: two designs flown on the same seeds, compared
  pair by pair (``PairedTest``).

Nothing here draws from a global random state: the jitter of seed ``s`` comes from
``numpy.random.default_rng(SeedSequence([s, JITTER_STREAM]))``.
"""

from __future__ import annotations

import math
import os
import re
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mambo_sim.errors import SweepError
from mambo_sim.run.metrics import RUN_CONTEXT_FIELDS

if TYPE_CHECKING:  # annotations only
    from mambo_sim.scenario.spec import Scenario

#: SeedSequence spawn key of the initial-state jitter: apart from every other stream.
JITTER_STREAM = 0x1_17_7E4
#: Largest ensemble a seed spec may ask for (each seed is a flight).
MAX_SEEDS = 100_000
#: The two-sided 95 % normal quantile (scipy.stats.norm.ppf(0.975)).
Z95 = 1.959963984540054

_SEEDS_RE = re.compile(r"^\s*(\d+)\s*(?:-\s*(\d+)\s*)?$")


# --- seeds ---------------------------------------------------------------------------------


def parse_seeds(text: str | int, *, option: str = "--seeds") -> tuple[int, ...]:
    """``"N"`` -> (0, ..., N-1); ``"A-B"`` -> (A, ..., B), both inclusive.  ``SweepError``
    (naming ``option``) for anything else, an empty range, or more than ``MAX_SEEDS``."""
    m = _SEEDS_RE.match(str(text))
    if m is None:
        raise SweepError(
            f"{option}: expected N (seeds 0..N-1) or A-B (seeds A..B inclusive), got {text!r}"
        )
    a, b = int(m.group(1)), m.group(2)
    if b is None:
        lo, hi = 0, a - 1
        if a < 1:
            raise SweepError(f"{option}: expected at least 1 seed, got {text!r}")
    else:
        lo, hi = a, int(b)
        if hi < lo:
            raise SweepError(f"{option}: expected A <= B in A-B, got {text!r}")
    if hi - lo + 1 > MAX_SEEDS:
        raise SweepError(f"{option}: expected at most {MAX_SEEDS} seeds, got {hi - lo + 1}")
    return tuple(range(lo, hi + 1))


# --- rates ---------------------------------------------------------------------------------


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of ``k`` successes in ``n`` trials (95 % for the default z):

    (p + z^2/2n -+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n),  p = k/n.

    Unlike p -+ z sqrt(p(1-p)/n) it stays inside [0, 1] and is not empty at k = 0 or n.
    ``n`` = 0: (0, 1), nothing is known.
    """
    if n < 0 or not 0 <= k <= n:
        raise ValueError(f"expected 0 <= k <= n, got k = {k}, n = {n}")
    if n == 0:
        return 0.0, 1.0
    p = k / n
    z2 = z * z
    centre = p + z2 / (2 * n)
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    den = 1 + z2 / n
    lo = 0.0 if k == 0 else (centre - half) / den  # exact 0 / 1 at the ends, not rounding
    hi = 1.0 if k == n else (centre + half) / den
    return lo, hi


@dataclass(frozen=True)
class Rate:
    """``k`` of ``n`` seeds; ``rate`` = k/n (NaN for n = 0) and its 95 % Wilson interval."""

    k: int
    n: int
    rate: float
    ci95: tuple[float, float]

    @classmethod
    def of(cls, flags: Iterable[bool]) -> Rate:
        flags = [bool(f) for f in flags]
        k, n = sum(flags), len(flags)
        return cls(k=k, n=n, rate=k / n if n else math.nan, ci95=wilson_interval(k, n))

    def to_json(self) -> dict[str, Any]:
        return {
            "rate": self.rate if self.n else None,
            "ci95": list(self.ci95),
            "k": self.k,
            "n": self.n,
        }

    def __str__(self) -> str:
        return f"{self.k}/{self.n} = {self.rate:.2f} [{self.ci95[0]:.2f}, {self.ci95[1]:.2f}]"


# --- quantiles -----------------------------------------------------------------------------


@dataclass(frozen=True)
class Quantiles:
    """A metric over an ensemble: numpy's linear-interpolation quantiles of the seeds that
    measured it (``n`` of them; a seed that did not, e.g. a waypoint never given, is left
    out).  All NaN when no seed measured it."""

    median: float
    p05: float
    p95: float
    min: float
    max: float
    n: int

    def to_json(self) -> dict[str, Any]:
        def num(v: float) -> float | None:
            return v if math.isfinite(v) else None

        return {
            "median": num(self.median),
            "p05": num(self.p05),
            "p95": num(self.p95),
            "min": num(self.min),
            "max": num(self.max),
            "n": self.n,
        }


def quantiles(values: Iterable[float | None]) -> Quantiles:
    """``Quantiles`` of the finite values (None and NaN: not measured, left out)."""
    x = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if not len(x):
        nan = math.nan
        return Quantiles(nan, nan, nan, nan, nan, 0)
    q = np.quantile(x, [0.5, 0.05, 0.95])  # method="linear", numpy's default
    return Quantiles(
        median=float(q[0]),
        p05=float(q[1]),
        p95=float(q[2]),
        min=float(x.min()),
        max=float(x.max()),
        n=len(x),
    )


# --- paired tests --------------------------------------------------------------------------


@dataclass(frozen=True)
class PairedTest:
    """Two designs on the same seeds.  ``p_value`` is two-sided; ``n`` the pairs that count
    (McNemar: the discordant ones; Wilcoxon: the pairs both measured).  ``a_better`` /
    ``b_better``: McNemar, the seeds only the other design failed; Wilcoxon, the pairs where
    a's value is lower / higher.  ``median_difference``: Wilcoxon, median of a - b."""

    test: str  # "mcnemar_exact" or "wilcoxon"
    metric: str
    n: int
    statistic: float
    p_value: float
    a_better: int
    b_better: int
    median_difference: float | None = None

    def to_json(self) -> dict[str, Any]:
        return {
            "test": self.test,
            "metric": self.metric,
            "n": self.n,
            "statistic": self.statistic if math.isfinite(self.statistic) else None,
            "p_value": self.p_value,
            "a_better": self.a_better,
            "b_better": self.b_better,
            "median_difference": self.median_difference,
        }


def mcnemar_exact(
    a_failed: Sequence[bool], b_failed: Sequence[bool], *, metric: str = "failed"
) -> PairedTest:
    """Exact McNemar test (the sign test on the discordant pairs): under "both designs fail
    equally often", a seed where only one fails is equally likely to be either; the p-value
    is the two-sided binomial test of ``n_a_only`` in ``n_a_only + n_b_only`` at 1/2
    (``scipy.stats.binomtest``).  No discordant pair: p = 1."""
    from scipy.stats import binomtest

    if len(a_failed) != len(b_failed):
        raise ValueError(f"expected pairs, got {len(a_failed)} and {len(b_failed)} values")
    a_only = sum(1 for x, y in zip(a_failed, b_failed, strict=True) if x and not y)
    b_only = sum(1 for x, y in zip(a_failed, b_failed, strict=True) if y and not x)
    n = a_only + b_only
    p = 1.0 if n == 0 else float(binomtest(a_only, n, 0.5).pvalue)
    return PairedTest(
        "mcnemar_exact", metric, n, float(a_only), p, a_better=b_only, b_better=a_only
    )


def wilcoxon_paired(
    a: Sequence[float | None], b: Sequence[float | None], *, metric: str = ""
) -> PairedTest:
    """Wilcoxon signed-rank test of a - b over the pairs both measured
    (``scipy.stats.wilcoxon``, its defaults: zero differences dropped, the exact distribution
    for small samples without ties).  Every difference zero, or none measured: p = 1 (no
    evidence of a difference), statistic NaN."""
    from scipy.stats import wilcoxon

    if len(a) != len(b):
        raise ValueError(f"expected pairs, got {len(a)} and {len(b)} values")
    pairs = [
        (float(x), float(y))
        for x, y in zip(a, b, strict=True)
        if x is not None and y is not None and math.isfinite(x) and math.isfinite(y)
    ]
    d = np.array([x - y for x, y in pairs])
    lower, higher = int(np.count_nonzero(d < 0)), int(np.count_nonzero(d > 0))
    med = float(np.median(d)) if len(d) else None
    if lower + higher == 0:
        return PairedTest("wilcoxon", metric, len(d), math.nan, 1.0, lower, higher, med)
    res = wilcoxon([x for x, _ in pairs], [y for _, y in pairs])
    return PairedTest(
        "wilcoxon", metric, len(d), float(res.statistic), float(res.pvalue), lower, higher, med
    )


# --- initial-state jitter ------------------------------------------------------------------


@dataclass(frozen=True)
class Jitter:
    """Per-seed perturbations of the initial state, each a standard deviation (0: none).

    Seed ``s`` draws, from ``default_rng(SeedSequence([s, JITTER_STREAM]))``, in this
    order: three normal position offsets (m, the scenario's frame), three velocity offsets
    (m/s), then one yaw offset (deg).  All three groups are always drawn, so a sigma set
    to 0 leaves the other groups' draws as they were.
    """

    position_m: float = 0.0
    velocity_mps: float = 0.0
    yaw_deg: float = 0.0

    @property
    def active(self) -> bool:
        return bool(self.position_m or self.velocity_mps or self.yaw_deg)

    def overrides(self, scenario: Scenario, seed: int) -> tuple[str, ...]:
        """``--set`` assignments that put seed ``seed``'s initial state into ``scenario``."""
        if not self.active:
            return ()
        from mambo_sim.campaigns.sweep import yaml_value

        rng = np.random.default_rng(np.random.SeedSequence([seed, JITTER_STREAM]))
        dp, dv, dy = rng.normal(0.0, 1.0, 3), rng.normal(0.0, 1.0, 3), rng.normal(0.0, 1.0)
        ini = scenario.initial
        out = []
        if self.position_m:
            pos = [float(p + self.position_m * e) for p, e in zip(ini.position_m, dp, strict=True)]
            out.append("initial.position_m=[" + ", ".join(map(yaml_value, pos)) + "]")
        if self.velocity_mps:
            vel = [
                float(v + self.velocity_mps * e) for v, e in zip(ini.velocity_mps, dv, strict=True)
            ]
            out.append("initial.velocity_mps=[" + ", ".join(map(yaml_value, vel)) + "]")
        if self.yaw_deg:
            out.append(f"initial.yaw_deg={yaml_value(float(ini.yaw_deg + self.yaw_deg * dy))}")
        return tuple(out)


# --- flying an ensemble --------------------------------------------------------------------


@dataclass(frozen=True)
class SeedJob:
    """One flight of an ensemble: the seed and its overrides (after the caller's own)."""

    seed: int
    overrides: tuple[str, ...]
    record: None = None  # never recorded (the Ray executor asks)


@dataclass(frozen=True)
class SeedRun:
    """One seed's flight: its ``Summary`` (None when the flight raised: then ``error``)."""

    seed: int
    summary: Any  # mambo_sim.run.metrics.Summary | None
    error: str | None
    wall_s: float
    overrides: tuple[str, ...] = ()

    @property
    def crashed(self) -> bool:
        """A vehicle crash, or a flight that raised (its outcome is not known to be safe)."""
        return self.summary is None or bool(self.summary.crashed)

    @property
    def failed(self) -> bool:
        """``Summary.failed`` (crash, divergence, a missed point, ...), or a flight that raised."""
        return self.summary is None or bool(getattr(self.summary, "failed", self.summary.crashed))


@dataclass(frozen=True)
class SeedRunner:
    """Parse and fly one seed in a worker; never raises (an exception becomes ``error``)."""

    text: str
    source: str
    controller: str | None
    overrides: tuple[str, ...] = ()

    def __call__(self, job: SeedJob) -> SeedRun:
        start = time.perf_counter()
        try:
            from mambo_sim.run.simulate import simulate
            from mambo_sim.scenario.spec import parse_scenario

            sc = parse_scenario(
                self.text, source=self.source, overrides=self.overrides + job.overrides
            )
            summary = simulate(sc, controller=self.controller).summary
            return SeedRun(job.seed, summary, None, time.perf_counter() - start, job.overrides)
        except Exception as exc:
            tb = traceback.format_exc(limit=-3)
            return SeedRun(
                job.seed,
                None,
                f"{type(exc).__name__}: {exc}\n{tb}",
                time.perf_counter() - start,
                job.overrides,
            )


#: Summary fields that are not flight outcomes: no quantiles of them (a run's context, the
#: scenario's own settings and the reasons, which are text).
NOT_OUTCOMES = RUN_CONTEXT_FIELDS | {
    "steps",
    "roll_bound_deg",
    "pitch_bound_deg",
    "waypoint_times_s",
    "crash_reason",
    "failure_reason",
}
#: Boolean outcomes: rates, not quantiles.
RATE_FIELDS = ("crashed", "failed")


@dataclass(frozen=True)
class Ensemble:
    """One scenario and controller over ``seeds``; ``runs`` in seed order."""

    scenario: str
    controller: str
    seeds: tuple[int, ...]
    runs: tuple[SeedRun, ...]
    wall_s: float
    jitter: Jitter = field(default_factory=Jitter)

    @property
    def n_seeds(self) -> int:
        return len(self.runs)

    @property
    def crash_rate(self) -> Rate:
        return Rate.of(r.crashed for r in self.runs)

    @property
    def failure_rate(self) -> Rate:
        return Rate.of(r.failed for r in self.runs)

    def values(self, metric: str) -> list:
        """Seed by seed, the summary's ``metric`` (None where a flight raised)."""
        return [None if r.summary is None else getattr(r.summary, metric) for r in self.runs]

    def metric_names(self) -> list[str]:
        """The scalar metrics of the summaries, lists as ``name_1, name_2, ...`` (as runs.csv)."""
        first = next((r.summary for r in self.runs if r.summary is not None), None)
        if first is None:
            return []
        names = []
        for name, v in first.__dict__.items():
            if name in NOT_OUTCOMES or name in RATE_FIELDS or isinstance(v, (bool, str)):
                continue
            if isinstance(v, tuple):
                names += [f"{name}_{i + 1}" for i in range(len(v))]
            else:
                names.append(name)
        return names

    def metric_values(self, name: str) -> list[float | None]:
        """Values of a scalar metric name from ``metric_names`` (``x_2``: element 2 of x)."""
        base, _, idx = name.rpartition("_")
        if base and idx.isdigit() and self.runs and not _is_field(self.runs, name):
            k = int(idx) - 1
            return [None if v is None or k >= len(v) else v[k] for v in self.values(base)]
        return [None if v is None else float(v) for v in self.values(name)]

    def metrics(self) -> dict[str, Quantiles]:
        return {name: quantiles(self.metric_values(name)) for name in self.metric_names()}

    def expectation_rates(self) -> dict[str, Rate]:
        """Per expectation of the scenario's expect block: the rate of seeds that passed it
        (a flight that raised passed none)."""
        names: list[str] = []
        for r in self.runs:
            for e in r.summary.expectations if r.summary is not None else ():
                if e.name not in names:
                    names.append(e.name)
        out = {}
        for name in names:
            out[name] = Rate.of(
                r.summary is not None
                and any(e.name == name and e.passed for e in r.summary.expectations)
                for r in self.runs
            )
        return out

    def to_json(self) -> dict[str, Any]:
        """The ``--summary-json`` of an ensemble (docs/cli.md): ``ensemble`` (``n_seeds``,
        ``crash_rate``, ``failure_rate``, ...), ``metrics`` and ``runs`` (one row a seed)."""
        runs = []
        for r in self.runs:
            row: dict[str, Any] = {"seed": r.seed}
            row.update(r.summary.to_json() if r.summary is not None else {})
            row["error"] = None if r.error is None else r.error.split("\n", 1)[0]
            runs.append(row)
        return {
            "scenario": self.scenario,
            "controller": self.controller,
            "ensemble": {
                "n_seeds": self.n_seeds,
                "seeds": list(self.seeds),
                "crash_rate": self.crash_rate.to_json(),
                "failure_rate": self.failure_rate.to_json(),
                "expectation_pass_rates": {
                    k: v.to_json() for k, v in self.expectation_rates().items()
                },
                "errors": sum(r.error is not None for r in self.runs),
                "wall_s": self.wall_s,
            },
            "metrics": {k: q.to_json() for k, q in self.metrics().items()},
            "runs": runs,
        }


# --- ensemble expectations ----------------------------------------------------------------


@dataclass(frozen=True)
class EnsembleResult:
    """One ensemble expectation, evaluated: ``value`` is the rate, or the quantile (a list
    of the elements' quantiles for a list metric); ``detail`` says how it was decided."""

    name: str
    controller: str
    metric: str
    passed: bool
    value: Any
    detail: str
    limit: Any = None  # in the name and the detail (the JUnit writer asks)

    def to_json(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "controller": self.controller,
            "metric": self.metric,
            "passed": self.passed,
            "value": self.value,
            "detail": self.detail,
        }


def rate_holds(rate: Rate, relation: str, limit: float) -> bool:
    """The decision rule of a rate condition (docs/scenarios.md, Ensembles): it fails only
    when the 95 % Wilson interval lies wholly on the wrong side of the limit, i.e. when the
    seeds show, at 95 %, that the rate breaks it.  ``at_most: L`` fails when lo > L,
    ``below: L`` when lo >= L, ``at_least: L`` when hi < L, ``above: L`` when hi <= L."""
    lo, hi = rate.ci95
    if rate.n == 0:
        return False  # nothing flown: nothing shown
    return {
        "at_most": lo <= limit,
        "below": lo < limit,
        "at_least": hi >= limit,
        "above": hi > limit,
    }[relation]


def evaluate_ensemble(
    ens: Ensemble, conditions: dict, per_run: bool = True
) -> tuple[EnsembleResult, ...]:
    """The scenario's ``ensemble.expect`` block of this controller against ``ens``; with
    ``per_run``, also each expectation of its per-flight ``expect`` block, which must then
    hold on every seed (pass rate 1; a flight that raised passed none)."""
    from mambo_sim.run.metrics import RELATIONS, holds  # the per-flight rule

    out: list[EnsembleResult] = []
    for metric, cond in conditions.items():
        if metric in ("crash_rate", "failure_rate"):
            rate = ens.crash_rate if metric == "crash_rate" else ens.failure_rate
            for rel in RELATIONS[:4]:
                limit = getattr(cond, rel)
                if limit is None:
                    continue
                out.append(
                    EnsembleResult(
                        f"{metric} {rel} {limit:g}",
                        ens.controller,
                        metric,
                        rate_holds(rate, rel, limit),
                        rate.rate,
                        f"{rate} (95 % Wilson)",
                    )
                )
            continue
        names = _element_names(ens, metric)
        for key in ("median", "p05", "p95", "min", "max"):
            c = getattr(cond, key)
            if c is None:
                continue
            qs = [getattr(quantiles(ens.metric_values(n)), key) for n in names]
            vals = [None if not math.isfinite(q) else q for q in qs]
            for rel in RELATIONS:
                limit = getattr(c, rel)
                if limit is None:
                    continue
                ok = bool(vals) and all(holds(v, rel, limit) for v in vals)
                value = vals if len(names) > 1 or names[0] != metric else vals[0]
                out.append(
                    EnsembleResult(
                        f"{metric} {key} {rel} {limit:g}",
                        ens.controller,
                        metric,
                        ok,
                        value,
                        f"{key} over {ens.n_seeds} seeds",
                    )
                )
    if per_run:
        for name, rate in ens.expectation_rates().items():
            out.append(
                EnsembleResult(
                    f"every seed: {name}",
                    ens.controller,
                    name,
                    rate.k == rate.n == ens.n_seeds,
                    rate.rate,
                    f"passed on {rate.k} of {ens.n_seeds} seeds",
                )
            )
    return tuple(out)


def _element_names(ens: Ensemble, metric: str) -> list[str]:
    """A list metric's element names (``x_1, x_2, ...``), or ``[metric]``."""
    v = next((x for x in ens.values(metric) if x is not None), None)
    if isinstance(v, tuple | list):
        return [f"{metric}_{i + 1}" for i in range(len(v))]
    return [metric]


def _is_field(runs: Sequence[SeedRun], name: str) -> bool:
    s = next((r.summary for r in runs if r.summary is not None), None)
    return s is not None and hasattr(s, name)


OnFlight = Callable[[SeedRun, int, int], None]


def make_executor(
    executor: str = "process", *, workers: int | None = None, n: int = 1, address: str | None = None
):
    """The executor of an ensemble of ``n`` flights: ``process`` (a pool of ``workers``,
    default the cores; serial for one worker or one flight), ``serial``, or ``ray``."""
    from mambo_sim.campaigns.executors import ProcessExecutor, SerialExecutor

    if workers is not None and workers < 1:
        raise SweepError(f"--workers: expected at least 1, got {workers}")
    if executor == "ray":
        from mambo_sim.campaigns.distributed import RayExecutor

        return RayExecutor(address, workers=workers)
    if executor not in ("process", "serial", "auto"):
        raise SweepError(f"--executor: expected process, serial or ray, got {executor!r}")
    w = min(workers or os.cpu_count() or 1, n)
    if executor == "serial" or w <= 1:
        return SerialExecutor()
    return ProcessExecutor(w, chunksize=1)  # a flight is seconds: progress per flight


def fly_ensemble(
    scenario: str | os.PathLike,
    seeds: Sequence[int],
    *,
    controller: str | None = None,
    overrides: Sequence[str] = (),
    jitter: Jitter | None = None,
    text: str | None = None,
    executor: str | Any = "process",
    workers: int | None = None,
    address: str | None = None,
    on_flight: OnFlight | None = None,
) -> Ensemble:
    """Fly ``scenario`` (a path or a shipped scenario's name; or ``text`` with ``scenario``
    as its source name) once per seed and return the ``Ensemble``.

    Seed ``s`` flies the scenario with ``overrides`` (``--set`` assignments), then
    ``seed=s``, then ``jitter``'s initial state for ``s`` (None: the scenario's own
    ``ensemble.jitter`` if it has one, else none).  ``controller``: as ``simulate`` takes
    by name (None: the file's).  ``executor``: ``"process"`` (default; ``workers``
    processes, default the cores), ``"serial"``, ``"ray"`` (``address``: a cluster's head,
    None: Ray started here), or an ``Executor`` object.  ``on_flight(run, done, total)`` is
    called in this process as each flight finishes (in completion order).  The scenario
    and every seed's variant are validated here first (``ScenarioError``); a flight that
    raises becomes a ``SeedRun`` with ``error`` set, never an exception.
    """
    from mambo_sim.resources import find_scenario
    from mambo_sim.scenario.spec import parse_scenario

    seeds = tuple(int(s) for s in seeds)
    if not seeds:
        raise SweepError("an ensemble needs at least one seed")
    if len(set(seeds)) != len(seeds):
        raise SweepError("an ensemble's seeds must differ (a repeated seed repeats a flight)")
    if text is None:
        path = find_scenario(os.fspath(scenario))
        try:
            text = Path(path).read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            from mambo_sim.errors import ScenarioError

            raise ScenarioError(f"cannot read: {exc}", file=str(path)) from None
        source = str(path)
    else:
        source = str(scenario)
    overrides = tuple(overrides)
    base = parse_scenario(text, source=source, overrides=overrides)
    if jitter is None:
        cfg = getattr(getattr(base, "ensemble", None), "jitter", None)
        jitter = Jitter() if cfg is None else Jitter(cfg.position_m, cfg.velocity_mps, cfg.yaw_deg)
    jobs = []
    for s in seeds:
        job_over = (f"seed={s}", *jitter.overrides(base, s))
        parse_scenario(text, source=source, overrides=overrides + job_over)  # validate now
        jobs.append(SeedJob(s, job_over))
    name = controller or base.controller.type
    runner = SeedRunner(text, source, controller, overrides)
    ex = (
        make_executor(executor, workers=workers, n=len(jobs), address=address)
        if isinstance(executor, str)
        else executor
    )
    start = time.perf_counter()
    got: dict[int, SeedRun] = {}
    for job, res in ex.map(runner, jobs):
        if isinstance(res, BaseException):  # the worker died: the flight's outcome
            res = SeedRun(job.seed, None, f"{type(res).__name__}: {res}", 0.0, job.overrides)
        got[job.seed] = res
        if on_flight is not None:
            on_flight(res, len(got), len(jobs))
    runs = tuple(got[s] for s in seeds)
    controller_name = next((r.summary.controller for r in runs if r.summary is not None), name)
    return Ensemble(
        scenario=base.name,
        controller=controller_name,
        seeds=seeds,
        runs=runs,
        wall_s=time.perf_counter() - start,
        jitter=jitter,
    )
