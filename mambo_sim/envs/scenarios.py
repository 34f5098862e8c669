"""The ``scenario=`` argument of the envs: a ``Scenario``, a YAML path, or a shipped name."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mambo_sim.errors import ScenarioError
from mambo_sim.resources import find_scenario
from mambo_sim.scenario.spec import Scenario, load_scenario


def resolve_scenario(scenario: Any, *, overrides: Sequence[str] = ()) -> Scenario:
    """A ``Scenario`` as it is, else a file or shipped scenario (``resources.find_scenario``,
    as the CLI takes them), with ``overrides`` (``PATH=VALUE``, as ``--set``).

    ``ScenarioError`` naming the argument when it is none of these.
    """
    if isinstance(scenario, Scenario):
        if overrides:
            raise ScenarioError(
                "overrides apply to a scenario file or name, not to a Scenario", file="scenario="
            )
        return scenario
    if not isinstance(scenario, (str, Path)):
        raise ScenarioError(
            "expected a path, a shipped scenario name or a Scenario, got "
            + type(scenario).__name__,
            file="scenario=",
        )
    return load_scenario(find_scenario(scenario), overrides=tuple(overrides))
