"""Which controller flies: a built-in name or a ``package.module:ClassName`` plug-in, built one way.

Every controller, built-in or plug-in, is built as ``factory(context=context, **params)``:
``context`` is a ``controllers.base.ControllerContext`` (the control period and the
scenario's nominal vehicle), ``params`` the scenario's ``controller.params`` (the built-in
UDE designs get their gains, reference rate and yaw map from the scenario's own fields).
A type string names a class or a factory function; ``package.module`` must be importable
(installed, or a file in the current folder: the current folder is put on ``sys.path``
when a plug-in is loaded, as ``python -m`` does).  Every failure is a ``ControllerError``
that names where the controller was chosen (a scenario field or a CLI option) and what
was expected.
"""

from __future__ import annotations

import importlib
import inspect
import math
import os
import re
import sys
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

from controllers import BUILTIN_CONTROLLERS, UDE_NAMES
from controllers.base import Bounds, ControllerContext
from mambo_sim.errors import ControllerError, MamboSimError, Terminated

if TYPE_CHECKING:  # annotations only
    from mambo_sim.scenario.spec import Scenario

#: ``package.module:ClassName`` (the JSON Schema's pattern of a plug-in type).
PLUGIN_TYPE_PATTERN = (
    r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*:"
    r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$"
)
_TYPE_RE = re.compile(PLUGIN_TYPE_PATTERN)
_NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def is_plugin_type(type_: str) -> bool:
    """``type_`` has the ``package.module:ClassName`` form (it may still fail to import)."""
    return bool(_TYPE_RE.match(type_))


def check_type(type_: str) -> str | None:
    """What is wrong with a controller type string (None: a built-in or a plug-in form)."""
    if type_ in BUILTIN_CONTROLLERS or is_plugin_type(type_):
        return None
    from mambo_sim.errors import did_you_mean

    return (
        f"expected a controller name ({', '.join(BUILTIN_CONTROLLERS)}) or a plug-in "
        f"package.module:ClassName, got {type_!r}" + did_you_mean(type_, BUILTIN_CONTROLLERS)
    )


def load_factory(type_: str, *, where: str) -> Callable[..., Any]:
    """The class or factory ``type_`` names; ``ControllerError`` (file = ``where``) if none."""
    problem = check_type(type_)
    if problem is not None:
        raise ControllerError(problem, file=where)
    target = BUILTIN_CONTROLLERS.get(type_, type_)
    module_name, _, attr = target.partition(":")
    if type_ not in BUILTIN_CONTROLLERS and os.getcwd() not in sys.path:
        sys.path.insert(0, os.getcwd())  # a plug-in file in the current folder, as python -m
    try:
        obj: Any = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        raise ControllerError(
            f"cannot import {module_name!r} for {type_!r} ({exc}); expected "
            "a module on the Python path (installed, or a .py file in the "
            "current folder)",
            file=where,
        ) from None
    except (KeyboardInterrupt, Terminated):
        raise
    except BaseException as exc:  # the plug-in's own import-time error (SystemExit too)
        raise ControllerError(
            f"importing {module_name!r} for {type_!r} raised {type(exc).__name__}: {exc}",
            file=where,
        ) from None
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise ControllerError(
                f"{module_name!r} has no {attr!r} (from {type_!r})", file=where
            ) from None
    if not callable(obj):
        raise ControllerError(
            f"{type_!r} is a {type(obj).__name__}, expected a controller "
            "class (or a factory function)",
            file=where,
        )
    if inspect.isclass(obj) and not callable(getattr(obj, "update", None)):
        raise ControllerError(
            f"{type_!r} is not a controller: expected a class with a method "
            "update(t, state, reference) -> Command",
            file=where,
        )
    return obj


def check_params(factory: Callable, type_: str, params: Mapping[str, Any], *, where: str) -> None:
    """Refuse ``params`` ``factory(context=..., **params)`` cannot take, without building it."""
    try:
        sig = inspect.signature(factory)
    except (TypeError, ValueError):  # a builtin without a signature: building will tell
        return
    try:
        sig.bind(context=None, **params)
    except TypeError as exc:
        takes = ", ".join(p for p in sig.parameters if p not in ("self", "context")) or "none"
        if "context" not in sig.parameters and not any(
            p.kind is p.VAR_KEYWORD for p in sig.parameters.values()
        ):
            msg = "expected a keyword argument context (a ControllerContext) in its signature"
        else:
            msg = f"{exc}; its parameters: {takes}"
        raise ControllerError(
            f"{type_!r} cannot be built with params {dict(params)!r}: {msg}", file=where
        ) from None


def build_controller(
    type_: str,
    context: ControllerContext,
    params: Mapping[str, Any] | None = None,
    *,
    where: str = "controller",
):
    """A controller built as the testbed builds one: ``factory(context=context, **params)``.

    ``type_``: a built-in name (``bounded_ude``, ``ude``, ``saturated_ude``,
    ``rate_bounded_ude``, ``pid``) or a plug-in ``package.module:ClassName``.  ``context``:
    a ``ControllerContext`` (``controller_context(scenario)``, or a plug-in's own).
    ``params`` (None: none): the factory's keyword arguments; the UDE designs take ``gains``
    (a ``Gains``: ``PRESETS[name]`` or ``gains_with(preset, {symbol: value})``; default
    the calibrated preset), ``attitude_ref_rate`` (bool, default False) and ``yaw_map``
    ("paper" or "rotate"), their bounds, nominal model and period coming from ``context``;
    ``pid`` its gains (controllers/pid.py).  ``where`` names the choice in error messages.
    Any failure is a ``ControllerError``; the result has ``update``, ``reset`` and
    ``signals`` (a plug-in may wrap it: docs/api.md)."""
    return build_from(load_factory(type_, where=where), type_, context, params or {}, where=where)


def build_from(
    factory: Callable,
    type_: str,
    context: ControllerContext,
    params: Mapping[str, Any],
    *,
    where: str,
):
    """``factory(context=context, **params)``, its params and result checked."""
    check_params(factory, type_, params, where=where)
    try:
        ctrl = factory(context=context, **params)
    except (TypeError, ValueError, KeyError) as exc:
        raise ControllerError(
            f"{type_!r} refused its params {dict(params)!r}: {exc}", file=where
        ) from None
    except (KeyboardInterrupt, Terminated, MamboSimError):
        raise
    except BaseException as exc:  # its own failure (SystemExit too): not the testbed's
        raise ControllerError(
            f"building {type_!r} raised {type(exc).__name__}: {exc}", file=where, cause=exc
        ) from None
    check_controller(ctrl, type_, where=where)
    return ctrl


def check_controller(ctrl, type_: str, *, where: str) -> None:
    """An object the loop can fly: ``update`` callable, ``signals`` a name -> unit mapping."""
    if not callable(getattr(ctrl, "update", None)):
        raise ControllerError(
            f"{type_!r} built a {type(ctrl).__name__} without update(t, state, reference)",
            file=where,
        )
    reset = getattr(ctrl, "reset", None)
    if reset is not None and not callable(reset):
        raise ControllerError(f"{type_!r}: reset must be a method", file=where)
    sig = getattr(ctrl, "signals", None)
    if sig is None:
        return
    if not isinstance(sig, Mapping):
        raise ControllerError(
            f"{type_!r}: signals must be a mapping name -> unit, got {type(sig).__name__}",
            file=where,
        )
    for name, unit in sig.items():
        if not isinstance(name, str) or not _NAME_RE.match(name):
            raise ControllerError(
                f"{type_!r}: signal name {name!r} is not an identifier", file=where
            )
        if not isinstance(unit, str):
            raise ControllerError(
                f"{type_!r}: the unit of signal {name!r} must be a string "
                f"(e.g. 'rad', '-'), got {unit!r}",
                file=where,
            )


def scenario_params(scenario: Scenario, type_: str) -> dict[str, Any]:
    """The keyword arguments ``type_`` gets from ``scenario``: its ``controller.params`` when
    ``type_`` is the scenario's ``controller.type``; a built-in UDE design also gets the
    scenario's gains, reference rate and yaw map."""
    cfg = scenario.controller
    params: dict[str, Any] = dict(cfg.params) if type_ == cfg.type else {}
    if type_ in UDE_NAMES:
        params = {
            "gains": cfg.gains_values(),
            "attitude_ref_rate": cfg.reference_rate == "closed_form",
            "yaw_map": cfg.yaw_map,
            **params,
        }
    return params


def controller_context(scenario: Scenario) -> ControllerContext:
    """The ``ControllerContext`` of ``scenario``: its control period, ``controller.nominal``,
    ``controller.bounds``, and the unedited vehicle model's arm length, rotor limits and
    h_M / h_F (what the flight software knows: plant changes are not in it)."""
    from mambo_sim.plant.build import nominal_model

    _, mixer, c = nominal_model()
    cfg = scenario.controller
    rate = cfg.bounds.rate_dps
    return ControllerContext(
        dt_s=scenario.physics.timestep_s * scenario.control_decimation,
        nominal=cfg.nominal.model(),
        bounds=Bounds(
            math.radians(cfg.bounds.roll_deg),
            math.radians(cfg.bounds.pitch_deg),
            math.inf if rate is None else math.radians(rate),
            cfg.bounds.k_b_min,
        ),
        arm_length_m=c.arm_length,
        thrust_min_N=min(mixer.thrust_min_N),
        thrust_max_N=max(mixer.thrust_max_N),
        yaw_moment_per_thrust_m=c.h_M / c.h_F,
    )
