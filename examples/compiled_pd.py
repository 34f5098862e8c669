"""A plug-in controller that flies on the compiled loop: a PD cascade written as one
numba-compilable step function (``controllers.compiled``, docs/api.md "A controller on the
compiled loop").

    PYTHONPATH=examples mambo-sim run three_waypoint --controller compiled_pd:CompiledPD

Paper frame throughout (NED world, FRD body, Z-Y-X Euler angles).  Outer to inner:

1. position PD in NED: a_des = k_p (xi_r - xi) + k_d (v_r - v) + a_r, with an integral of
   the altitude error (the nominal g = 10 against the plant's 9.81);
2. tilt references in the yaw frame, small-angle (a = -g theta forward, g phi right),
   each clipped to the scenario's roll and pitch bounds;
   thrust F = m (g - a_z) / (cos phi cos theta), within the rotors' total;
3. attitude PD on the body rates: tau = I (k_att (eta_r - eta) - k_att_d w) per axis, the
   yaw error wrapped to [-pi, pi).

``pd_step`` is plain Python that numba compiles: the compiled loop calls it in place of
``update``, and ``update`` calls the same function, so the Python loop flies the same
controller (tests/test_compiled_plugin.py checks both give the same trace).
"""

from __future__ import annotations

import math
from typing import ClassVar, NamedTuple

from mambo_sim import Command, CompiledControl, ControllerContext, Reference, State

_TWO_PI = 2.0 * math.pi


class PDParams(NamedTuple):
    """``pd_step``'s constants (built once by ``CompiledPD``), read by name in the step."""

    dt: float  # s, the control period
    m: float  # kg, nominal mass
    g: float  # m/s^2, gravity along NED +z
    I_x: float  # kg m^2, nominal inertia about x_B (FRD)
    I_y: float  # kg m^2, about y_B
    I_z: float  # kg m^2, about z_B
    k_p: float  # 1/s^2, horizontal position gain (NED x, y)
    k_d: float  # 1/s, horizontal velocity gain
    k_p_z: float  # 1/s^2, altitude position gain (NED z)
    k_d_z: float  # 1/s, altitude velocity gain
    k_i_z: float  # 1/s^3, altitude integral gain
    k_att: float  # 1/s^2, roll and pitch angle gain
    k_att_d: float  # 1/s, roll and pitch body-rate gain
    k_yaw: float  # 1/s^2, yaw angle gain
    k_yaw_d: float  # 1/s, yaw body-rate gain
    phi_max: float  # rad, the roll reference bound
    theta_max: float  # rad, the pitch reference bound
    F_max: float  # N, the rotors' total thrust


def pd_step(P, C, state, ref):
    """One control step: ``(PDParams, (integral,), state, reference) -> ((integral,), command)``,
    command ``(F, tau_phi, tau_theta, tau_psi, phi_r, theta_r, psi_r, ax, ay, az)``.  The
    state and reference are unpacked in ``State``'s and ``Reference``'s field order."""
    x, y, z, vx, vy, vz, phi, theta, psi, _phi_dot, _theta_dot, _psi_dot, p, q, r = state
    x_r, y_r, z_r, vx_r, vy_r, vz_r, ax_r, ay_r, az_r, psi_r, _psi_r_dot, _psi_r_ddot = ref
    ez = z_r - z
    iz = C[0] + P.dt * ez
    ax = P.k_p * (x_r - x) + P.k_d * (vx_r - vx) + ax_r
    ay = P.k_p * (y_r - y) + P.k_d * (vy_r - vy) + ay_r
    az = P.k_p_z * ez + P.k_d_z * (vz_r - vz) + P.k_i_z * iz + az_r
    c, sn = math.cos(psi), math.sin(psi)
    theta_r = -(ax * c + ay * sn) / P.g
    phi_r = (-ax * sn + ay * c) / P.g
    theta_r = max(-P.theta_max, min(P.theta_max, theta_r))
    phi_r = max(-P.phi_max, min(P.phi_max, phi_r))
    F = P.m * (P.g - az) / (math.cos(phi) * math.cos(theta))
    F = max(0.0, min(P.F_max, F))
    e_psi = psi_r - psi
    e_psi -= _TWO_PI * math.floor((e_psi + math.pi) / _TWO_PI)
    tau_phi = P.I_x * (P.k_att * (phi_r - phi) - P.k_att_d * p)
    tau_theta = P.I_y * (P.k_att * (theta_r - theta) - P.k_att_d * q)
    tau_psi = P.I_z * (P.k_yaw * e_psi - P.k_yaw_d * r)
    return (iz,), (F, tau_phi, tau_theta, tau_psi, phi_r, theta_r, psi_r, ax, ay, az)


class CompiledPD:
    """Position PD (with an altitude integral), tilt clip, attitude PD: ``pd_step``."""

    name = "compiled_pd"
    #: Recorded as /controller/<name>: the acceleration asked for (NED).
    signals: ClassVar[dict[str, str]] = {"ax_des": "m/s^2", "ay_des": "m/s^2", "az_des": "m/s^2"}

    def __init__(
        self,
        *,
        context: ControllerContext,
        k_p: float = 2.0,
        k_d: float = 2.5,
        k_p_z: float = 4.0,
        k_d_z: float = 4.0,
        k_i_z: float = 2.0,
        k_att: float = 100.0,
        k_att_d: float = 20.0,
        k_yaw: float = 16.0,
        k_yaw_d: float = 8.0,
    ) -> None:
        n, b = context.nominal, context.bounds
        self.params = PDParams(
            context.dt_s,
            n.m_kg,
            n.g_mps2,
            n.I_x_kgm2,
            n.I_y_kgm2,
            n.I_z_kgm2,
            k_p,
            k_d,
            k_p_z,
            k_d_z,
            k_i_z,
            k_att,
            k_att_d,
            k_yaw,
            k_yaw_d,
            b.phi_max_rad,
            b.theta_max_rad,
            4.0 * context.thrust_max_N,
        )
        self._C = (0.0,)

    def reset(self, t: float, state: State, reference: Reference) -> None:
        self._C = (0.0,)

    def update(self, t: float, state: State, reference: Reference) -> Command:
        self._C, c = pd_step(self.params, self._C, tuple(state), tuple(reference))
        return Command(c[0], c[1], c[2], c[3], c[4], c[5], c[6], signals=c[7:])

    def compiled_control(self) -> CompiledControl:
        """The compiled loop's stages: ``pd_step`` on these constants, from this state."""
        return CompiledControl(pd_step, self.params, self._C)
