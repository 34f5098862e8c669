"""The command line as a new user meets it: --version, help, conflicting flags, progress."""

from __future__ import annotations

import io
import re
import signal
import subprocess
import sys
from importlib.metadata import version
from pathlib import Path

import pytest

from mambo_sim import cli, progress
from mambo_sim.progress import Progress
from tests.helpers import SHORT, mambo

COMMANDS = ("run", "check", "compare", "schema", "inspect", "plot", "sweep")


@pytest.fixture
def keep_sigterm():
    """cli.main installs a SIGTERM handler; put pytest's back afterwards."""
    old = signal.getsignal(signal.SIGTERM)
    yield
    signal.signal(signal.SIGTERM, old)


@pytest.fixture
def short(tmp_path) -> Path:
    p = tmp_path / "short.yaml"
    p.write_text(SHORT)
    return p


@pytest.mark.subprocess
def test_version_is_the_installed_distribution(tmp_path):
    r = mambo("--version", cwd=tmp_path)
    assert r.returncode == 0
    assert r.stdout.strip() == f"mambo-sim {version('mambo-sim')}"


def test_every_command_has_a_description_an_example_and_helped_options():
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert set(COMMANDS) <= set(sub.choices)
    for name, sp in sub.choices.items():
        assert sp.description and len(sp.description) > 40, name
        assert sp.epilog and sp.epilog.startswith("example") and "mambo-sim " + name in sp.epilog
        for action in sp._actions:
            assert action.help, f"{name} {action.option_strings or action.dest} has no help"


@pytest.mark.slow
@pytest.mark.subprocess
@pytest.mark.parametrize(
    "flags",
    [
        ["-o", "x.png", "--no-record"],
        ["-o", "x.rrd", "--no-record"],
        ["--overwrite", "--no-record"],
    ],
)
@pytest.mark.parametrize("command", ["run", "compare"])
def test_conflicting_flags_exit_2_with_one_line(tmp_path, short, command, flags):
    r = mambo(command, str(short), *flags, cwd=tmp_path)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "--no-record" in lines[0] and "contradict" in lines[0], r.stderr
    assert r.stdout == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == ["short.yaml"]


@pytest.mark.slow
@pytest.mark.subprocess
def test_argparse_errors_are_one_line(tmp_path):
    r = mambo("run", cwd=tmp_path)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        "mambo-sim run: error: the following arguments are required: scenario "
        "(see mambo-sim run --help)"
    ]


@pytest.mark.slow
@pytest.mark.subprocess
def test_a_typo_in_controllers_names_that_flag(tmp_path, short):
    r = mambo("compare", str(short), "--controllers", "ude,bounded_ud", "--no-record", cwd=tmp_path)
    assert r.returncode == 2
    assert r.stderr.startswith("mambo-sim: error: --controllers: ")
    assert "did you mean 'bounded_ude'" in r.stderr


class _Log(io.StringIO):
    def isatty(self) -> bool:
        return False


LINE = re.compile(
    r"^(?P<label>.+): (?P<done>\d+)/(?P<total>\d+) steps \((?P<pct>[\d.]+)%\), "
    r"(?P<rate>[\d.e+]+|\?) steps/s, elapsed [\d.]+ s, ETA (?:[\d.]+ s|\?)$"
)


def test_progress_without_a_terminal_prints_plain_lines():
    log = _Log()
    p = Progress("demo", stream=log, interval_s=0.0)
    for i in range(0, 1001, 250):
        p(i, 1000)
    p.close()
    lines = log.getvalue().splitlines()
    assert "\r" not in log.getvalue()
    assert len(lines) == 6  # five calls and the closing line
    got = [LINE.match(x) for x in lines]
    assert all(got), lines
    assert [int(m["done"]) for m in got] == [0, 250, 500, 750, 1000, 1000]
    assert {int(m["total"]) for m in got} == {1000}
    assert float(got[2]["pct"]) == 50.0


def test_the_eta_counts_from_the_first_report_not_from_the_set_up(monkeypatch):
    """20 s of set-up (the fast loop's cold compile) before the first report, then 500
    steps a second: 490 steps left read 0.98 s, not the 20 s a rate from the start gives."""
    import mambo_sim.progress as progress

    clock = iter([0.0, 20.0, 21.0])  # created, first report, second report
    monkeypatch.setattr(progress.time, "perf_counter", lambda: next(clock))
    log = _Log()
    p = Progress("demo", stream=log, interval_s=0.0)
    p(10, 1000)
    p(510, 1000)
    first, second = log.getvalue().splitlines()
    assert first.endswith("? steps/s, elapsed 20.0 s, ETA ?"), first
    assert second.endswith("500 steps/s, elapsed 21.0 s, ETA 1.0 s"), second


def test_progress_lines_are_spaced_by_the_interval():
    log = _Log()
    p = Progress("demo", stream=log, interval_s=3600.0)
    for i in range(100):
        p(i, 100)
    p.close()
    assert log.getvalue() == ""  # nothing inside the first interval, so no closing line


def test_quiet_silences_progress():
    log = _Log()
    p = Progress("demo", stream=log, interval_s=0.0, quiet=True)
    p(5, 10)
    p.close()
    assert log.getvalue() == ""


@pytest.mark.parametrize("quiet", [False, True])
def test_run_without_a_terminal_reports_progress_unless_quiet(
    short, monkeypatch, capsys, quiet, keep_sigterm
):
    monkeypatch.setattr(progress, "INTERVAL_S", 0.0)
    code = cli.main(["run", str(short), "--no-record", *(["--quiet"] if quiet else [])])
    assert code == 0
    from mambo_sim.fast.jit import COMPILE_NOTICE

    # the fast loop's one-time compile is announced whenever the cache is cold, -q or not
    err = capsys.readouterr().err.replace(COMPILE_NOTICE + "\n", "")
    if quiet:
        assert err == ""
    else:
        lines = err.splitlines()
        assert len(lines) > 10 and all(LINE.match(x) for x in lines), lines[:3]
        assert lines[-1].startswith("short bounded_ude: 3000/3000 steps (100.0%)")


def test_check_reports_progress_over_all_its_runs(short, monkeypatch, capsys, keep_sigterm):
    monkeypatch.setattr(progress, "INTERVAL_S", 0.0)
    code = cli.main(["check", str(short)])
    assert code == 0
    lines = capsys.readouterr().err.splitlines()
    assert lines and lines[-1].startswith("check: 3000/3000 steps")


@pytest.mark.subprocess
def test_help_runs_in_a_subprocess(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "mambo_sim.cli", "sweep", "--help"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert r.returncode == 0 and "--grid PATH=v1,v2,..." in r.stdout
    assert "every combination is flown" in r.stdout.replace("\n", " ").replace("  ", " ")


@pytest.mark.slow
@pytest.mark.subprocess
def test_scenarios_lists_every_shipped_file_with_its_description(tmp_path):
    import yaml

    root = Path(__file__).resolve().parents[1] / "scenarios"
    r = mambo("scenarios", "--full", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    text = " ".join(r.stdout.split())
    for f in sorted(root.glob("*.yaml")):
        data = yaml.safe_load(f.read_text())
        assert f" {f.stem} {data['duration_s']:g} s " in text, f.stem
        assert " ".join(str(data["description"]).split()) in text, f.stem


@pytest.mark.slow
@pytest.mark.subprocess
@pytest.mark.parametrize(
    ("arg", "hint"),
    [
        ("three_waypont", "did you mean 'three_waypoint'?"),
        ("wind_gust.yaml", "did you mean 'wind_gusts'?"),
        ("scenarios/three_waypont.yaml", "did you mean 'scenarios/three_waypoint.yaml'?"),
    ],
)
def test_a_missing_scenario_gets_did_you_mean(arg, hint):
    r = mambo("run", arg, "--no-record", cwd=Path(__file__).resolve().parents[1])
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"mambo-sim: error: {arg}: ")
    assert hint in lines[0]


@pytest.mark.slow
@pytest.mark.subprocess
def test_a_shipped_scenario_runs_by_name_from_any_folder(tmp_path):
    r = mambo(
        "run",
        "three_waypoint",
        "--set",
        "duration_s=0.3",
        "--set",
        "reference.waypoints=[{t_s: 0.1, position_m: [0, 0, -0.8]}]",
        "--no-record",
        cwd=tmp_path,
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("three_waypoint with bounded_ude: 0.300 s simulated")
