"""What the commands show for plug-ins and pid: the scenario's bounds measured and printed
for every design alike, expectations never skipped silently, ``--controller`` taking the
plug-in's own ``controller.params``, and UDE-only fields refused where nothing reads them.

Real CLI subprocesses; the plug-in is tests/test_plugins.py's ``HoverPD``.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = [pytest.mark.slow, pytest.mark.subprocess]

ROOT = Path(__file__).resolve().parent.parent
PLUGIN = "tests.test_plugins:HoverPD"
G_PLANT = 9.81  # models/mambo.xml; the controller's nominal model says 10

HOVER = """\
name: hover
duration_s: 1.0
frame: paper
control_rate_hz: 200
initial: {position_m: [0, 0, -0.8]}
controller: {bounds: {roll_deg: 12, pitch_deg: 10}}
expect:
  bounded_ude: {crashed: {equals: false}}
"""


def mambo(*args: str) -> subprocess.CompletedProcess:
    exe = Path(sys.executable).with_name("mambo-sim")
    return subprocess.run([str(exe), *args], cwd=ROOT, capture_output=True, text=True, timeout=300)


@pytest.fixture
def hover(tmp_path) -> Path:
    p = tmp_path / "hover.yaml"
    p.write_text(HOVER)
    return p


def test_run_and_compare_measure_a_plugin_against_the_scenarios_bounds(hover, tmp_path):
    js = tmp_path / "s.json"
    r = mambo(
        "run", str(hover), "--controller", PLUGIN, "--no-record", "-q", "--summary-json", str(js)
    )
    assert r.returncode == 0, r.stderr
    s = json.loads(js.read_text())
    assert (s["roll_bound_deg"], s["pitch_bound_deg"]) == (12.0, 10.0)
    rows = [ln for ln in r.stdout.splitlines() if ln.lstrip().startswith(("roll", "pitch"))]
    assert rows[0].rstrip().endswith("12.0 deg") and rows[1].rstrip().endswith("10.0 deg")
    assert f"{PLUGIN} has no bound of its own" in r.stdout
    assert (
        f"actual angle outside the bound {s['time_outside_bound_s']:.3f} s, worst "
        f"{s['max_actual_over_bound_deg']:+.2f} deg past it"
    ) in r.stdout
    # level hover: the margin inside the tighter bound is all of it
    assert s["max_actual_over_bound_deg"] == pytest.approx(-10.0, abs=1e-6)
    c = mambo("compare", str(hover), "--controllers", f"pid,{PLUGIN}", "--no-record", "-q")
    assert c.returncode == 0, c.stderr
    assert "max |phi_r| deg (bound 12)" in c.stdout and "max |theta_r| deg (bound 10)" in c.stdout
    row = next(ln for ln in c.stdout.splitlines() if "actual past the bound deg" in ln)
    assert row.split()[-1] == f"{s['max_actual_over_bound_deg']:+.2f}"  # the same number


def test_expectations_that_name_other_designs_are_a_warning_not_silence(hover, tmp_path):
    r = mambo("run", str(hover), "--controller", PLUGIN, "--no-record", "-q")
    assert r.returncode == 0, r.stderr
    [line] = r.stderr.strip().splitlines()
    assert line.startswith(
        "mambo-sim: warning: scenario 'hover': its expect block names "
        f"bounded_ude, not {PLUGIN}: no expectation is checked"
    ), line
    keyed = tmp_path / "keyed.yaml"
    keyed.write_text(HOVER + f"  '{PLUGIN}': {{max_abs_roll_deg: {{below: 0.001}}}}\n")
    k = mambo("run", str(keyed), "--controller", PLUGIN, "--no-record", "-q")
    assert k.returncode == 0 and k.stderr == "", k.stderr
    assert f"PASS {PLUGIN}: max_abs_roll_deg below 0.001" in k.stdout


def test_controller_option_takes_the_plugins_own_params(hover, tmp_path):
    js = tmp_path / "s.json"
    r = mambo(
        "run",
        str(hover),
        "--controller",
        PLUGIN,
        "--set",
        "controller.params.k_z=40",
        "--no-record",
        "-q",
        "--summary-json",
        str(js),
    )
    assert r.returncode == 0, r.stderr
    # an altitude PD settles (g_nominal - g_plant) / k_z above its reference (eq 10 at rest)
    s = json.loads(js.read_text())
    assert s["final_position_error_m"] == pytest.approx((10.0 - G_PLANT) / 40.0, abs=2e-4)
    bad = mambo(
        "run", str(hover), "--controller", PLUGIN, "--set", "controller.params.k_q=1", "--no-record"
    )
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1, bad.stderr
    assert "controller.params" in bad.stderr and "k_q" in bad.stderr and "k_z" in bad.stderr
    # a file's params are its own type's: another --controller flies without them
    own = tmp_path / "own.yaml"
    own.write_text(
        HOVER.replace(
            "controller: {bounds: {roll_deg: 12, pitch_deg: 10}}",
            f"controller: {{type: '{PLUGIN}', params: {{k_z: 40}}}}",
        )
    )
    b = mambo("run", str(own), "--controller", "bounded_ude", "--no-record", "-q")
    assert b.returncode == 0, b.stderr


@pytest.mark.parametrize(
    ("args", "field"),
    [
        (["run", "--controller", PLUGIN, "--set", "controller.gains.k_xi1=2"], "controller.gains"),
        (
            ["run", "--controller", "pid", "--set", "controller.yaw_map=rotate"],
            "controller.yaw_map",
        ),
        (
            [
                "compare",
                "--controllers",
                f"pid,{PLUGIN}",
                "--set",
                "controller.reference_rate=zero",
            ],
            "controller.reference_rate",
        ),
        (
            ["sweep", "--controller", "pid", "--grid", "controller.gains.k_xi1=1,2", "-o", "never"],
            "controller.gains",
        ),
    ],
)
def test_ude_only_fields_are_refused_where_nothing_reads_them(hover, args, field):
    command, *rest = args
    r = mambo(command, str(hover), *rest, *([] if command == "sweep" else ["--no-record"]))
    assert r.returncode == 2, r.stdout + r.stderr
    [line] = r.stderr.strip().splitlines()
    assert f"does not read {field} (only the UDE designs" in line, line
    assert not (ROOT / "never").exists()


def test_ude_only_fields_still_apply_when_a_ude_design_flies(hover):
    r = mambo(
        "compare",
        str(hover),
        "--controllers",
        f"bounded_ude,{PLUGIN}",
        "--set",
        "controller.gains.k_xi1=2",
        "--no-record",
        "-q",
    )
    assert r.returncode == 0, r.stderr


def test_a_scenarios_controller_type_runs_code_as_the_docs_say(tmp_path):
    """The trust boundary: naming a plug-in in a scenario imports (runs) its module, from the
    current folder, on mere loading (here the class does not even exist: exit 2, after the
    import ran).  docs/scenarios.md, cli.md and api.md say so."""
    (tmp_path / "sidefx.py").write_text(
        "from pathlib import Path\nPath('ran.txt').write_text('imported')\n"
    )
    (tmp_path / "s.yaml").write_text(
        HOVER.replace(
            "controller: {bounds: {roll_deg: 12, pitch_deg: 10}}",
            "controller: {type: 'sidefx:Nothing'}",
        )
    )
    exe = Path(sys.executable).with_name("mambo-sim")
    r = subprocess.run(
        [str(exe), "run", "s.yaml", "--no-record"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2 and "has no 'Nothing'" in r.stderr, r.stderr
    assert (tmp_path / "ran.txt").read_text() == "imported"
    for doc in ("scenarios.md", "cli.md", "api.md"):
        text = (ROOT / "docs" / doc).read_text()
        assert "runs code" in text.lower() or "run its code" in text, doc
