"""Scenario files: every class of bad input gets one clear error; overrides equal edits."""

from __future__ import annotations

import json
import math
import re
import textwrap
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mambo_sim.errors import ScenarioError
from mambo_sim.scenario.spec import Scenario, load_scenario, parse_scenario, scenario_schema

BASE = textwrap.dedent(
    """\
    name: t
    duration_s: 5
    frame: paper
    initial:
      position_m: [0, 0, -0.8]
    reference:
      waypoints:
        - {t_s: 1, position_m: [-0.1, -0.1, -0.8]}
        - {t_s: 3, position_m: [-0.1, 0.9, -0.8]}
    controller:
      type: bounded_ude
      gains: {preset: calibrated}
      bounds: {roll_deg: 12, pitch_deg: 12}
    disturbances:
      - {kind: force, vector: [0.01, 0, 0], shape: gust, start_s: 2, duration_s: 1}
    expect:
      bounded_ude:
        max_abs_roll_ref_deg: {below: 12}
    """
)


def err(text: str, overrides=()) -> ScenarioError:
    with pytest.raises(ScenarioError) as info:
        parse_scenario(text, source="s.yaml", overrides=overrides)
    return info.value


def replace(old: str, new: str) -> str:
    assert old in BASE, old
    return BASE.replace(old, new, 1)


def test_base_loads_with_paper_values():
    s = parse_scenario(BASE, source="s.yaml")
    assert isinstance(s, Scenario)
    assert s.duration_s == 5.0
    assert s.reference.waypoints[1].position_m == (-0.1, 0.9, -0.8)
    assert s.controller.bounds.roll_deg == 12.0
    assert s.disturbances[0].shape == "gust"
    assert s.n_steps == 5000
    assert s.control_decimation == 1


@pytest.mark.parametrize(
    ("text", "line", "path", "words"),
    [
        (replace("duration_s: 5", "duraton_s: 5"), 2, "duraton_s", "did you mean 'duration_s'"),
        (replace("roll_deg: 12", "rol_deg: 12"), 13, "controller.bounds.rol_deg", "roll_deg"),
        (replace("duration_s: 5", "duration_s: five"), 2, "duration_s", "expected a number"),
        (replace("duration_s: 5", "duration_s: 0"), 2, "duration_s", "> 0"),
        (replace("duration_s: 5", "duration_s: -2"), 2, "duration_s", "> 0"),
        (replace("duration_s: 5", "duration_s: .inf"), 2, "duration_s", "finite"),
        (replace("roll_deg: 12", "roll_deg: .nan"), 13, "controller.bounds.roll_deg", "finite"),
        (replace("name: t\n", ""), None, "name", "missing required field"),
        (replace("{t_s: 3,", "{t_s: 0.5,"), 9, "reference.waypoints.1.t_s", "increase"),
        (replace("{t_s: 3,", "{t_s: 6,"), 9, "reference.waypoints.1.t_s", "before the end"),
        (replace("type: bounded_ude", "type: bounded"), 11, "controller.type", "bounded_ude"),
        (
            replace("preset: calibrated", "preset: calbrated"),
            12,
            "controller.gains.preset",
            "did you mean 'calibrated'",
        ),
        (
            replace("preset: calibrated}", "preset: calibrated, k_xii: 1}"),
            12,
            "controller.gains.k_xii",
            "unknown key",
        ),
        (
            replace("preset: calibrated}", "preset: calibrated, T_xi1: -1}"),
            12,
            "controller.gains.T_xi1",
            "> 0",
        ),
        (replace("kind: force", "kind: forse"), 15, "disturbances.0.kind", "'force'"),
        (replace("shape: gust", "shape: gusty"), 15, "disturbances.0.shape", "'gust'"),
        (
            replace("position_m: [0, 0, -0.8]", "position_m: [0, 0]"),
            5,
            "initial.position_m",
            "3 numbers",
        ),
        (
            replace("max_abs_roll_ref_deg:", "max_abs_rol_ref_deg:"),
            18,
            "expect.bounded_ude.max_abs_rol_ref_deg",
            "did you mean 'max_abs_roll_ref_deg'",
        ),
        (
            replace("  bounded_ude:\n    max", "  bounded:\n    max"),
            17,
            "expect.bounded",
            "controller name",
        ),
        (
            replace("{below: 12}", "{}"),
            18,
            "expect.bounded_ude.max_abs_roll_ref_deg",
            "at least one of below, at_most",
        ),
        (replace("frame: paper", "frame: ned"), 3, "frame", "'paper'"),
        (BASE + "control_rate_hz: 300\n", 19, "control_rate_hz", "divides the physics rate"),
        (BASE + "control_rate_hz: 2000\n", 19, "control_rate_hz", "divides"),
        (BASE + "sensors: {delay_s: 0.0015}\n", 19, "sensors.delay_s", "multiple of the physics"),
        (replace("duration_s: 5", "duration_s: true"), 2, "duration_s", "expected a number"),
        (replace("name: t", "name: [1, 2]"), 1, "name", "expected a string"),
    ],
)
def test_bad_input_names_file_line_field_and_expectation(text, line, path, words):
    e = err(text)
    msg = str(e)
    assert msg.startswith("s.yaml"), msg
    assert e.path == path, msg
    assert f" {path}:" in msg, msg
    assert words in msg, msg
    if line is not None:
        assert e.line == line, msg
        assert msg.startswith(f"s.yaml:{line}:"), msg
    assert "\n" not in msg


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("", "empty"),
        ("# only a comment\n", "empty"),
        ("- 1\n- 2\n", "mapping"),
        ("just a string\n", "mapping"),
        ("name: [unclosed\n", "YAML syntax error"),
        ("name: a\n  bad: indent\n", "YAML syntax error"),
        ("name: a\nname: b\nduration_s: 1\n", "duplicate key 'name'"),
        ("!!python/object/apply:os.system ['true']\n", "YAML syntax error"),
    ],
)
def test_bad_documents(text, words):
    msg = str(err(text))
    assert msg.startswith("s.yaml"), msg
    assert words in msg, msg


def test_yaml_is_loaded_safely_without_object_construction(tmp_path):
    marker = tmp_path / "pwned"
    text = f"name: !!python/object/apply:os.system ['touch {marker}']\nduration_s: 1\n"
    with pytest.raises(ScenarioError):
        parse_scenario(text, source="s.yaml")
    assert not marker.exists()


def test_file_errors(tmp_path):
    with pytest.raises(ScenarioError, match="file not found"):
        load_scenario(tmp_path / "missing.yaml")
    with pytest.raises(ScenarioError, match="directory"):
        load_scenario(tmp_path)
    bad = tmp_path / "bin.yaml"
    bad.write_bytes(b"name: \xff\xfe\n")
    with pytest.raises(ScenarioError, match="UTF-8"):
        load_scenario(bad)


def test_override_equals_editing_the_file():
    edited = parse_scenario(replace("roll_deg: 12", "roll_deg: 8"), source="s.yaml")
    overridden = parse_scenario(BASE, source="s.yaml", overrides=["controller.bounds.roll_deg=8"])
    assert overridden == edited
    listed = parse_scenario(
        BASE, source="s.yaml", overrides=["reference.waypoints.1.position_m=[1, 2, -0.8]"]
    )
    assert listed.reference.waypoints[1].position_m == (1.0, 2.0, -0.8)
    new_section = parse_scenario(BASE, source="s.yaml", overrides=["plant.motor_tau_s=0.02"])
    assert new_section.plant.motor_tau_s == 0.02


@pytest.mark.parametrize(
    ("override", "words"),
    [
        ("controller.bounds.roll_deg=-3", "> 0"),
        ("controller.bounds.rol_deg=8", "did you mean 'roll_deg'"),
        ("controller.bounds.roll_deg", "PATH=VALUE"),
        ("reference.waypoints.7.t_s=1", "list index below 2"),
        ("duration_s=[1", "not valid YAML"),
        ("name.x=1", "inside a scalar"),
    ],
)
def test_bad_overrides_are_reported_as_set(override, words):
    msg = str(err(BASE, overrides=[override]))
    assert "--set" in msg, msg
    assert words in msg, msg


def test_gain_override_reaches_the_gains():
    s = parse_scenario(BASE, source="s.yaml", overrides=["controller.gains.k_xi1=3.5"])
    assert s.controller.gains_values().k_xi1 == 3.5
    from controllers import PRESETS

    assert s.controller.gains_values().k_xi2 == PRESETS["calibrated"].k_xi2


def test_schema_is_json_and_describes_every_field():
    schema = scenario_schema()
    json.dumps(schema)
    props = schema["properties"]
    assert {"name", "duration_s", "physics", "controller", "disturbances", "expect"} <= set(props)
    assert schema["required"] == ["name", "duration_s"]
    assert props["duration_s"]["exclusiveMinimum"] == 0
    ctrl = schema["$defs"]["ControllerConfig"]["properties"]["type"]
    assert ctrl["anyOf"][0]["enum"] == [
        "bounded_ude",
        "ude",
        "saturated_ude",
        "rate_bounded_ude",
        "pid",
    ]
    assert re.match(ctrl["anyOf"][1]["pattern"], "my_pkg.ctrl:MyController")
    assert not re.match(ctrl["anyOf"][1]["pattern"], "my_pkg.ctrl")
    dist = schema["$defs"]["Disturbance"]["properties"]
    assert set(dist["shape"]["enum"]) == {
        "constant",
        "step",
        "ramp",
        "sine",
        "gust",
        "impulse",
        "random",
    }


def _validates_against_schema(data, schema) -> bool:
    """A small JSON Schema subset check (type, enum, properties, required, items, bounds)."""

    def ok(node, sch) -> bool:
        if "$ref" in sch:
            sch = schema["$defs"][sch["$ref"].split("/")[-1]]
        if "anyOf" in sch:
            return any(ok(node, s) for s in sch["anyOf"])
        if "enum" in sch:
            if isinstance(node, bool):
                return any(e is node for e in sch["enum"])
            return node in sch["enum"]
        t = sch.get("type")
        if t == "object":
            if not isinstance(node, dict):
                return False
            for k in sch.get("required", []):
                if k not in node:
                    return False
            props = sch.get("properties", {})
            extra = sch.get("additionalProperties")
            for k, v in node.items():
                if k in props:
                    good = ok(v, props[k])
                elif isinstance(extra, dict):
                    good = ok(v, extra)
                else:
                    good = extra is not False
                if not good:
                    return False
            return True
        if t == "array":
            if not isinstance(node, list):
                return False
            if "minItems" in sch and not sch["minItems"] <= len(node) <= sch["maxItems"]:
                return False
            return all(ok(v, sch["items"]) for v in node)
        if t == "number":
            if isinstance(node, bool) or not isinstance(node, (int, float)):
                return False
            if not math.isfinite(node):
                return False
            if "exclusiveMinimum" in sch and not node > sch["exclusiveMinimum"]:
                return False
            if "minimum" in sch and not node >= sch["minimum"]:
                return False
            return not ("maximum" in sch and not node <= sch["maximum"])
        if t == "integer":
            return (
                isinstance(node, int)
                and not isinstance(node, bool)
                and ("minimum" not in sch or node >= sch["minimum"])
            )
        if t == "string":
            return isinstance(node, str)
        if t == "boolean":
            return isinstance(node, bool)
        if t == "null":
            return node is None
        return True

    return ok(data, schema)


def test_shipped_scenarios_load_and_match_the_schema():
    from pathlib import Path

    schema = scenario_schema()
    files = sorted((Path(__file__).resolve().parent.parent / "scenarios").glob("*.yaml"))
    assert files, "no scenarios shipped"
    for f in files:
        s = load_scenario(f)
        assert s.expect or (s.ensemble and s.ensemble.expect), f"{f.name} has no expect block"
        if s.vision is not None and s.sensors is not None and s.sensors.position == "visual":
            # a flight on vision is chaotic: its expectations are over an ensemble (issue 24)
            assert not s.expect and s.ensemble.expect, f"{f.name}: one-seed expect on vision"
        assert _validates_against_schema(yaml.safe_load(f.read_text()), schema), f.name


# --- random documents: load or ScenarioError, never anything else ---------------------------

scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**6), 10**6),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
)
KEYS = [
    "name",
    "duration_s",
    "frame",
    "physics",
    "timestep_s",
    "integrator",
    "control_rate_hz",
    "seed",
    "initial",
    "position_m",
    "reference",
    "waypoints",
    "t_s",
    "profile",
    "controller",
    "type",
    "gains",
    "preset",
    "bounds",
    "roll_deg",
    "plant",
    "mass_kg",
    "disturbances",
    "kind",
    "vector",
    "shape",
    "expect",
    "bounded_ude",
    "crashed",
    "below",
    "equals",
    "bogus",
]
values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4),
        st.dictionaries(st.sampled_from(KEYS), inner, max_size=5),
    ),
    max_leaves=25,
)


@pytest.mark.slow
@settings(max_examples=1500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(doc=st.dictionaries(st.sampled_from(KEYS), values, max_size=8))
def test_random_documents_load_or_raise_scenario_error(doc):
    text = yaml.safe_dump(doc)
    try:
        parse_scenario(text, source="r.yaml")
    except ScenarioError as e:
        assert str(e).startswith("r.yaml")


@pytest.mark.slow
@settings(max_examples=800, deadline=None)
@given(
    edits=st.dictionaries(
        st.sampled_from(["duration_s", "frame", "seed", "control_rate_hz", "name"]),
        scalars,
        max_size=3,
    ),
    text_noise=st.text(max_size=20),
)
def test_mutated_valid_documents_load_or_raise_scenario_error(edits, text_noise):
    data = yaml.safe_load(BASE)
    data.update(edits)
    for text in (yaml.safe_dump(data), yaml.safe_dump(data) + text_noise, text_noise):
        try:
            parse_scenario(text, source="m.yaml")
        except ScenarioError as e:
            assert str(e).startswith("m.yaml")


def test_a_text_parsed_again_is_read_afresh_whatever_the_overrides_before():
    # parse_scenario keeps a text's parse for the next call (sweeps): overrides must apply
    # to a copy, never to what is kept
    text = (Path(__file__).resolve().parents[1] / "scenarios" / "three_waypoint.yaml").read_text()
    plain = parse_scenario(text)
    changed = parse_scenario(
        text, overrides=["duration_s=19", "reference.waypoints.0.t_s=0.5", "plant.payload_kg=0.004"]
    )
    assert (changed.duration_s, changed.reference.waypoints[0].t_s) == (19.0, 0.5)
    again = parse_scenario(text)
    assert again == plain and again.duration_s != 19.0
    assert again.reference.waypoints[0].t_s == plain.reference.waypoints[0].t_s != 0.5
    with pytest.raises(ScenarioError, match=r"\(--set\).*duration_s"):
        parse_scenario(text, overrides=["duration_s=-1"])
    assert parse_scenario(text) == plain
