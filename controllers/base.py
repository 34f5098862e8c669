"""The one call shape every controller has, and the small immutable records it passes.

Everything here is in the paper's frame: world north-east-down (NED), body
forward-right-down (FRD), Z-Y-X Euler angles (roll phi, pitch theta, yaw psi).
Controllers never see MuJoCo; ``mambo_sim.plant.frames`` converts at the boundary.

The records are ``typing.NamedTuple``: immutable, typed and named like a frozen
dataclass, but built once per control step.  Measured here (Python 3.11, 15 float
fields): a frozen slotted dataclass costs 2.0 us to build, a NamedTuple 0.35 us,
against a physics step of 5-14 us.  Read fields by name only; never index them.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol


class State(NamedTuple):
    """Vehicle state as the controller sees it (true or measured)."""

    x: float  # m, NED world (north)
    y: float  # m, NED world (east)
    z: float  # m, NED world (down: altitude is -z)
    vx: float  # m/s, NED world
    vy: float  # m/s, NED world
    vz: float  # m/s, NED world
    phi: float  # rad, roll (Z-Y-X Euler, FRD body relative to NED)
    theta: float  # rad, pitch
    psi: float  # rad, yaw
    phi_dot: float  # rad/s, Euler-angle rate (the paper's eta-dot), not a body rate
    theta_dot: float  # rad/s, Euler-angle rate
    psi_dot: float  # rad/s, Euler-angle rate
    p: float  # rad/s, body rate about x_B (FRD)
    q: float  # rad/s, body rate about y_B (FRD)
    r: float  # rad/s, body rate about z_B (FRD)


class Reference(NamedTuple):
    """Position and yaw reference with its derivatives (paper's xi_r, psi_r)."""

    x: float  # m, NED world
    y: float  # m, NED world
    z: float  # m, NED world
    vx: float = 0.0  # m/s, NED world, d(xi_r)/dt
    vy: float = 0.0
    vz: float = 0.0
    ax: float = 0.0  # m/s^2, NED world, d2(xi_r)/dt2
    ay: float = 0.0
    az: float = 0.0
    psi: float = 0.0  # rad, yaw reference
    psi_dot: float = 0.0  # rad/s
    psi_ddot: float = 0.0  # rad/s^2


class Command(NamedTuple):
    """What a controller returns: the wrench to apply, and the internal signals worth recording.

    ``F`` and the torques are the paper's u_xi3 and u_eta (eqs 1-4, 30, 40).  The
    position-loop signals are per horizontal axis: index 1 is x (j = 1, drives theta_r),
    index 2 is y (j = 2, drives phi_r).  ``d_hat_*`` are the UDE estimates of the lumped
    uncertainty D of each channel (eqs 12-18, 28): rad/s^2 for attitude, m/s^2 for position.
    """

    F: float  # N, total thrust along -z_B
    tau_phi: float  # N m, about x_B (FRD)
    tau_theta: float  # N m, about y_B
    tau_psi: float  # N m, about z_B
    phi_r: float  # rad, roll reference produced by the position loop
    theta_r: float  # rad, pitch reference
    psi_r: float  # rad, yaw reference
    u_xi1: float  # -, unbounded position-loop output for x (eq 35), same unit as u_b1
    u_xi2: float  # -, unbounded position-loop output for y
    u_b1: float  # -, bounded virtual output for x (eq 38); u_xi1 where there is no bound
    u_b2: float  # -, bounded virtual output for y
    k_b1: float  # -, time-varying gain of the x loop (eq 39); 1 where there is no bound
    k_b2: float  # -, time-varying gain of the y loop
    eps_phi: float  # rad/s, filtered tracking error eps_eta1 (eq 21)
    eps_theta: float  # rad/s
    eps_psi: float  # rad/s
    eps_x: float  # m/s, filtered tracking error eps_xi1 (eq 33)
    eps_y: float  # m/s
    eps_z: float  # m/s
    d_hat_phi: float  # rad/s^2, UDE estimate of D_eta1
    d_hat_theta: float  # rad/s^2
    d_hat_psi: float  # rad/s^2
    d_hat_x: float  # m/s^2, UDE estimate of D_xi1
    d_hat_y: float  # m/s^2
    d_hat_z: float  # m/s^2


class NominalModel(NamedTuple):
    """The controller's model of the vehicle (kept apart from the plant's, on purpose)."""

    m_kg: float = 0.073  # paper, Sec. IV-A
    I_x_kgm2: float = 5.829e-5  # paper
    I_y_kgm2: float = 7.169e-5  # paper
    I_z_kgm2: float = 1.0e-4  # Simulink; the paper's 1e-5 breaks the triangle inequality
    g_mps2: float = 10.0  # the paper's controller uses g = 10


class Bounds(NamedTuple):
    """Roll and pitch limits of the bounded design (Sec. II-B, III-C)."""

    phi_max_rad: float
    theta_max_rad: float


class Controller(Protocol):
    """One interface for every controller in ``controllers``."""

    name: str

    def reset(self, t: float, state: State, reference: Reference) -> None:
        """Clear all internal state; the next ``update`` is the first one after ``t``."""

    def update(self, t: float, state: State, reference: Reference) -> Command:
        """One control step at time ``t`` (s); called every ``dt_s`` given at construction."""
