"""The vector env's step, compiled: every copy's command and physics steps in one call.

``env_step`` is ``MamboEnv.step``'s work for each copy j that ``run[j]`` marks, one copy
after the other, on the copies' own MjData (``mj_step_raw`` through their addresses):

* when ``fresh_cmd[j]``: the action map (``envs.actions``: the hover-scaled thrusts, the
  torques, or the attitude references with the paper's UDE attitude loop,
  ``controllers.ude.attitude_axis``, the yaw reference moved at its rate and wrapped by
  ``controllers.stages.remainder_2pi``) and the mixer (``controllers.mixer.mix_thrusts``,
  every loop's), held in
  ``cmd``, ``thr``, ``sat`` (a resumed copy keeps its held command);
* physics steps from ``idx[j]`` to ``stop[j]`` with the command held: the world-frame
  disturbance wrench of the step, one raw row [qpos | qvel | actuator force | command |
  thrusts | bits] when ``rows`` has them, ``mj_step``, the tilt excess of the pre-step state
  (``MamboEnv._physics``), the state conversion (``frames.state_tuple_from_mujoco``) into
  ``S[:, j]``, and the crash screen (``pipeline.stages.crash_screen``, every loop's) and
  MuJoCo's warning counters
  after each step.

``status[j]``: DONE (reached ``stop[j]``), SCREEN (the screen fired on the state at
``idx[j]``: the Python side names the crash with ``simulate.crash_reason``, or, when it is
none, calls again for the copy with ``fresh_cmd[j]`` False to fly on with the held command)
or WARNING (a MuJoCo warning in the last step: a crash).  Only the copies that end an
episode go back to Python one by one.
"""

from __future__ import annotations

import math

from controllers.mixer import limits4, matrix_rows, mix_thrusts
from controllers.stages import remainder_2pi
from controllers.ude import attitude_axis, ude_start
from mambo_sim.fast.kernels import DONE, SCREEN, WARNING, mj_step_raw
from mambo_sim.pipeline.stages import crash_screen
from mambo_sim.plant.frames import state_tuple_from_mujoco

ROTOR_THRUSTS, THRUST_TORQUES, ATTITUDE = 0, 1, 2  # the action kinds (envs.actions.ACTIONS)

#: Columns of the address table (``ADDRESSES``: one row a copy) and of ``sizes``.
ADDRESSES = ("qpos", "qvel", "ctrl", "xfrc_applied", "actuator_force", "ncon", "warning")


def f64_at(addr: int):
    """A float64 pointer at ``addr``; bound by ``mambo_sim.fast.jit`` to a numba intrinsic."""
    raise RuntimeError("f64_at runs only inside the compiled kernels (mambo_sim.fast.jit)")


def i32_at(addr: int):
    """An int32 pointer at ``addr``; bound by ``mambo_sim.fast.jit`` to a numba intrinsic."""
    raise RuntimeError("i32_at runs only inside the compiled kernels (mambo_sim.fast.jit)")


def carray(ptr, shape):
    """``numba.carray``, bound by ``mambo_sim.fast.jit``."""
    raise RuntimeError("carray runs only inside the compiled kernels (mambo_sim.fast.jit)")


def env_step(
    kind,
    run,
    fresh_cmd,
    A,
    idx,
    stop,
    fn,
    m_addr,
    d_addrs,
    addr,
    sizes,
    bid,
    wrench,
    wrench_of,
    scale,
    M,
    inv,
    lo,
    hi,
    axes,
    ude,
    fresh_ude,
    psi_r,
    bound,
    cmd,
    thr,
    sat,
    S,
    excess,
    status,
    rows,
):
    """Physics of the ``run`` copies for one env step (module docstring); returns how many
    of them did not reach ``stop`` (``status`` not DONE: the Python side looks at those).

    ``addr`` (nsim, 7): each copy's MjData fields' addresses (``ADDRESSES``; ``warning``: the
    first ``mjWarningStat.number``, int32 pairs), ``sizes``: nq, nv, nu, nbody, mjNWARNING.
    ``scale``: (h, df_1..df_4, F_h, dF, tau_max x 3, max_tilt, yaw step, dt_env, dt);
    ``axes``: (3, 4) rows (lambda, k, 1/T, inertia) of the attitude axes (eq 30);
    ``ude`` (nsim, 3, 2) their UDE state, started where ``fresh_ude``; ``wrench`` (nw, n, 6)
    world wrenches, copy j's is ``wrench[wrench_of[j]]`` (-1: none); ``excess`` accumulates
    sum max(|phi| - phi_max, |theta| - theta_max, 0) (times dt by the caller).
    """
    h = scale[0]
    F_h, dF = scale[5], scale[6]
    max_tilt, yaw_step, dt_env = scale[10], scale[11], scale[12]
    pmax, tmax = bound[0], bound[1]
    keep = rows.shape[1] != 0
    nc = cmd.shape[1]
    inv4, lo4, hi4 = matrix_rows(inv), limits4(lo), limits4(hi)  # the mixer's, as tuples
    flagged = 0
    for j in range(run.shape[0]):
        if not run[j]:
            continue
        qpos = carray(f64_at(addr[j, 0]), (sizes[0],))
        qvel = carray(f64_at(addr[j, 1]), (sizes[1],))
        if fresh_cmd[j]:
            a0, a1, a2, a3 = A[j, 0], A[j, 1], A[j, 2], A[j, 3]
            if kind == ROTOR_THRUSTS:
                f0, f1, f2, f3 = (
                    h + a0 * scale[1],
                    h + a1 * scale[2],
                    h + a2 * scale[3],
                    (h + a3 * scale[4]),
                )
                for r in range(4):  # Mixer.forward: (F, tau) of the thrusts sent
                    cmd[j, r] = M[r, 0] * f0 + M[r, 1] * f1 + M[r, 2] * f2 + M[r, 3] * f3
                m = 0
            else:
                if kind == THRUST_TORQUES:
                    F = F_h + a0 * dF
                    tp, tt, ts = a1 * scale[7], a2 * scale[8], a3 * scale[9]
                else:  # the attitude loop at the env rate, as actions.Attitude.command
                    F = F_h + a3 * dF
                    phi_r, theta_r = a0 * max_tilt, a1 * max_tilt
                    yaw = remainder_2pi(psi_r[j] + a2 * yaw_step)
                    psi_r[j] = yaw
                    e0, e1 = phi_r - S[6, j], theta_r - S[7, j]
                    e2 = remainder_2pi(yaw - S[8, j])
                    d0, d1, d2 = -S[9, j], -S[10, j], -S[11, j]
                    if fresh_ude[j]:
                        fresh_ude[j] = False
                        ude[j, 0, 0], ude[j, 0, 1] = ude_start(0.0, axes[0, 0] * e0 + d0)
                        ude[j, 1, 0], ude[j, 1, 1] = ude_start(0.0, axes[1, 0] * e1 + d1)
                        ude[j, 2, 0], ude[j, 2, 1] = ude_start(0.0, axes[2, 0] * e2 + d2)
                    tp = _axis(j, 0, e0, d0, axes, ude, cmd, dt_env)  # eq (30), per axis
                    tt = _axis(j, 1, e1, d1, axes, ude, cmd, dt_env)
                    ts = _axis(j, 2, e2, d2, axes, ude, cmd, dt_env)
                    cmd[j, 4], cmd[j, 5], cmd[j, 6] = phi_r, theta_r, yaw
                cmd[j, 0], cmd[j, 1], cmd[j, 2], cmd[j, 3] = F, tp, tt, ts
                f0, f1, f2, f3, m = mix_thrusts(inv4, lo4, hi4, F, tp, tt, ts)
            thr[j, 0], thr[j, 1], thr[j, 2], thr[j, 3] = f0, f1, f2, f3
            sat[j] = m
            ctrl = carray(f64_at(addr[j, 2]), (sizes[2],))
            ctrl[0], ctrl[1], ctrl[2], ctrl[3] = f0, f1, f2, f3
        xfrc = carray(f64_at(addr[j, 3]), (sizes[3], 6))
        force = carray(f64_at(addr[j, 4]), (sizes[2],))
        ncon = carray(i32_at(addr[j, 5]), (1,))
        warn = carray(i32_at(addr[j, 6]), (2 * sizes[4],))  # number at 0, 2, 4, ...
        w = wrench_of[j]
        i = idx[j]
        st = DONE
        ex_sum = 0.0
        state = (
            S[0, j],
            S[1, j],
            S[2, j],
            S[3, j],
            S[4, j],
            S[5, j],
            S[6, j],
            S[7, j],
            S[8, j],
            S[9, j],
            S[10, j],
            S[11, j],
            S[12, j],
            S[13, j],
            S[14, j],
        )
        while i < stop[j]:
            if w >= 0:
                for c in range(6):
                    xfrc[bid, c] = wrench[w, i, c]
            if keep:
                row = rows[j, i]
                for c in range(7):
                    row[c] = qpos[c]
                for c in range(6):
                    row[7 + c] = qvel[c]
                for c in range(nc):
                    row[17 + c] = cmd[j, c]
                for c in range(4):
                    row[17 + nc + c] = thr[j, c]
                row[21 + nc] = sat[j]
            mj_step_raw(fn, m_addr, d_addrs[j])
            if keep:
                for c in range(4):
                    rows[j, i, 13 + c] = force[c]
            e = max(abs(state[6]) - pmax, abs(state[7]) - tmax)  # the pre-step state's
            if e > 0.0:
                ex_sum += e
            i += 1
            state = state_tuple_from_mujoco(qpos, qvel)
            for c in range(sizes[4]):
                if warn[2 * c] != 0:
                    st = WARNING
            if st == WARNING:
                break
            if crash_screen(state, qpos, ncon[0]):
                st = SCREEN
                break
        for c in range(15):
            S[c, j] = state[c]
        idx[j] = i
        excess[j] += ex_sum
        status[j] = st
        if st != DONE:
            flagged += 1
    return flagged


def _axis(j, x, e, e_dot, axes, ude, cmd, dt) -> float:
    """Axis x of copy j's UDE attitude loop (``attitude_axis``, eq 30): its torque; eps and
    D-hat into the signals' columns of ``cmd``."""
    a, b, eps, u_d, tau = attitude_axis(
        0.0,
        ude[j, x, 0],
        ude[j, x, 1],
        axes[x, 0],
        axes[x, 1],
        axes[x, 2],
        axes[x, 3],
        e,
        e_dot,
        0.0,
        dt,
    )
    ude[j, x, 0], ude[j, x, 1] = a, b
    cmd[j, 7 + x] = eps  # the signals, in core.ATTITUDE_SIGNALS' order
    cmd[j, 10 + x] = -u_d
    return tau


def env_outcome(
    idx,
    n,
    S,
    p_start,
    refs,
    prev,
    A,
    resetting,
    crashed,
    excess,
    dt,
    w,
    cap,
    near_length,
    maxd,
    inv_scale,
    terms,
    d_end,
    lost,
    obs,
    tilt,
    reward,
    term,
    trunc,
):
    """``MamboEnv.step``'s outcome for every copy, after its physics: the distance to the
    reference of the step's end ``d_end``, the copies farther than ``maxd`` (< 0: none) that
    had not crashed (``lost``, named by the caller), the reward terms (``reward.TERMS``'
    order, rows of ``terms``; 0 for the copies ``resetting``; ``w``: the weights of progress,
    distance, tilt, action_rate, crash, then dt_env, then those of alive and near) and their sum
    ``reward``, ``tilt`` = ``excess`` dt (rad s over the bound), the previous action
    (``prev`` = ``A`` but where resetting), the observation, and Gymnasium's ``term``
    (crashed or lost) and ``trunc`` (at the episode's last physics step) of the copies not
    resetting.  Returns (copies lost, copies whose episode ended)."""
    nlost = 0
    nend = 0
    for j in range(idx.shape[0]):
        i = idx[j] if idx[j] < n else n
        rx, ry, rz = refs[i, 0], refs[i, 1], refs[i, 2]
        de = math.sqrt((S[0, j] - rx) ** 2 + (S[1, j] - ry) ** 2 + (S[2, j] - rz) ** 2)
        ds = math.sqrt(
            (p_start[0, j] - rx) ** 2 + (p_start[1, j] - ry) ** 2 + (p_start[2, j] - rz) ** 2
        )
        d_end[j] = de
        lost[j] = maxd >= 0.0 and not crashed[j] and not resetting[j] and de > maxd
        tilt[j] = excess[j] * dt
        if resetting[j]:
            for t in range(terms.shape[0]):
                terms[t, j] = 0.0
            reward[j] = 0.0
            term[j] = False
            trunc[j] = False
        else:
            De, Ds = min(de, cap), min(ds, cap)
            change = 0.0
            for c in range(A.shape[1]):
                change += (A[j, c] - prev[j, c]) ** 2
                prev[j, c] = A[j, c]
            ended = crashed[j] or lost[j]
            terms[0, j] = w[0] * (Ds - De)
            terms[1, j] = -w[1] * De * w[5]
            terms[2, j] = -w[2] * tilt[j]
            terms[3, j] = -w[3] * change
            terms[4, j] = -w[4] if ended else 0.0
            terms[5, j] = 0.0 if ended else w[6] * w[5]
            terms[6, j] = 0.0 if ended else w[7] * math.exp(-De / near_length) * w[5]
            total = 0.0
            for t in range(terms.shape[0]):
                total += terms[t, j]
            reward[j] = total
            term[j] = ended
            trunc[j] = not ended and idx[j] >= n
            if lost[j]:
                nlost += 1
            if ended or idx[j] >= n:
                nend += 1
        for c in range(15):
            obs[j, c] = S[c, j] * inv_scale[c]
        obs[j, 15] = (rx - S[0, j]) * inv_scale[15]
        obs[j, 16] = (ry - S[1, j]) * inv_scale[16]
        obs[j, 17] = (rz - S[2, j]) * inv_scale[17]
        for c in range(A.shape[1]):
            obs[j, 18 + c] = prev[j, c] * inv_scale[18 + c]
    return nlost, nend
