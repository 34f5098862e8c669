"""Independent reference simulator of the paper's own model, eqs (5)-(10) (no MuJoCo, no mambo_sim).

Used by tests/test_controllers_*.py to check the controllers against closed forms.  The
plant is kept apart from the controller's nominal model: by default the plant has
g = 9.81 m/s^2 (as the MuJoCo plant), the controller g = 10 (the paper).

* ``PlantParams``: m, I_x, I_y, I_z, g, J (J = 0 by default; J > 0 needs the rotor speeds,
  recovered from (F, tau) by inverting eqs (1)-(4) with the Mambo's h_F, h_M, arm l).
* ``simulate(controller, ...)``: RK4 at ``dt`` with the command held over each step
  (zero-order hold), controller called every step at t_n = n dt on the exact state;
  returns a dict of numpy arrays (states, command fields, true lumped uncertainties).
* ``paper_waypoints``: the three-waypoint flight of Sec. IV-B in NED.

State vector: (x, y, z, vx, vy, vz, phi, theta, psi, phi_dot, theta_dot, psi_dot), NED
world, Z-Y-X Euler angles, Euler-angle rates (the paper's eta-dot).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from controllers.base import COMMAND_FIELDS, Command, Reference, State

Disturbance = Callable[
    [float], Sequence[float]
]  # t -> (d_eta1, d_eta2, d_eta3, d_xi1, d_xi2, d_xi3)


@dataclass(frozen=True)
class PlantParams:
    """The plant of eqs (5)-(10); SI units."""

    m: float = 0.073
    I_x: float = 5.829e-5
    I_y: float = 7.169e-5
    I_z: float = 1.0e-4
    g: float = 9.81
    J: float = 0.0  # propeller inertia; 1.0209e-7 for the Mambo (mambo-parameters.md)
    h_F: float = 4.72e-8
    h_M: float = 1.1393e-10
    arm: float = 0.0624


def rotor_Omega(
    p: PlantParams, F: float, tau_phi: float, tau_theta: float, tau_psi: float
) -> float:
    """Omega = w2 + w4 - w1 - w3 from eqs (1)-(4) inverted (w_k^2 clipped at 0)."""
    s = F / p.h_F
    d13 = tau_theta / (p.h_F * p.arm)  # w1^2 - w3^2
    d42 = tau_phi / (p.h_F * p.arm)  # w4^2 - w2^2
    y = tau_psi / p.h_M  # w2^2 + w4^2 - w1^2 - w3^2
    s24 = 0.5 * (s + y)
    s13 = 0.5 * (s - y)
    w1 = math.sqrt(max(0.0, 0.5 * (s13 + d13)))
    w3 = math.sqrt(max(0.0, 0.5 * (s13 - d13)))
    w4 = math.sqrt(max(0.0, 0.5 * (s24 + d42)))
    w2 = math.sqrt(max(0.0, 0.5 * (s24 - d42)))
    return w2 + w4 - w1 - w3


def derivative(
    p: PlantParams, s: Sequence[float], u: Sequence[float], d: Sequence[float], Omega: float
) -> tuple[float, ...]:
    """Right-hand side of eqs (5)-(10); u = (F, tau_phi, tau_theta, tau_psi); d = disturbances."""
    _, _, _, vx, vy, vz, phi, theta, psi, dphi, dtheta, dpsi = s
    F, tp, tt, ts = u
    cph, sph = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(theta), math.sin(theta)
    cps, sps = math.cos(psi), math.sin(psi)
    Fm = F / p.m
    ax = -Fm * (cps * sth * cph + sps * sph) + d[3]  # (8)
    ay = -Fm * (sps * sth * cph - cps * sph) + d[4]  # (9)
    az = -Fm * (cth * cph) + p.g + d[5]  # (10)
    ddphi = (
        tp / p.I_x + (p.I_y - p.I_z) / p.I_x * dtheta * dpsi - p.J * dtheta * Omega / p.I_x + d[0]
    )  # (5)
    ddtheta = (
        tt / p.I_y + (p.I_z - p.I_x) / p.I_y * dphi * dpsi - p.J * dphi * Omega / p.I_y + d[1]
    )  # (6)
    ddpsi = ts / p.I_z + (p.I_x - p.I_y) / p.I_z * dtheta * dphi + d[2]  # (7)
    return (vx, vy, vz, ax, ay, az, dphi, dtheta, dpsi, ddphi, ddtheta, ddpsi)


def rk4_step(
    p: PlantParams, s: Sequence[float], u: Sequence[float], d: Sequence[float], dt: float
) -> tuple[float, ...]:
    """One RK4 step with u and d held (zero-order hold)."""
    Om = rotor_Omega(p, *u) if p.J != 0.0 else 0.0
    k1 = derivative(p, s, u, d, Om)
    s2 = [a + 0.5 * dt * b for a, b in zip(s, k1, strict=True)]
    k2 = derivative(p, s2, u, d, Om)
    s3 = [a + 0.5 * dt * b for a, b in zip(s, k2, strict=True)]
    k3 = derivative(p, s3, u, d, Om)
    s4 = [a + dt * b for a, b in zip(s, k3, strict=True)]
    k4 = derivative(p, s4, u, d, Om)
    return tuple(
        a + dt / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
        for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4, strict=True)
    )


def to_state(s: Sequence[float]) -> State:
    """Controller-facing State (body rates p, q, r from the Euler rates, Z-Y-X)."""
    x, y, z, vx, vy, vz, phi, theta, psi, dphi, dtheta, dpsi = s
    sph, cph = math.sin(phi), math.cos(phi)
    sth, cth = math.sin(theta), math.cos(theta)
    p = dphi - dpsi * sth
    q = dtheta * cph + dpsi * cth * sph
    r = -dtheta * sph + dpsi * cth * cph
    return State(x, y, z, vx, vy, vz, phi, theta, psi, dphi, dtheta, dpsi, p, q, r)


def lumped_uncertainty(
    p: PlantParams, s: Sequence[float], cmd: Command, d: Sequence[float], Omega: float, g_hat: float
) -> tuple[float, ...]:
    """The true D of each channel, eqs (12)-(18), as the controller defines it.

    Attitude: eq (11) with the controller's B = 1/I is exact when nominal I = plant I, so
    D_eta = eta_ddot - tau/I (coupling + d).  Position: D_xi = xi_ddot + B u_xi - g_hat with
    u_xi1 = u_x, u_xi2 = u_y taken as what the controller computed (Command.signals.u_xi1, u_xi2, F)
    and g_hat the controller's g; this includes the nominal-vs-plant g mismatch.
    """
    k = derivative(p, s, (cmd.F, cmd.tau_phi, cmd.tau_theta, cmd.tau_psi), d, Omega)
    D_phi = k[9] - cmd.tau_phi / p.I_x
    D_theta = k[10] - cmd.tau_theta / p.I_y
    D_psi = k[11] - cmd.tau_psi / p.I_z
    Fm = cmd.F / p.m
    D_x = k[3] + Fm * cmd.signals.u_xi1  # eq (15): xi'' = -B u + D
    D_y = k[4] + Fm * cmd.signals.u_xi2
    D_z = k[5] + cmd.F / p.m - g_hat
    return (D_phi, D_theta, D_psi, D_x, D_y, D_z)


def paper_waypoints(t: float) -> Reference:
    """Sec. IV-B: start [0, 0, 0.8] (altitude up), steps at 1, 7, 16 s; NED z = -0.8."""
    if t < 1.0:
        return Reference(0.0, 0.0, -0.8)
    if t < 7.0:
        return Reference(-0.1, -0.1, -0.8)
    if t < 16.0:
        return Reference(-0.1, 0.9, -0.8)
    return Reference(-1.1, 0.9, -0.8)


_ZERO6 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def simulate(
    controller,
    *,
    t_end: float,
    dt: float = 1e-3,
    plant: PlantParams | None = None,
    reference: Callable[[float], Reference] = paper_waypoints,
    s0: Sequence[float] | None = None,
    disturbance: Disturbance | None = None,
    g_hat: float = 10.0,
) -> dict[str, np.ndarray]:
    """Fly ``controller`` on eqs (5)-(10) from ``s0`` (default: hover at the reference at t=0).

    Returns arrays keyed 't', 'x', 'y', 'z', 'vx', ..., 'psi_dot' (plant state at t_n),
    every ``Command`` field and signal (command computed at t_n), and 'D_phi' ... 'D_z' (true lumped
    uncertainty over [t_n, t_n+1) given that command).
    """
    p = plant or PlantParams()
    n = round(t_end / dt)
    r0 = reference(0.0)
    s = tuple(s0) if s0 is not None else (r0.x, r0.y, r0.z) + (0.0,) * 9
    controller.reset(0.0, to_state(s), r0)
    states = np.empty((n + 1, 12))
    cmds: list[Command] = []
    Ds = np.empty((n, 6))
    states[0] = s
    for i in range(n):
        t = i * dt
        d = disturbance(t) if disturbance is not None else _ZERO6
        cmd = controller.update(t, to_state(s), reference(t))
        u = (cmd.F, cmd.tau_phi, cmd.tau_theta, cmd.tau_psi)
        Om = rotor_Omega(p, *u) if p.J != 0.0 else 0.0
        Ds[i] = lumped_uncertainty(p, s, cmd, d, Om, g_hat)
        cmds.append(cmd)
        try:
            s = rk4_step(p, s, u, d, dt)
        except (ValueError, OverflowError) as exc:  # math.cos(inf) etc. once it has diverged
            raise FloatingPointError(f"plant state not finite at t={t + dt:.4f}") from exc
        if not all(math.isfinite(v) for v in s):
            raise FloatingPointError(f"plant state not finite at t={t + dt:.4f}")
        states[i + 1] = s
    out: dict[str, np.ndarray] = {"t": np.arange(n + 1) * dt}
    names = (
        "x",
        "y",
        "z",
        "vx",
        "vy",
        "vz",
        "phi",
        "theta",
        "psi",
        "phi_dot",
        "theta_dot",
        "psi_dot",
    )
    for j, name in enumerate(names):
        out[name] = states[:, j]
    for j, name in enumerate(COMMAND_FIELDS):
        out[name] = np.array([cmd[j] for cmd in cmds], dtype=float)
    for j, name in enumerate(getattr(controller, "signals", None) or ()):
        out[name] = np.array([cmd.signals[j] for cmd in cmds], dtype=float)
    for j, name in enumerate(("D_phi", "D_theta", "D_psi", "D_x", "D_y", "D_z")):
        out[name] = Ds[:, j]
    return out
