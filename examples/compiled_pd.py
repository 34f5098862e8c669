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
from typing import ClassVar

from mambo_sim import Command, CompiledControl, ControllerContext, Reference, State

_TWO_PI = 2.0 * math.pi


def pd_step(P, C, s, r):
    """One control step: ``(params, (integral,), state, reference) -> ((integral,), command)``,
    command ``(F, tau_phi, tau_theta, tau_psi, phi_r, theta_r, psi_r, ax, ay, az)``."""
    (
        dt,
        m,
        g,
        Ix,
        Iy,
        Iz,
        kp,
        kd,
        kpz,
        kdz,
        kiz,
        katt,
        katt_d,
        kyaw,
        kyaw_d,
        phi_max,
        theta_max,
        F_max,
    ) = P
    ez = r[2] - s[2]
    iz = C[0] + dt * ez
    ax = kp * (r[0] - s[0]) + kd * (r[3] - s[3]) + r[6]
    ay = kp * (r[1] - s[1]) + kd * (r[4] - s[4]) + r[7]
    az = kpz * ez + kdz * (r[5] - s[5]) + kiz * iz + r[8]
    c, sn = math.cos(s[8]), math.sin(s[8])
    theta_r = -(ax * c + ay * sn) / g
    phi_r = (-ax * sn + ay * c) / g
    theta_r = max(-theta_max, min(theta_max, theta_r))
    phi_r = max(-phi_max, min(phi_max, phi_r))
    F = m * (g - az) / (math.cos(s[6]) * math.cos(s[7]))
    F = max(0.0, min(F_max, F))
    e_psi = r[9] - s[8]
    e_psi -= _TWO_PI * math.floor((e_psi + math.pi) / _TWO_PI)
    tau_phi = Ix * (katt * (phi_r - s[6]) - katt_d * s[12])
    tau_theta = Iy * (katt * (theta_r - s[7]) - katt_d * s[13])
    tau_psi = Iz * (kyaw * e_psi - kyaw_d * s[14])
    return (iz,), (F, tau_phi, tau_theta, tau_psi, phi_r, theta_r, r[9], ax, ay, az)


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
        self.params = (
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
