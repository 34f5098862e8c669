"""The full cascade of Fig. 2: position loop -> (phi_r, theta_r) -> attitude loop; altitude -> F.

One class, three position outputs (the ``position`` option):

* ``"bounded"``   (``bounded_ude``): eq (35) with the time-varying k_b, then eqs (38)-(39)
  (``BoundedIntegrator``) and theta_r = u_b1 / K_x (36), phi_r = -u_b2 / K_y (37), with
  u_xi1max = theta_max K_x and u_xi2max = phi_max K_y (Sec. III-C);
* ``"ude"``       (``ude``): the traditional design, eq (35) with k_b = 1,
  theta_r = u_xi1 / K_x, phi_r = -u_xi2 / K_y, no bound;
* ``"saturated"`` (``saturated_ude``): the same with phi_r, theta_r clipped to the bound.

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
"""

from __future__ import annotations

import math
from typing import NamedTuple

from controllers.base import Bounds, Command, ControllerContext, NominalModel, Reference, State
from controllers.bounded import BoundedIntegrator
from controllers.gains import PRESETS, Gains
from controllers.ude import AttitudeUDE, PositionUDE

POSITION_MODES = ("bounded", "ude", "saturated")
YAW_MAPS = ("paper", "rotate")

_TWO_PI = 2.0 * math.pi
_new_tuple = tuple.__new__

# The fused update unpacks the records whole, so it relies on their field order.
_STATE_ORDER = "x y z vx vy vz phi theta psi phi_dot theta_dot psi_dot p q r"
_REFERENCE_ORDER = "x y z vx vy vz ax ay az psi psi_dot psi_ddot"
if State._fields != tuple(_STATE_ORDER.split()) or Reference._fields != tuple(
    _REFERENCE_ORDER.split()
):
    raise ImportError("controllers.base: State/Reference field order changed (cascade.update)")


def body_from_world(c: float, s: float, u1: float, u2: float) -> tuple[float, float]:
    """(forward, right) components of the NED-horizontal vector (u1, u2) at yaw psi.

    c = cos psi, s = sin psi: R(psi)^T (u1, u2).  yaw_map "rotate" (not the paper's).
    """
    return c * u1 + s * u2, c * u2 - s * u1


def k_b_world(c: float, s: float, k_b1: float, k_b2: float) -> tuple[float, float, float]:
    """(K_xx, K_xy, K_yy) of K_b = R(psi) diag(k_b1, k_b2) R(psi)^T; yaw_map "rotate"."""
    cc = c * c
    ss = s * s
    return cc * k_b1 + ss * k_b2, c * s * (k_b1 - k_b2), ss * k_b1 + cc * k_b2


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
UDE_SIGNALS = dict(zip(UDESignals._fields, (
    "-", "-", "-", "-", "-", "-", "rad/s", "rad/s", "rad/s", "m/s", "m/s", "m/s",
    "rad/s^2", "rad/s^2", "rad/s^2", "m/s^2", "m/s^2", "m/s^2"), strict=True))  # fmt: skip


class CascadeUDE:
    """UDE attitude (30) + altitude (40) + position (35) with a bounded/plain/saturated output."""

    signals = UDE_SIGNALS

    __slots__ = (
        "_K_x",
        "_K_y",
        "_acc",
        "_bounded",
        "_bx",
        "_by",
        "_clip",
        "_composed",
        "_consts",
        "_dt",
        "_eps0",
        "_g",
        "_m",
        "_phi",
        "_phi_max",
        "_psi",
        "_ref_rate",
        "_rotate",
        "_theta",
        "_theta_max",
        "_thrust_floor",
        "_x",
        "_y",
        "_z",
        "bounds",
        "gains",
        "name",
        "nominal",
        "yaw_map",
    )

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
        fused: bool = True,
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
        self.gains = gains
        self.bounds = bounds
        self.nominal = nominal
        self._dt = float(dt_s)
        self._m = nominal.m_kg
        self._g = nominal.g_mps2
        self._thrust_floor = 0.1 * nominal.m_kg * nominal.g_mps2
        self._K_x = gains.K_x
        self._K_y = gains.K_y
        self._phi_max = bounds.phi_max_rad
        self._theta_max = bounds.theta_max_rad
        self._bounded = position == "bounded"
        self._clip = position == "saturated"
        self._ref_rate = bool(attitude_ref_rate) and self._bounded
        self.yaw_map = yaw_map
        self._rotate = yaw_map == "rotate"
        g = gains
        lit = literal_ude
        self._phi = AttitudeUDE(
            lambda_=g.lambda_eta1, k=g.k_eta1, T=g.T_eta1, inertia=nominal.I_x_kgm2,
            dt_s=dt_s, literal=lit,
        )  # fmt: skip
        self._theta = AttitudeUDE(
            lambda_=g.lambda_eta2, k=g.k_eta2, T=g.T_eta2, inertia=nominal.I_y_kgm2,
            dt_s=dt_s, literal=lit,
        )  # fmt: skip
        self._psi = AttitudeUDE(
            lambda_=g.lambda_eta3, k=g.k_eta3, T=g.T_eta3, inertia=nominal.I_z_kgm2,
            dt_s=dt_s, literal=lit,
        )  # fmt: skip
        self._x = PositionUDE(lambda_=g.lambda_xi1, k=g.k_xi1, T=g.T_xi1, dt_s=dt_s, literal=lit)
        self._y = PositionUDE(lambda_=g.lambda_xi2, k=g.k_xi2, T=g.T_xi2, dt_s=dt_s, literal=lit)
        self._z = PositionUDE(lambda_=g.lambda_xi3, k=g.k_xi3, T=g.T_xi3, dt_s=dt_s, literal=lit)
        # Integrators exist for every mode (cheap); only the bounded mode steps them.
        self._bx = BoundedIntegrator(
            u_max=bounds.theta_max_rad * gains.K_x, c1=g.c1_xi1, c2=g.c2_xi1,
            k_b_floor=g.k_b_floor,
        )  # fmt: skip
        self._by = BoundedIntegrator(
            u_max=bounds.phi_max_rad * gains.K_y, c1=g.c1_xi2, c2=g.c2_xi2,
            k_b_floor=g.k_b_floor,
        )  # fmt: skip
        # The fused update (default) is the composed one with every UDE law inlined and the
        # UDE integrals held here; the composed update is its reference (tests compare the
        # two bit for bit) and the only one with the literal eq (28) filter.
        self._composed = bool(literal_ude) or not fused
        inv_T = [1.0 / T for T in (g.T_eta1, g.T_eta2, g.T_eta3, g.T_xi1, g.T_xi2, g.T_xi3)]
        self._consts = (
            self._m, self._g, self._thrust_floor, self._dt, self._K_x, self._K_y,
            self._phi_max, self._theta_max, self._bounded, self._clip, self._ref_rate,
            self._rotate, g.lambda_eta1, g.k_eta1, inv_T[0], nominal.I_x_kgm2,
            g.lambda_eta2, g.k_eta2, inv_T[1], nominal.I_y_kgm2,
            g.lambda_eta3, g.k_eta3, inv_T[2], nominal.I_z_kgm2,
            g.lambda_xi1, g.k_xi1, inv_T[3],
            g.lambda_xi2, g.k_xi2, inv_T[4],
            g.lambda_xi3, g.k_xi3, inv_T[5],
        )  # fmt: skip
        self._acc = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        self._eps0 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    # ------------------------------------------------------------------ reset
    def reset(self, t: float, state: State, reference: Reference) -> None:
        """Start every loop at t: UDE integrals at zero with eps(t0) from this state (eq 29)."""
        m = self._m
        ex, ey, ez = reference.x - state.x, reference.y - state.y, reference.z - state.z
        evx, evy, evz = reference.vx - state.vx, reference.vy - state.vy, reference.vz - state.vz
        self._x.reset(ex, evx)
        self._y.reset(ey, evy)
        self._z.reset(ez, evz)
        # The laws at t0 with u_d(t0) = 0, to get the attitude references at t0.
        F0 = m * (self._g - self._z.law(self._z.eps, evz, reference.az, 1.0, 0.0))
        inv_B = m / (F0 if self._thrust_floor < F0 else self._thrust_floor)
        u_xi1 = -inv_B * self._x.law(self._x.eps, evx, reference.ax, 1.0, 0.0)
        u_xi2 = -inv_B * self._y.law(self._y.eps, evy, reference.ay, 1.0, 0.0)
        if self._rotate:
            u_xi1, u_xi2 = body_from_world(math.cos(state.psi), math.sin(state.psi), u_xi1, u_xi2)
        self._bx.reset(u_b0=0.0, k_b0=1.0)  # start on the ellipse (findings sec 4)
        self._by.reset(u_b0=0.0, k_b0=1.0)
        if self._bounded:
            theta_r = self._bx.u_b / self._K_x
            phi_r = -self._by.u_b / self._K_y
            if self._ref_rate:
                theta_r_dot = self._bx.rate(u_xi1) / self._K_x
                phi_r_dot = -self._by.rate(u_xi2) / self._K_y
            else:
                theta_r_dot = phi_r_dot = 0.0
        else:
            theta_r = u_xi1 / self._K_x
            phi_r = -u_xi2 / self._K_y
            if self._clip:
                theta_r = min(self._theta_max, max(-self._theta_max, theta_r))
                phi_r = min(self._phi_max, max(-self._phi_max, phi_r))
            theta_r_dot = phi_r_dot = 0.0
        self._phi.reset(phi_r - state.phi, phi_r_dot - state.phi_dot)
        self._theta.reset(theta_r - state.theta, theta_r_dot - state.theta_dot)
        e_psi = math.remainder(reference.psi - state.psi, _TWO_PI)
        self._psi.reset(e_psi, reference.psi_dot - state.psi_dot)
        # The fused update's copy of the UDE integrals: sum k eps dt = 0 and eps(t0) (eq 29).
        self._acc = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        self._eps0 = (self._phi.eps, self._theta.eps, self._psi.eps, self._x.eps, self._y.eps,
                      self._z.eps)  # fmt: skip

    # ----------------------------------------------------------------- update
    def update(self, t: float, state: State, reference: Reference) -> Command:
        """One control step (every dt_s); returns the wrench and the recorded signals.

        Steps 1-5 of the module docstring, with the UDE laws of ``controllers.ude`` written
        out in place: nine method calls a step cost as much as all their arithmetic.  The
        order of every floating-point operation is the composed update's, so both give the
        same bits (tests/test_controllers_cascade.py).
        """
        if self._composed:
            return self._update_composed(t, state, reference)
        (m, g, F_floor, dt, K_x, K_y, phi_max, theta_max, bounded, clip, ref_rate, rotate,
         lam_p, k_p, iT_p, I_p, lam_t, k_t, iT_t, I_t, lam_s, k_s, iT_s, I_s,
         lam_x, k_x, iT_x, lam_y, k_y, iT_y, lam_z, k_z, iT_z) = self._consts  # fmt: skip
        S_p, S_t, S_s, S_x, S_y, S_z = self._acc
        e0_p, e0_t, e0_s, e0_x, e0_y, e0_z = self._eps0
        x, y, z, vx, vy, vz, phi, theta, psi, phi_dot, theta_dot, psi_dot, _, _, _ = state
        (x_r, y_r, z_r, vx_r, vy_r, vz_r, ax_r, ay_r, az_r, psi_r, psi_r_dot,
         psi_r_ddot) = reference  # fmt: skip

        # 1. Altitude, eq (40) with k_b = 1: eps (33), integral (29), D_hat = -u_d (25).
        e_dot = vz_r - vz
        eps_z = lam_z * (z_r - z) + e_dot
        S_z = S_z + k_z * eps_z * dt
        u_d_z = iT_z * (eps_z - e0_z + S_z)
        F = m * (g - (k_z * eps_z + lam_z * e_dot + az_r + u_d_z))

        # 2. Horizontal, eq (35): B = F/m (floored), k -> k_b k, g_hat = 0.
        inv_B = m / (F if F_floor < F else F_floor)
        if bounded:
            bx = self._bx
            by = self._by
            k_b1 = bx.k_b
            k_b2 = by.k_b
        else:
            k_b1 = k_b2 = 1.0
        e_dot_x = vx_r - vx
        eps_x = lam_x * (x_r - x) + e_dot_x
        e_dot_y = vy_r - vy
        eps_y = lam_y * (y_r - y) + e_dot_y
        if rotate:
            c_psi = math.cos(psi)
            s_psi = math.sin(psi)
        if rotate and bounded:
            # k_b k eps with K_b = R diag(k_b1, k_b2) R^T (module docstring).
            kxx, kxy, kyy = k_b_world(c_psi, s_psi, k_b1, k_b2)
            t_x = kxx * k_x * eps_x + kxy * k_x * eps_y
            t_y = kyy * k_y * eps_y + kxy * k_y * eps_x
        else:
            t_x = k_b1 * k_x * eps_x
            t_y = k_b2 * k_y * eps_y
        S_x = S_x + t_x * dt
        u_d_x = iT_x * (eps_x - e0_x + S_x)
        u_xi1 = inv_B * (0.0 - (t_x + lam_x * e_dot_x + ax_r + u_d_x))
        S_y = S_y + t_y * dt
        u_d_y = iT_y * (eps_y - e0_y + S_y)
        u_xi2 = inv_B * (0.0 - (t_y + lam_y * e_dot_y + ay_r + u_d_y))
        if rotate:
            v1, v2 = body_from_world(c_psi, s_psi, u_xi1, u_xi2)
        else:
            v1 = u_xi1
            v2 = u_xi2

        # 3.-4. Position output -> attitude references.
        if bounded:
            bx.advance(v1, dt)  # eqs (38)-(39)
            by.advance(v2, dt)
            u_b1 = bx.u_b
            u_b2 = by.u_b
            k_b1 = bx.k_b
            k_b2 = by.k_b
            theta_r = u_b1 / K_x  # eq (36)
            phi_r = -u_b2 / K_y  # eq (37)
            if ref_rate:
                theta_r_dot = bx.u_b_dot / K_x  # closed form from eq (38)
                phi_r_dot = -by.u_b_dot / K_y
            else:
                theta_r_dot = phi_r_dot = 0.0
        else:
            u_b1 = v1
            u_b2 = v2
            theta_r = v1 / K_x
            phi_r = -v2 / K_y
            if clip:
                tm = theta_max
                pm = phi_max
                theta_r = tm if theta_r > tm else (-tm if theta_r < -tm else theta_r)
                phi_r = pm if phi_r > pm else (-pm if phi_r < -pm else phi_r)
            theta_r_dot = phi_r_dot = 0.0

        # 5. Attitude, eq (30) per axis: eps (21), integral (29), torque (30).
        e = phi_r - phi
        e_dot = phi_r_dot - phi_dot
        eps_p = lam_p * e + e_dot
        S_p = S_p + k_p * eps_p * dt
        u_d_p = iT_p * (eps_p - e0_p + S_p)
        tau_phi = I_p * (k_p * eps_p + lam_p * e_dot + 0.0 + u_d_p)
        e = theta_r - theta
        e_dot = theta_r_dot - theta_dot
        eps_t = lam_t * e + e_dot
        S_t = S_t + k_t * eps_t * dt
        u_d_t = iT_t * (eps_t - e0_t + S_t)
        tau_theta = I_t * (k_t * eps_t + lam_t * e_dot + 0.0 + u_d_t)
        e = math.remainder(psi_r - psi, _TWO_PI)
        e_dot = psi_r_dot - psi_dot
        eps_s = lam_s * e + e_dot
        S_s = S_s + k_s * eps_s * dt
        u_d_s = iT_s * (eps_s - e0_s + S_s)
        tau_psi = I_s * (k_s * eps_s + lam_s * e_dot + psi_r_ddot + u_d_s)

        self._acc = (S_p, S_t, S_s, S_x, S_y, S_z)
        # tuple.__new__ skips the NamedTuple's Python-level __new__ (0.3 us of 25 arguments).
        return _new_tuple(Command, (
            F, tau_phi, tau_theta, tau_psi, phi_r, theta_r, psi_r, _new_tuple(UDESignals, (
                u_xi1, u_xi2, u_b1, u_b2, k_b1, k_b2, eps_p, eps_t, eps_s, eps_x, eps_y, eps_z,
                -u_d_p, -u_d_t, -u_d_s, -u_d_x, -u_d_y, -u_d_z)),
        ))  # fmt: skip

    def _update_composed(self, t: float, state: State, reference: Reference) -> Command:
        """The same step from the per-axis laws of ``controllers.ude`` (the reference)."""
        m = self._m
        zl = self._z
        xl = self._x
        yl = self._y
        bx = self._bx
        by = self._by

        # 1. Altitude, eq (40): B_xi3 = 1/m, g_hat_3 = g.
        evz = reference.vz - state.vz
        F = zl.update(reference.z - state.z, evz, reference.az, 1.0, m, self._g)

        # 2. Horizontal, eq (35): B = F/m with this step's F (floored), g_hat = 0.
        inv_B = m / (F if self._thrust_floor < F else self._thrust_floor)
        if self._bounded:
            k_b1 = bx.k_b
            k_b2 = by.k_b
        else:
            k_b1 = k_b2 = 1.0
        if self._rotate:
            c_psi = math.cos(state.psi)
            s_psi = math.sin(state.psi)
        if self._rotate and self._bounded:
            # K_b = R diag(k_b1, k_b2) R^T couples the two axes' k_b k eps terms.
            ex, evx = reference.x - state.x, reference.vx - state.vx
            ey, evy = reference.y - state.y, reference.vy - state.vy
            eps_x, eps_y = xl.filtered_error(ex, evx), yl.filtered_error(ey, evy)
            kxx, kxy, kyy = k_b_world(c_psi, s_psi, k_b1, k_b2)
            k_x, k_y = xl.k, yl.k
            u_xi1 = xl.update_term(ex, evx, reference.ax, kxx * k_x * eps_x + kxy * k_x * eps_y,
                                   inv_B, 0.0)  # fmt: skip
            u_xi2 = yl.update_term(ey, evy, reference.ay, kyy * k_y * eps_y + kxy * k_y * eps_x,
                                   inv_B, 0.0)  # fmt: skip
        else:
            u_xi1 = xl.update(
                reference.x - state.x, reference.vx - state.vx, reference.ax, k_b1, inv_B, 0.0
            )
            u_xi2 = yl.update(
                reference.y - state.y, reference.vy - state.vy, reference.ay, k_b2, inv_B, 0.0
            )
        if self._rotate:
            v1, v2 = body_from_world(c_psi, s_psi, u_xi1, u_xi2)
        else:
            v1, v2 = u_xi1, u_xi2

        # 3.-4. Position output -> attitude references.
        if self._bounded:
            bx.advance(v1, self._dt)  # eqs (38)-(39)
            by.advance(v2, self._dt)
            u_b1 = bx.u_b
            u_b2 = by.u_b
            k_b1 = bx.k_b
            k_b2 = by.k_b
            theta_r = u_b1 / self._K_x  # eq (36)
            phi_r = -u_b2 / self._K_y  # eq (37)
            if self._ref_rate:
                theta_r_dot = bx.u_b_dot / self._K_x  # closed form from eq (38)
                phi_r_dot = -by.u_b_dot / self._K_y
            else:
                theta_r_dot = phi_r_dot = 0.0
        else:
            u_b1 = v1
            u_b2 = v2
            theta_r = v1 / self._K_x
            phi_r = -v2 / self._K_y
            if self._clip:
                tm = self._theta_max
                pm = self._phi_max
                theta_r = tm if theta_r > tm else (-tm if theta_r < -tm else theta_r)
                phi_r = pm if phi_r > pm else (-pm if phi_r < -pm else phi_r)
            theta_r_dot = phi_r_dot = 0.0

        # 5. Attitude, eq (30); second derivatives of phi_r, theta_r are 0 (module docstring).
        pl = self._phi
        tl = self._theta
        ql = self._psi
        tau_phi = pl.update(phi_r - state.phi, phi_r_dot - state.phi_dot, 0.0)
        tau_theta = tl.update(theta_r - state.theta, theta_r_dot - state.theta_dot, 0.0)
        psi_r = reference.psi
        e_psi = math.remainder(psi_r - state.psi, _TWO_PI)
        tau_psi = ql.update(e_psi, reference.psi_dot - state.psi_dot, reference.psi_ddot)

        return Command(F, tau_phi, tau_theta, tau_psi, phi_r, theta_r, psi_r, UDESignals(
            u_xi1,
            u_xi2,
            u_b1,
            u_b2,
            k_b1,
            k_b2,
            pl.eps,
            tl.eps,
            ql.eps,
            xl.eps,
            yl.eps,
            zl.eps,
            pl.d_hat,
            tl.d_hat,
            ql.d_hat,
            xl.d_hat,
            yl.d_hat,
            zl.d_hat,
        ))


def _design(name: str, position: str):
    def build(*, context: ControllerContext, gains: Gains | None = None,
              attitude_ref_rate: bool = False, yaw_map: str = "paper") -> CascadeUDE:
        return CascadeUDE(name=name, position=position,
                          gains=PRESETS["calibrated"] if gains is None else gains,
                          bounds=context.bounds, nominal=context.nominal, dt_s=context.dt_s,
                          attitude_ref_rate=attitude_ref_rate, yaw_map=yaw_map)  # fmt: skip

    build.__name__ = build.__qualname__ = name
    build.__doc__ = (f"``{name}`` built from a ControllerContext (its bounds, nominal model and "
                     "period): the testbed's factory of this design.")  # fmt: skip
    return build


#: The three designs as factories of the one construction contract
#: (``factory(context=ControllerContext, **params)``, ``controllers.BUILTIN_CONTROLLERS``).
bounded_ude = _design("bounded_ude", "bounded")
ude = _design("ude", "ude")
saturated_ude = _design("saturated_ude", "saturated")
