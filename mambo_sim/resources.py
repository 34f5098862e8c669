"""Where the shipped models and scenarios are, installed or in a checkout.

A wheel installs them as package data (``mambo_sim/models``, ``mambo_sim/scenarios``, found
with ``importlib.resources``); in a checkout (and an editable install) they are the
top-level ``models/`` and ``scenarios/`` folders, which setup.py maps into the package, so
there is one copy of each file.  ``find_scenario`` turns a command-line argument into a
file: an existing path as it is, otherwise the name of a shipped scenario.
"""

from __future__ import annotations

from functools import cache
from importlib import resources
from pathlib import Path

from mambo_sim.errors import ScenarioError

_CHECKOUT = Path(__file__).resolve().parents[1]
SCENARIO_SUFFIXES = (".yaml", ".yml")


def _data_dir(name: str) -> Path:
    installed = Path(str(resources.files("mambo_sim").joinpath(name)))
    if installed.is_dir():
        return installed
    return _CHECKOUT / name


@cache
def models_dir() -> Path:
    """The folder holding ``scene.xml`` and ``mambo.xml``."""
    return _data_dir("models")


@cache
def scenarios_dir() -> Path:
    """The folder of the shipped scenario files."""
    return _data_dir("scenarios")


def shipped_scenarios() -> dict[str, Path]:
    """Shipped scenarios by name (the file name without ``.yaml``), sorted by name."""
    d = scenarios_dir()
    if not d.is_dir():
        return {}
    files = sorted(p for p in d.iterdir() if p.suffix in SCENARIO_SUFFIXES and p.is_file())
    return {p.stem: p for p in files}


def find_scenario(arg: Path | str) -> Path:
    """The scenario file ``arg`` names: a path that exists, else a shipped scenario's name.

    ``ScenarioError`` (naming ``arg``, with the closest existing file or shipped name) when
    it is neither.
    """
    from mambo_sim.errors import did_you_mean

    path = Path(arg)
    if path.exists():
        return path
    text = str(arg)
    shipped = shipped_scenarios()
    bare = path.name == text  # no folder in it
    if bare and (path.suffix in SCENARIO_SUFFIXES or not path.suffix):
        name = path.stem if path.suffix in SCENARIO_SUFFIXES else text
        if name in shipped:
            return shipped[name]
    # Neither: suggest a file next to it, or a shipped name.
    near: list[str] = []
    parent = path.parent
    if parent.is_dir():
        near = [
            str(parent / p.name) if not bare else p.name
            for p in parent.iterdir()
            if p.suffix in SCENARIO_SUFFIXES
        ]
    hint = did_you_mean(text, near)
    if not hint:
        hint = did_you_mean(path.stem if path.suffix in SCENARIO_SUFFIXES else text, shipped)
    what = "no such file, nor a shipped scenario of that name" if bare else "file not found"
    raise ScenarioError(f"{what}{hint}; `mambo-sim scenarios` lists the shipped ones", file=text)
