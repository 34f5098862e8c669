"""The package as a user installs it: a wheel in a fresh venv, used from another folder."""

from __future__ import annotations

import json
import os
import site
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from mambo_sim.resources import find_scenario, models_dir, scenarios_dir, shipped_scenarios

ROOT = Path(__file__).resolve().parents[1]


def test_the_checkout_finds_its_own_folders():
    assert models_dir() == ROOT / "models"
    assert scenarios_dir() == ROOT / "scenarios"
    assert set(shipped_scenarios()) == {p.stem for p in (ROOT / "scenarios").glob("*.yaml")}


def test_find_scenario_takes_paths_then_names(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert find_scenario("three_waypoint") == ROOT / "scenarios" / "three_waypoint.yaml"
    assert find_scenario("three_waypoint.yaml") == ROOT / "scenarios" / "three_waypoint.yaml"
    (tmp_path / "three_waypoint.yaml").write_text("name: mine\n")
    assert find_scenario("three_waypoint.yaml") == Path("three_waypoint.yaml")  # a file wins


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Path:
    """A venv outside the checkout with the wheel built from it, without dependencies: the
    venv sees this environment's site-packages (numpy, mujoco, rerun) through a .pth file,
    but not its editable install of mambo-sim (a plain path line runs no .pth inside it)."""
    tmp = tmp_path_factory.mktemp("install")
    wheels = tmp / "wheels"
    # pip runs without PYTHONPATH (_env): with the checkout on it, pip would see the
    # checkout's mambo_sim.egg-info (the wheel build writes it) as mambo-sim installed
    # already, and install nothing into the venv.
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "-q",
            "--no-deps",
            "--no-build-isolation",
            "-w",
            str(wheels),
            str(ROOT),
        ],
        check=True,
        capture_output=True,
        cwd=tmp,
        env=_env(),
    )
    (wheel,) = wheels.glob("mambo_sim-*.whl")
    venv = tmp / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    py = venv / "bin" / "python"
    out = subprocess.run(
        [str(py), "-c", "import site; print(site.getsitepackages()[0])"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    Path(out, "_test_env.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "--python",
            str(py),
            "install",
            "-q",
            "--no-deps",
            "--no-index",
            str(wheel),
        ],
        check=True,
        capture_output=True,
        env=_env(),
    )
    return venv


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env["PYTHONNOUSERSITE"] = "1"
    return env


@pytest.mark.slow
@pytest.mark.subprocess
def test_wheel_holds_models_and_scenarios(installed):
    (wheel,) = (installed.parent / "wheels").glob("*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for p in (ROOT / "models").glob("*.xml"):
        assert f"mambo_sim/models/{p.name}" in names
    for p in (ROOT / "scenarios").glob("*.yaml"):
        assert f"mambo_sim/scenarios/{p.name}" in names


@pytest.mark.slow
@pytest.mark.subprocess
def test_installed_wheel_flies_a_shipped_scenario_from_another_folder(installed, tmp_path):
    bin_ = installed / "bin"
    where = subprocess.run(
        [
            str(bin_ / "python"),
            "-c",
            "import mambo_sim, controllers, mambo_sim.resources as r;"
            "print(mambo_sim.__file__); print(controllers.__file__); print(r.models_dir())",
        ],
        cwd=tmp_path,
        env=_env(),
        check=True,
        capture_output=True,
        text=True,
    ).stdout.split()
    for w in where:  # the code and the models come from the venv, not from the checkout
        assert Path(w).resolve().is_relative_to(installed.resolve()), where
        assert not Path(w).resolve().is_relative_to(ROOT), where
    r = subprocess.run(
        [str(bin_ / "mambo-sim"), "scenarios"],
        cwd=tmp_path,
        env=_env(),
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    assert "three_waypoint " in r.stdout and "The paper's three-waypoint" in r.stdout
    r = subprocess.run(
        [
            str(bin_ / "mambo-sim"),
            "run",
            "three_waypoint",
            "--set",
            "duration_s=1.5",
            "--set",
            "reference.waypoints=[{t_s: 0.5, position_m: [0.1, 0, -0.8]}]",
            "-o",
            "flight.rrd",
            "--summary-json",
            "s.json",
        ],
        cwd=tmp_path,
        env=_env(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    # The first run of a fresh install compiles the fast loop (numba refuses the index of
    # another install: other source paths and mtimes) and says so, whatever else the
    # cache holds; no ETA counts the compile as flight (0.1 s of it here).
    from mambo_sim.fast.jit import COMPILE_NOTICE

    assert COMPILE_NOTICE in r.stderr, r.stderr
    etas = [float(x.split(" s")[0]) for x in r.stderr.split("ETA ")[1:] if x[0].isdigit()]
    assert all(e < 5.0 for e in etas), r.stderr
    assert (tmp_path / "flight.rrd").stat().st_size > 10_000
    s = json.loads((tmp_path / "s.json").read_text())
    assert s["scenario"] == "three_waypoint" and s["steps"] == 1500 and not s["crashed"]
