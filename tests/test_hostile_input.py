"""Hostile input: whatever a scenario file, a --set or a sweep option holds, the loader
answers with a Scenario or the project's own one-line error (exit 2 on the CLI).

A seeded hypothesis fuzz mutates the shipped scenarios (values, keys, YAML text) in
process; a few CLI subprocess cases check the exit code and the one line for each class
the issue names (huge numbers, rates, sizes, nesting, aliases, unicode, 1e6 as a number).
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mambo_sim.campaigns.sweep import SweepSpec
from mambo_sim.errors import ScenarioError, SweepError
from mambo_sim.scenario.spec import parse_scenario

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = sorted((ROOT / "scenarios").glob("*.yaml"))
TEXTS = [p.read_text() for p in SHIPPED]
DATA = [yaml.safe_load(t) for t in TEXTS]

FUZZ = settings(
    max_examples=300,
    derandomize=True,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

NUMBERS = st.one_of(
    st.integers(min_value=-(10**30), max_value=10**30),
    st.sampled_from([0, -1, 1, 2**63, 10**400, 10**4000]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([1e308, -1e308, 1e-300, 5e-324, 1e12, 1e13, 0.0, -0.0]),
)
SCALARS = st.one_of(
    NUMBERS,
    st.booleans(),
    st.none(),
    st.text(max_size=12),
    st.sampled_from(["1e6", "nan", ".inf", "\x00", "a\nb", "\u0663", "\u00b2", "\udcff"]),
)
VALUES = st.recursive(
    SCALARS,
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=3)
    ),
    max_leaves=12,
)


def _paths(node, prefix=()):
    """Every path to a value in plain YAML data."""
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, (*prefix, i))


def _set(data, path, value):
    node = data
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = value


def assert_own_error(fn):
    """fn() returns, or raises the project's error as one printable line."""
    try:
        fn()
    except (ScenarioError, SweepError) as exc:
        text = str(exc)
        assert "\n" not in text and text.isprintable(), repr(text)
        assert text.strip(), "empty message"
        return exc
    return None


@pytest.mark.slow
@FUZZ
@given(
    which=st.integers(0, len(DATA) - 1),
    pick=st.integers(0, 10**6),
    value=VALUES,
    how=st.sampled_from(["replace", "delete", "add"]),
)
def test_fuzz_mutated_values_give_a_scenario_or_one_line(which, pick, value, how):
    import copy

    data = copy.deepcopy(DATA[which])
    paths = [p for p in _paths(data) if p]
    path = paths[pick % len(paths)]
    if how == "replace":
        _set(data, path, value)
    elif how == "delete":
        node = data
        for p in path[:-1]:
            node = node[p]
        del node[path[-1]]
    else:
        _set(data, (*path[:-1], f"extra_{pick % 7}"), value) if isinstance(
            _parent(data, path), dict
        ) else None
    try:
        text = yaml.safe_dump(data, allow_unicode=True)
    except (yaml.YAMLError, UnicodeEncodeError, ValueError, OverflowError):
        return  # not representable as YAML text: nothing a file could hold
    assert_own_error(lambda: parse_scenario(text, source="mutated.yaml"))


def _parent(data, path):
    node = data
    for p in path[:-1]:
        node = node[p]
    return node


YAML_NOISE = st.sampled_from(
    [*"&*[]{}:,-?!|>%@`'\"#\n\t\x00\x07 ", "&a ", "*a", "<<: ", "!!python/object "]
)


@pytest.mark.slow
@FUZZ
@given(
    which=st.integers(0, len(TEXTS) - 1),
    at=st.integers(0, 10**6),
    noise=st.lists(YAML_NOISE, min_size=1, max_size=6),
    cut=st.integers(0, 3),
)
def test_fuzz_mutated_text_gives_a_scenario_or_one_line(which, at, noise, cut):
    text = TEXTS[which]
    i = at % (len(text) + 1)
    mutated = text[:i] + "".join(noise) + text[i + cut :]
    assert_own_error(lambda: parse_scenario(mutated, source="noisy.yaml"))


FIELD_PATHS = sorted(
    {".".join(map(str, p)) for d in DATA for p in _paths(d) if p}
    | {
        "duration_s",
        "seed",
        "sensors.delay_s",
        "sensors.pose_rate_hz",
        "camera.rate_hz",
        "camera.width_px",
        "plant.mass_kg",
        "plant.inertia_kgm2",
        "reference.waypoints.\u0663.t_s",
        "disturbances",
    }
)


@pytest.mark.slow
@FUZZ
@given(
    path=st.sampled_from(FIELD_PATHS),
    raw=st.one_of(
        st.text(max_size=20),
        NUMBERS.map(str),
        st.sampled_from(["1e6", "[1, 2", "&a [*a]", "{a: 1}", "[" * 200, "\udcff", "1" * 5000]),
    ),
)
def test_fuzz_overrides_give_a_scenario_or_one_line(path, raw):
    exc = assert_own_error(
        lambda: parse_scenario(TEXTS[0], source="base.yaml", overrides=[f"{path}={raw}"])
    )
    if isinstance(exc, ScenarioError) and exc.line is not None:
        # an override's error never blames a line of the file; a line is named only for a
        # field of the file itself (a waypoint after a --set duration_s, say)
        p = path.split("=")[0].strip()
        assert not (
            exc.path == p or exc.path.startswith(p + ".") or p.startswith(exc.path + ".")
        ), exc


@settings(max_examples=150, derandomize=True, deadline=None, database=None)
@given(
    grid=st.lists(st.text(max_size=25), max_size=2),
    random=st.lists(
        st.one_of(
            st.text(max_size=25),
            st.builds("plant.payload_kg=uniform({},{})".format, NUMBERS, NUMBERS),
        ),
        max_size=2,
    ),
    n=st.one_of(st.none(), st.integers(-3, 5)),
)
def test_fuzz_sweep_options_give_a_spec_or_one_line(grid, random, n):
    assert_own_error(lambda: SweepSpec.parse(grid, random, n))


# --- each class on the real CLI -----------------------------------------------------------------

BASE = "name: x\nduration_s: 2\nframe: paper\ninitial: {position_m: [0, 0, -0.8]}\n"
BOMB = "".join(
    f"l{k}: &l{k} [{', '.join([f'*l{k - 1}'] * 9 if k else ['x'] * 9)}]\n" for k in range(9)
)  # 9**9 leaves once expanded


def mambo(*args, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "mambo_sim.cli", *args], cwd=cwd, capture_output=True, timeout=120
    )


@pytest.mark.slow
@pytest.mark.subprocess
@pytest.mark.parametrize(
    ("text", "sets", "words"),
    [
        (BASE + BOMB, [], "aliases are expanded"),
        (BASE + "description: &a [*a]\n", [], "refers to its own anchor"),
        (BASE + "description: " + "[" * 3000 + "]" * 3000 + "\n", [], "nest"),
        (BASE + "seed: " + "7" * 5000 + "\n", [], "4300 digits"),
        ("name: x\nduration_s: 1" + "0" * 400 + "\n", [], "duration_s: expected a finite number"),
        (BASE, ["duration_s=1e6"], "duration_s: expected a number <= 86400"),
        (BASE, ["sensors.delay_s=1e308"], "sensors.delay_s"),
        (BASE, ["sensors.pose_rate_hz=1e-30"], "sensors.pose_rate_hz"),
        (BASE, ["camera.rate_hz=1e9"], "camera.rate_hz: expected at most the physics rate"),
        (BASE, ["camera.width_px=100000"], "camera.width_px: expected at most 4096"),
        (BASE, ["vision={rate_hz: 5000}"], "vision.rate_hz: expected at most the physics rate"),
        (BASE, ["plant.mass_kg=1.0e-300"], "plant.mass_kg"),
        (BASE, ["plant.inertia_kgm2=[1.0e-5,1.0e-5,1.0e-4]"], "A + B >= C"),
        (
            BASE,
            ["disturbances=[{kind: force, vector: [1,0,0], shape: sine, period_s: 1.0e-300}]"],
            "disturbances.0.period_s",
        ),
        (BASE, ["disturbances=[{kind: force, vector: [1.0e+300,0,0]}]"], "within +-1e+12"),
        (
            BASE + "reference: {waypoints: [{t_s: 1, position_m: [0, 0, -1]}]}\n",
            ["reference.waypoints.\u0663.t_s=0.5"],
            "list index",
        ),
        (BASE + "description: a\x00b\n", [], "unacceptable character #x0000"),
        (BASE + '"dura\\ntion_s": 1\n', [], "dura\\ntion_s: unknown key"),
    ],
)
def test_cli_refuses_each_class_with_exit_2_and_one_line(tmp_path, text, sets, words):
    (tmp_path / "s.yaml").write_text(text)
    args = ["run", "s.yaml", "--no-record"]
    for s in sets:
        args += ["--set", s]
    start = time.perf_counter()
    r = mambo(*args, cwd=tmp_path)
    err = r.stderr.decode("utf-8")
    assert r.returncode == 2, err
    assert time.perf_counter() - start < 30
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert words in lines[0], lines[0]
    assert "s.yaml" in lines[0] or "--set" in lines[0], lines[0]
    if sets:
        assert "s.yaml:" not in lines[0].split(" ")[2:], lines[0]  # no line of the file
    assert r.stdout == b""
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.yaml"]


@pytest.mark.slow
@pytest.mark.subprocess
def test_cli_refuses_a_lone_surrogate_in_argv(tmp_path):
    (tmp_path / "s.yaml").write_text(BASE)
    # bytes that are not UTF-8 reach Python as lone surrogates (surrogateescape)
    r = mambo(
        "run",
        "s.yaml",
        "--no-record",
        "--set",
        b"name=\xff\xfe".decode("utf-8", "surrogateescape"),
        cwd=tmp_path,
    )
    err = r.stderr.decode("utf-8")
    assert r.returncode == 2 and len(err.strip().splitlines()) == 1, err
    assert "name" in err and "Traceback" not in err


@pytest.mark.subprocess
def test_sweep_refuses_an_unbounded_distribution(tmp_path):
    (tmp_path / "s.yaml").write_text(BASE)
    r = mambo(
        "sweep",
        "s.yaml",
        "--random",
        "plant.payload_kg=uniform(-1e308,1e308)",
        "--n",
        "3",
        "-o",
        "out",
        cwd=tmp_path,
    )
    err = r.stderr.decode("utf-8")
    assert r.returncode == 2 and len(err.strip().splitlines()) == 1, err
    assert "uniform" in err and not (tmp_path / "out").exists()


@pytest.mark.slow
@pytest.mark.subprocess
@pytest.mark.parametrize(
    "text",
    [
        "SECRET-TOKEN=abc123 do not print me\nsecond line\n",  # one scalar
        "aws_secret_access_key: AKIA-do-not-print-me\nregion: eu\n",  # a mapping, no field
        "- hunter2-do-not-print-me\n- b\n",  # a list
    ],
)
def test_a_foreign_file_is_not_a_scenario_and_none_of_it_is_quoted(tmp_path, text):
    (tmp_path / "creds.txt").write_text(text)
    r = mambo("run", "creds.txt", "--no-record", cwd=tmp_path)
    err = r.stderr.decode("utf-8")
    assert r.returncode == 2 and len(err.strip().splitlines()) == 1, err
    assert "creds.txt: not a scenario YAML" in err, err
    assert "print-me" not in err and "aws" not in err and "SECRET" not in err, err


@pytest.mark.slow
@pytest.mark.render
@pytest.mark.subprocess
def test_a_bogus_mujoco_gl_fails_only_the_runs_that_render(tmp_path):
    """mujoco's import refuses a MUJOCO_GL it does not know; a run without a camera must not
    care, a run with one fails with one line naming the variable (exit 3, no traceback)."""
    import os

    (tmp_path / "s.yaml").write_text(BASE.replace("duration_s: 2", "duration_s: 0.2"))
    env = {**os.environ, "MUJOCO_GL": "bogus"}

    def run(*extra):
        return subprocess.run(
            [sys.executable, "-m", "mambo_sim.cli", "run", "s.yaml", "--no-record", "-q", *extra],
            cwd=tmp_path,
            env=env,
            capture_output=True,
            text=True,
            timeout=300,
        )

    plain = run()
    assert plain.returncode == 0, plain.stderr
    assert "crash: none" in plain.stdout
    cam = run("--set", "camera={rate_hz: 10}")
    assert cam.returncode == 3, cam.stdout + cam.stderr
    lines = cam.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in cam.stderr, cam.stderr
    assert "MUJOCO_GL='bogus' is not an OpenGL backend" in lines[0], lines[0]
