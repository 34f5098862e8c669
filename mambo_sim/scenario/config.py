"""Typed configuration from plain YAML data: one generic, validating converter.

Every section of a scenario is a frozen dataclass.  Its fields' type hints say what YAML
may hold there, and ``field(metadata=...)`` adds a unit, bounds and a line of docs.  The
same description drives validation (``from_data``) and the JSON Schema (``json_schema``),
so the two cannot drift apart.

Supported field types: float, int, bool, str, ``Literal[...]``, ``X | None``,
``tuple[float, ...]`` of fixed length, ``tuple[Dataclass, ...]``, ``dict[str, float]``,
``dict[str, Dataclass]`` and nested dataclasses.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import types
from collections.abc import Callable, Mapping
from typing import Any, Literal, Union, get_args, get_origin, get_type_hints

from mambo_sim.errors import did_you_mean


class ConfigError(ValueError):
    """A value does not fit its field; ``path`` is the dotted field path."""

    def __init__(self, path: str, message: str) -> None:
        super().__init__(message)
        self.path = path
        self.message = message


#: Every number in a scenario: beyond MuJoCo's own "huge value" (1e10) with room for units,
#: below what turns into an overflow (1e12 s / 1e-5 s steps is still an int64).
MAX_ABS_NUMBER = 1e12
MAX_INT = 2**63 - 1
MAX_STRING = 10_000


def _short(value: Any) -> str:
    """repr of a value, cut to 60 characters (a 5000-digit number, a long list)."""
    text = repr(value) if not isinstance(value, int) or abs(value) < 10**60 else "a huge integer"
    return text if len(text) <= 60 else text[:57] + "..."


def spec(
    doc: str,
    *,
    unit: str | None = None,
    gt: float | None = None,
    ge: float | None = None,
    le: float | None = None,
) -> dict[str, Any]:
    """Field metadata: documentation, unit and numeric bounds."""
    return {"doc": doc, "unit": unit, "gt": gt, "ge": ge, "le": le}


def _describe(tp: Any) -> str:
    origin = get_origin(tp)
    if tp is Any:
        return "any YAML value"
    if tp is float:
        return "a number"
    if tp is int:
        return "an integer"
    if tp is bool:
        return "true or false"
    if tp is str:
        return "a string"
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in get_args(tp))
    if origin in (Union, types.UnionType):
        inner = [a for a in get_args(tp) if a is not type(None)]
        return " or ".join(_describe(a) for a in inner) + " or null"
    if origin is tuple:
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            one = _describe(args[0]).removeprefix("an ").removeprefix("a ")
            return f"a list of {one}s"
        return f"a list of {len(args)} numbers"
    if origin is dict:
        return "a mapping"
    if dataclasses.is_dataclass(tp):
        return "a mapping"
    return str(tp)


def _check_bounds(path: str, value: float, meta: Mapping[str, Any]) -> None:
    unit = f" {meta['unit']}" if meta.get("unit") else ""
    if meta.get("gt") is not None and not value > meta["gt"]:
        raise ConfigError(path, f"expected a number > {meta['gt']}{unit}, got {value!r}")
    if meta.get("ge") is not None and not value >= meta["ge"]:
        raise ConfigError(path, f"expected a number >= {meta['ge']}{unit}, got {value!r}")
    if meta.get("le") is not None and not value <= meta["le"]:
        raise ConfigError(path, f"expected a number <= {meta['le']}{unit}, got {value!r}")


def convert(tp: Any, value: Any, path: str, meta: Mapping[str, Any] | None = None) -> Any:
    """Convert plain YAML data to ``tp``, or raise ``ConfigError`` naming ``path``."""
    meta = meta or {}
    if tp is Any:  # plain YAML data, passed on as it is (a plug-in's params)
        return value
    origin = get_origin(tp)
    if origin in (Union, types.UnionType):
        args = get_args(tp)
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        if len(inner) == 1:
            return convert(inner[0], value, path, meta)
        errors = []
        for a in inner:
            try:
                return convert(a, value, path, meta)
            except ConfigError as exc:
                errors.append(exc)
        raise ConfigError(path, f"expected {_describe(tp)}, got {value!r}")
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(path, f"expected a number, got {_short(value)}")
        if not -MAX_ABS_NUMBER <= value <= MAX_ABS_NUMBER:  # also NaN, inf, 10**400
            raise ConfigError(
                path, f"expected a finite number within +-{MAX_ABS_NUMBER:g}, got {_short(value)}"
            )
        value = float(value)
        _check_bounds(path, value, meta)
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(path, f"expected an integer, got {_short(value)}")
        if not -MAX_INT <= value <= MAX_INT:
            raise ConfigError(
                path, f"expected an integer within +-(2**63 - 1), got {_short(value)}"
            )
        _check_bounds(path, value, meta)
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(path, f"expected true or false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(path, f"expected a string, got {_short(value)}")
        if len(value) > MAX_STRING:
            raise ConfigError(path, f"expected at most {MAX_STRING} characters, got {len(value)}")
        try:
            value.encode("utf-8")
        except UnicodeEncodeError:
            raise ConfigError(path, f"expected text (no lone surrogates), got {value!r}") from None
        return value
    if origin is Literal:
        choices = get_args(tp)
        if value not in choices or isinstance(value, bool):
            hint = did_you_mean(value, map(str, choices)) if isinstance(value, str) else ""
            listed = ", ".join(repr(c) for c in choices)
            raise ConfigError(path, f"expected one of {listed}, got {value!r}{hint}")
        return value
    if origin is tuple:
        args = get_args(tp)
        if not isinstance(value, list):
            raise ConfigError(path, f"expected {_describe(tp)}, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(convert(args[0], v, f"{path}.{i}", meta) for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(path, f"expected a list of {len(args)} numbers, got {value!r}")
        pairs = enumerate(zip(args, value, strict=True))
        return tuple(convert(a, v, f"{path}.{i}", meta) for i, (a, v) in pairs)
    if origin is dict:
        _, vt = get_args(tp)
        if not isinstance(value, dict):
            raise ConfigError(path, f"expected a mapping, got {value!r}")
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise ConfigError(path, f"expected string keys, got {k!r}")
            out[k] = convert(vt, v, f"{path}.{k}", meta)
        return out
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return from_data(tp, value, path)
    raise TypeError(f"unsupported field type {tp!r} at {path}")  # a programming error


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    # once a class: get_type_hints evaluates every annotation's string (costly a scenario)
    return get_type_hints(cls, include_extras=False)


def from_data(cls: type, data: Any, path: str = "") -> Any:
    """Build dataclass ``cls`` from a mapping; unknown keys, missing fields, bad values raise."""
    where = path or "<top level>"
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(where, f"expected a mapping, got {data!r}")
    hints = _hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    for key in data:
        if key not in fields:
            hint = did_you_mean(str(key), fields)
            raise ConfigError(f"{path}.{key}" if path else str(key), f"unknown key{hint}")
    kwargs = {}
    for name, f in fields.items():
        sub = f"{path}.{name}" if path else name
        if name not in data:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise ConfigError(sub, f"missing required field ({_describe(hints[name])})")
            continue
        kwargs[name] = convert(hints[name], data[name], sub, f.metadata)
    try:
        return cls(**kwargs)
    except ConfigError as exc:
        raise ConfigError(f"{path}.{exc.path}" if path else exc.path, exc.message) from None
    except ValueError as exc:  # __post_init__ cross-field checks
        raise ConfigError(where, str(exc)) from None


def json_schema(cls: type) -> dict[str, Any]:
    """JSON Schema (draft 2020-12) of a dataclass tree, from the same hints ``from_data`` uses."""
    defs: dict[str, Any] = {}

    def sch(tp: Any, meta: Mapping[str, Any]) -> dict[str, Any]:
        origin = get_origin(tp)
        out: dict[str, Any]
        if origin in (Union, types.UnionType):
            inner = [a for a in get_args(tp) if a is not type(None)]
            alts = [sch(a, meta) for a in inner]
            if type(None) in get_args(tp):
                alts.append({"type": "null"})
            return {"anyOf": alts} if len(alts) > 1 else alts[0]
        if tp is Any:
            return {}
        if tp is float:
            out = {"type": "number"}
        elif tp is int:
            out = {"type": "integer"}
        elif tp is bool:
            return {"type": "boolean"}
        elif tp is str:
            return {"type": "string"}
        elif origin is Literal:
            return {"enum": list(get_args(tp))}
        elif origin is tuple:
            args = get_args(tp)
            if len(args) == 2 and args[1] is Ellipsis:
                return {"type": "array", "items": sch(args[0], meta)}
            return {
                "type": "array",
                "items": sch(args[0], meta),
                "minItems": len(args),
                "maxItems": len(args),
            }
        elif origin is dict:
            return {"type": "object", "additionalProperties": sch(get_args(tp)[1], meta)}
        elif isinstance(tp, type) and dataclasses.is_dataclass(tp):
            name = tp.__name__
            if name not in defs:
                defs[name] = {}
                defs[name] = obj(tp)
            return {"$ref": f"#/$defs/{name}"}
        else:
            raise TypeError(tp)
        if meta.get("gt") is not None:
            out["exclusiveMinimum"] = meta["gt"]
        if meta.get("ge") is not None:
            out["minimum"] = meta["ge"]
        if meta.get("le") is not None:
            out["maximum"] = meta["le"]
        return out

    def obj(c: type) -> dict[str, Any]:
        hints = _hints(c)
        props = {}
        required = []
        for f in dataclasses.fields(c):
            s = dict(sch(hints[f.name], f.metadata))
            doc = f.metadata.get("doc")
            if doc:
                unit = f.metadata.get("unit")
                s["description"] = f"{doc} [{unit}]" if unit else doc
            if f.default is not dataclasses.MISSING and _jsonable(f.default):
                s["default"] = _plain(f.default)
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                required.append(f.name)
            props[f.name] = s
        out: dict[str, Any] = {
            "type": "object",
            "properties": props,
            "additionalProperties": False,
        }
        if c.__doc__:
            out["description"] = " ".join(c.__doc__.split())
        if required:
            out["required"] = required
        return out

    root = obj(cls)
    root["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    root["$defs"] = defs
    return root


def _plain(v: Any) -> Any:
    if isinstance(v, tuple):
        return [_plain(x) for x in v]
    return v


def _jsonable(v: Any) -> bool:
    if v is None or isinstance(v, (bool, int, float, str)):
        return not (isinstance(v, float) and not math.isfinite(v))
    if isinstance(v, tuple):
        return all(_jsonable(x) for x in v)
    return False


def to_data(obj: Any) -> Any:
    """Plain data (dicts, lists, scalars) of a dataclass tree; ``from_data`` inverts it."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_data(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, tuple):
        return [to_data(v) for v in obj]
    if isinstance(obj, dict):
        return {k: to_data(v) for k, v in obj.items()}
    return obj


Validator = Callable[[Any], None]


def markdown_fields(cls: type) -> str:
    """A Markdown table of every field of a dataclass tree: path, type, default, meaning."""
    rows = ["| field | type | default | meaning |", "| --- | --- | --- | --- |"]

    def nested(tp: Any) -> type | None:
        origin = get_origin(tp)
        if isinstance(tp, type) and dataclasses.is_dataclass(tp):
            return tp
        if origin in (Union, types.UnionType) or origin is tuple:
            for a in get_args(tp):
                if isinstance(a, type) and dataclasses.is_dataclass(a):
                    return a
        return None

    def walk(c: type, prefix: str) -> None:
        hints = _hints(c)
        for f in dataclasses.fields(c):
            tp = hints[f.name]
            path = f"{prefix}{f.name}"
            if f.default is not dataclasses.MISSING:
                default = f"`{_plain(f.default)!r}`".replace("None", "null")
            elif f.default_factory is not dataclasses.MISSING:
                default = "(section)" if nested(tp) else "`{}`"
            else:
                default = "**required**"
            meta = f.metadata
            unit = f" [{meta['unit']}]" if meta.get("unit") else ""
            doc = (meta.get("doc") or "").replace("|", "\\|")
            kind = _describe(tp).replace("|", "\\|")
            rows.append(f"| `{path}` | {kind} | {default} | {doc}{unit} |")
            sub = nested(tp)
            if sub is not None:
                sep = "[]." if get_origin(tp) is tuple else "."
                walk(sub, f"{path}{sep}")

    walk(cls, "")
    return "\n".join(rows)
