"""The compiled loops' source: plain Python that ``mambo_sim.fast.jit`` hands to numba.

``step_chunk`` is ``mambo_sim.run.simulate._loop`` (without vision)
for the paper's cascade, step for step and operation for operation: state conversion
(``frames.state_tuple_from_mujoco``), the crash screen (``pipeline.stages.crash_screen``),
``controllers.cascade.cascade_step`` every ``decim`` steps, the mixer
(``controllers.mixer.mix_thrusts``), the disturbance wrench
(``simulate.disturbance_applier``) plus the plant effects' (``plant.aero.effects_wrench``),
the measured state when there are sensors (``plant.sensors.sensor_reading`` on the
pre-drawn noise), ``mj_step`` through its C address (``mj_step_raw``), one packed row.  It
runs steps ``i0 .. i1 - 1`` and returns ``(i, status)`` so that the Python driver
(``mambo_sim.fast.loop``) can report progress, take Ctrl-C between chunks and turn what the
kernel saw into the Python loop's outcome:

* ``DONE``: steps up to ``i1`` ran;
* ``SCREEN``: the cheap crash screen fired before step ``i`` (the driver names the crash
  with ``simulate._crash`` or resumes with ``skip_screen = i``);
* ``NAN_WRENCH``: the mixer got a non-finite wrench at step ``i`` (the driver raises, as
  ``Mixer.mix`` does);
* ``WARNING``: MuJoCo raised a warning in step ``i`` (its row is written).

``sense_variants`` and ``control_variants`` are the Batch's stages (``campaigns.batch``):
the same state conversion, crash screen, ``cascade_step`` and mixer for every active
variant, one after the other, between the Batch's physics steps.

The names ``mj_step_raw`` and ``to_fixed_tuple`` are bound by ``mambo_sim.fast.jit`` to a
numba intrinsic and numba's own; the plain-Python stand-ins below let
``cascade_variants`` run without numba (the batch path's fallback), never ``step_chunk``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from controllers.cascade import cascade_step
from controllers.mixer import limits4, matrix_rows, mix_thrusts
from controllers.stages import CascadeParams
from mambo_sim.pipeline.stages import crash_screen, disturbance_wrench
from mambo_sim.plant.aero import effects_wrench
from mambo_sim.plant.frames import state_tuple_from_mujoco
from mambo_sim.plant.sensors import pose_sample, sensor_reading

DONE, SCREEN, NAN_WRENCH, WARNING = 0, 1, 2, 3

#: Lengths of the controller records and tuples (literal constants for numba).
N_STATE, N_REF, N_CMD, N_PARAMS, N_CSTATE = 15, 12, 25, 48, 26


#: The control stage ``step_chunk`` calls: the cascade.  A plug-in that supplies compiled
#: stages (``controllers.compiled``) gets its own compiled copy of ``step_chunk`` in which
#: this name, ``N_CMD`` and ``N_CSTATE`` are its own (``mambo_sim.fast.jit.plugin_kernels``).
control_step = cascade_step


def mj_step_raw(fn: int, m: int, d: int) -> None:
    """``mj_step(m, d)`` through its C address; only the compiled kernel can do that."""
    raise RuntimeError("mj_step_raw runs only inside the compiled loop (mambo_sim.fast.jit)")


def to_fixed_tuple(a, n: int) -> tuple:
    """The first ``n`` elements of a 1-D array as a tuple (numba's has the same name)."""
    return tuple(a[:n].tolist())


class MjArrays(NamedTuple):
    """The MjData the compiled loop steps: ``mj_step``'s C address and the model's and
    data's struct addresses, then live views of the fields it reads and writes."""

    fn: int  # the address of mj_step (jit.mj_step_address)
    m_addr: int  # MjModel._address
    d_addr: int  # MjData._address
    qpos: np.ndarray  # (7,) MuJoCo's free joint: z-up world position, wxyz quaternion
    qvel: np.ndarray  # (6,) world linear (m/s), body angular (FLU, rad/s) velocity
    ctrl: np.ndarray  # (4,) rotor thrusts, N
    xfrc: np.ndarray  # (nbody, 6) xfrc_applied: world force (N), torque (N m)
    xmat: np.ndarray  # (nbody, 9) body axes in the world, row-major
    act_force: np.ndarray  # (4,) actuator_force: the thrusts MuJoCo applied, N
    act: np.ndarray  # (na,) the lagged rotor thrusts (motor lag), N
    ncon: np.ndarray  # (1,) int32 view of mjData.ncon (loop.ncon_view)
    warn: np.ndarray  # (mjNWARNING,) the warning counters, live
    warn0: np.ndarray  # the counters when the run started
    bid: int  # the vehicle's body id


class MixerArrays(NamedTuple):
    """``controllers.mixer.mix_thrusts``'s data: the inverse matrix's rows, thrust limits (N)."""

    inv: tuple
    lo: tuple
    hi: tuple


class DisturbanceArrays(NamedTuple):
    """The run's disturbance series, (n, 3) each (zeros when absent; ``eta`` (0, 3) when
    absent), for ``pipeline.stages.disturbance_wrench``."""

    mode: int  # 0 none; 1 world-frame force/torque only; 2 with body-frame or accel_eta terms
    fw: np.ndarray  # world force, N
    tw: np.ndarray  # world torque, N m
    fb: np.ndarray  # body (FLU) force, N
    tb: np.ndarray  # body torque, N m
    eta: np.ndarray  # Euler-angle acceleration d_eta, rad/s^2
    inertia: np.ndarray  # (3,) the plant's Ix, Iy, Iz, kg m^2


class SensorArrays(NamedTuple):
    """``plant.sensors.Sensors``' pre-drawn arrays (length 0 without sensors)."""

    delay: int  # steps
    refreshed: np.ndarray  # (n,) bool: a new pose sample at this step
    pose_count: np.ndarray  # (n,) int64: pose samples so far
    pose_noise: np.ndarray  # (samples, 6)
    att_noise: np.ndarray  # (n, 3)
    rate_noise: np.ndarray  # (n, 3)


class RowArrays(NamedTuple):
    """Where the loop writes: the packed rows and their column offsets, the disturbance's
    and the effects' wrench rows, the measured states (length 0 when not recorded)."""

    rows: np.ndarray  # (n, width) packed rows (run.trace.row_layout)
    cols: np.ndarray  # offsets of state, command, thrust_cmd, thrust, qpos, saturation
    wrench: np.ndarray  # (n, 6) the disturbance's world wrench
    effects: np.ndarray  # (n, 6) or (0, 6): the plant effects' wrench
    measured: np.ndarray  # (n, 15) or (0, 15): the controller's (measured) states


def step_chunk(
    i0, i1, skip_screen, decim, dt, P, C_arr, hold, pose_hold, refs, mj, mixer, dist, E, sens, out
):
    """Steps ``i0 .. i1 - 1`` of the compiled loop; returns ``(i, status)``.

    ``P``, ``C_arr``: the control stage's constants and state (``control_step``); ``C_arr``
    and ``hold`` (the held command, thrusts and saturation mask) are read at the start and
    written back at the end.  ``refs`` (n, 12): the references.  ``mj`` (``MjArrays``): the
    MjData; ``mixer`` (``MixerArrays``); ``dist`` (``DisturbanceArrays``).  ``E``: the
    plant effects' parameters (``aero.effects_params``) when ``out.effects`` has rows, else
    unused; ``mj.act`` holds the lagged rotor thrusts (read when ``E`` says so).  Sensors
    (``SensorArrays``), when ``out.measured`` has rows: the controller gets
    ``sensors.sensor_reading`` of the true state ``delay`` steps back (from the rows), the
    pose held in ``pose_hold`` (read and written back like ``hold``) and refreshed where
    ``refreshed``, with the noise arrays of ``sensors.Sensors``.  ``out`` (``RowArrays``):
    where the rows go.
    """
    fn, m_addr, d_addr, qpos, qvel, ctrl, xfrc, xmat, act_force, act, ncon, warn, warn0, bid = mj
    inv, lo, hi = mixer
    dist_mode, fw, tw, fb, tb, eta, inertia = dist
    delay, refreshed, pose_count, pose_noise, att_noise, rate_noise = sens
    rows, cols, wrench, effects, measured = out
    C = to_fixed_tuple(C_arr, N_CSTATE)
    cmd = to_fixed_tuple(hold, N_CMD)
    t0 = hold[N_CMD]
    t1 = hold[N_CMD + 1]
    t2 = hold[N_CMD + 2]
    t3 = hold[N_CMD + 3]
    mask = hold[N_CMD + 4]
    Ix, Iy, Iz = inertia[0], inertia[1], inertia[2]
    c_state, c_cmd, c_tc, c_th, c_qpos, c_sat = cols[0], cols[1], cols[2], cols[3], cols[4], cols[5]
    nwarn = warn.shape[0]
    eff_on = effects.shape[0] != 0
    sens_on = measured.shape[0] != 0
    pose = to_fixed_tuple(pose_hold, 6)
    lagged = E.lagged != 0.0
    i = i0
    status = DONE
    while i < i1:
        state = state_tuple_from_mujoco(qpos, qvel)
        if i != skip_screen and crash_screen(state, qpos, ncon[0]):
            status = SCREEN
            break
        seen = state
        if sens_on:
            # sensors.Sensors.measure: the sample of step j = max(i - delay, 0), true state
            j = i - delay if i >= delay else 0
            sample = (
                state if j == i else to_fixed_tuple(rows[j, c_state : c_state + N_STATE], N_STATE)
            )
            if refreshed[i]:
                en = pose_noise[pose_count[i] - 1]
                pose = pose_sample(sample, en[0], en[1], en[2], en[3], en[4], en[5])
            seen = sensor_reading(
                sample,
                pose,
                att_noise[j, 0],
                att_noise[j, 1],
                att_noise[j, 2],
                rate_noise[j, 0],
                rate_noise[j, 1],
                rate_noise[j, 2],
            )
            for k in range(N_STATE):
                measured[i, k] = seen[k]
        if i % decim == 0:
            ref = to_fixed_tuple(refs[i], N_REF)
            C, cmd = control_step(P, C, seen, ref)
            f0, f1, f2, f3, m = mix_thrusts(inv, lo, hi, cmd[0], cmd[1], cmd[2], cmd[3])
            if not (f0 == f0 and f1 == f1 and f2 == f2 and f3 == f3):
                status = NAN_WRENCH
                break
            t0, t1, t2, t3 = f0, f1, f2, f3
            mask = float(m)
            ctrl[0], ctrl[1], ctrl[2], ctrl[3] = t0, t1, t2, t3
        if dist_mode != 0 or eff_on:
            fx = fy = fz = tx = ty = tz = 0.0
            if dist_mode != 0:  # the one disturbance stage (pipeline.stages)
                fx, fy, fz, tx, ty, tz = disturbance_wrench(
                    fw[i],
                    tw[i],
                    fb[i],
                    tb[i],
                    eta[i] if eta.shape[0] != 0 else fw[i],
                    xmat[bid],
                    state[6],
                    state[7],
                    Ix,
                    Iy,
                    Iz,
                    dist_mode == 2,
                    eta.shape[0] != 0,
                )
            if dist_mode != 0:
                wrench[i, 0], wrench[i, 1], wrench[i, 2] = fx, fy, fz
                wrench[i, 3], wrench[i, 4], wrench[i, 5] = tx, ty, tz
            if eff_on:
                # simulate._loop: the effects' wrench, added to the disturbance's
                if lagged:
                    e = effects_wrench(E, qpos, qvel, act[0], act[1], act[2], act[3])
                else:
                    e = effects_wrench(E, qpos, qvel, t0, t1, t2, t3)
                for k in range(6):
                    effects[i, k] = e[k]
                if dist_mode != 0:
                    fx, fy, fz = fx + e[0], fy + e[1], fz + e[2]
                    tx, ty, tz = tx + e[3], ty + e[4], tz + e[5]
                else:
                    fx, fy, fz, tx, ty, tz = e
            xfrc[bid, 0], xfrc[bid, 1], xfrc[bid, 2] = fx, fy, fz
            xfrc[bid, 3], xfrc[bid, 4], xfrc[bid, 5] = tx, ty, tz
        row = rows[i]
        for k in range(N_STATE):
            row[c_state + k] = state[k]
        for k in range(N_CMD):
            row[c_cmd + k] = cmd[k]
        row[c_tc], row[c_tc + 1], row[c_tc + 2], row[c_tc + 3] = t0, t1, t2, t3
        for k in range(7):
            row[c_qpos + k] = qpos[k]
        row[c_sat] = mask
        mj_step_raw(fn, m_addr, d_addr)
        row[c_th] = act_force[0]
        row[c_th + 1] = act_force[1]
        row[c_th + 2] = act_force[2]
        row[c_th + 3] = act_force[3]
        i += 1
        for k in range(nwarn):
            if warn[k] != warn0[k]:
                status = WARNING
        if status == WARNING:
            break
    for k in range(N_CSTATE):
        C_arr[k] = C[k]
    for k in range(N_CMD):
        hold[k] = cmd[k]
    hold[N_CMD], hold[N_CMD + 1], hold[N_CMD + 2], hold[N_CMD + 3] = t0, t1, t2, t3
    hold[N_CMD + 4] = mask
    for k in range(6):
        pose_hold[k] = pose[k]
    return i, status


def cascade_variants(P, C, S, R, out, active) -> None:
    """``cascade_step`` for each active variant j: parameters ``P[j]`` (nsim, N_PARAMS), state
    ``C[j]`` (nsim, N_CSTATE, updated), states ``S[:, j]`` (15, nsim), references
    ``R[:, j]`` (12, nsim), commands into ``out[:, j]`` (25, nsim)."""
    for j in range(P.shape[0]):
        if not active[j]:
            continue
        state = to_fixed_tuple(S[:, j].copy(), N_STATE)
        ref = to_fixed_tuple(R[:, j].copy(), N_REF)
        prm = CascadeParams(*to_fixed_tuple(P[j], N_PARAMS))
        c_new, cmd = cascade_step(prm, to_fixed_tuple(C[j], N_CSTATE), state, ref)
        for k in range(N_CSTATE):
            C[j, k] = c_new[k]
        for k in range(N_CMD):
            out[k, j] = cmd[k]


def sense_variants(qpos, qvel, ncon, active, S, screen) -> None:
    """The Batch's sense and screen stages for each active variant j (``step_chunk``'s):
    the state of ``qpos[j]``, ``qvel[j]`` (``frames.state_tuple_from_mujoco``) into
    ``S[:, j]`` (15, nsim), and ``crash_screen`` of it into ``screen[j]`` (False for the
    inactive ones)."""
    for j in range(qpos.shape[0]):
        screen[j] = False
        if not active[j]:
            continue
        state = state_tuple_from_mujoco(qpos[j], qvel[j])
        for k in range(N_STATE):
            S[k, j] = state[k]
        screen[j] = crash_screen(state, qpos[j], ncon[j])


def control_variants(P, C, S, R, out, active, inv, lo, hi, thr, mask, bad) -> None:
    """The Batch's control and mix stages for each active variant j: ``cascade_step`` as
    ``cascade_variants``, then ``controllers.mixer.mix_thrusts`` on the variant's inverse
    matrix ``inv[j]`` (nsim, 4, 4) and limits ``lo[j]``, ``hi[j]`` (nsim, 4): thrusts into
    ``thr[:, j]`` (4, nsim), the saturation mask into ``mask[j]``, and ``bad[j]`` set when
    the wrench was not finite (NaN thrusts: the run raises, as ``Mixer.mix`` does)."""
    cascade_variants(P, C, S, R, out, active)
    for j in range(P.shape[0]):
        bad[j] = False
        if not active[j]:
            continue
        f0, f1, f2, f3, m = mix_thrusts(
            matrix_rows(inv[j]),
            limits4(lo[j]),
            limits4(hi[j]),
            out[0, j],
            out[1, j],
            out[2, j],
            out[3, j],
        )
        if not (f0 == f0 and f1 == f1 and f2 == f2 and f3 == f3):
            bad[j] = True
        thr[0, j], thr[1, j], thr[2, j], thr[3, j] = f0, f1, f2, f3
        mask[j] = m
