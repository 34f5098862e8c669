"""Scenario YAML -> ``Scenario``: the loader (unique keys, bounded expansion), the line of
each field path, ``--set PATH=VALUE`` overrides, then the dataclasses and their validation.

Bad input raises one ``ScenarioError`` naming the file, the line, the field path and what
was expected.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

from controllers import UDE_NAMES
from mambo_sim.errors import ScenarioError
from mambo_sim.files import read_text_bounded
from mambo_sim.resources import find_scenario
from mambo_sim.scenario.config import ConfigError, from_data
from mambo_sim.scenario.schema import ControllerConfig, Scenario
from mambo_sim.scenario.validation import validate


class _UniqueKeyLoader(yaml.SafeLoader):
    """SafeLoader that refuses duplicate keys (PyYAML silently keeps the last one)."""


def _construct_mapping(loader: yaml.SafeLoader, node: yaml.MappingNode, deep: bool = False):
    seen: dict[Any, int] = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=True)
        try:
            hash(key)
        except TypeError:
            raise yaml.constructor.ConstructorError(
                None, None, "mapping keys must be plain scalars", key_node.start_mark
            ) from None
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None,
                None,
                f"duplicate key {key!r} (first on line {seen[key] + 1})",
                key_node.start_mark,
            )
        seen[key] = key_node.start_mark.line
    return loader.construct_mapping(node, deep=deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)
# YAML 1.1 reads 1e6 (no dot) as a string; a number is meant (YAML 1.2 reads it so).
_UniqueKeyLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)

#: At most this many nodes once every alias is expanded, and this deep: a scenario has a
#: few hundred; an alias bomb (a few lines that expand a million-fold) or a nesting that
#: would exhaust the recursion limit is refused before anything walks it.
MAX_YAML_NODES = 100_000
MAX_YAML_DEPTH = 64


def _check_expansion(node: yaml.Node | None) -> None:
    """Refuse self-referencing aliases, nesting past MAX_YAML_DEPTH and more than
    MAX_YAML_NODES nodes after alias expansion (counted without expanding: shared nodes are
    counted once a use, each node's size computed once)."""
    sizes: dict[int, int] = {}
    on_path: set[int] = set()

    def size(n: yaml.Node, depth: int) -> int:
        key = id(n)
        if key in sizes:
            return sizes[key]
        if key in on_path:
            raise ScenarioError(f"an alias refers to its own anchor (line {n.start_mark.line + 1})")
        if depth > MAX_YAML_DEPTH:
            raise ScenarioError(
                f"expected at most {MAX_YAML_DEPTH} levels of nesting "
                f"(line {n.start_mark.line + 1})"
            )
        on_path.add(key)
        total = 1
        if isinstance(n, yaml.MappingNode):
            for k, v in n.value:
                total += size(k, depth + 1) + size(v, depth + 1)
        elif isinstance(n, yaml.SequenceNode):
            for v in n.value:
                total += size(v, depth + 1)
        on_path.discard(key)
        sizes[key] = total
        if total > MAX_YAML_NODES:
            raise ScenarioError(
                f"expected at most {MAX_YAML_NODES} values once aliases are expanded, got more "
                f"(an alias bomb?)"
            )
        return total

    if node is not None:
        size(node, 0)


def _load_yaml(text: str) -> tuple[yaml.Node | None, Any]:
    """The composed node tree (for line numbers) and the data, parsed once and checked by
    ``_check_expansion`` before anything is built from it.  Raises ``yaml.YAMLError``,
    ``ScenarioError`` (no file named), or ValueError (e.g. an integer of over 4300 digits)."""
    loader = _UniqueKeyLoader(text)
    try:
        node = loader.get_single_node()
        _check_expansion(node)
        data = loader.construct_document(node) if node is not None else None
    finally:
        loader.dispose()
    return node, data


@functools.lru_cache(maxsize=8)
def _parsed(text: str) -> tuple[Any, dict[str, int]]:
    """``_load_yaml(text)``'s data and its line map, kept for the next parse of the same text:
    a sweep parses one text with other overrides for every variant (YAML was 5 ms of the 6 a
    parse).  Callers get the data to read only; ``parse_scenario`` copies it before the
    overrides.  A text that raises is not kept."""
    node, data = _load_yaml(text)
    return data, _line_map(node)


def _line_map(node: yaml.Node | None, prefix: str = "", out: dict | None = None) -> dict[str, int]:
    """Dotted path -> 1-based line of every node in a composed YAML document."""
    out = {} if out is None else out
    if node is None:
        return out
    out.setdefault(prefix, node.start_mark.line + 1)
    if isinstance(node, yaml.MappingNode):
        for k, v in node.value:
            path = f"{prefix}.{k.value}" if prefix else str(k.value)
            out[path] = k.start_mark.line + 1
            _line_map(v, path, out)
    elif isinstance(node, yaml.SequenceNode):
        for i, v in enumerate(node.value):
            _line_map(v, f"{prefix}.{i}" if prefix else str(i), out)
    return out


def _line_for(lines: dict[str, int], path: str) -> int | None:
    while True:
        if path in lines:
            return lines[path]
        if "." not in path:
            return lines.get("")
        path = path.rsplit(".", 1)[0]


#: Scenario fields only the UDE designs read (pid and plug-ins never see them).
UDE_ONLY_FIELDS = ("controller.gains", "controller.yaw_map", "controller.reference_rate")


def check_design_settings(paths: Sequence[str], designs: Sequence[str], *, where: str) -> None:
    """``ScenarioError`` for an override path that none of ``designs`` reads (it would be
    silently ignored): the UDE designs' gains, yaw map and reference rate when only pid or
    plug-ins fly.  A scenario *file* may hold them: it serves several designs (compare,
    check), so only what a command line sets is refused."""
    if any(d in UDE_NAMES for d in designs):
        return
    for path in paths:
        for name in UDE_ONLY_FIELDS:
            if path == name or path.startswith(name + "."):
                raise ScenarioError(
                    f"{', '.join(designs)} does not read {name} (only the UDE designs "
                    f"{', '.join(UDE_NAMES)} do), so this would change nothing; a plug-in's "
                    "own settings are controller.params",
                    file=where,
                    path=path,
                )


def controller_overrides(text: str, overrides: Sequence[str], controller: str) -> tuple[str, ...]:
    """``overrides`` that also make ``controller`` the scenario's ``controller.type`` (the
    CLI's ``--controller``; sweep workers get the same list): unchanged when the text and
    overrides name it already, else ``controller.type`` set last and, unless an override
    sets ``controller.params``, the file's params (its own type's) emptied."""
    data, _ = _parsed(text)
    data = copy.deepcopy(data) if isinstance(data, dict) else {}
    try:
        touched = {_apply_override(data, a) for a in overrides}
    except ScenarioError:
        return tuple(overrides)  # parse_scenario reports it
    section = data.get("controller")
    default = ControllerConfig.__dataclass_fields__["type"].default
    if (isinstance(section, dict) and section.get("type", default) == controller) or (
        section is None and controller == default
    ):
        return tuple(overrides)
    extra = (
        () if any(_related(p, "controller.params") for p in touched) else ("controller.params={}",)
    )
    return (*overrides, *extra, f"controller.type={controller}")


def _related(a: str, b: str) -> bool:
    """One dotted path is the other or inside it."""
    return a == b or a.startswith(b + ".") or b.startswith(a + ".")


def _index(part: str) -> bool:
    """A list index: ASCII digits only ('²' and '٣' are digits to str.isdigit)."""
    return part.isascii() and part.isdigit() and len(part) < 10


def _reason(exc: BaseException) -> str:
    if isinstance(exc, RecursionError):
        return "nested too deeply"
    return str(exc).split("\n", 1)[0]


def _apply_override(data: dict, assignment: str) -> str:
    """Apply one ``PATH=VALUE``; return the path. VALUE is YAML (a scalar or a [list])."""
    if "=" not in assignment:
        raise ScenarioError(
            f"expected PATH=VALUE (e.g. controller.bounds.roll_deg=8), got {assignment!r}",
            file="--set",
        )
    path, raw = assignment.split("=", 1)
    path = path.strip()
    if not path or any(not p for p in path.split(".")):
        raise ScenarioError(f"expected a dotted field path, got {path!r}", file="--set")
    try:
        _, value = _load_yaml(raw)
    except yaml.YAMLError as exc:
        problem = getattr(exc, "problem", None) or str(exc).split("\n", 1)[0]
        raise ScenarioError(
            f"value is not valid YAML: {problem}", file="--set", path=path
        ) from None
    except ScenarioError as exc:
        raise ScenarioError(exc.message, file="--set", path=path) from None
    except (ValueError, RecursionError) as exc:
        raise ScenarioError(
            f"value cannot be read: {_reason(exc)}", file="--set", path=path
        ) from None
    node: Any = data
    parts = path.split(".")
    for i, part in enumerate(parts[:-1]):
        here = ".".join(parts[: i + 1])
        if isinstance(node, list):
            if not _index(part) or int(part) >= len(node):
                raise ScenarioError(
                    f"expected a list index below {len(node)}, got {part!r}",
                    file="--set",
                    path=here,
                )
            node = node[int(part)]
        elif isinstance(node, dict):
            if node.get(part) is None:
                node[part] = {}
            node = node[part]
        else:
            raise ScenarioError("cannot set a field inside a scalar", file="--set", path=here)
        if not isinstance(node, (dict, list)):
            raise ScenarioError("cannot set a field inside a scalar", file="--set", path=here)
    last = parts[-1]
    if isinstance(node, list):
        if not _index(last) or int(last) >= len(node):
            raise ScenarioError(
                f"expected a list index below {len(node)}, got {last!r}", file="--set", path=path
            )
        node[int(last)] = value
    else:
        node[last] = value
    return path


_SCENARIO_KEYS = frozenset(f.name for f in dataclasses.fields(Scenario))
_FIELD_HINT = "name, duration_s, reference, controller, ...: mambo-sim schema --markdown"


def parse_scenario(
    text: str,
    *,
    source: str = "<string>",
    overrides: Sequence[str] = (),
    controller: str | None = None,
) -> Scenario:
    """Parse and validate scenario YAML text; ``ScenarioError`` on any problem.

    ``controller`` (the CLI's ``--controller``): fly that one instead of ``controller.type``.
    It becomes ``controller.type`` after the overrides, so ``controller.params`` are checked
    against it; when it differs from the type the file and overrides give, the file's
    ``controller.params`` (which belong to that type) are dropped, unless an override set
    them."""
    try:
        data, lines = _parsed(text)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark is not None else None
        problem = exc.problem or str(exc)
        raise ScenarioError(f"YAML syntax error: {problem}", file=source, line=line) from None
    except yaml.YAMLError as exc:  # e.g. a NUL byte: the reason, without the position lines
        problem = str(exc).split("\n", 1)[0]
        raise ScenarioError(f"YAML error: {problem}", file=source) from None
    except ScenarioError as exc:
        raise ScenarioError(exc.message, file=source) from None
    except (ValueError, RecursionError) as exc:  # int("1" * 5000), nesting past the stack
        raise ScenarioError(f"cannot be read: {_reason(exc)}", file=source) from None
    if data is None:
        raise ScenarioError("the file is empty; expected a mapping of scenario fields", file=source)
    # A file that is not a scenario at all (a config, a key file, a document): say so and
    # quote nothing of it (its first line or keys may be a secret).
    if not isinstance(data, dict):
        raise ScenarioError(
            f"not a scenario YAML: its top level is a {type(data).__name__}, expected a "
            f"mapping of scenario fields ({_FIELD_HINT})",
            file=source,
        )
    if data and not any(isinstance(k, str) and k in _SCENARIO_KEYS for k in data):
        raise ScenarioError(
            f"not a scenario YAML: none of its {len(data)} top-level keys is "
            f"a scenario field ({_FIELD_HINT})",
            file=source,
        )
    if controller is not None:
        overrides = controller_overrides(text, overrides, controller)
    data = copy.deepcopy(data)  # the kept parse stays as it was read
    overridden = {_apply_override(data, a) for a in overrides}
    try:
        scenario = from_data(Scenario, data)
        validate(scenario)
    except ConfigError as exc:
        if any(_related(exc.path, p) for p in overridden):
            raise ScenarioError(exc.message, file=f"{source} (--set)", path=exc.path) from None
        raise ScenarioError(
            exc.message, file=source, line=_line_for(lines, exc.path), path=exc.path
        ) from None
    return scenario


def load_scenario(
    path: Path | str, *, overrides: Sequence[str] = (), controller: str | None = None
) -> Scenario:
    """Read, parse and validate one scenario file (a path, or a shipped scenario's name);
    ``controller``: as ``parse_scenario``'s."""
    path = find_scenario(path)
    try:
        text = read_text_bounded(path, what="YAML scenario")
    except FileNotFoundError:
        raise ScenarioError("file not found", file=str(path)) from None
    except IsADirectoryError:
        raise ScenarioError("is a directory, expected a YAML file", file=str(path)) from None
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"not UTF-8 text ({exc.reason})", file=str(path)) from None
    except ValueError as exc:  # a FIFO, a device (/dev/zero), a huge file: never read on
        raise ScenarioError(str(exc), file=str(path)) from None
    except OSError as exc:
        raise ScenarioError(f"cannot read: {exc.strerror}", file=str(path)) from None
    return parse_scenario(text, source=str(path), overrides=overrides, controller=controller)
