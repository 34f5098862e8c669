"""The ``scenario=`` argument of the envs: a ``Scenario``, a YAML path, or a shipped name."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mambo_sim.errors import ScenarioError
from mambo_sim.scenario.config import did_you_mean
from mambo_sim.scenario.spec import Scenario, load_scenario

#: The scenarios that ship with the project (the repository's scenarios/ folder).
SHIPPED_DIR = Path(__file__).resolve().parents[2] / "scenarios"


def shipped_names() -> list[str]:
    return sorted(p.stem for p in SHIPPED_DIR.glob("*.yaml"))


def resolve_scenario(scenario: Any, *, overrides: Sequence[str] = ()) -> Scenario:
    """A ``Scenario`` as it is, else a path to a YAML file, else a shipped scenario's name.

    ``ScenarioError`` (naming the argument) when it is none of these.
    """
    if isinstance(scenario, Scenario):
        if overrides:
            raise ScenarioError("overrides apply to a scenario file or name, not to a Scenario",
                                file="scenario=")  # fmt: skip
        return scenario
    if not isinstance(scenario, (str, Path)):
        raise ScenarioError(
            "expected a path, a shipped scenario name or a Scenario, got "
            + type(scenario).__name__,
            file="scenario=",
        )
    path = Path(scenario)
    if path.suffix in (".yaml", ".yml") or path.exists() or len(path.parts) > 1:
        return load_scenario(path, overrides=tuple(overrides))
    names = shipped_names()
    if str(scenario) in names:
        return load_scenario(SHIPPED_DIR / f"{scenario}.yaml", overrides=tuple(overrides))
    raise ScenarioError(
        f"no scenario file or shipped scenario named {str(scenario)!r}; shipped: "
        + ", ".join(names) + did_you_mean(str(scenario), names),
        file="scenario=",
    )
