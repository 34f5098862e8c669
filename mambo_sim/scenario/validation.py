"""Cross-field checks of a parsed ``Scenario``: what passes each field's own bounds but not
the simulator (masses, inertias, image sizes), the expect and ensemble blocks, plug-ins.

``scenario.yaml_io`` calls ``validate`` once, after the dataclasses are built; a problem is
a ``ConfigError`` naming the field path (the loader adds the file and line).
"""

from __future__ import annotations

import math

from controllers import BUILTIN_CONTROLLERS
from controllers.base import NominalModel
from mambo_sim.errors import ControllerError, ScenarioError
from mambo_sim.plant.sensors import check_scenario as check_sensors
from mambo_sim.run.controllers import check_params, check_type, load_factory
from mambo_sim.scenario.config import ConfigError, did_you_mean
from mambo_sim.scenario.expectable import EXPECTABLE_METRICS, RELATIONS
from mambo_sim.scenario.schema import ENSEMBLE_RATES, MAX_STEPS, QUANTILE_KEYS, Scenario

_NOMINAL = NominalModel()

#: What MuJoCo compiles (its mjMINVAL is 1e-15) and a 1 ms step can resolve, with margin.
MIN_PLANT_MASS_KG = 1e-6
MIN_PLANT_INERTIA_KGM2 = 1e-12
MAX_IMAGE_PX = 4096


def _validate_simulable(s: Scenario) -> None:
    """Values that pass their own field's bounds but not what the simulator can take:
    time scales below the physics step, rates above its rate, a plant MuJoCo refuses."""
    dt = s.physics.timestep_s
    rate = 1.0 / dt
    for i, d in enumerate(s.disturbances):
        here = f"disturbances.{i}"
        if d.shape == "sine" and d.period_s < 2 * dt:
            raise ConfigError(
                f"{here}.period_s",
                f"expected at least two physics steps ({2 * dt:g} s), got {d.period_s:g}",
            )
        if d.shape in ("ramp", "gust", "impulse") and d.duration_s < dt:
            raise ConfigError(
                f"{here}.duration_s",
                f"expected at least one physics step ({dt:g} s), got {d.duration_s:g}",
            )
        if d.shape == "random" and d.bandwidth_hz > rate / 2:
            raise ConfigError(
                f"{here}.bandwidth_hz",
                f"expected at most half the physics rate ({rate / 2:g} Hz), got {d.bandwidth_hz:g}",
            )
    if s.sensors is not None and s.sensors.delay_s > s.duration_s:
        raise ConfigError(
            "sensors.delay_s",
            f"expected at most duration_s = {s.duration_s:g} s, got {s.sensors.delay_s:g}",
        )
    for name in ("camera", "vision"):  # a frame at most every physics step
        section = getattr(s, name)
        if section is not None and section.rate_hz > rate:
            raise ConfigError(
                f"{name}.rate_hz",
                f"expected at most the physics rate {rate:g} Hz, got {section.rate_hz:g}",
            )
    if s.camera is not None:
        c = s.camera
        for name in ("width_px", "height_px"):
            if getattr(c, name) > MAX_IMAGE_PX:
                raise ConfigError(
                    f"camera.{name}", f"expected at most {MAX_IMAGE_PX} px, got {getattr(c, name)}"
                )
    p = s.plant
    mass = (p.mass_kg if p.mass_kg is not None else _NOMINAL.m_kg) + p.payload_kg
    if mass < MIN_PLANT_MASS_KG:
        raise ConfigError(
            "plant.mass_kg",
            f"expected a plant mass of at least {MIN_PLANT_MASS_KG:g} kg, got {mass:g}",
        )
    given = p.inertia_kgm2 is not None
    base = (
        p.inertia_kgm2
        if p.inertia_kgm2 is not None
        else (_NOMINAL.I_x_kgm2, _NOMINAL.I_y_kgm2, _NOMINAL.I_z_kgm2)
    )
    inertia = [v * p.inertia_scale for v in base]
    where = "plant.inertia_kgm2" if given else "plant.inertia_scale"
    if min(inertia) < MIN_PLANT_INERTIA_KGM2:
        raise ConfigError(
            where,
            f"expected every principal inertia (times inertia_scale) to "
            f"be at least {MIN_PLANT_INERTIA_KGM2:g} kg m^2, got "
            f"{min(inertia):g}",
        )
    i_a, i_b, i_c = sorted(inertia)
    if i_a + i_b < i_c * (1 - 1e-9):  # what MuJoCo's compiler refuses ("A + B >= C")
        raise ConfigError(
            "plant.inertia_kgm2",
            f"expected principal inertias that satisfy A + B >= C, got {list(base)}",
        )


def validate(s: Scenario) -> None:
    """Cross-field checks that no single field can make; raise ``ConfigError``."""
    times = [w.t_s for w in s.reference.waypoints]
    for i, t in enumerate(times):
        if i and t <= times[i - 1]:
            raise ConfigError(
                f"reference.waypoints.{i}.t_s",
                f"expected waypoint times to increase, got {t} after {times[i - 1]}",
            )
        if t >= s.duration_s:
            raise ConfigError(
                f"reference.waypoints.{i}.t_s",
                f"expected a time before the end (duration_s = {s.duration_s}), got {t}",
            )
    if s.control_rate_hz is not None:
        prod = s.physics.timestep_s * s.control_rate_hz  # 0.0 when it underflows (5e-324)
        ratio = 1.0 / prod if prod > 0.0 else math.inf
        if not math.isfinite(ratio) or ratio < 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
            rate = 1.0 / s.physics.timestep_s
            raise ConfigError(
                "control_rate_hz",
                f"expected a rate that divides the physics rate {rate:g} Hz evenly, "
                f"got {s.control_rate_hz:g}",
            )
    if s.duration_s < s.physics.timestep_s:
        raise ConfigError("duration_s", "expected at least one physics step")
    if s.n_steps > MAX_STEPS:
        raise ConfigError(
            "duration_s",
            f"expected at most {MAX_STEPS} physics steps (duration_s / physics.timestep_s), "
            f"got {s.n_steps}",
        )
    for i, d in enumerate(s.disturbances):
        if d.kind.startswith("accel") and d.frame != "world":
            raise ConfigError(
                f"disturbances.{i}.frame",
                "expected 'world' (accel_xi and accel_eta are the paper's own d terms)",
            )
    _validate_simulable(s)
    try:
        check_sensors(s)
    except ScenarioError as exc:
        raise ConfigError(exc.path or "sensors", exc.message) from None
    if s.sensors is not None and s.sensors.position == "visual" and s.vision is None:
        raise ConfigError(
            "sensors.position",
            "expected 'truth' without a vision: section ('visual' needs the camera and front "
            "end; add vision: {})",
        )
    _check_plugin(s.controller.type, "controller.type", s.controller.params)
    for ctrl, conds in s.expect.items():
        problem = check_type(ctrl)
        if problem is not None:
            raise ConfigError(f"expect.{ctrl}", problem)
        _check_plugin(
            ctrl, f"expect.{ctrl}", s.controller.params if ctrl == s.controller.type else {}
        )
        for metric in conds:
            if metric not in EXPECTABLE_METRICS:
                raise ConfigError(
                    f"expect.{ctrl}.{metric}",
                    "unknown metric" + did_you_mean(metric, EXPECTABLE_METRICS),
                )
    if s.ensemble is not None:
        _validate_ensemble(s)


def _validate_ensemble(s: Scenario) -> None:
    """Seeds that parse; per controller, rates with relations only, metrics with quantiles."""
    from mambo_sim.campaigns.ensemble import parse_seeds
    from mambo_sim.errors import SweepError

    ens = s.ensemble
    assert ens is not None  # called for a scenario with an ensemble block
    try:
        parse_seeds(ens.seeds, option="ensemble.seeds")
    except SweepError as exc:
        raise ConfigError("ensemble.seeds", str(exc).split(": ", 1)[-1]) from None
    for ctrl, conds in ens.expect.items():
        here = f"ensemble.expect.{ctrl}"
        problem = check_type(ctrl)
        if problem is not None:
            raise ConfigError(here, problem)
        _check_plugin(ctrl, here, s.controller.params if ctrl == s.controller.type else {})
        for metric, cond in conds.items():
            given = [k for k in (*RELATIONS[:4], *QUANTILE_KEYS) if getattr(cond, k) is not None]
            if metric in ENSEMBLE_RATES:
                wrong = [k for k in given if k in QUANTILE_KEYS]
                if wrong:
                    raise ConfigError(
                        f"{here}.{metric}.{wrong[0]}",
                        "a rate takes below, at_most, above or at_least",
                    )
            elif metric in EXPECTABLE_METRICS and metric not in ("crashed", "failed"):
                wrong = [k for k in given if k not in QUANTILE_KEYS]
                if wrong:
                    raise ConfigError(
                        f"{here}.{metric}.{wrong[0]}",
                        "a metric takes a quantile: "
                        + ", ".join(QUANTILE_KEYS)
                        + " (each a condition, e.g. p95: {below: 0.05})",
                    )
            else:
                known = {*ENSEMBLE_RATES, *EXPECTABLE_METRICS} - {"crashed", "failed"}
                raise ConfigError(
                    f"{here}.{metric}",
                    "unknown rate or metric (crashed and "
                    "failed: crash_rate, failure_rate)" + did_you_mean(metric, known),
                )


def _check_plugin(type_: str, path: str, params: dict) -> None:
    """A plug-in type must import, be a controller and take its params (built-ins: known)."""
    if type_ in BUILTIN_CONTROLLERS:
        return
    try:
        factory = load_factory(type_, where=path)
        if path == "controller.type":
            check_params(factory, type_, params, where="controller.params")
    except ControllerError as exc:
        where = exc.file if exc.file == "controller.params" else path
        raise ConfigError(where, exc.message) from None
