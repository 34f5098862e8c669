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

from mambo_sim.plant.frames import body_rates_from_euler_rates

__all__ = ["crash_screen", "disturbance_wrench"]


def crash_screen(state, qpos, ncon: int) -> bool:
    """The cheap crash screen every loop runs on the state before each step: a non-finite
    state (x, z, vz, phi, p: any NaN spreads to them within a step), the body z axis below
    the horizon (MuJoCo's quaternion x, y: the tilt's cosine is 1 - 2 (qx^2 + qy^2)), or a
    contact (``ncon``).  When it fires the loop
    asks ``run.simulate.crash_reason``, which names the crash or clears it (a false alarm)."""
    finite = math.isfinite(state[0] + state[2] + state[5] + state[6] + state[12])
    tipped = qpos[4] * qpos[4] + qpos[5] * qpos[5] > 0.5
    return not finite or tipped or ncon != 0


def disturbance_wrench(
    fw,
    tw,
    fb,
    tb,
    eta,
    r,
    phi: float,
    theta: float,
    Ix: float,
    Iy: float,
    Iz: float,
    body: bool,
    with_eta: bool,
) -> tuple:
    """The disturbance's world wrench of one step, (fx, fy, fz, tx, ty, tz) (N, N m, MuJoCo's
    z-up world, about the centre of mass): what goes into ``xfrc_applied``.

    ``fw``, ``tw``: the world-frame force and torque of the step (3 floats each).  With
    ``body``: the body-frame force ``fb`` and torque ``tb`` turned into the world through
    ``r``, the body's FLU axes in the world (``xmat``, 9 floats row-major), and with
    ``with_eta`` the Euler-acceleration disturbance ``eta`` (paper's d_eta, rad/s^2) as
    the body torque I W^-1 d_eta (FRD, here turned into FLU: y and z change sign) at the
    attitude ``phi``, ``theta`` (rad); inertia ``Ix``, ``Iy``, ``Iz`` (kg m^2)."""
    fx, fy, fz = fw[0], fw[1], fw[2]
    tx, ty, tz = tw[0], tw[1], tw[2]
    if body:
        bx, by, bz = fb[0], fb[1], fb[2]
        fx += r[0] * bx + r[1] * by + r[2] * bz
        fy += r[3] * bx + r[4] * by + r[5] * bz
        fz += r[6] * bx + r[7] * by + r[8] * bz
        bx, by, bz = tb[0], tb[1], tb[2]
        if with_eta:
            wp, wq, wr = body_rates_from_euler_rates(phi, theta, eta[0], eta[1], eta[2])
            bx, by, bz = bx + Ix * wp, by - Iy * wq, bz - Iz * wr
        tx += r[0] * bx + r[1] * by + r[2] * bz
        ty += r[3] * bx + r[4] * by + r[5] * bz
        tz += r[6] * bx + r[7] * by + r[8] * bz
    return fx, fy, fz, tx, ty, tz
