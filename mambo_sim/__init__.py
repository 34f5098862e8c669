"""mambo-sim: a MuJoCo testbed for the bounded UDE control of a SLAM-equipped Parrot Mambo.

The public API (docs/api.md has a runnable walk-through)::

    import mambo_sim as ms

    sc = ms.load_scenario("three_waypoint")              # a shipped name or a YAML path
    res = ms.simulate(sc, controller="pid")              # a name, "pkg.mod:Class", a class
    res.trace.state.x, res.trace.command.signals         # named (n,) arrays, SI units
    ms.write_recording("run.rrd", [res])                 # open with: rerun run.rrd
    rec = ms.read_recording("run.rrd")                   # the same arrays back

Frames and units, once: every array and record is in the paper's frame, world NED
(x north, y east, z down: altitude is -z) and body FRD, Z-Y-X Euler angles; SI units
(m, m/s, rad, rad/s, N, N m, s); MuJoCo's z-up world appears only in ``Trace.qpos`` and in
the recording's 3D scene.

A controller is any object with ``update(t, state, reference) -> Command`` (and optional
``reset(t, state, reference)`` and ``signals``, a name -> unit mapping of what it records);
the testbed builds one as ``Class(context=ControllerContext, **params)``.

Attributes are imported on first use: ``import mambo_sim`` itself loads no MuJoCo, numpy
or rerun (the CLI's start-up stays what it was).
"""

from __future__ import annotations

import importlib
import os
import sys
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

#: Where a ``MUJOCO_GL`` value ``import mujoco`` would refuse is kept (and seen by workers).
INVALID_MUJOCO_GL_VAR = "MAMBO_SIM_INVALID_MUJOCO_GL"
_MUJOCO_GL_OK = {"linux": ("glx", "egl", "osmesa"), "win32": ("wgl",), "darwin": ("cgl",)}


def _set_aside_invalid_mujoco_gl() -> None:
    """``import mujoco`` raises on a ``MUJOCO_GL`` it does not know (mujoco 4.0.1,
    rendering/classic/gl_context.py), which would break runs that render nothing.  Such a
    value is moved to ``MAMBO_SIM_INVALID_MUJOCO_GL`` before mujoco is imported; only a run
    that renders then fails, with a message naming it (mambo_sim.plant.camera)."""
    value = os.environ.get("MUJOCO_GL")
    if value is None or "mujoco" in sys.modules:
        return
    valid = (
        "disable",
        "disabled",
        "off",
        "false",
        "0",
        "enable",
        "enabled",
        "on",
        "true",
        "1",
        "glfw",
        "",
        *_MUJOCO_GL_OK.get(sys.platform, ()),
    )
    if value.lower().strip() not in valid:
        os.environ[INVALID_MUJOCO_GL_VAR] = value
        del os.environ["MUJOCO_GL"]


_set_aside_invalid_mujoco_gl()

#: Public name -> the module that defines it.
_EXPORTS = {
    "load_scenario": "mambo_sim.scenario.spec",
    "parse_scenario": "mambo_sim.scenario.spec",
    "Scenario": "mambo_sim.scenario.spec",
    "simulate": "mambo_sim.run.simulate",
    "Result": "mambo_sim.run.trace",
    "Trace": "mambo_sim.run.trace",
    "NamedArrays": "mambo_sim.run.trace",
    "Summary": "mambo_sim.run.metrics",
    "fly_ensemble": "mambo_sim.campaigns.ensemble",
    "Ensemble": "mambo_sim.campaigns.ensemble",
    "parse_seeds": "mambo_sim.campaigns.ensemble",
    "controller_context": "mambo_sim.run.controllers",
    "build_controller": "mambo_sim.run.controllers",
    "write_recording": "mambo_sim.recording.writer",
    "read_recording": "mambo_sim.recording.runs",
    "RecordedRun": "mambo_sim.recording.runs",
    "Controller": "controllers.base",
    "ControllerContext": "controllers.base",
    "State": "controllers.base",
    "Reference": "controllers.base",
    "Command": "controllers.base",
    "CompiledControl": "controllers.compiled",
    "NominalModel": "controllers.base",
    "Bounds": "controllers.base",
    "Gains": "controllers.gains",
    "PRESETS": "controllers.gains",
    "gains_with": "controllers.gains",
    "MamboSimError": "mambo_sim.errors",
    "ScenarioError": "mambo_sim.errors",
    "ControllerError": "mambo_sim.errors",
    "ModelError": "mambo_sim.errors",
    "RecordingError": "mambo_sim.errors",
    "SweepError": "mambo_sim.errors",
}

__all__ = [
    "PRESETS",
    "Bounds",
    "Command",
    "CompiledControl",
    "Controller",
    "ControllerContext",
    "ControllerError",
    "Ensemble",
    "Gains",
    "MamboSimError",
    "ModelError",
    "NamedArrays",
    "NominalModel",
    "RecordedRun",
    "RecordingError",
    "Reference",
    "Result",
    "Scenario",
    "ScenarioError",
    "State",
    "Summary",
    "SweepError",
    "Trace",
    "build_controller",
    "controller_context",
    "fly_ensemble",
    "gains_with",
    "load_scenario",
    "parse_scenario",
    "parse_seeds",
    "read_recording",
    "simulate",
    "write_recording",
]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'mambo_sim' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # the next lookup is a plain attribute
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})


if TYPE_CHECKING:  # for type checkers and IDEs; nothing of this runs
    from controllers.base import (
        Bounds,
        Command,
        Controller,
        ControllerContext,
        NominalModel,
        Reference,
        State,
    )
    from controllers.compiled import CompiledControl
    from controllers.gains import PRESETS, Gains, gains_with
    from mambo_sim.campaigns.ensemble import Ensemble, fly_ensemble, parse_seeds
    from mambo_sim.errors import (
        ControllerError,
        MamboSimError,
        ModelError,
        RecordingError,
        ScenarioError,
        SweepError,
    )
    from mambo_sim.recording.runs import RecordedRun, read_recording
    from mambo_sim.recording.writer import write_recording
    from mambo_sim.run.controllers import build_controller, controller_context
    from mambo_sim.run.metrics import Summary
    from mambo_sim.run.simulate import simulate
    from mambo_sim.run.trace import NamedArrays, Result, Trace
    from mambo_sim.scenario.spec import Scenario, load_scenario, parse_scenario
