"""Which loop can fly a run: the one place that answers it.

Three loops compose the same stages (docs/architecture.md, "The step pipeline"): the
compiled loop (``mambo_sim.fast``), the Python loops (``run.simulate``: any controller, any
option) and the Batch (``campaigns.batch``: many variants in one ``mujoco.batch.Batch``);
the vector env (``envs.vector``) flies what the Batch can.  Each function returns why a
loop cannot fly the run (a sentence for ``summary.loop_reason`` and error messages), or
None when it can.  ``simulate``, the Batch executor, the envs and the benchmarks ask here.
"""

from __future__ import annotations

__all__ = [
    "batch_ineligibility",
    "compiled_ineligibility",
    "no_vector_port",
    "supplies_compiled_control",
]


def supplies_compiled_control(ctrl) -> bool:
    """``ctrl`` is a plug-in with compilable stages: a ``compiled_control()`` method
    (``controllers.compiled``, docs/api.md "A controller on the compiled loop")."""
    return callable(getattr(ctrl, "compiled_control", None))


def compiled_ineligibility(ctrl, *, vision: bool = False) -> str | None:
    """Why this run goes through the Python loop (None: the compiled loop flies it).

    The compiled loop flies the UDE cascades and any plug-in that supplies compiled stages,
    with any disturbances, plant effects (``aero.effects_wrench``) and sensors
    (``sensors.sensor_reading``); vision, which renders and tracks images inside the loop,
    it does not."""
    if vision:
        return "vision"
    from controllers.cascade import CascadeUDE
    from mambo_sim.fast.jit import jit_unavailable, mj_step_address
    from mambo_sim.fast.loop import ncon_offset

    reason = jit_unavailable()
    if reason is not None:
        return reason
    if type(ctrl) is not CascadeUDE and not supplies_compiled_control(ctrl):
        name = getattr(ctrl, "name", type(ctrl).__name__)
        return (
            f"controller {name!r} is not the cascade and supplies no compiled stages "
            "(compiled_control)"
        )
    try:
        ncon_offset()
        mj_step_address()
    except RuntimeError as exc:
        return str(exc)
    return None


def no_vector_port(controller: str) -> str | None:
    """Why ``controller`` cannot fly in a Batch (None: it has a vectorised port)."""
    from controllers import POSITION_MODE_OF

    if controller in POSITION_MODE_OF:
        return None
    return f"controller {controller!r} has no vectorised port (only {', '.join(POSITION_MODE_OF)})"


def batch_ineligibility(scenario, controller: str | None = None) -> str | None:
    """Why ``scenario`` cannot fly in a Batch (None: it can), from its fields alone."""
    why = no_vector_port(controller or scenario.controller.type)
    if why is not None:
        return why
    if scenario.camera is not None:
        return "camera images"
    if scenario.vision is not None:
        return "vision (rendering and tracking in the loop)"
    if scenario.sensors is not None:
        return "sensors"
    for d in scenario.disturbances:
        if d.kind == "accel_eta" or d.frame != "world":
            # these need the attitude of every step (simulate.disturbance_applier rotates them)
            return "body-frame or accel_eta disturbances"
    p = scenario.plant
    # The switches of aero.plant_effects; batch._run_group checks plant_effects() itself too.
    if p.gyroscopic or p.ground_effect or any(p.body_drag_Ns_per_m) or any(p.rotor_drag_kg_per_rad):
        return "plant effects (gyroscopic, drag or ground effect)"
    return None
