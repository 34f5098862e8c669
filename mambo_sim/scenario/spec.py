"""Scenario files: YAML -> typed, validated, frozen dataclasses, once, at the boundary.

The names of the scenario format, in one place; each lives in the module of its job:

* ``scenario.schema``: the dataclasses (each checks its own fields), the JSON Schema and
  the field table of docs/scenarios.md;
* ``scenario.yaml_io``: the YAML loader, the line of each field, ``--set`` overrides,
  ``parse_scenario`` and ``load_scenario``;
* ``scenario.validation``: the checks across fields, run once after the dataclasses are
  built;
* ``scenario.expectable``: the metrics and relations an ``expect`` block may name.

Bad input raises one ``ScenarioError`` naming the file, the line, the field path and what
was expected.
"""

from __future__ import annotations

from mambo_sim.scenario.expectable import (
    EXPECTABLE_METRICS,
    RELATIONS,
)
from mambo_sim.scenario.schema import (
    ENSEMBLE_RATES,
    MAX_STEPS,
    QUANTILE_KEYS,
    BoundsConfig,
    CameraConfig,
    Condition,
    ControllerConfig,
    Disturbance,
    DisturbanceKind,
    DisturbanceShape,
    EnsembleCondition,
    EnsembleConfig,
    GainsConfig,
    Initial,
    JitterConfig,
    JudgeConfig,
    NominalConfig,
    Physics,
    PlantConfig,
    ReferenceConfig,
    Scenario,
    SensorsConfig,
    Vec3,
    VisionConfig,
    Waypoint,
    scenario_field_table,
    scenario_schema,
)
from mambo_sim.scenario.validation import (
    MAX_IMAGE_PX,
    MIN_PLANT_INERTIA_KGM2,
    MIN_PLANT_MASS_KG,
    validate,
)
from mambo_sim.scenario.yaml_io import (
    MAX_YAML_DEPTH,
    MAX_YAML_NODES,
    UDE_ONLY_FIELDS,
    check_design_settings,
    controller_overrides,
    load_scenario,
    parse_scenario,
)

__all__ = [
    "ENSEMBLE_RATES",
    "EXPECTABLE_METRICS",
    "MAX_IMAGE_PX",
    "MAX_STEPS",
    "MAX_YAML_DEPTH",
    "MAX_YAML_NODES",
    "MIN_PLANT_INERTIA_KGM2",
    "MIN_PLANT_MASS_KG",
    "QUANTILE_KEYS",
    "RELATIONS",
    "UDE_ONLY_FIELDS",
    "BoundsConfig",
    "CameraConfig",
    "Condition",
    "ControllerConfig",
    "Disturbance",
    "DisturbanceKind",
    "DisturbanceShape",
    "EnsembleCondition",
    "EnsembleConfig",
    "GainsConfig",
    "Initial",
    "JitterConfig",
    "JudgeConfig",
    "NominalConfig",
    "Physics",
    "PlantConfig",
    "ReferenceConfig",
    "Scenario",
    "SensorsConfig",
    "Vec3",
    "VisionConfig",
    "Waypoint",
    "check_design_settings",
    "controller_overrides",
    "load_scenario",
    "parse_scenario",
    "scenario_field_table",
    "scenario_schema",
    "validate",
]
