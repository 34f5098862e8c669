"""A cascaded PID with a tilt limit: the controller style of the Mambo's own flight software
and the Crazyflie, written only against mambo_sim's public API (``import mambo_sim``).

It is the fourth baseline (built-in name ``pid``) and the example of a plug-in: a class
built as ``CascadedPID(context=ControllerContext, **params)``, with ``update(t, state,
reference) -> Command``, ``reset`` and declared ``signals``.  Paper frame throughout (NED
world, FRD body, Z-Y-X Euler angles), as every controller sees it.

Loops, outer to inner, each a few times slower than the next:

1. position P: v_des = k_pos (xi_r - xi) + v_r, horizontal speed limited to ``v_max_mps``;
2. velocity PI: a_des = k_vel (v_des - v) + k_vel_i int(v_des - v) + a_r; the integral
   (clamped to ``i_max_mps2``, frozen while the tilt is clipped) absorbs what the nominal
   model gets wrong (g = 10 against the plant's 9.81, payload, wind);
3. thrust vector -> references (NED: a = g e3 - (F/m) R e3): in the yaw frame,
   theta_r = atan(-a_fwd / (g - a_z)), phi_r = atan(a_right cos(theta_r) / (g - a_z)),
   each clipped to +-``tilt_max_deg`` (default: the scenario's bound, as the flight
   software clips its angle setpoints); F = m (g - a_z) / (cos phi cos theta) with the
   measured angles, within the rotors' total thrust;
4. attitude P -> Euler-rate set points: eta_dot_des = k_att (eta_r - eta) (yaw wrapped);
5. rate PD: tau = I (k_rate (eta_dot_des - eta_dot) - k_rate_d d(eta_dot)/dt) per axis.
"""

from __future__ import annotations

import math
from typing import ClassVar

from mambo_sim import Command, ControllerContext, Reference, State

_TWO_PI = 2.0 * math.pi


class CascadedPID:
    """Position P, velocity PI, tilt clip, attitude P, rate PD (see the module docstring)."""

    #: Recorded as /controller/<name>: the velocity set point, the acceleration asked for
    #: (NED) and whether a tilt reference was clipped at this step.
    signals: ClassVar[dict[str, str]] = {
        "vx_des": "m/s",
        "vy_des": "m/s",
        "vz_des": "m/s",
        "ax_des": "m/s^2",
        "ay_des": "m/s^2",
        "az_des": "m/s^2",
        "tilt_clipped": "0/1",
    }

    def __init__(
        self,
        *,
        context: ControllerContext,
        k_pos: float = 1.2,
        k_vel: float = 3.0,
        k_vel_i: float = 1.0,
        k_pos_z: float = 2.0,
        k_vel_z: float = 6.0,
        k_vel_z_i: float = 4.0,
        i_max_mps2: float = 2.0,
        v_max_mps: float = 1.0,
        k_att: float = 12.0,
        k_att_yaw: float = 4.0,
        k_rate: float = 60.0,
        k_rate_d: float = 0.0,
        tilt_max_deg: float | None = None,
        name: str = "pid",
    ) -> None:
        gains = {
            "k_pos": k_pos,
            "k_vel": k_vel,
            "k_vel_i": k_vel_i,
            "k_pos_z": k_pos_z,
            "k_vel_z": k_vel_z,
            "k_vel_z_i": k_vel_z_i,
            "i_max_mps2": i_max_mps2,
            "v_max_mps": v_max_mps,
            "k_att": k_att,
            "k_att_yaw": k_att_yaw,
            "k_rate": k_rate,
            "k_rate_d": k_rate_d,
        }
        for key, v in gains.items():
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{key}: expected a finite number >= 0, got {v!r}")
        if tilt_max_deg is None:
            tilt = min(context.bounds.phi_max_rad, context.bounds.theta_max_rad)
        elif not (isinstance(tilt_max_deg, (int, float)) and 0.0 < tilt_max_deg < 90.0):
            raise ValueError(f"tilt_max_deg: expected a number in (0, 90), got {tilt_max_deg!r}")
        else:
            tilt = math.radians(tilt_max_deg)
        self.name = name
        self.context = context
        self._dt = context.dt_s
        nom = context.nominal
        self._m, self._g = nom.m_kg, nom.g_mps2
        self._I = (nom.I_x_kgm2, nom.I_y_kgm2, nom.I_z_kgm2)
        self._F_max = 4.0 * context.thrust_max_N
        self._F_min = 4.0 * context.thrust_min_N
        self._tilt = tilt
        self._k = (
            float(k_pos),
            float(k_vel),
            float(k_vel_i),
            float(k_pos_z),
            float(k_vel_z),
            float(k_vel_z_i),
            float(i_max_mps2),
            float(v_max_mps),
            float(k_att),
            float(k_att_yaw),
            float(k_rate),
            float(k_rate_d),
        )
        self._ix = self._iy = self._iz = 0.0
        self._prev_rates: tuple[float, float, float] | None = None

    def reset(self, t: float, state: State, reference: Reference) -> None:
        """Integrals to zero; the rate derivative starts from this state."""
        self._ix = self._iy = self._iz = 0.0
        self._prev_rates = (state.phi_dot, state.theta_dot, state.psi_dot)

    def update(self, t: float, state: State, reference: Reference) -> Command:
        (
            k_pos,
            k_vel,
            k_vel_i,
            k_pos_z,
            k_vel_z,
            k_vel_z_i,
            i_max,
            v_max,
            k_att,
            k_att_yaw,
            k_rate,
            k_rate_d,
        ) = self._k
        s, r, dt, g, m = state, reference, self._dt, self._g, self._m

        # 1. Position P -> velocity set point (horizontal speed limited).
        vx_des = k_pos * (r.x - s.x) + r.vx
        vy_des = k_pos * (r.y - s.y) + r.vy
        vz_des = k_pos_z * (r.z - s.z) + r.vz
        speed = math.hypot(vx_des, vy_des)
        if speed > v_max:
            vx_des *= v_max / speed
            vy_des *= v_max / speed

        # 2. Velocity PI -> acceleration asked for (NED).
        ex, ey, ez = vx_des - s.vx, vy_des - s.vy, vz_des - s.vz
        self._iz = min(i_max, max(-i_max, self._iz + ez * dt))
        ax = k_vel * ex + k_vel_i * self._ix + r.ax
        ay = k_vel * ey + k_vel_i * self._iy + r.ay
        az = k_vel_z * ez + k_vel_z_i * self._iz + r.az

        # 3. Thrust direction -> tilt references in the yaw frame, clipped to the bound.
        c, sn = math.cos(s.psi), math.sin(s.psi)
        a_fwd, a_right = c * ax + sn * ay, -sn * ax + c * ay
        lift = max(g - az, 0.1 * g)  # never ask for a free fall: the tilt is then undefined
        theta_r = math.atan(-a_fwd / lift)
        phi_r = math.atan(a_right * math.cos(theta_r) / lift)
        tilt = self._tilt
        clipped = abs(theta_r) > tilt or abs(phi_r) > tilt
        theta_r = min(tilt, max(-tilt, theta_r))
        phi_r = min(tilt, max(-tilt, phi_r))
        if not clipped:  # conditional integration: no wind-up while the tilt is at the limit
            self._ix = min(i_max, max(-i_max, self._ix + ex * dt))
            self._iy = min(i_max, max(-i_max, self._iy + ey * dt))
        tilt_cos = max(math.cos(s.phi) * math.cos(s.theta), 0.5)
        F = min(self._F_max, max(self._F_min, m * (g - az) / tilt_cos))

        # 4.-5. Attitude P -> Euler-rate set points -> rate PD -> torques.
        psi_r = r.psi
        e_psi = math.remainder(psi_r - s.psi, _TWO_PI)
        rates = (s.phi_dot, s.theta_dot, s.psi_dot)
        prev = self._prev_rates or rates
        self._prev_rates = rates
        want = (k_att * (phi_r - s.phi), k_att * (theta_r - s.theta), k_att_yaw * e_psi + r.psi_dot)
        i_x, i_y, i_z = self._I
        tau_phi = i_x * (k_rate * (want[0] - rates[0]) - k_rate_d * (rates[0] - prev[0]) / dt)
        tau_theta = i_y * (k_rate * (want[1] - rates[1]) - k_rate_d * (rates[1] - prev[1]) / dt)
        tau_psi = i_z * (k_rate * (want[2] - rates[2]) - k_rate_d * (rates[2] - prev[2]) / dt)
        return Command(
            F,
            tau_phi,
            tau_theta,
            tau_psi,
            phi_r,
            theta_r,
            psi_r,
            (vx_des, vy_des, vz_des, ax, ay, az, 1.0 if clipped else 0.0),
        )
