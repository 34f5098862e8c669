"""The step pipeline's stages that are neither the controller's nor the plant's own.

A step of every loop is: sense (``plant.frames.state_tuple_from_mujoco``, then
``plant.sensors.sensor_reading`` when there are sensors), screen (``crash_screen``), control
(``controllers.cascade.cascade_step``, or a plug-in's), mix
(``controllers.mixer.mix_thrusts``), apply the wrench and the effects (``disturbance_wrench``
plus ``plant.aero.effects_wrench``), step the physics (``mj_step``), record the row.  Each
is one pure function on floats and tuples (arrays only where a series is read), so that the
Python loops call it as CPython and ``mambo_sim.fast`` compiles the same source with numba
(docs/architecture.md, "The step pipeline").
"""

from __future__ import annotations

import math

__all__ = ["crash_screen"]


def crash_screen(state, qpos, ncon: int) -> bool:
    """The cheap crash screen every loop runs on the state before each step: a non-finite
    state (x, z, vz, phi, p: any NaN spreads to them within a step), the body z axis below
    the horizon (MuJoCo's quaternion x, y: the tilt's cosine is 1 - 2 (qx^2 + qy^2)), or a
    contact (``ncon``).  When it fires the loop
    asks ``run.simulate.crash_reason``, which names the crash or clears it (a false alarm)."""
    finite = math.isfinite(state[0] + state[2] + state[5] + state[6] + state[12])
    tipped = qpos[4] * qpos[4] + qpos[5] * qpos[5] > 0.5
    return not finite or tipped or ncon != 0
