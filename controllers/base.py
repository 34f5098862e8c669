"""The one call shape every controller has, and the small immutable records it passes.

Everything here is in the paper's frame: world north-east-down (NED), body
forward-right-down (FRD), Z-Y-X Euler angles (roll phi, pitch theta, yaw psi).
Controllers never see MuJoCo; ``mambo_sim.plant.frames`` converts at the boundary.

The records are ``typing.NamedTuple``: immutable, typed and named like a frozen
dataclass, but built once per control step.  A NamedTuple is several times cheaper to build
than a frozen slotted dataclass, which would cost a noticeable part of a physics step
(docs/performance.md, "Figures behind the code").  Read fields by name only; never index
them.
"""

from __future__ import annotations

from collections.abc import Mapping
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
    """What a controller returns: the wrench to apply, and what else it wants recorded.

    Only ``F`` and the three torques are required: the paper's u_xi3 and u_eta (eqs 1-4,
    30, 40), which the mixer turns into rotor thrusts.  ``phi_r``, ``theta_r``, ``psi_r``
    are the attitude references the controller asked its attitude loop for; when given, the
    bound metrics (``max_abs_roll_ref_deg`` ...) and the plots use them; when None they read
    "not given" (JSON null), never a number.  ``signals`` are the controller's own values, in
    the order of the names its ``signals`` attribute declares (name -> unit): a plain tuple
    of floats, or a ``NamedTuple`` of them (``controllers.cascade.UDESignals``); the run
    records each one as ``/controller/<name>``.
    """

    F: float  # N, total thrust along -z_B
    tau_phi: float  # N m, about x_B (FRD)
    tau_theta: float  # N m, about y_B
    tau_psi: float  # N m, about z_B
    phi_r: float | None = None  # rad, roll reference (None: the controller has none)
    theta_r: float | None = None  # rad, pitch reference
    psi_r: float | None = None  # rad, yaw reference
    signals: tuple[float, ...] = ()  # in the order of the controller's ``signals`` names


#: Where the fixed part of a Command sits in a recorded row: ``Command`` fields before
#: ``signals``; the signals follow in their declared order.
COMMAND_FIELDS = Command._fields[:-1]


class NominalModel(NamedTuple):
    """The controller's model of the vehicle (kept apart from the plant's, on purpose)."""

    m_kg: float = 0.073  # paper, Sec. IV-A
    I_x_kgm2: float = 5.829e-5  # paper
    I_y_kgm2: float = 7.169e-5  # paper
    I_z_kgm2: float = 1.0e-4  # Simulink; the paper's 1e-5 breaks the triangle inequality
    g_mps2: float = 10.0  # the paper's controller uses g = 10


class Bounds(NamedTuple):
    """Roll and pitch limits of the bounded design (Sec. II-B, III-C).

    ``rate_max_radps`` and ``k_b_min`` are the rate-bounded design's (``rate_bounded_ude``,
    ``controllers.bounded``); the paper's designs ignore them.
    """

    phi_max_rad: float
    theta_max_rad: float
    rate_max_radps: float = float("inf")  # rad/s, bound on |d phi_r/dt|, |d theta_r/dt|
    k_b_min: float = 0.0  # -, k_b >= k_b_min by the input clip (0: none)


class ControllerContext(NamedTuple):
    """What a controller is built with: its step and the scenario's nominal vehicle.

    Every controller the testbed builds (built-in or plug-in) is called as
    ``factory(context=ControllerContext(...), **params)``, ``params`` being the scenario's
    ``controller.params``.  The values are the controller's model, not the plant's: the
    scenario's ``controller.nominal`` block and the unedited vehicle model's geometry and
    rotor limits (plant changes such as payload or ``arm_length_m`` are not in here).
    """

    dt_s: float  # s, time between two update() calls (the control period)
    nominal: NominalModel  # mass (kg), inertia (kg m^2), g (m/s^2) the controller assumes
    bounds: Bounds  # rad, the scenario's roll and pitch limits (controller.bounds)
    arm_length_m: float  # m, centre to rotor axis
    thrust_min_N: float  # N, per rotor
    thrust_max_N: float  # N, per rotor
    yaw_moment_per_thrust_m: float  # m, h_M / h_F: rotor drag torque per N of thrust


class Controller(Protocol):
    """What the testbed flies: any object with ``update`` (``reset`` and ``signals`` optional).

    ``signals`` maps the name of each value in ``Command.signals`` to its unit, in order
    (absent or empty: the controller records nothing of its own).  ``update`` is called
    every ``context.dt_s`` with the (true or measured) state and the reference in the
    paper's frame; ``reset`` once before the first ``update``, at t = 0.
    """

    signals: Mapping[str, str]

    def reset(self, t: float, state: State, reference: Reference) -> None:
        """Clear all internal state; the next ``update`` is the first one after ``t``."""

    def update(self, t: float, state: State, reference: Reference) -> Command:
        """One control step at time ``t`` (s)."""
