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
from typing import NamedTuple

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


class EffectsParams(NamedTuple):
    """``E``: the plant effects' constants of ``effects_wrench``, built once by
    ``effects_params`` (floats; flags 1.0 / 0.0, so that a zero ``E`` means all off)."""

    gyroscopic: float  # flag: the rotors' gyroscopic torque
    body_drag: float  # flag: linear body drag
    rotor_drag: float  # flag: rotor (induced) drag
    ground_effect: float  # flag
    lagged: float  # flag: the thrusts are the rotors' lagged state d.act (motor lag)
    inv_h_F: float  # (rad/s)^2 / N, the ESC's map 1 / h_F (nominal): thrust -> speed^2, eq (1)
    J: float  # kg m^2, propeller inertia about its axis
    thrust_gain: float  # -, the plant's thrust gain (ground effect scales the actual thrust)
    R: float  # m, rotor radius
    z_min: float  # m, the ground effect's height clamp (ground_effect_min_z_over_R R)
    floor: float  # m, the floor's height (MuJoCo world z, up)
    D_x: float  # N s/m, body drag along x_B (FLU)
    D_y: float  # N s/m, along y_B
    D_z: float  # N s/m, along z_B
    k_x: float  # kg/rad, rotor drag per rad/s of the rotor speed sum along x_B (FLU)
    k_y: float  # kg/rad, along y_B
    k_z: float  # kg/rad, along z_B
    rotor1_px: float  # m, rotor 1's x from the centre of mass (FLU body)
    rotor1_py: float  # m, rotor 1's y from the centre of mass (FLU body)
    rotor2_px: float  # m, rotor 2's x from the centre of mass (FLU body)
    rotor2_py: float  # m, rotor 2's y from the centre of mass (FLU body)
    rotor3_px: float  # m, rotor 3's x from the centre of mass (FLU body)
    rotor3_py: float  # m, rotor 3's y from the centre of mass (FLU body)
    rotor4_px: float  # m, rotor 4's x from the centre of mass (FLU body)
    rotor4_py: float  # m, rotor 4's y from the centre of mass (FLU body)
    rotor1_ox: float  # m, rotor 1's x from the body origin (FLU body)
    rotor1_oy: float  # m, rotor 1's y from the body origin (FLU body)
    rotor1_oz: float  # m, rotor 1's z from the body origin (FLU body)
    rotor2_ox: float  # m, rotor 2's x from the body origin (FLU body)
    rotor2_oy: float  # m, rotor 2's y from the body origin (FLU body)
    rotor2_oz: float  # m, rotor 2's z from the body origin (FLU body)
    rotor3_ox: float  # m, rotor 3's x from the body origin (FLU body)
    rotor3_oy: float  # m, rotor 3's y from the body origin (FLU body)
    rotor3_oz: float  # m, rotor 3's z from the body origin (FLU body)
    rotor4_ox: float  # m, rotor 4's x from the body origin (FLU body)
    rotor4_oy: float  # m, rotor 4's y from the body origin (FLU body)
    rotor4_oz: float  # m, rotor 4's z from the body origin (FLU body)


#: ``E``'s fields, in order.
EFFECTS_FIELDS = EffectsParams._fields
N_EFFECTS = len(EFFECTS_FIELDS)


def effects_params(plant, cfg) -> EffectsParams | None:
    """``E`` (``EffectsParams``) of a scenario's plant config, or None when all are off."""
    gyro = bool(cfg.gyroscopic)
    Dx, Dy, Dz = (float(v) for v in cfg.body_drag_Ns_per_m)
    kx, ky, kz = (float(v) for v in cfg.rotor_drag_kg_per_rad)
    body_drag = Dx != 0.0 or Dy != 0.0 or Dz != 0.0
    rotor_drag = kx != 0.0 or ky != 0.0 or kz != 0.0
    ground = bool(cfg.ground_effect)
    if not (gyro or body_drag or rotor_drag or ground):
        return None
    nominal = plant.nominal_constants or plant.constants
    R = float(plant.rotor_radius_m)
    com = tuple(float(v) for v in plant.model.body_ipos[plant.body])
    rotors = plant.rotor_pos_body  # FLU, from the centre of mass
    flags = (gyro, body_drag, rotor_drag, ground, plant.model.na > 0)
    # in EffectsParams' field order
    return EffectsParams._make(
        (
            *(1.0 if f else 0.0 for f in flags),
            1.0 / nominal.h_F,  # commanded thrust -> rotor speed^2 (the ESC's map)
            float(plant.constants.propeller_inertia),
            float(plant.thrust_gain),
            R,
            float(cfg.ground_effect_min_z_over_R) * R,
            float(plant.floor_height_m),
            Dx,
            Dy,
            Dz,
            kx,
            ky,
            kz,
            *(float(v) for x, y, _ in rotors for v in (x, y)),
            # from the body origin (qpos[0:3]), for the rotors' heights
            *(float(v) for x, y, z in rotors for v in (x + com[0], y + com[1], z + com[2])),
        )
    )


def rotor_speed(f: float, inv_hF: float) -> float:
    """Rotor speed (rad/s) of a thrust f (N): w = sqrt(f / h_F), eq (1); 0 for f <= 0."""
    return math.sqrt(f * inv_hF) if f > 0.0 else 0.0


def ground_extra(
    z0: float,
    r20: float,
    r21: float,
    r22: float,
    ox: float,
    oy: float,
    oz: float,
    zmin: float,
    R: float,
    gain: float,
    f: float,
) -> float:
    """The thrust (N, along body +z) that ground effect adds to a rotor at (ox, oy, oz) from
    the body origin (FLU) making f: (T_IGE / T_OGE - 1) gain f, ``ground_effect_ratio`` with
    the rotor's height above the floor (z0: the origin's; r2*: the body axes' world z)."""
    h = z0 + r20 * ox + r21 * oy + r22 * oz
    if h < zmin:  # ground_effect_ratio's clamp
        h = zmin
    q = R / (4.0 * h)
    return (1.0 / (1.0 - q * q) - 1.0) * gain * f


def effects_wrench(
    E: EffectsParams, qpos, qvel, f0: float, f1: float, f2: float, f3: float
) -> tuple:
    """The effects' wrench (fx, fy, fz, tx, ty, tz): world frame, about the centre of mass.

    ``E`` is ``effects_params``; ``qpos``, ``qvel`` MuJoCo's at the start of the step (any
    indexable: lists, arrays); f0..f3 the rotor thrusts (N): the mixer's commanded ones, or
    with motor lag the rotors' state ``d.act``.  The one source of the effects: the Python
    loops call it through ``plant_effects``, ``mambo_sim.fast`` compiles it (no fastmath:
    every operation the IEEE one, in the order written, so the same bits).
    """
    w, a, b, c = qpos[3], qpos[4], qpos[5], qpos[6]
    # R: body FLU -> world z-up, from the unit quaternion (w, a, b, c)
    r00, r01, r02 = 1.0 - 2.0 * (b * b + c * c), 2.0 * (a * b - w * c), 2.0 * (a * c + w * b)
    r10, r11, r12 = 2.0 * (a * b + w * c), 1.0 - 2.0 * (a * a + c * c), 2.0 * (b * c - w * a)
    r20, r21, r22 = 2.0 * (a * c - w * b), 2.0 * (b * c + w * a), 1.0 - 2.0 * (a * a + b * b)
    fbx = fby = fbz = tbx = tby = 0.0
    s1 = s2 = s3 = s4 = 0.0
    if E.gyroscopic != 0.0 or E.rotor_drag != 0.0:
        s1, s2, s3, s4 = (
            rotor_speed(f0, E.inv_h_F),
            rotor_speed(f1, E.inv_h_F),
            rotor_speed(f2, E.inv_h_F),
            rotor_speed(f3, E.inv_h_F),
        )
        if E.gyroscopic != 0.0:
            # gyroscopic_torque_frd in FLU: -w x h, h = J Omega z, Omega = w2 + w4 - w1 - w3
            jo = E.J * (s2 + s4 - s1 - s3)
            tbx = -jo * qvel[4]
            tby = jo * qvel[3]
    if E.body_drag != 0.0 or E.rotor_drag != 0.0:
        vx, vy, vz = qvel[0], qvel[1], qvel[2]  # world
        ux = r00 * vx + r10 * vy + r20 * vz  # body = R^T world
        uy = r01 * vx + r11 * vy + r21 * vz
        uz = r02 * vx + r12 * vy + r22 * vz
        cx, cy, cz = E.D_x, E.D_y, E.D_z
        if E.rotor_drag != 0.0:  # rotor_drag_force_body: k times the sum of rotor speeds
            ssum = s1 + s2 + s3 + s4
            cx, cy, cz = cx + E.k_x * ssum, cy + E.k_y * ssum, cz + E.k_z * ssum
        fbx, fby, fbz = -cx * ux, -cy * uy, -cz * uz
    tbz = 0.0
    if E.ground_effect != 0.0:
        # each rotor's extra thrust along body +z at (px, py) from the centre of mass: the
        # torque r x (0, 0, extra)
        z0 = qpos[2] - E.floor
        e = ground_extra(
            z0,
            r20,
            r21,
            r22,
            E.rotor1_ox,
            E.rotor1_oy,
            E.rotor1_oz,
            E.z_min,
            E.R,
            E.thrust_gain,
            f0,
        )
        fbz, tbx, tby = fbz + e, tbx + E.rotor1_py * e, tby - E.rotor1_px * e
        e = ground_extra(
            z0,
            r20,
            r21,
            r22,
            E.rotor2_ox,
            E.rotor2_oy,
            E.rotor2_oz,
            E.z_min,
            E.R,
            E.thrust_gain,
            f1,
        )
        fbz, tbx, tby = fbz + e, tbx + E.rotor2_py * e, tby - E.rotor2_px * e
        e = ground_extra(
            z0,
            r20,
            r21,
            r22,
            E.rotor3_ox,
            E.rotor3_oy,
            E.rotor3_oz,
            E.z_min,
            E.R,
            E.thrust_gain,
            f2,
        )
        fbz, tbx, tby = fbz + e, tbx + E.rotor3_py * e, tby - E.rotor3_px * e
        e = ground_extra(
            z0,
            r20,
            r21,
            r22,
            E.rotor4_ox,
            E.rotor4_oy,
            E.rotor4_oz,
            E.z_min,
            E.R,
            E.thrust_gain,
            f3,
        )
        fbz, tbx, tby = fbz + e, tbx + E.rotor4_py * e, tby - E.rotor4_px * e
    return (
        r00 * fbx + r01 * fby + r02 * fbz,
        r10 * fbx + r11 * fby + r12 * fbz,
        r20 * fbx + r21 * fby + r22 * fbz,
        r00 * tbx + r01 * tby + r02 * tbz,
        r10 * tbx + r11 * tby + r12 * tbz,
        r20 * tbx + r21 * tby + r22 * tbz,
    )


def plant_effects(plant, cfg) -> EffectsFn | None:
    """The per-step wrench function of a scenario's plant config, or None when all are off.

    ``effects(qpos, qvel, thrusts, d)`` returns ``effects_wrench``'s (fx, fy, fz, tx, ty, tz)
    in the world frame, about the centre of mass.  ``thrusts`` are the commanded rotor
    thrusts (the mixer's output); with motor lag the rotors' state ``d.act`` is used instead.
    """
    E = effects_params(plant, cfg)
    if E is None:
        return None
    lagged = E.lagged != 0.0

    def effects(qpos, qvel, thrusts, d):
        f = d.act.tolist() if lagged else thrusts
        return effects_wrench(E, qpos, qvel, f[0], f[1], f[2], f[3])

    return effects
