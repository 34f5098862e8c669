"""mambo-sim sweep: the variant rule, validation, the executors, and a real 8-run campaign."""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st

from mambo_sim.campaigns import sweep
from mambo_sim.campaigns.sweep import (
    Distribution,
    ProcessExecutor,
    SerialExecutor,
    SweepSpec,
    WorkerDied,
    parse_distribution,
    parse_grid,
    parse_random,
    plan_sweep,
    prepare_output,
    run_sweep,
    yaml_value,
)
from mambo_sim.errors import SweepError

SHORT = textwrap.dedent(
    """\
    name: short
    duration_s: 1.5
    frame: paper
    initial: {position_m: [0, 0, -0.8]}
    reference:
      waypoints:
        - {t_s: 0.5, position_m: [-0.1, -0.1, -0.8]}
    expect:
      bounded_ude:
        max_abs_roll_ref_deg: {below: 12}
        final_position_error_m: {below: 0.5}
        crashed: {equals: false}
    """
)

# 100 m/s^2 of plant gravity: four rotors at full thrust lift 1.3 N, the vehicle weighs 7.3 N
# and hits the floor from 0.8 m in about 0.14 s, every time.
GRID = "plant.gravity_mps2=9.81,100"
RANDOM = "plant.payload_kg=uniform(0,0.01)"


def mambo(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "mambo_sim.cli", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=120,
    )


@pytest.fixture
def short(tmp_path) -> Path:
    p = tmp_path / "short.yaml"
    p.write_text(SHORT)
    return p


def read_rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


# --- specification ---------------------------------------------------------------------------


def test_distributions_parse_numbers_only():
    assert parse_distribution("normal(0.1, 2e-3)") == Distribution("normal", 0.1, 0.002)
    assert parse_distribution(" uniform( -1 , .5 ) ") == Distribution("uniform", -1.0, 0.5)
    bad_texts = (
        "normal(0,)",
        "normal(0,1,2)",
        "gauss(0,1)",
        "uniform(1,0)",
        "normal(0,-1)",
        "__import__('os').system('true')",
        "normal(0, 1+1)",
        "uniform(0, inf)",
        "",
    )
    for bad in bad_texts:
        with pytest.raises(SweepError):
            parse_distribution(bad)


def test_grid_values_are_yaml_scalars():
    assert parse_grid("plant.mass_kg=0.07, 0.08,1e-2") == ("plant.mass_kg", (0.07, 0.08, 0.01))
    assert parse_grid("controller.type=ude,bounded_ude") == (
        "controller.type",
        ("ude", "bounded_ude"),
    )
    assert parse_grid("seed=1,2") == ("seed", (1, 2))
    assert parse_grid("x.y=true,false") == ("x.y", (True, False))
    for bad in (
        "plant.mass_kg",
        "plant.mass_kg=",
        "plant.mass_kg=1,,2",
        "=1,2",
        "a..b=1",
        "plant.mass_kg=[1],2",
        "plant.mass_kg=1,1",
        "plant.mass_kg={a: 1}",
    ):
        with pytest.raises(SweepError):
            parse_grid(bad)
    with pytest.raises(SweepError):
        parse_random("plant.mass_kg")


@given(st.floats(allow_nan=True, allow_infinity=True) | st.integers() | st.booleans())
def test_override_values_read_back_exactly(v):
    back = yaml.safe_load(yaml_value(v))
    if isinstance(v, float) and math.isnan(v):
        assert math.isnan(back)
    else:
        assert back == v and type(back) is type(v)


def test_variant_rule_grid_times_draws():
    spec = SweepSpec.parse(["a.b=1,2", "c=x,y,z"], ["d=normal(0,1)", "e=uniform(2,3)"], n=4, seed=7)
    vs = spec.variants()
    assert len(vs) == 2 * 3 * 4
    rng = np.random.default_rng(7)
    d, e = rng.normal(0, 1, 24), rng.uniform(2, 3, 24)
    for v in vs:
        g, j = divmod(v.run, 4)
        vals = dict(v.values)
        assert (vals["a.b"], vals["c"]) == [(a, c) for a in (1, 2) for c in "xyz"][g]
        assert vals["d"] == d[v.run] and vals["e"] == e[v.run]
        assert 0 <= j < 4
    assert [v.values for v in SweepSpec.parse(["a=1,2"]).variants()] == [(("a", 1),), (("a", 2),)]


@pytest.mark.parametrize(
    ("grid", "random", "n"),
    [
        ([], [], None),
        (["a=1"], [], 3),
        ([], ["a=normal(0,1)"], None),
        ([], ["a=normal(0,1)"], 0),
        (["a=1,2"], ["a=normal(0,1)"], 2),
    ],
)
def test_bad_combinations(grid, random, n):
    with pytest.raises(SweepError):
        SweepSpec.parse(grid, random, n)


def test_every_variant_is_validated_before_anything_runs(short):
    # draws from normal(0, 0.01) go negative: payload_kg must be >= 0
    spec = SweepSpec.parse([], ["plant.payload_kg=normal(0,0.01)"], n=20)
    with pytest.raises(SweepError, match=r"run \d+ .*payload_kg"):
        plan_sweep(short, spec)
    with pytest.raises(SweepError, match="unknown key"):
        plan_sweep(short, SweepSpec.parse(["plant.mass_kgg=0.07"]))


def test_output_folder_must_be_empty(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    (out / "keep.txt").write_text("x")
    with pytest.raises(SweepError, match="not empty"):
        prepare_output(out, overwrite=False)
    (out / "runs.csv").write_text("old")
    (out / "run-0001.rrd").write_text("old")
    prepare_output(out, overwrite=True)
    # old results stay until a campaign has new ones (run_sweep; tests/test_faults.py)
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt", "run-0001.rrd", "runs.csv"]


# --- executors -------------------------------------------------------------------------------


def _square_or_die(x: int) -> int:
    if x == 3:
        os._exit(1)  # the worker process dies, as on a crash inside a C library
    if x == 5:
        raise ValueError("five")
    return x * x


@pytest.mark.slow
@pytest.mark.subprocess
def test_process_executor_survives_a_dying_worker_and_an_exception():
    ex = ProcessExecutor(2, chunksize=2)
    out = dict(ex.map(_square_or_die, list(range(8))))
    assert sorted(out) == list(range(8))
    assert isinstance(out[3], WorkerDied)
    assert isinstance(out[5], ValueError)
    assert {k: v for k, v in out.items() if k not in (3, 5)} == {
        k: k * k for k in range(8) if k not in (3, 5)
    }


def test_serial_executor_hands_back_exceptions():
    out = dict(SerialExecutor().map(lambda x: 1 // x, [1, 0, 2]))
    assert out[1] == 1 and out[2] == 0 and isinstance(out[0], ZeroDivisionError)


def test_an_exception_in_a_run_is_a_crashed_row(short, tmp_path, monkeypatch):
    import mambo_sim.run.simulate

    real = mambo_sim.run.simulate.simulate

    def flaky(scenario, **kw):
        if scenario.plant.payload_kg == 0.002:
            raise RuntimeError("boom in the loop")
        return real(scenario, **kw)

    monkeypatch.setattr(mambo_sim.run.simulate, "simulate", flaky)
    plan = plan_sweep(short, SweepSpec.parse(["plant.payload_kg=0,0.002,0.004"]))
    out = tmp_path / "exc"
    prepare_output(out, overwrite=False)
    res = run_sweep(plan, out, executor=SerialExecutor())
    rows = read_rows(out / "runs.csv")
    assert [r["crashed"] for r in rows] == ["False", "True", "False"]
    assert rows[1]["error"] == "RuntimeError: boom in the loop"
    assert rows[1]["max_abs_roll_deg"] == "" and rows[0]["max_abs_roll_deg"] != ""
    assert res.summary["counts"]["errors"] == 1
    [err] = res.summary["errors"]
    assert (err["run"], err["error"]) == (1, "RuntimeError: boom in the loop")
    assert "flaky" in err["traceback"]
    assert res.failed
    e = res.summary["expectations"]["crashed equals False"]
    assert (e["passed"], e["failed"], e["not_run"]) == (2, 0, 1)


# --- a real campaign through the CLI ---------------------------------------------------------


@pytest.mark.slow
@pytest.mark.subprocess
def test_eight_variant_sweep(short, tmp_path):
    out = tmp_path / "a"
    p = mambo(
        "sweep",
        str(short),
        "--grid",
        GRID,
        "--random",
        RANDOM,
        "--n",
        "4",
        "--workers",
        "2",
        "--seed",
        "11",
        "-o",
        str(out),
        cwd=tmp_path,
    )
    assert p.returncode == 1, p.stderr  # the crashes fail "crashed equals False"
    # off a terminal no bar, only the plain progress lines (one every 5 s on a slow machine)
    assert all(x.startswith("sweep short: ") for x in p.stderr.splitlines()), p.stderr
    rows = read_rows(out / "runs.csv")
    assert [r["run"] for r in rows] == [str(i) for i in range(8)]
    assert [r["plant.gravity_mps2"] for r in rows] == ["9.81"] * 4 + ["100"] * 4
    draws = np.random.default_rng(11).uniform(0, 0.01, 8)
    assert [float(r["plant.payload_kg"]) for r in rows] == draws.tolist()
    assert [r["crashed"] for r in rows] == ["False"] * 4 + ["True"] * 4
    assert all("floor" in r["crash_reason"] for r in rows[4:])
    assert all(r["error"] == "" for r in rows)
    assert "wall_time_s" not in rows[0] and "real_time_factor" not in rows[0]
    assert {"waypoint_errors_m_1", "waypoint_reach_times_s_1", "min_k_b"} <= set(rows[0])
    assert [r["pass:crashed equals False"] for r in rows] == ["True"] * 4 + ["False"] * 4
    assert all(r["pass:max_abs_roll_ref_deg below 12.0"] == "True" for r in rows)

    s = json.loads((out / "summary.json").read_text())
    assert s["counts"] == {
        "runs": 8,
        "crashed": 4,
        "vehicle_crashes": 4,
        "errors": 0,
        "all_expectations_passed": 4,
    }
    crash = s["expectations"]["crashed equals False"]
    assert (crash["passed"], crash["failed"], crash["pass_rate"]) == (4, 4, 0.5)
    assert crash["worst_run"] == 4 and crash["recording"] == "run-0004.rrd"
    fpe = s["expectations"]["final_position_error_m below 0.5"]
    worst = max(range(4, 8), key=lambda i: float(rows[i]["final_position_error_m"]))
    assert fpe["worst_run"] == worst
    assert fpe["worst_value"] == float(rows[worst]["final_position_error_m"])
    assert s["expectations"]["max_abs_roll_ref_deg below 12.0"]["recording"] is None
    m = s["metrics"]["max_abs_roll_deg"]
    assert m["worst"] == max(float(r["max_abs_roll_deg"]) for r in rows)
    assert rows[m["worst_run"]]["max_abs_roll_deg"] == repr(m["worst"])
    assert s["metrics"]["min_k_b"]["worst_is"] == "min"
    assert s["wall_time_s"] > 0 and s["workers"] == 2
    recordings = sorted(p.name for p in out.glob("*.rrd"))
    assert recordings == sorted({"run-0004.rrd", f"run-{worst:04d}.rrd"})
    assert "FAIL 4/8 (50.0%) crashed equals False" in p.stdout

    # the same seed again (in this process, serially): the same runs.csv, byte for byte
    again = tmp_path / "b"
    q = mambo(
        "sweep",
        str(short),
        "--grid",
        GRID,
        "--random",
        RANDOM,
        "--n",
        "4",
        "--workers",
        "1",
        "--seed",
        "11",
        "-o",
        str(again),
        cwd=tmp_path,
    )
    assert q.returncode == 1, q.stderr
    assert (again / "runs.csv").read_bytes() == (out / "runs.csv").read_bytes()

    # an occupied folder is refused, and kept as it was
    r = mambo("sweep", str(short), "--grid", GRID, "-o", str(out), cwd=tmp_path)
    assert r.returncode == 2 and "--overwrite" in r.stderr
    assert (out / "runs.csv").read_bytes() == (again / "runs.csv").read_bytes()


@pytest.mark.slow
@pytest.mark.subprocess
@pytest.mark.parametrize(
    "args",
    [
        ["--grid", "plant.mass_kg"],
        ["--grid", "plant.mass_kgg=0.07,0.08"],
        ["--grid", "plant.mass_kg=0.07,abc"],
        ["--random", "plant.payload_kg=normal(0,)", "--n", "2"],
        ["--random", "plant.payload_kg=exec('1')", "--n", "2"],
        ["--random", "plant.payload_kg=uniform(0,0.01)"],
        ["--random", "plant.payload_kg=normal(0,0.01)", "--n", "50"],  # negative draws
        ["--grid", "plant.mass_kg=0.07", "--controller", "lqr"],
        ["--grid", "plant.mass_kg=0.07", "--set", "duration_s=-1"],
        [],
    ],
)
def test_bad_input_exits_2_and_writes_nothing(short, tmp_path, args):
    out = tmp_path / "never"
    p = mambo("sweep", str(short), *args, "-o", str(out), cwd=tmp_path)
    assert p.returncode == 2, (p.stdout, p.stderr)
    assert p.stderr.startswith("mambo-sim: error:") or "usage" in p.stderr
    assert not out.exists()


@pytest.mark.slow
@pytest.mark.subprocess
def test_all_passing_sweep_exits_0_with_no_recordings(short, tmp_path):
    out = tmp_path / "ok"
    p = mambo(
        "sweep",
        str(short),
        "--grid",
        "controller.bounds.roll_deg=10,12",
        "--workers",
        "2",
        "-o",
        str(out),
        cwd=tmp_path,
    )
    assert p.returncode == 0, p.stderr
    rows = read_rows(out / "runs.csv")
    assert [r["controller.bounds.roll_deg"] for r in rows] == ["10", "12"]
    assert [r["roll_bound_deg"] for r in rows] == ["10.0", "12.0"]
    assert sorted(x.name for x in out.iterdir()) == ["runs.csv", "summary.json"]
    assert sweep.RUNS_CSV == "runs.csv"


@pytest.mark.slow
@pytest.mark.subprocess
def test_sweep_takes_a_shipped_scenario_by_name(tmp_path):
    """``sweep three_waypoint`` (a name, as for run and compare; no such file here)."""
    out = tmp_path / "named"
    p = mambo(
        "sweep",
        "three_waypoint",
        "--grid",
        "controller.bounds.roll_deg=10",
        "--set",
        "duration_s=0.3",
        "--set",
        "reference={waypoints: []}",
        "--set",
        "expect={}",
        "--workers",
        "1",
        "-q",
        "-o",
        str(out),
        cwd=tmp_path,
    )
    assert p.returncode == 0, p.stdout + p.stderr
    rows = read_rows(out / "runs.csv")
    assert [(r["steps"], r["crashed"]) for r in rows] == [("300", "False")]
    assert "three_waypoint" in (out / "summary.json").read_text()
