"""Eqs (1)-(4): rotor thrusts <-> (F, tau_phi, tau_theta, tau_psi), derived from the model.

The allocation matrix is built from each actuator's site (position and orientation in the
body frame) and gear, so a model with another rotor layout (an X frame) gets its own
correct mixer; for models/mambo.xml it equals eqs (1)-(4) exactly.  The per-step inverse is
``controllers.mixer.mix_thrusts`` (the one mixer of every loop) on this matrix.  The wrench
is in the paper's FRD body frame about the centre of mass; F is the thrust along -z_B (up).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from controllers.mixer import matrix_rows, mix_thrusts
from mambo_sim.errors import ModelError
from mambo_sim.plant.model import actuator_ids, body_id, rotor_constants


@dataclass(frozen=True)
class Allocation:
    """The outcome of one inverse mix, with the saturation report."""

    requested_N: tuple[float, ...]  # thrust each rotor would need, N
    thrust_N: tuple[float, ...]  # thrust after clipping to the rotor speed range, N
    rotor_speed_radps: tuple[float, ...]  # w_k = sqrt(f_k / h_F) of the clipped thrusts
    saturated: tuple[int, ...]  # 1-based rotor numbers that were clipped
    excess_N: tuple[float, ...]  # requested - clipped, per saturated rotor (signed), N
    excess_radps: tuple[float, ...]  # the same as rotor speed: sqrt(|req|/h_F) - w_k, signed

    @property
    def is_saturated(self) -> bool:
        return bool(self.saturated)


class Mixer:
    """Forward and inverse of eqs (1)-(4) for one compiled model."""

    def __init__(self, model: mujoco.MjModel) -> None:
        self.constants = rotor_constants(model)
        self.actuators = actuator_ids(model)
        self.matrix = allocation_matrix(model, self.actuators)  # wrench = matrix @ thrusts
        try:
            inverse = np.linalg.inv(self.matrix)
        except np.linalg.LinAlgError as exc:
            raise ModelError("rotor layout cannot produce every wrench (singular mixer)") from exc
        self.inverse_matrix = inverse
        lo = model.actuator_ctrlrange[list(self.actuators), 0]
        hi = model.actuator_ctrlrange[list(self.actuators), 1]
        self.thrust_min_N = tuple(float(v) for v in lo)
        self.thrust_max_N = tuple(float(v) for v in hi)
        #: ``inverse_matrix`` as four rows of four floats: ``controllers.mixer.mix_thrusts``'s
        self.rows = matrix_rows(inverse)

    def forward(self, thrusts_N: Sequence[float]) -> tuple[float, float, float, float]:
        """(F, tau_phi, tau_theta, tau_psi) produced by four rotor thrusts."""
        w = self.matrix @ np.asarray(thrusts_N, dtype=float)
        return float(w[0]), float(w[1]), float(w[2]), float(w[3])

    def mix(self, F: float, tau_phi: float, tau_theta: float, tau_psi: float, out: list) -> int:
        """Per-step inverse: clipped thrusts into ``out`` (len 4); returns a saturation bitmask.

        Bit k-1 is set when rotor k was clipped.  The one mixer,
        ``controllers.mixer.mix_thrusts``, on this model's matrix and limits; a non-finite
        wrench raises ``FloatingPointError`` (never passed on to the rotors).
        """
        f0, f1, f2, f3, mask = mix_thrusts(
            self.rows, self.thrust_min_N, self.thrust_max_N, F, tau_phi, tau_theta, tau_psi
        )
        if not (f0 == f0 and f1 == f1 and f2 == f2 and f3 == f3):
            raise FloatingPointError("mixer received a non-finite wrench")  # NaN: never pass on
        out[0], out[1], out[2], out[3] = f0, f1, f2, f3
        return mask

    def inverse(self, F: float, tau_phi: float, tau_theta: float, tau_psi: float) -> Allocation:
        """Thrusts for a wrench, clipped to the rotor range, with a report of what was clipped."""
        req = self.inverse_matrix @ np.array([F, tau_phi, tau_theta, tau_psi], dtype=float)
        clipped = np.clip(req, self.thrust_min_N, self.thrust_max_N)
        h_F = self.constants.h_F
        sat = [k for k in range(4) if clipped[k] != req[k]]
        speeds = np.sqrt(clipped / h_F)
        return Allocation(
            requested_N=tuple(float(v) for v in req),
            thrust_N=tuple(float(v) for v in clipped),
            rotor_speed_radps=tuple(float(v) for v in speeds),
            saturated=tuple(k + 1 for k in sat),
            excess_N=tuple(float(req[k] - clipped[k]) for k in sat),
            excess_radps=tuple(
                float(math.copysign(math.sqrt(abs(req[k]) / h_F), req[k]) - speeds[k]) for k in sat
            ),
        )

    def rotor_speeds(self, thrusts_N: Sequence[float]) -> tuple[float, ...]:
        """w_k = sqrt(f_k / h_F), rad/s."""
        h_F = self.constants.h_F
        return tuple(math.sqrt(max(f, 0.0) / h_F) for f in thrusts_N)


def allocation_matrix(model: mujoco.MjModel, actuators: Sequence[int]) -> np.ndarray:
    """4x4 map from rotor thrusts (actuator controls, N) to the paper's FRD body wrench.

    Each actuator must be a site transmission on the vehicle body with a fixed gain and no
    bias, whose force is along the body z axis (a rotor).
    """
    bid = body_id(model)
    com = model.body_ipos[bid]
    matrix = np.zeros((4, len(actuators)))
    for col, aid in enumerate(actuators):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, aid)
        if model.actuator_trntype[aid] != mujoco.mjtTrn.mjTRN_SITE:
            raise ModelError(f"actuator {name!r}: expected a site transmission")
        sid = int(model.actuator_trnid[aid, 0])
        if model.site_bodyid[sid] != bid:
            raise ModelError(f"actuator {name!r}: its site is not on body 'mambo'")
        if model.actuator_biastype[aid] != mujoco.mjtBias.mjBIAS_NONE:
            raise ModelError(f"actuator {name!r}: expected biastype='none'")
        gain = float(model.actuator_gainprm[aid, 0])
        rot9 = np.zeros(9)
        mujoco.mju_quat2Mat(rot9, model.site_quat[sid])
        rot = rot9.reshape(3, 3)
        gear = model.actuator_gear[aid]
        force = gain * (rot @ gear[:3])
        torque = np.cross(model.site_pos[sid] - com, force) + gain * (rot @ gear[3:])
        if abs(force[0]) > 1e-12 * abs(force[2]) or abs(force[1]) > 1e-12 * abs(force[2]):
            raise ModelError(f"actuator {name!r}: thrust is not along the body z axis")
        # FLU body -> FRD body: (x, y, z) -> (x, -y, -z); F is thrust along -z_B (FRD) = +z FLU.
        matrix[:, col] = (force[2], torque[0], -torque[1], -torque[2])
    return matrix
