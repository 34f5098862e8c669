"""The MuJoCo plant of a scenario: models/scene.xml with the scenario's plant changes.

The controller's mixer is built from the unmodified model (the flight software knows the
nominal vehicle); the plant is compiled from an edited MjSpec, so that every change is a
change of the physics, not of what the controller believes.  docs/plant.md explains each
change and how it is modelled.

Mismatches of the rotor constants are modelled at the actuator.  The actuator's control
stays the thrust the flight software commands, f_cmd = h_F,nom w^2 (the ESC turns it into a
rotor speed w with the nominal h_F); the plant's rotor then makes f = h_F,plant w^2 =
(h_F,plant / h_F,nom) f_cmd (the actuator gain) and the reaction torque
h_M,plant w^2 = (h_M,plant / h_F,plant) f (the gear).  ``ctrlrange`` keeps the rotor speed
limits in commanded units, so the limits stay w_min .. w_max of the model.
"""

from __future__ import annotations

import copy
import functools
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco

from mambo_sim.errors import ModelError
from mambo_sim.plant.mixer import Mixer
from mambo_sim.plant.model import (
    BODY_NAME,
    ROTOR_ACTUATORS,
    SCENE_XML,
    RotorConstants,
    body_id,
    compile_spec,
    load_spec,
    rotor_constants,
)

if TYPE_CHECKING:  # annotations only
    from mambo_sim.scenario.spec import Scenario

INTEGRATORS = {
    "Euler": mujoco.mjtIntegrator.mjINT_EULER,
    "RK4": mujoco.mjtIntegrator.mjINT_RK4,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}
ROTOR_SITES = ("thrust1", "thrust2", "thrust3", "thrust4")
PROPELLER_GEOMS = ("prop1", "prop2", "prop3", "prop4")
ARM_GEOMS = ("arm_x", "arm_y")
FLOOR_GEOM = "floor"


@dataclass
class Plant:
    """A compiled plant, its data, and the controller-side mixer."""

    model: mujoco.MjModel
    data: mujoco.MjData
    mixer: Mixer
    constants: RotorConstants  # of the plant (h_F, h_M, arm length as edited)
    body: int  # body id of the vehicle
    mass_kg: float  # plant mass (with payload)
    gravity_mps2: float  # plant gravity magnitude
    inertia_kgm2: tuple[float, float, float]  # plant principal inertia (FLU = FRD diagonal)
    nominal_constants: RotorConstants | None = None  # of the unedited model (the mixer's)
    thrust_gain: float = 1.0  # thrust made per thrust commanded (h_F,plant / h_F,nominal)
    rotor_radius_m: float = 0.033  # radius of the propeller geoms
    rotor_pos_body: tuple[tuple[float, float, float], ...] = ()  # FLU, from the centre of mass
    floor_height_m: float = 0.0  # world z of the floor plane

    @property
    def hover_thrust_N(self) -> float:
        """Per-rotor thrust that balances the plant's weight."""
        return self.mass_kg * self.gravity_mps2 / 4.0

    @property
    def hover_ctrl_N(self) -> float:
        """Per-rotor *commanded* thrust that balances the plant's weight (h_F mismatch)."""
        return self.hover_thrust_N / self.thrust_gain


@functools.lru_cache(maxsize=1)
def nominal_model() -> tuple[mujoco.MjModel, Mixer, RotorConstants]:
    """The unedited model, its mixer and rotor constants: the flight software's view.

    Compiled once a process (a sweep builds thousands of plants); nothing writes to it.
    """
    nominal = compile_spec(load_spec(SCENE_XML))
    return nominal, Mixer(nominal), rotor_constants(nominal)


def build_plant(scenario: Scenario, *, textures: bool | None = None) -> Plant:
    """Compile the plant of a scenario (physics options and plant changes applied).

    ``textures`` (the sky gradient and the floor checker, 5 MB) are for rendering; by
    default (None) they are compiled only when the scenario has a ``camera:`` or a
    ``vision:`` (which also lays its floor, mambo_sim.plant.texture).  They are most of
    a compile's time, and a sweep compiles one plant a variant (docs/performance.md, "Figures
    behind the code").  Textures
    are visual only: the physics is the same to the bit (tests/test_camera.py).

    Without vision the model is compiled once a process for each (physics, plant, textures)
    and each call gets its own copy (``copy.copy`` of an MjModel is a full copy, several
    times cheaper than a compile) for runs that share a plant (repeated runs; sweeps over
    gains, seeds, disturbances or references).  A sweep over plant values compiles each
    variant's plant as before (the last 16 are kept).
    """
    _, mixer, nominal_constants = nominal_model()
    p = scenario.plant
    vision = scenario.vision
    wants = scenario.camera is not None or vision is not None
    keep = bool(textures if textures is not None else wants)
    thrust_gain = float(p.h_F_scale)
    if vision is None:
        model = copy.copy(_compiled_plant(scenario.physics, p, keep))
    else:
        model = compile_spec(_plant_spec(scenario.physics, p, vision, keep))
    data = mujoco.MjData(model)
    bid = body_id(model)
    g = float(-model.opt.gravity[2])
    inertia_t = tuple(float(v) for v in model.body_inertia[bid])
    com = model.body_ipos[bid]
    rotor_pos = tuple(tuple(float(v) for v in (model.site(s).pos - com)) for s in ROTOR_SITES)
    return Plant(
        model=model,
        data=data,
        mixer=mixer,
        constants=rotor_constants(model),
        body=bid,
        mass_kg=float(model.body_mass[bid]),
        gravity_mps2=g,
        inertia_kgm2=inertia_t,  # type: ignore[arg-type]
        nominal_constants=nominal_constants,
        thrust_gain=thrust_gain,
        rotor_radius_m=float(model.geom(PROPELLER_GEOMS[0]).size[0]),
        rotor_pos_body=rotor_pos,  # type: ignore[arg-type]
        floor_height_m=_floor_height(model),
    )


@functools.lru_cache(maxsize=16)
def _compiled_plant(physics, plant, textures: bool) -> mujoco.MjModel:
    """The compiled model of a plant without vision; never handed out (callers copy it)."""
    return compile_spec(_plant_spec(physics, plant, None, textures))


def _plant_spec(physics, p, vision, textures: bool) -> mujoco.MjSpec:
    """The scene's spec with the physics options and plant changes ``p`` applied."""
    spec = load_spec(SCENE_XML)
    spec.option.timestep = physics.timestep_s
    spec.option.integrator = INTEGRATORS[physics.integrator]
    if p.gravity_mps2 is not None:
        spec.option.gravity = [0.0, 0.0, -p.gravity_mps2]
    body = spec.body(BODY_NAME)
    if body is None:
        raise ModelError(f"{SCENE_XML}: no body named {BODY_NAME!r}")
    if p.mass_kg is not None:
        body.mass = p.mass_kg
    body.mass = body.mass + p.payload_kg  # a point mass at the CoM adds no inertia
    inertia = list(p.inertia_kgm2) if p.inertia_kgm2 is not None else list(body.inertia)
    body.inertia = [v * p.inertia_scale for v in inertia]
    if p.motor_tau_s is not None:
        # filterexact is exact for the implicit integrators; with RK4/Euler use filter
        # (platform-facts.md: error 5e-9 at 1 ms).
        exact = physics.integrator in ("implicit", "implicitfast")
        dyn = mujoco.mjtDyn.mjDYN_FILTEREXACT if exact else mujoco.mjtDyn.mjDYN_FILTER
        for name in ROTOR_ACTUATORS:
            act = spec.actuator(name)
            act.dyntype = dyn
            act.dynprm[0] = p.motor_tau_s
    thrust_gain = float(p.h_F_scale)
    torque_scale = float(p.h_M_scale)
    if thrust_gain != 1.0 or torque_scale != 1.0:
        _scale_rotor_constants(spec, thrust_gain, torque_scale)
    arm = p.arm_length_m
    if arm is not None:
        _set_arm_length(spec, arm)
    if vision is not None:
        from mambo_sim.plant.texture import edit_spec  # OpenCV only when vision is on

        edit_spec(spec, vision)
    if not textures:
        _drop_textures(spec)
    return spec


def _drop_textures(spec: mujoco.MjSpec) -> None:
    """Remove every texture and every material's reference to one (colours stay)."""
    for mat in spec.materials:
        mat.textures = [""] * len(mat.textures)
    for tex in list(spec.textures):
        spec.delete(tex)


def _scale_rotor_constants(spec: mujoco.MjSpec, thrust_gain: float, torque_scale: float) -> None:
    """h_F and h_M of the plant differ from the model's by these factors (module docstring)."""
    for name in ROTOR_ACTUATORS:
        act = spec.actuator(name)
        if act.gainprm[0] != 1.0:
            raise ModelError(f"actuator {name!r}: expected gainprm 1 (thrust in N)")
        act.gainprm[0] = thrust_gain
        gear = list(act.gear)
        gear[5] *= torque_scale / thrust_gain  # torque = gain * gear5 * f_cmd = s_M h_M/h_F f_cmd
        act.gear = gear
    for name, factor in (("h_F", thrust_gain), ("h_M", torque_scale)):
        num = spec.numeric(name)
        if num is None:
            raise ModelError(f"model has no <numeric name={name!r}> in <custom>")
        num.data = [float(num.data[0]) * factor]


def _set_arm_length(spec: mujoco.MjSpec, arm_m: float) -> None:
    """Move the rotor sites (and their propellers) radially to ``arm_m`` from the body z axis."""
    for sname, gname in zip(ROTOR_SITES, PROPELLER_GEOMS, strict=True):
        site = spec.site(sname)
        if site is None:
            raise ModelError(f"model has no site named {sname!r}")
        x, y, z = (float(v) for v in site.pos)
        r = math.hypot(x, y)
        if r == 0.0:
            raise ModelError(f"site {sname!r} lies on the body z axis: no arm to scale")
        pos = [x * arm_m / r, y * arm_m / r, z]
        site.pos = pos
        geom = spec.geom(gname)
        if geom is not None:
            geom.pos = pos
    for gname in ARM_GEOMS:  # visual only
        geom = spec.geom(gname)
        if geom is not None:
            size = list(geom.size)
            i = 0 if gname.endswith("x") else 1
            size[i] = arm_m
            geom.size = size
    num = spec.numeric("arm_length")
    if num is not None:
        num.data = [arm_m]


def _floor_height(model: mujoco.MjModel) -> float:
    gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, FLOOR_GEOM)
    return float(model.geom_pos[gid][2]) if gid >= 0 else 0.0
