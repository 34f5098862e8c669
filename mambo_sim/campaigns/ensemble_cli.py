"""``run``, ``compare`` and ``check`` over a seed ensemble (``--seeds``, or a scenario's
``ensemble:`` section): the flights, the tables on stdout and the ``--summary-json``.

The statistics are ``campaigns.ensemble``'s; this module only flies and prints them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

from mambo_sim.campaigns.ensemble import (
    Ensemble,
    EnsembleResult,
    PairedTest,
    evaluate_ensemble,
    fly_ensemble,
    mcnemar_exact,
    wilcoxon_paired,
)
from mambo_sim.errors import RecordingError

if TYPE_CHECKING:  # annotations only
    from mambo_sim.scenario.spec import Scenario

#: Metrics the ensemble table shows (those a design measured), in this order.
TABLE_METRICS = (
    "final_position_error_m",
    "max_position_error_after_s",
    "waypoint_errors_m",
    "max_overshoot_m",
    "max_abs_roll_ref_deg",
    "max_abs_pitch_ref_deg",
    "max_tilt_ref_deg",
    "max_abs_roll_deg",
    "max_abs_pitch_deg",
    "max_tilt_deg",
    "time_outside_bound_s",
    "rotor_saturation_s",
    "min_k_b",
    "tracking_lost_frames",
    "max_tracking_gap_s",
    "min_tracking_inliers",
    "wrong_model_frames",
    "max_vo_error_m",
    "final_vo_error_m",
    "sim_time_s",
)
#: Continuous metrics ``compare`` pairs with the Wilcoxon signed-rank test.
PAIRED_METRICS = (
    "final_position_error_m",
    "max_position_error_after_s",
    "max_tilt_deg",
    "max_tilt_ref_deg",
    "time_outside_bound_s",
    "rotor_saturation_s",
    "tracking_lost_frames",
    "max_tracking_gap_s",
    "max_vo_error_m",
)


def check_no_recording(args) -> None:
    """An ensemble writes no recording: ``-o`` with ``--seeds`` is a contradiction."""
    if getattr(args, "output", None) or getattr(args, "video", None):
        raise RecordingError(
            "--seeds flies an ensemble, which writes no recording or video "
            "(re-run one seed with --set seed=S to record it); drop -o/--video"
        )


def fly(path: str, seeds: Sequence[int], controller: str | None, args, label: str) -> Ensemble:
    """One ensemble with a progress line per finished flight."""
    from mambo_sim.progress import Progress

    progress = Progress(label, quiet=getattr(args, "quiet", False), unit="flights")
    try:
        return fly_ensemble(
            path,
            seeds,
            controller=controller,
            overrides=tuple(args.set),
            executor=getattr(args, "executor", None) or "process",
            workers=getattr(args, "workers", None),
            address=getattr(args, "address", None),
            on_flight=lambda run, done, total: progress(done, total),
        )
    finally:
        progress.close()


def seed_range(seeds: Sequence[int]) -> str:
    s = list(seeds)
    if s == list(range(s[0], s[0] + len(s))):
        return f"{s[0]}-{s[-1]}" if len(s) > 1 else str(s[0])
    return ",".join(map(str, s))


def _is_element(name: str, base: str) -> bool:
    """``name`` is metric ``base`` or one element of it (``base_2``)."""
    return name == base or (name.startswith(base + "_") and name[len(base) + 1 :].isdigit())


def _num(v: float | None, fmt: str = ".4g") -> str:
    return "-" if v is None or not math.isfinite(v) else format(v, fmt)


def format_ensemble(ens: Ensemble, results: Sequence[EnsembleResult] = ()) -> str:
    """One design over its seeds: rates with Wilson intervals, quantiles, failures."""
    lines = [
        f"{ens.scenario} with {ens.controller}: {ens.n_seeds} seeds "
        f"({seed_range(ens.seeds)}) flown in {ens.wall_s:.1f} s"
    ]
    j = ens.jitter
    if j.active:
        lines.append(
            f"  initial-state jitter (sigma): position {j.position_m:g} m, velocity "
            f"{j.velocity_mps:g} m/s, yaw {j.yaw_deg:g} deg"
        )
    lines.append("  rates (95 % Wilson score interval):")
    lines.append(f"    {'crashed':44} {ens.crash_rate}")
    lines.append(f"    {'failed':44} {ens.failure_rate}")
    for name, rate in ens.expectation_rates().items():
        lines.append(f"    {'passes ' + name:44} {rate}")
    lines.append(
        f"  {'metric':34}{'median':>10}{'p05':>10}{'p95':>10}{'min':>10}{'max':>10}{'n':>5}"
    )
    qs = ens.metrics()
    for base in TABLE_METRICS:
        for name, q in qs.items():
            if _is_element(name, base) and q.n:
                lines.append(
                    f"  {name:34}"
                    + "".join(f"{_num(v):>10}" for v in (q.median, q.p05, q.p95, q.min, q.max))
                    + f"{q.n:>5}"
                )
    failed = [r for r in ens.runs if r.failed]
    for r in failed[:8]:
        why = r.summary.failure_reason if r.summary is not None else (r.error or "").split("\n")[0]
        lines.append(f"  seed {r.seed}: {why}")
    if len(failed) > 8:
        lines.append(f"  ... and {len(failed) - 8} more failed seeds (--summary-json has all)")
    for e in results:
        lines.append(
            f"  {'PASS' if e.passed else 'FAIL'} {e.controller}: {e.name} "
            f"({e.detail}{value_text(e)})"
        )
    return "\n".join(lines)


def value_text(e: EnsembleResult) -> str:
    """What a PASS/FAIL line adds after the detail: the quantile's value (rates and
    every-seed lines say theirs in the detail)."""
    if e.metric.endswith("_rate") or e.name.startswith("every seed"):
        return ""
    return f": {_fmt_q(e.value)}"


def _fmt_q(v: Any) -> str:
    if isinstance(v, list):
        return "[" + ", ".join(_num(x) for x in v) + "]"
    return _num(v, ".6g") if v is not None else "none (not measured)"


def paired_tests(a: Ensemble, b: Ensemble) -> list[PairedTest]:
    """Design ``a`` against ``b`` on the same seeds: exact McNemar on failure and on crash,
    Wilcoxon signed-rank on each continuous metric both measured."""
    if a.seeds != b.seeds:
        raise ValueError("paired tests need the same seeds")
    out = [
        mcnemar_exact([r.failed for r in a.runs], [r.failed for r in b.runs], metric="failed"),
        mcnemar_exact([r.crashed for r in a.runs], [r.crashed for r in b.runs], metric="crashed"),
    ]
    for m in PAIRED_METRICS:
        va, vb = a.values(m), b.values(m)
        if any(v is not None for v in va) and any(v is not None for v in vb):
            out.append(wilcoxon_paired(va, vb, metric=m))
    return out


def format_comparison(ensembles: Sequence[Ensemble], paired: dict[str, list[PairedTest]]) -> str:
    """Designs side by side over the same seeds, then the paired tests against the first."""
    names = [e.controller for e in ensembles]
    w = max(24, *(len(n) + 2 for n in names))
    e0 = ensembles[0]
    lines = [
        f"{e0.scenario}: " + ", ".join(names) + f" on the same {e0.n_seeds} seeds "
        f"({seed_range(e0.seeds)})",
        " " * 36 + "".join(f"{n:>{w}}" for n in names),
    ]

    def rate_cell(r) -> str:
        return f"{r.k}/{r.n} [{r.ci95[0]:.2f},{r.ci95[1]:.2f}]"

    lines.append(
        f"  {'crashed (95 % Wilson)':34}"
        + "".join(f"{rate_cell(e.crash_rate):>{w}}" for e in ensembles)
    )
    lines.append(
        f"  {'failed (95 % Wilson)':34}"
        + "".join(f"{rate_cell(e.failure_rate):>{w}}" for e in ensembles)
    )
    qs = [e.metrics() for e in ensembles]
    for base in TABLE_METRICS:
        for name in qs[0]:
            if not _is_element(name, base):
                continue
            cells = []
            for q in qs:
                x = q.get(name)
                cells.append(
                    "-"
                    if x is None or not x.n
                    else f"{_num(x.median)} [{_num(x.p05)},{_num(x.p95)}]"
                )
            if any(c != "-" for c in cells):
                lines.append(
                    f"  {name + ' median [p05,p95]':34}"[:38] + "".join(f"{c:>{w}}" for c in cells)
                )
    for other, tests in paired.items():
        lines.append(f"  paired tests, {e0.controller} (a) vs {other} (b), two-sided p:")
        for t in tests:
            if t.test == "mcnemar_exact":
                lines.append(
                    f"    {t.metric:28} exact McNemar: only a {t.b_better}, only b "
                    f"{t.a_better}, p = {t.p_value:.3g}"
                )
            else:
                lines.append(
                    f"    {t.metric:28} Wilcoxon signed-rank: n = {t.n}, a lower on "
                    f"{t.a_better}, higher on {t.b_better}, median a-b "
                    f"{_num(t.median_difference)}, p = {t.p_value:.3g}"
                )
    return "\n".join(lines)


def exit_code(ensembles: Sequence[Ensemble], results: Sequence[EnsembleResult]) -> int:
    """0, or 1 when an ensemble expectation failed (crashes alone are rates, not failures)."""
    return 1 if any(not e.passed for e in results) else 0


def expectations_of(
    scenario: Scenario, controller: str, ens: Ensemble
) -> tuple[EnsembleResult, ...]:
    """The scenario's ensemble expectations of this design, with its per-flight ones."""
    block = scenario.ensemble.expect.get(controller, {}) if scenario.ensemble else {}
    return evaluate_ensemble(ens, block)


def comparison_json(
    ensembles: Sequence[Ensemble],
    paired: dict[str, list[PairedTest]],
    results: Mapping[str, Sequence[EnsembleResult]],
) -> dict[str, Any]:
    """``compare --seeds --summary-json``: each design's ensemble JSON, and the paired tests."""
    return {
        "scenario": ensembles[0].scenario,
        "seeds": list(ensembles[0].seeds),
        "designs": [
            dict(e.to_json(), expectations=[r.to_json() for r in results.get(e.controller, ())])
            for e in ensembles
        ],
        "paired": [
            {"a": ensembles[0].controller, "b": other, "tests": [t.to_json() for t in ts]}
            for other, ts in paired.items()
        ],
    }
