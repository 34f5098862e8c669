"""``--seeds`` on run, compare and check, and the scenario's ``ensemble:`` section, through
the command line (subprocesses, as a user runs it)."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from mambo_sim.campaigns.ensemble import Rate, rate_holds, wilson_interval
from mambo_sim.errors import ScenarioError
from mambo_sim.scenario.spec import parse_scenario

# 2 s with noisy sensors: every seed flies differently, all finish within 5 cm
NOISY = textwrap.dedent(
    """\
    name: noisy
    duration_s: 2
    frame: paper
    control_rate_hz: 200
    initial: {position_m: [0, 0, -0.8]}
    reference:
      waypoints:
        - {t_s: 0.2, position_m: [-0.1, 0.1, -0.8]}
    controller: {type: bounded_ude, gains: {preset: calibrated}}
    sensors: {position_noise_m: 0.002}
    expect:
      bounded_ude:
        crashed: {equals: false}
    """
)


def mambo(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "mambo_sim.cli", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.fixture
def noisy(tmp_path) -> Path:
    p = tmp_path / "noisy.yaml"
    p.write_text(NOISY)
    return p


@pytest.mark.slow
@pytest.mark.subprocess
def test_run_seeds_summary_json_layout(tmp_path, noisy):
    r = mambo(
        "run",
        str(noisy),
        "--seeds",
        "2-4",
        "--workers",
        "2",
        "--summary-json",
        "e.json",
        "-q",
        cwd=tmp_path,
    )
    assert r.returncode == 0, r.stderr
    d = json.loads((tmp_path / "e.json").read_text())
    e = d["ensemble"]
    assert e["n_seeds"] == 3 and e["seeds"] == [2, 3, 4]
    for key in ("crash_rate", "failure_rate"):
        assert e[key]["rate"] == 0.0 and e[key]["ci95"] == list(wilson_interval(0, 3))
    q = d["metrics"]["final_position_error_m"]
    assert set(q) >= {"median", "p05", "p95", "min", "max"}
    finals = sorted(row["final_position_error_m"] for row in d["runs"])
    assert q["min"] == finals[0] and q["max"] == finals[-1] and q["median"] == finals[1]
    assert [row["seed"] for row in d["runs"]] == [2, 3, 4]
    assert len(set(finals)) == 3  # the sensor noise differs seed to seed
    assert "noisy with bounded_ude: 3 seeds (2-4)" in r.stdout
    assert "PASS bounded_ude: every seed: crashed equals False (passed on 3 of 3 seeds)" in r.stdout
    assert not (tmp_path / "runs").exists()  # an ensemble records nothing


@pytest.mark.slow
@pytest.mark.subprocess
def test_check_fails_a_broken_ensemble_expectation_and_writes_junit(tmp_path):
    p = tmp_path / "e.yaml"
    p.write_text(
        NOISY
        + textwrap.dedent(
            """\
        judge: {position_tolerance_m: 1.0e-6}   # every seed misses by more: all fail
        ensemble:
          seeds: 3
          expect:
            bounded_ude:
              failure_rate: {at_most: 0.1}
              crash_rate: {at_most: 0.0}
              final_position_error_m: {max: {below: 0.05}, median: {below: 1.0e-9}}
        """
        )
    )
    r = mambo("check", str(p), "--workers", "2", "--junit", "j.xml", "-q", cwd=tmp_path)
    assert r.returncode == 1, r.stdout + r.stderr
    out = r.stdout
    assert "FAIL" in out and "failure_rate at_most 0.1 (3/3 = 1.00 [0.44, 1.00]" in out
    assert "PASS " in out and "crash_rate at_most 0 (0/3" in out
    assert "final_position_error_m max below 0.05" in out
    assert f"FAIL {p} bounded_ude: final_position_error_m median below 1e-09" in out
    assert "every seed: crashed equals False" in out
    assert "3 passed, 2 failed" in out
    suite = ET.parse(tmp_path / "j.xml").getroot()
    assert suite.get("tests") == "5" and suite.get("failures") == "2"


@pytest.mark.slow
@pytest.mark.subprocess
def test_compare_seeds_pairs_the_designs(tmp_path, noisy):
    r = mambo(
        "compare",
        str(noisy),
        "--seeds",
        "3",
        "--controllers",
        "bounded_ude,pid",
        "--workers",
        "2",
        "--summary-json",
        "c.json",
        "-q",
        cwd=tmp_path,
    )
    assert r.returncode == 0, r.stderr
    assert "paired tests, bounded_ude (a) vs pid (b)" in r.stdout
    assert "exact McNemar" in r.stdout and "Wilcoxon signed-rank" in r.stdout
    d = json.loads((tmp_path / "c.json").read_text())
    assert [x["controller"] for x in d["designs"]] == ["bounded_ude", "pid"]
    tests = {t["metric"]: t for t in d["paired"][0]["tests"]}
    assert tests["failed"]["test"] == "mcnemar_exact" and tests["failed"]["p_value"] == 1.0
    w = tests["final_position_error_m"]
    a = [row["final_position_error_m"] for row in d["designs"][0]["runs"]]
    b = [row["final_position_error_m"] for row in d["designs"][1]["runs"]]
    from scipy.stats import wilcoxon

    assert w["test"] == "wilcoxon" and w["p_value"] == pytest.approx(wilcoxon(a, b).pvalue)


@pytest.mark.slow
@pytest.mark.subprocess
@pytest.mark.parametrize(
    "args",
    [
        ("--seeds", "0"),
        ("--seeds", "x"),
        ("--seeds", "3", "-o", "a.rrd"),
        ("--seeds", "3", "--workers", "0"),
    ],
)
def test_bad_ensemble_arguments_exit_2(tmp_path, noisy, args):
    r = mambo("run", str(noisy), *args, cwd=tmp_path)
    assert r.returncode == 2, r.stdout + r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr


def test_rate_decision_rule_through_the_wilson_interval():
    none, all_, half = Rate.of([False] * 10), Rate.of([True] * 10), Rate.of([True, False] * 10)
    assert rate_holds(none, "at_most", 0.0)  # 0 of 10: the interval starts at 0
    assert not rate_holds(Rate.of([True] + [False] * 9), "at_most", 0.0)  # lo > 0
    assert not rate_holds(all_, "at_most", 0.5)  # lo = 10/(10 + z^2) = 0.72 > 0.5
    assert rate_holds(half, "at_most", 0.4) and not rate_holds(half, "at_least", 0.8)
    lo, hi = half.ci95
    assert rate_holds(half, "at_most", lo) and not rate_holds(half, "below", lo)
    assert rate_holds(half, "at_least", hi) and not rate_holds(half, "above", hi)
    assert not rate_holds(Rate.of([]), "at_most", 1.0)


@pytest.mark.parametrize(
    ("section", "words"),
    [
        ("ensemble: {seeds: 5-2}", "ensemble.seeds: expected A <= B"),
        (
            "ensemble: {expect: {bounded_ude: {failure_rate: {p95: {below: 1}}}}}",
            "failure_rate.p95: a rate takes",
        ),
        (
            "ensemble: {expect: {bounded_ude: {final_position_error_m: {below: 1}}}}",
            "final_position_error_m.below: a metric takes a quantile",
        ),
        ("ensemble: {expect: {bounded_ude: {crashed: {at_most: 0}}}}", "did you mean 'crash_rate'"),
        ("ensemble: {jitter: {position_m: -1}}", "ensemble.jitter.position_m"),
    ],
)
def test_bad_ensemble_sections_name_the_field(section, words):
    with pytest.raises(ScenarioError, match=words.replace("(", r"\(")):
        parse_scenario(NOISY + section + "\n")
