"""What the plant adds to the rigid body and its rotor thrusts: gyroscopic torque, drag,
ground effect (docs/plant.md gives the physics, the signs and the sources).

All of it is one external wrench on the vehicle, computed every physics step from the state
at the start of the step and written into ``xfrc_applied`` (force at the centre of mass and
torque, world z-up frame) next to the scenario's disturbance wrench.  The per-step function
is built once, with only the terms that are switched on, and touches plain floats only.

Frames: MuJoCo's body FLU and world z-up here; ``mambo_sim.plant.frames`` has the paper's.
"""

from __future__ import annotations

import math
from collections.abc import Callable

EffectsFn = Callable[[list, list, list, object], tuple]

#: Cheeseman & Bennett (1955) ground effect diverges at z/R = 1/4.
GROUND_EFFECT_SINGULAR_Z_OVER_R = 0.25


def ground_effect_ratio(height_m: float, radius_m: float, min_z_over_R: float = 0.5) -> float:
    """T_IGE / T_OGE = 1 / (1 - (R / (4 z))^2) of one rotor at height z above the ground.

    Cheeseman, I. C. and Bennett, W. E., "The effect of the ground on a helicopter rotor in
    forward flight", ARC R&M 3021, 1955 (the hover form, constant rotor power / speed).
    Below ``min_z_over_R`` rotor radii (and under the floor) the height is clamped there:
    the formula diverges at z/R = 0.25 and overstates the effect well before that.
    """
    z = max(height_m, min_z_over_R * radius_m)
    a = radius_m / (4.0 * z)
    return 1.0 / (1.0 - a * a)


def gyroscopic_torque_frd(J: float, Omega: float, p: float, q: float) -> tuple[float, float, float]:
    """Propeller gyroscopic torque on the body, FRD body axes, N m.

    The rotors' angular momentum relative to the body is h = -J Omega z_B (FRD), with
    Omega = w2 + w4 - w1 - w3: eq (3)'s reaction torques say rotors 1, 3 spin about +z_B
    (down) and rotors 2, 4 about -z_B.  Euler's equation of body plus rotors gives the extra
    torque -w x h = (J Omega q, -J Omega p, 0).  In the paper's eqs (5)-(6) (small angles,
    Euler rates = body rates) that is +J theta_dot Omega / I_x and -J phi_dot Omega / I_y:
    the printed eq (6) agrees, the printed eq (5) has the opposite sign (docs/plant.md).
    """
    return J * Omega * q, -J * Omega * p, 0.0


def rotor_drag_force_body(
    k: tuple[float, float, float], speed_sum_radps: float, v_body: tuple[float, float, float]
) -> tuple[float, float, float]:
    """Rotor (induced / blade-flapping) drag F = -k (sum of rotor speeds) v, per body axis."""
    return tuple(-ki * speed_sum_radps * vi for ki, vi in zip(k, v_body, strict=True))  # type: ignore[return-value]


def plant_effects(plant, cfg) -> EffectsFn | None:
    """The per-step wrench function of a scenario's plant config, or None when all are off.

    ``effects(qpos, qvel, thrusts, d)`` returns (fx, fy, fz, tx, ty, tz) in the world frame,
    about the centre of mass.  ``thrusts`` are the commanded rotor thrusts (the mixer's
    output); with motor lag the rotors' state ``d.act`` is used instead.
    """
    gyro = bool(cfg.gyroscopic)
    Dx, Dy, Dz = (float(v) for v in cfg.body_drag_Ns_per_m)
    kx, ky, kz = (float(v) for v in cfg.rotor_drag_kg_per_rad)
    body_drag = Dx != 0.0 or Dy != 0.0 or Dz != 0.0
    rotor_drag = kx != 0.0 or ky != 0.0 or kz != 0.0
    ground = bool(cfg.ground_effect)
    if not (gyro or body_drag or rotor_drag or ground):
        return None
    lagged = plant.model.na > 0
    nominal = plant.nominal_constants or plant.constants
    inv_hF = 1.0 / nominal.h_F  # commanded thrust -> rotor speed^2 (the ESC's map)
    J = plant.constants.propeller_inertia
    gain = plant.thrust_gain
    R = plant.rotor_radius_m
    zmin = float(cfg.ground_effect_min_z_over_R) * R
    floor = plant.floor_height_m
    com = tuple(float(v) for v in plant.model.body_ipos[plant.body])
    rotors = plant.rotor_pos_body  # FLU, from the centre of mass
    # rotor positions from the body origin (qpos[0:3]) for their heights
    rotors_origin = tuple((x + com[0], y + com[1], z + com[2]) for x, y, z in rotors)
    need_speeds = gyro or rotor_drag
    need_v = body_drag or rotor_drag
    sqrt = math.sqrt

    def effects(qpos, qvel, thrusts, d):
        f = d.act.tolist() if lagged else thrusts
        w, a, b, c = qpos[3], qpos[4], qpos[5], qpos[6]
        # R: body FLU -> world z-up, from the unit quaternion (w, a, b, c)
        r00, r01, r02 = 1.0 - 2.0 * (b * b + c * c), 2.0 * (a * b - w * c), 2.0 * (a * c + w * b)
        r10, r11, r12 = 2.0 * (a * b + w * c), 1.0 - 2.0 * (a * a + c * c), 2.0 * (b * c - w * a)
        r20, r21, r22 = 2.0 * (a * c - w * b), 2.0 * (b * c + w * a), 1.0 - 2.0 * (a * a + b * b)
        fbx = fby = fbz = tbx = tby = 0.0
        if need_speeds:
            s1 = sqrt(f[0] * inv_hF) if f[0] > 0.0 else 0.0
            s2 = sqrt(f[1] * inv_hF) if f[1] > 0.0 else 0.0
            s3 = sqrt(f[2] * inv_hF) if f[2] > 0.0 else 0.0
            s4 = sqrt(f[3] * inv_hF) if f[3] > 0.0 else 0.0
            if gyro:
                # -w x h with h = J Omega z (FLU): (-J Omega w_y, J Omega w_x, 0)
                jo = J * (s2 + s4 - s1 - s3)
                tbx = -jo * qvel[4]
                tby = jo * qvel[3]
        if need_v:
            vx, vy, vz = qvel[0], qvel[1], qvel[2]  # world
            ux = r00 * vx + r10 * vy + r20 * vz  # body = R^T world
            uy = r01 * vx + r11 * vy + r21 * vz
            uz = r02 * vx + r12 * vy + r22 * vz
            cx, cy, cz = Dx, Dy, Dz
            if rotor_drag:
                ssum = s1 + s2 + s3 + s4
                cx, cy, cz = cx + kx * ssum, cy + ky * ssum, cz + kz * ssum
            fbx, fby, fbz = -cx * ux, -cy * uy, -cz * uz
        tbz = 0.0
        if ground:
            z0 = qpos[2] - floor
            for k in range(4):
                ox, oy, oz = rotors_origin[k]
                h = z0 + r20 * ox + r21 * oy + r22 * oz
                if h < zmin:
                    h = zmin
                q = R / (4.0 * h)
                extra = (1.0 / (1.0 - q * q) - 1.0) * gain * f[k]  # along body +z
                px, py, _ = rotors[k]
                fbz += extra
                tbx += py * extra  # r x (0, 0, extra)
                tby -= px * extra
        return (
            r00 * fbx + r01 * fby + r02 * fbz,
            r10 * fbx + r11 * fby + r12 * fbz,
            r20 * fbx + r21 * fby + r22 * fbz,
            r00 * tbx + r01 * tby + r02 * tbz,
            r10 * tbx + r11 * tby + r12 * tbz,
            r20 * tbx + r21 * tby + r22 * tbz,
        )

    return effects
