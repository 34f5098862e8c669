"""The full cascade of Fig. 2: position loop -> (phi_r, theta_r) -> attitude loop; altitude -> F.

One class, three position outputs (the ``position`` option):

* ``"bounded"``   (``bounded_ude``): eq (35) with the time-varying k_b, then eqs (38)-(39)
  (``BoundedIntegrator``) and theta_r = u_b1 / K_x (36), phi_r = -u_b2 / K_y (37), with
  u_xi1max = theta_max K_x and u_xi2max = phi_max K_y (Sec. III-C);
* ``"ude"``       (``ude``): the traditional design, eq (35) with k_b = 1,
  theta_r = u_xi1 / K_x, phi_r = -u_xi2 / K_y, no bound;
* ``"saturated"`` (``saturated_ude``): the same with phi_r, theta_r clipped to the bound;
* ``"rate_bounded"`` (``rate_bounded_ude``, NOT the paper's): ``"bounded"`` with the
  integrators' rate bound rate_max = w_max K_x (x), w_max K_y (y), so that
  |d theta_r/dt|, |d phi_r/dt| <= w_max (``Bounds.rate_max_radps``) at every step, and the
  anti-latch input clip ``Bounds.k_b_min`` (``controllers.bounded`` derives both).  With
  w_max = inf and k_b_min = 0 it is ``bounded_ude`` to the bit.

Order of one control step at time t_n (all plain floats, no numpy):

1. altitude, eq (40): F (N);
2. x and y, eq (35), with B_xi1 = B_xi2 = F / m using this step's F (the paper's
   B = F/m, eq 15), floored at 0.1 m g so that a commanded free fall cannot divide by zero;
   k_b in eq (35) and in the UDE integral is the integrator's value at t_n (before this
   step's advance: the only choice without an algebraic loop);
3. bounded: the integrator advances over dt with u_xi(t_n) held and its new state gives
   u_b, k_b and u_b_dot (eq 38 at the new state);
4. attitude references and their derivatives (findings sec 6, the choice stated here):
   by default 0 in every design (``attitude_ref_rate=False``); with ``attitude_ref_rate=True``
   the bounded design uses d(theta_r)/dt = u_b1_dot / K_x, d(phi_r)/dt = -u_b2_dot / K_y in
   closed form from eq (38); traditional and saturated always use 0:
   d(eta_r)/dt = 0, because their references jump on a waypoint step and any numerical
   derivative of a jump is a 1/dt impulse; second derivatives are 0 for roll and pitch in
   all designs (d(u_b_dot)/dt would need d(u_xi)/dt, which jumps); yaw uses the
   reference's psi_dot and psi_ddot;
5. attitude, eq (30), three axes; the yaw error is wrapped to [-pi, pi].

The closed-form reference rate follows the findings; its measured price (torque peaks
several times the Mambo's authority, actual angle 13.9 deg for a 12 deg bound in the
calibrated flight, against 11.99 deg with a zero rate) is in docs/gains.md, and is why the
default is zero.
``literal_ude=True`` swaps every UDE term for the literal eq (28) filter (reference only).

Yaw map (``yaw_map``; ``"paper"`` is the default and the literal design).  Eqs (36)-(37)
map u_xi (NED world axes) to theta_r, phi_r as if psi were 0.  From eqs (8)-(9) at small
tilt, the world acceleration is -B (c theta + s phi, s theta - c phi) with c = cos psi,
s = sin psi, so at psi != 0 the paper's map points the thrust the wrong way; beyond a
yaw of a few tens of degrees the position loop goes unstable (docs/reproduction.md has
the measured limit).  ``"rotate"`` (NOT the paper's design) expresses u_xi in the
yaw-rotated frame (forward, right) before eqs (36)-(37)::

    v1 = c u_xi1 + s u_xi2,   v2 = c u_xi2 - s u_xi1,   theta_r = v1 / K_x,  phi_r = -v2 / K_y

(the inverse of the small-tilt map above, so -B u_xi is the acceleration at any yaw), with
psi the measured yaw.  What is rotated in the bounded design:

* the bounded integrators (38)-(39) run on v, so u_b1, u_b2, k_b1, k_b2 belong to the body
  forward / right axes and |theta_r| <= theta_max, |phi_r| <= phi_max hold exactly at any
  yaw (rotating a bounded u_b afterwards would exceed the box by up to sqrt 2 at 45 deg);
* eq (35) and its UDE integrals stay in the world frame (the disturbances they estimate,
  wind, are world-fixed, so a yaw change does not scramble their memory); the k_b of
  eq (35) is the body-axis diag(k_b1, k_b2) seen in the world frame,
  K_b = R(psi) diag(k_b1, k_b2) R(psi)^T, so the integral freezes along the body axis
  that latched (the anti-windup k_b provides in the paper) and not along the other;
* at psi = 0 (c = 1, s = 0) every rotated quantity equals the paper's to the bit.

``UDESignals.u_xi1``/``u_xi2`` stay the world-frame outputs of eq (35); ``u_b1``/``u_b2`` and
``k_b1``/``k_b2`` are the forward/right ones under ``rotate``.

One source of the math: ``cascade_params`` / ``cascade_reset`` / ``cascade_step`` are pure
functions on floats and tuples (the controller's constants ``P``, a ``CascadeParams`` named
tuple read by field name, its state ``C``, the ``State``
and ``Reference`` records as tuples in field order; a new ``C`` and the ``Command`` fields
out), built from the per-axis laws of ``controllers.ude`` and the integrator of
``controllers.bounded``.  ``CascadeUDE`` calls them in plain CPython; ``mambo_sim.fast``
compiles the same functions with numba (no fastmath: every operation the IEEE one, in the
order written) for the compiled step loop and the batch path's loop over variants, and
tests check that both give the same bits.  They use only what numba compiles with CPython's
results: float arithmetic, ``math`` functions of the C library, tuples and named tuples;
``math.remainder`` is not among them, so ``remainder_2pi`` computes it exactly from ``fmod``.

Layouts (floats; flags 1.0 / 0.0): ``P`` is ``CascadeParams`` (``PARAM_FIELDS``, unit and
frame of each field in ``controllers.stages``); ``C`` is ``STATE_FIELDS``: per
UDE channel (phi, theta, psi, x, y, z) its (a, b) of ``controllers.ude.ude_term``, then per
bounded axis (x, y) ``controllers.bounded.BOUNDED_FIELDS``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import NamedTuple

from controllers.base import Bounds, Command, ControllerContext, NominalModel, Reference, State
from controllers.bounded import BOUNDED_FIELDS, bounded_params
from controllers.gains import PRESETS, Gains
from controllers.stages import (
    CascadeParams,
    altitude_loop,
    altitude_start,
    attitude_loop,
    attitude_start,
    body_from_world,
    k_b_world,
    position_loop,
    position_start,
    remainder_2pi,
)

# body_from_world, k_b_world and remainder_2pi moved to controllers.stages; still importable here.
__all__ = [
    "PARAM_FIELDS",
    "POSITION_MODES",
    "STATE_FIELDS",
    "UDE_SIGNALS",
    "YAW_MAPS",
    "CascadeParams",
    "CascadeUDE",
    "UDESignals",
    "body_from_world",
    "bounded_ude",
    "cascade_params",
    "cascade_reset",
    "cascade_step",
    "k_b_world",
    "rate_bounded_ude",
    "remainder_2pi",
    "saturated_ude",
    "ude",
]

POSITION_MODES = ("bounded", "ude", "saturated", "rate_bounded")
YAW_MAPS = ("paper", "rotate")

_new_tuple = tuple.__new__

#: ``P``'s fields (``controllers.stages.CascadeParams``: unit and frame of each).
PARAM_FIELDS = CascadeParams._fields
STATE_FIELDS = (
    *(f"{a}_{ch}" for ch in ("phi", "theta", "psi", "x", "y", "z") for a in ("a", "b")),
    *(f"bx_{f}" for f in BOUNDED_FIELDS),
    *(f"by_{f}" for f in BOUNDED_FIELDS),
)

# The pure functions take the records as plain tuples in field order.
_STATE_ORDER = "x y z vx vy vz phi theta psi phi_dot theta_dot psi_dot p q r"
_REFERENCE_ORDER = "x y z vx vy vz ax ay az psi psi_dot psi_ddot"
if State._fields != tuple(_STATE_ORDER.split()) or Reference._fields != tuple(
    _REFERENCE_ORDER.split()
):
    raise ImportError("controllers.base: State/Reference field order changed (cascade_step)")


def cascade_params(
    position: str,
    gains,
    bounds,
    nominal,
    dt_s: float,
    *,
    literal: bool = False,
    attitude_ref_rate: bool = False,
    yaw_map: str = "paper",
) -> CascadeParams:
    """``P`` (``CascadeParams``) of a cascade; ``position`` is one of ``POSITION_MODES``,
    ``yaw_map`` paper or rotate.  Only ``rate_bounded`` reads ``bounds.rate_max_radps`` and
    ``bounds.k_b_min``.

    The caller validates the records (``CascadeUDE`` does).  The UDE constant c is 1/T for
    the integral form, 1 - exp(-dt/T) (exact zero-order-hold discretisation of 1/(Ts + 1))
    for the literal one.
    """
    g = gains
    bounded = position in ("bounded", "rate_bounded")
    rate_bounded = position == "rate_bounded"

    def c(T: float) -> float:
        return -math.expm1(-dt_s / T) if literal else 1.0 / T

    def axis(u_max: float, c1: float, c2: float, K: float) -> tuple:
        if not rate_bounded:
            return bounded_params(u_max, c1, c2, g.k_b_floor)
        rate = bounds.rate_max_radps
        return bounded_params(
            u_max, c1, c2, g.k_b_floor, rate * K if rate < math.inf else math.inf, bounds.k_b_min
        )

    flag = {True: 1.0, False: 0.0}
    return CascadeParams(
        nominal.m_kg,
        nominal.g_mps2,
        0.1 * nominal.m_kg * nominal.g_mps2,
        float(dt_s),
        g.K_x,
        g.K_y,
        bounds.phi_max_rad,
        bounds.theta_max_rad,
        flag[bounded],
        flag[position == "saturated"],
        flag[bool(attitude_ref_rate) and bounded],
        flag[bool(literal)],
        flag[yaw_map == "rotate"],
        g.lambda_eta1,
        g.k_eta1,
        c(g.T_eta1),
        nominal.I_x_kgm2,
        g.lambda_eta2,
        g.k_eta2,
        c(g.T_eta2),
        nominal.I_y_kgm2,
        g.lambda_eta3,
        g.k_eta3,
        c(g.T_eta3),
        nominal.I_z_kgm2,
        g.lambda_xi1,
        g.k_xi1,
        c(g.T_xi1),
        g.lambda_xi2,
        g.k_xi2,
        c(g.T_xi2),
        g.lambda_xi3,
        g.k_xi3,
        c(g.T_xi3),
        *axis(bounds.theta_max_rad * g.K_x, g.c1_xi1, g.c2_xi1, g.K_x),
        *axis(bounds.phi_max_rad * g.K_y, g.c1_xi2, g.c2_xi2, g.K_y),
    )


def cascade_reset(P: CascadeParams, state: tuple, ref: tuple) -> tuple:
    """The controller state ``C`` at t0: UDE terms at zero with eps(t0) from this state (eq 29),
    the bounded integrators on the ellipse at (u_b, k_b) = (0, 1) (findings sec 4): the
    stages' ``*_start`` composed (``controllers.stages``)."""
    (a_z, b_z), F0 = altitude_start(P, state, ref)
    Cxy, (phi_r, theta_r, phi_r_dot, theta_r_dot) = position_start(P, state, ref, F0)
    (a_x, b_x, a_y, b_y, sx0, sx1, sx2, sx3, sx4, sx5, sx6, sy0, sy1, sy2, sy3, sy4, sy5, sy6) = Cxy
    a_p, b_p, a_t, b_t, a_s, b_s = attitude_start(
        P, state, ref, phi_r, theta_r, phi_r_dot, theta_r_dot
    )
    return (
        a_p,
        b_p,
        a_t,
        b_t,
        a_s,
        b_s,
        a_x,
        b_x,
        a_y,
        b_y,
        a_z,
        b_z,
        sx0,
        sx1,
        sx2,
        sx3,
        sx4,
        sx5,
        sx6,
        sy0,
        sy1,
        sy2,
        sy3,
        sy4,
        sy5,
        sy6,
    )


def cascade_step(P: CascadeParams, C: tuple, state: tuple, ref: tuple) -> tuple[tuple, tuple]:
    """One control step of the cascade (every dt): returns (new ``C``, the command tuple).

    The three stages of ``controllers.stages``, in this order (the module docstring gives
    the reasons):

    1. ``altitude_loop``, eq (40): F;
    2. ``position_loop``: x and y, eq (35), B = F/m with this step's F (floored at 0.1 m g),
       k_b at t_n; bounded, the integrators advance over dt with u_xi(t_n) held; the
       attitude references (36)-(37) and their derivatives;
    3. ``attitude_loop``, eq (30), three axes; the yaw error wrapped to [-pi, pi].

    The command tuple is ``Command``'s F, torques and references, then ``UDESignals`` (25).
    """
    (
        a_p,
        b_p,
        a_t,
        b_t,
        a_s,
        b_s,
        a_x,
        b_x,
        a_y,
        b_y,
        a_z,
        b_z,
        sx0,
        sx1,
        sx2,
        sx3,
        sx4,
        sx5,
        sx6,
        sy0,
        sy1,
        sy2,
        sy3,
        sy4,
        sy5,
        sy6,
    ) = C
    (a_z, b_z), F, eps_z, u_d_z = altitude_loop(P, (a_z, b_z), state, ref)
    Cxy, pos = position_loop(
        P,
        (a_x, b_x, a_y, b_y, sx0, sx1, sx2, sx3, sx4, sx5, sx6, sy0, sy1, sy2, sy3, sy4, sy5, sy6),
        state,
        ref,
        F,
    )
    (a_x, b_x, a_y, b_y, sx0, sx1, sx2, sx3, sx4, sx5, sx6, sy0, sy1, sy2, sy3, sy4, sy5, sy6) = Cxy
    (
        phi_r,
        theta_r,
        phi_r_dot,
        theta_r_dot,
        u_xi1,
        u_xi2,
        u_b1,
        u_b2,
        k_b1,
        k_b2,
        eps_x,
        eps_y,
        u_d_x,
        u_d_y,
    ) = pos
    (a_p, b_p, a_t, b_t, a_s, b_s), att = attitude_loop(
        P, (a_p, b_p, a_t, b_t, a_s, b_s), state, ref, phi_r, theta_r, phi_r_dot, theta_r_dot
    )
    tau_phi, tau_theta, tau_psi, eps_p, eps_t, eps_s, u_d_p, u_d_t, u_d_s = att

    C_new = (
        a_p,
        b_p,
        a_t,
        b_t,
        a_s,
        b_s,
        a_x,
        b_x,
        a_y,
        b_y,
        a_z,
        b_z,
        sx0,
        sx1,
        sx2,
        sx3,
        sx4,
        sx5,
        sx6,
        sy0,
        sy1,
        sy2,
        sy3,
        sy4,
        sy5,
        sy6,
    )
    cmd = (
        F,
        tau_phi,
        tau_theta,
        tau_psi,
        phi_r,
        theta_r,
        ref[9],
        u_xi1,
        u_xi2,
        u_b1,
        u_b2,
        k_b1,
        k_b2,
        eps_p,
        eps_t,
        eps_s,
        eps_x,
        eps_y,
        eps_z,
        -u_d_p,
        -u_d_t,
        -u_d_s,
        -u_d_x,
        -u_d_y,
        -u_d_z,
    )
    return C_new, cmd


class UDESignals(NamedTuple):
    """The cascade's own values, recorded as ``/controller/<name>`` (``Command.signals``).

    The position-loop signals are per horizontal axis: index 1 is x (j = 1, drives
    theta_r), index 2 is y (j = 2, drives phi_r).  ``d_hat_*`` are the UDE estimates of the
    lumped uncertainty D of each channel (eqs 12-18, 28).
    """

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


#: Unit of each ``UDESignals`` field, in order: the cascade's ``signals`` declaration.
UDE_SIGNALS = dict(
    zip(
        UDESignals._fields,
        (
            "-",
            "-",
            "-",
            "-",
            "-",
            "-",
            "rad/s",
            "rad/s",
            "rad/s",
            "m/s",
            "m/s",
            "m/s",
            "rad/s^2",
            "rad/s^2",
            "rad/s^2",
            "m/s^2",
            "m/s^2",
            "m/s^2",
        ),
        strict=True,
    )
)


class CascadeUDE:
    """UDE attitude (30) + altitude (40) + position (35) with a bounded/plain/saturated output.

    The records' wrapper around ``cascade_reset`` / ``cascade_step``: it validates the
    configuration once, holds the constants ``params`` and the state ``C``, and turns the
    command tuple into a ``Command``.
    """

    signals: Mapping[str, str] = UDE_SIGNALS

    __slots__ = ("_C", "bounds", "gains", "name", "nominal", "params", "position", "yaw_map")

    def __init__(
        self,
        *,
        name: str,
        position: str,
        gains: Gains,
        bounds: Bounds,
        nominal: NominalModel,
        dt_s: float,
        literal_ude: bool = False,
        attitude_ref_rate: bool = False,
        yaw_map: str = "paper",
    ) -> None:
        if position not in POSITION_MODES:
            raise ValueError(f"position must be one of {POSITION_MODES}, got {position!r}")
        if yaw_map not in YAW_MAPS:
            raise ValueError(f"yaw_map must be one of {YAW_MAPS}, got {yaw_map!r}")
        if not 0.0 < dt_s <= 0.1:
            raise ValueError(f"dt_s must be in (0, 0.1] s, got {dt_s}")
        if not bounds.phi_max_rad > 0.0 or not bounds.theta_max_rad > 0.0:
            raise ValueError(f"bounds must be > 0, got {bounds}")
        for field in ("m_kg", "I_x_kgm2", "I_y_kgm2", "I_z_kgm2", "g_mps2"):
            if not getattr(nominal, field) > 0.0:
                raise ValueError(f"nominal.{field} must be > 0, got {getattr(nominal, field)}")
        gains.check()
        self.name = name
        self.position = position
        self.gains = gains
        self.bounds = bounds
        self.nominal = nominal
        self.yaw_map = yaw_map
        #: The constants of ``cascade_step`` (``PARAM_FIELDS``).
        self.params = cascade_params(
            position,
            gains,
            bounds,
            nominal,
            dt_s,
            literal=literal_ude,
            attitude_ref_rate=attitude_ref_rate,
            yaw_map=yaw_map,
        )
        self._C = cascade_reset(self.params, (0.0,) * 15, (0.0,) * 12)

    @property
    def controller_state(self) -> tuple:
        """The state ``C`` (``STATE_FIELDS``) after the last reset or update."""
        return self._C

    def reset(self, t: float, state: State, reference: Reference) -> None:
        """Start every loop at t: UDE terms at zero with eps(t0) from this state (eq 29)."""
        self._C = cascade_reset(self.params, state, reference)

    def update(self, t: float, state: State, reference: Reference) -> Command:
        """One control step (every dt_s); returns the wrench and the recorded signals."""
        self._C, cmd = cascade_step(self.params, self._C, state, reference)
        # tuple.__new__ skips the NamedTuple's Python-level __new__ (its argument handling).
        return _new_tuple(Command, (*cmd[:7], _new_tuple(UDESignals, cmd[7:])))


def _design(name: str, position: str):
    def build(
        *,
        context: ControllerContext,
        gains: Gains | None = None,
        attitude_ref_rate: bool = False,
        yaw_map: str = "paper",
    ) -> CascadeUDE:
        return CascadeUDE(
            name=name,
            position=position,
            gains=PRESETS["calibrated"] if gains is None else gains,
            bounds=context.bounds,
            nominal=context.nominal,
            dt_s=context.dt_s,
            attitude_ref_rate=attitude_ref_rate,
            yaw_map=yaw_map,
        )

    build.__name__ = build.__qualname__ = name
    build.__doc__ = (
        f"``{name}`` built from a ControllerContext (its bounds, nominal model and "
        "period): the testbed's factory of this design."
    )
    return build


#: The designs as factories of the one construction contract
#: (``factory(context=ControllerContext, **params)``, ``controllers.BUILTIN_CONTROLLERS``).
bounded_ude = _design("bounded_ude", "bounded")
rate_bounded_ude = _design("rate_bounded_ude", "rate_bounded")
ude = _design("ude", "ude")
saturated_ude = _design("saturated_ude", "saturated")
