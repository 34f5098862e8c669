"""The one place where MuJoCo's frames meet the paper's.

MuJoCo: world z-up (x, y, z) and body forward-left-up (FLU); quaternions w, x, y, z.
Paper (eqs 5-10): world north-east-down (NED), body forward-right-down (FRD), Z-Y-X Euler
angles phi (roll), theta (pitch), psi (yaw).  A rotation by pi about x maps one to the
other: (x, y, z) -> (x, -y, -z) for positions, velocities and body rates alike; roll keeps
its sign, pitch and yaw change sign.  rerun and scipy use x, y, z, w quaternions:
``quat_wxyz_to_xyzw`` is the one function that converts.

The per-step functions take and return plain floats: on 3-vectors, numpy costs more than
the physics step (see docs/performance.md).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from controllers.base import State

_new_tuple = tuple.__new__


def quat_wxyz_to_xyzw(q: Sequence[float] | np.ndarray) -> np.ndarray:
    """MuJoCo's (w, x, y, z) order to rerun/scipy's (x, y, z, w); works on (..., 4) arrays."""
    q = np.asarray(q)
    return q[..., [1, 2, 3, 0]]


def quat_xyzw_to_wxyz(q: Sequence[float] | np.ndarray) -> np.ndarray:
    """rerun/scipy's (x, y, z, w) order to MuJoCo's (w, x, y, z); works on (..., 4) arrays."""
    q = np.asarray(q)
    return q[..., [3, 0, 1, 2]]


def vec_mujoco_to_paper(x: float, y: float, z: float) -> tuple[float, float, float]:
    """A world (z-up) or body (FLU) vector in NED or FRD; the map is its own inverse."""
    return x, -y, -z


vec_paper_to_mujoco = vec_mujoco_to_paper


def quat_mujoco_to_paper(w: float, x: float, y: float, z: float) -> tuple[float, ...]:
    """Attitude of FLU-in-z-up (wxyz) as FRD-in-NED (wxyz): conjugation by R_x(pi)."""
    return w, x, -y, -z


quat_paper_to_mujoco = quat_mujoco_to_paper


def euler_from_quat(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """Z-Y-X Euler angles (phi, theta, psi) in rad of a unit quaternion (wxyz)."""
    phi = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = 2.0 * (w * y - z * x)
    theta = math.asin(1.0 if s > 1.0 else (-1.0 if s < -1.0 else s))
    psi = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return phi, theta, psi


def quat_from_euler(phi: float, theta: float, psi: float) -> tuple[float, float, float, float]:
    """Unit quaternion (wxyz) of R = R_z(psi) R_y(theta) R_x(phi)."""
    cr, sr = math.cos(0.5 * phi), math.sin(0.5 * phi)
    cp, sp = math.cos(0.5 * theta), math.sin(0.5 * theta)
    cy, sy = math.cos(0.5 * psi), math.sin(0.5 * psi)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def euler_rates_from_body_rates(
    phi: float, theta: float, p: float, q: float, r: float
) -> tuple[float, float, float]:
    """Euler-angle rates (the paper's eta-dot) from FRD body rates: eta_dot = W(phi, theta) w."""
    sphi, cphi = math.sin(phi), math.cos(phi)
    ctheta = math.cos(theta)
    ttheta = math.sin(theta) / ctheta
    return (
        p + (sphi * q + cphi * r) * ttheta,
        cphi * q - sphi * r,
        (sphi * q + cphi * r) / ctheta,
    )


def body_rates_from_euler_rates(
    phi: float, theta: float, phi_dot: float, theta_dot: float, psi_dot: float
) -> tuple[float, float, float]:
    """FRD body rates from Euler-angle rates: the inverse of ``euler_rates_from_body_rates``."""
    sphi, cphi = math.sin(phi), math.cos(phi)
    stheta, ctheta = math.sin(theta), math.cos(theta)
    return (
        phi_dot - stheta * psi_dot,
        cphi * theta_dot + sphi * ctheta * psi_dot,
        -sphi * theta_dot + cphi * ctheta * psi_dot,
    )


def state_from_mujoco(qpos: Sequence[float], qvel: Sequence[float]) -> State:
    """The paper-frame state of a free body from MuJoCo's qpos (7) and qvel (6).

    MuJoCo's free-joint qvel holds the linear velocity in the world frame and the angular
    velocity in the body frame.
    """
    # tuple.__new__ skips the NamedTuple's Python-level __new__ (its argument handling).
    return _new_tuple(State, state_tuple_from_mujoco(qpos, qvel))


def state_tuple_from_mujoco(qpos, qvel) -> tuple:
    """``state_from_mujoco`` as a plain tuple in ``State`` field order, from any indexable
    qpos and qvel (lists, arrays): the pure function that ``mambo_sim.fast`` compiles."""
    # quat_mujoco_to_paper, euler_from_quat and euler_rates_from_body_rates inlined, operation
    # for operation (this runs every physics step; the calls cost as much as the math).
    w, x, y, z = qpos[3], qpos[4], -qpos[5], -qpos[6]
    phi = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = 2.0 * (w * y - z * x)
    theta = math.asin(1.0 if s > 1.0 else (-1.0 if s < -1.0 else s))
    psi = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    p, q, r = qvel[3], -qvel[4], -qvel[5]
    sphi, cphi = math.sin(phi), math.cos(phi)
    ctheta = math.cos(theta)
    ttheta = math.sin(theta) / ctheta
    a = sphi * q + cphi * r
    phi_dot, theta_dot, psi_dot = p + a * ttheta, cphi * q - sphi * r, a / ctheta
    return (
        qpos[0],
        -qpos[1],
        -qpos[2],
        qvel[0],
        -qvel[1],
        -qvel[2],
        phi,
        theta,
        psi,
        phi_dot,
        theta_dot,
        psi_dot,
        p,
        q,
        r,
    )


def states_from_mujoco(
    qpos: np.ndarray, qvel: np.ndarray, out: np.ndarray | None = None
) -> np.ndarray:
    """The paper-frame states (15, n) of n free bodies from qpos (n, 7) and qvel (n, 6).

    ``state_from_mujoco`` operation for operation on arrays (the vector env's recorded rows):
    the same bits only with numpy's SIMD functions off
    (``campaigns.batch_executor.exact_numpy_env``); rows are ``State`` fields in order.
    """
    q = qpos.T
    v = qvel.T
    S = np.empty((len(State._fields), q.shape[1])) if out is None else out
    w, x, y, z = q[3], q[4], -q[5], -q[6]
    phi = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = 2.0 * (w * y - z * x)
    theta = np.arcsin(np.clip(s, -1.0, 1.0))  # 1 if s > 1, -1 if s < -1, NaN stays NaN
    psi = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    p, qq, r = v[3], -v[4], -v[5]
    sphi, cphi = np.sin(phi), np.cos(phi)
    ctheta = np.cos(theta)
    ttheta = np.sin(theta) / ctheta
    a = sphi * qq + cphi * r
    S[0] = q[0]
    np.negative(q[1], out=S[1])
    np.negative(q[2], out=S[2])
    S[3] = v[0]
    np.negative(v[1], out=S[4])
    np.negative(v[2], out=S[5])
    S[6] = phi
    S[7] = theta
    S[8] = psi
    np.add(p, a * ttheta, out=S[9])
    np.subtract(cphi * qq, sphi * r, out=S[10])
    np.divide(a, ctheta, out=S[11])
    S[12] = p
    S[13] = qq
    S[14] = r
    return S


def mujoco_from_state(state: State) -> tuple[list[float], list[float]]:
    """MuJoCo qpos (7) and qvel (6) of a paper-frame state; inverse of ``state_from_mujoco``.

    Body rates come from the state's Euler-angle rates, which define them.
    """
    w, x, y, z = quat_paper_to_mujoco(*quat_from_euler(state.phi, state.theta, state.psi))
    p, q, r = body_rates_from_euler_rates(
        state.phi, state.theta, state.phi_dot, state.theta_dot, state.psi_dot
    )
    qpos = [state.x, -state.y, -state.z, w, x, y, z]
    qvel = [state.vx, -state.vy, -state.vz, p, -q, -r]
    return qpos, qvel


def state_at_rest(x: float, y: float, z: float, psi: float = 0.0) -> State:
    """A paper-frame state at (x, y, z) NED, level, with yaw psi and no motion."""
    return State(x, y, z, 0.0, 0.0, 0.0, 0.0, 0.0, psi, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
