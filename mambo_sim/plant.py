"""The MuJoCo plant of a scenario: models/scene.xml with the scenario's plant changes.

The controller's mixer is built from the unmodified model (the flight software knows the
nominal vehicle); the plant is compiled from an edited MjSpec, so that every change is a
change of the physics, not of what the controller believes.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco

from mambo_sim.errors import ModelError
from mambo_sim.mixer import Mixer
from mambo_sim.model import (
    BODY_NAME,
    ROTOR_ACTUATORS,
    SCENE_XML,
    RotorConstants,
    body_id,
    compile_spec,
    load_spec,
    rotor_constants,
)

INTEGRATORS = {
    "Euler": mujoco.mjtIntegrator.mjINT_EULER,
    "RK4": mujoco.mjtIntegrator.mjINT_RK4,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}


@dataclass
class Plant:
    """A compiled plant, its data, and the controller-side mixer."""

    model: mujoco.MjModel
    data: mujoco.MjData
    mixer: Mixer
    constants: RotorConstants  # of the plant
    body: int  # body id of the vehicle
    mass_kg: float  # plant mass (with payload)
    gravity_mps2: float  # plant gravity magnitude
    inertia_kgm2: tuple[float, float, float]  # plant principal inertia (FLU = FRD diagonal)

    @property
    def hover_thrust_N(self) -> float:
        """Per-rotor thrust that balances the plant's weight."""
        return self.mass_kg * self.gravity_mps2 / 4.0


def build_plant(scenario) -> Plant:
    """Compile the plant of a scenario (physics options and plant changes applied)."""
    nominal = compile_spec(load_spec(SCENE_XML))
    spec = load_spec(SCENE_XML)
    p = scenario.plant
    spec.option.timestep = scenario.physics.timestep_s
    spec.option.integrator = INTEGRATORS[scenario.physics.integrator]
    if p.gravity_mps2 is not None:
        spec.option.gravity = [0.0, 0.0, -p.gravity_mps2]
    body = spec.body(BODY_NAME)
    if body is None:
        raise ModelError(f"{SCENE_XML}: no body named {BODY_NAME!r}")
    if p.mass_kg is not None:
        body.mass = p.mass_kg
    body.mass = body.mass + p.payload_kg  # a point mass at the CoM adds no inertia
    body.inertia = [v * p.inertia_scale for v in body.inertia]
    if p.motor_tau_s is not None:
        # filterexact is exact for the implicit integrators; with RK4/Euler use filter
        # (platform-facts.md: error 5e-9 at 1 ms).
        exact = scenario.physics.integrator in ("implicit", "implicitfast")
        dyn = mujoco.mjtDyn.mjDYN_FILTEREXACT if exact else mujoco.mjtDyn.mjDYN_FILTER
        for name in ROTOR_ACTUATORS:
            act = spec.actuator(name)
            act.dyntype = dyn
            act.dynprm[0] = p.motor_tau_s
    model = compile_spec(spec)
    data = mujoco.MjData(model)
    bid = body_id(model)
    g = float(-model.opt.gravity[2])
    inertia = tuple(float(v) for v in model.body_inertia[bid])
    return Plant(
        model=model,
        data=data,
        mixer=Mixer(nominal),
        constants=rotor_constants(model),
        body=bid,
        mass_kg=float(model.body_mass[bid]),
        gravity_mps2=g,
        inertia_kgm2=inertia,  # type: ignore[arg-type]
    )
