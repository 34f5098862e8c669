"""The cascade of Fig. 2 as three stages: altitude (40), position (33)-(39), attitude (30).

``controllers.cascade.cascade_step`` is these three composed, in this order (its docstring
gives the reasons):

1. ``altitude_loop``: eq (40), the collective thrust F (N);
2. ``position_loop``: eq (35) for x and y with B = F/m of this step's F, then the bounded
   integrators (38)-(39) (or the plain / saturated map) and eqs (36)-(37): the attitude
   references phi_r, theta_r (rad) and their rates (rad/s);
3. ``attitude_loop``: eq (30) on the three axes, the body torques (N m, FRD).

A controller that replaces one stage keeps the others: docs/api.md flies a plug-in whose
position loop is a PD and whose altitude and attitude loops are these.  Every stage is a
pure function on plain floats and tuples (numba compiles it with CPython's bits, see
``controllers.cascade``) of the cascade's constants ``P`` (``CascadeParams``, built by
``cascade.cascade_params``; each stage reads the fields it uses by name), its own part of the
controller state, the ``State`` and ``Reference`` records (or plain tuples in their field
order), and returns its new state part first:

* altitude: ``Cz = (a_z, b_z)``, the z channel's UDE state (``controllers.ude.ude_term``);
* position: ``Cxy`` (``POSITION_STATE_FIELDS``, 18 floats): the x and y UDE channels, then
  the x and y bounded integrators (``controllers.bounded.BOUNDED_FIELDS``);
* attitude: ``Ceta = (a_phi, b_phi, a_theta, b_theta, a_psi, b_psi)``.

The ``*_start`` functions give each part at t0 (u_d(t0) = 0, eq 29): ``cascade_reset`` is
them composed.  Frames: NED world, FRD body, Z-Y-X Euler angles (``controllers.base``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from controllers.bounded import (
    BOUNDED_FIELDS,
    BOUNDED_PARAMS,
    bounded_advance,
    bounded_rate,
    bounded_reset,
)
from controllers.ude import attitude_axis, position_axis, ude_start

_TWO_PI = 2.0 * math.pi
_PI = math.pi  # = _TWO_PI / 2 exactly


class CascadeParams(NamedTuple):
    """``P``: the cascade's constants, built once by ``controllers.cascade.cascade_params``
    (the only place that fills them) and read by attribute, each stage reading its own.

    Symbols as the paper's (Table I, eqs 21-40): index 1, 2, 3 of eta is phi, theta, psi and
    of xi is x, y, z (NED world); torques about the FRD body axes.  Flags are 1.0 / 0.0 (all
    fields are floats: the Batch holds one row of them per variant, ``campaigns.batch``).  The
    UDE constant ``c_*`` is 1/T (1/s) for the integral form, 1 - exp(-dt/T) (-) for the
    literal one.  ``bx_*`` / ``by_*``: the x and y bounded integrators'
    ``controllers.bounded.BOUNDED_PARAMS`` (u_b per rad of reference: eqs 36-37)."""

    m: float  # kg, nominal mass (B = F/m, eqs 15, 35; eq 40)
    g: float  # m/s^2, gravity along NED +z (g_hat of eq 40)
    F_floor: float  # N, the floor of F in B = F/m (0.1 m g: no division by a free fall's 0)
    dt: float  # s, the control period
    K_x: float  # -, u_b1 per rad of theta_r (eq 36)
    K_y: float  # -, u_b2 per rad of -phi_r (eq 37)
    phi_max: float  # rad, the roll reference bound
    theta_max: float  # rad, the pitch reference bound
    bounded: float  # flag: eqs (38)-(39) (bounded_ude, rate_bounded_ude)
    clip: float  # flag: the references clipped to the bounds (saturated_ude)
    ref_rate: float  # flag: closed-form attitude reference rates (bounded designs only)
    literal: float  # flag: the literal eq (28) filter in every UDE term
    rotate: float  # flag: yaw_map rotate (not the paper's; controllers.cascade)
    lam_phi: float  # 1/s, lambda_eta1 (eq 21)
    k_phi: float  # 1/s, k_eta1 (eq 30)
    c_phi: float  # 1/s (literal: -), the UDE constant of T_eta1
    I_x: float  # kg m^2, nominal inertia about x_B (FRD)
    lam_theta: float  # 1/s, lambda_eta2
    k_theta: float  # 1/s, k_eta2
    c_theta: float  # 1/s (literal: -), of T_eta2
    I_y: float  # kg m^2, about y_B (FRD)
    lam_psi: float  # 1/s, lambda_eta3
    k_psi: float  # 1/s, k_eta3
    c_psi: float  # 1/s (literal: -), of T_eta3
    I_z: float  # kg m^2, about z_B (FRD)
    lam_x: float  # 1/s, lambda_xi1 (eq 33), NED x (north)
    k_x: float  # 1/s, k_xi1 (eq 35)
    c_x: float  # 1/s (literal: -), of T_xi1
    lam_y: float  # 1/s, lambda_xi2, NED y (east)
    k_y: float  # 1/s, k_xi2
    c_y: float  # 1/s (literal: -), of T_xi2
    lam_z: float  # 1/s, lambda_xi3, NED z (down)
    k_z: float  # 1/s, k_xi3 (eq 40)
    c_z: float  # 1/s (literal: -), of T_xi3
    bx_u_max: float  # -, u_xi1max = theta_max K_x (Sec. III-C)
    bx_inv_u_max: float  # -, 1 / u_xi1max
    bx_c1: float  # 1/s, c1_xi1 (eq 38)
    bx_c2: float  # 1/s, c2_xi1 (eq 38)
    bx_k_b_floor: float  # -, the floor of k_b1 (0: the paper's)
    bx_rate_max: float  # 1/s in u_b units, the rate bound of u_b1 (inf: off)
    bx_a_sat: float  # -, the input clip of the rate-bounded design (inf: off)
    by_u_max: float  # -, u_xi2max = phi_max K_y
    by_inv_u_max: float  # -
    by_c1: float  # 1/s, c1_xi2
    by_c2: float  # 1/s, c2_xi2
    by_k_b_floor: float  # -
    by_rate_max: float  # 1/s in u_b units (inf: off)
    by_a_sat: float  # - (inf: off)


if CascadeParams._fields[-14:] != (
    *(f"bx_{f}" for f in BOUNDED_PARAMS),
    *(f"by_{f}" for f in BOUNDED_PARAMS),
):
    raise ImportError("controllers.bounded: BOUNDED_PARAMS changed (CascadeParams)")


def bounded_x_params(P: CascadeParams) -> tuple:
    """The x integrator's ``controllers.bounded.BOUNDED_PARAMS`` out of ``P``."""
    return (
        P.bx_u_max,
        P.bx_inv_u_max,
        P.bx_c1,
        P.bx_c2,
        P.bx_k_b_floor,
        P.bx_rate_max,
        P.bx_a_sat,
    )


def bounded_y_params(P: CascadeParams) -> tuple:
    """The y integrator's ``controllers.bounded.BOUNDED_PARAMS`` out of ``P``."""
    return (
        P.by_u_max,
        P.by_inv_u_max,
        P.by_c1,
        P.by_c2,
        P.by_k_b_floor,
        P.by_rate_max,
        P.by_a_sat,
    )


#: ``Cxy``, the position loop's state: UDE (a, b) of x and y, then the bounded integrators.
POSITION_STATE_FIELDS = (
    "a_x",
    "b_x",
    "a_y",
    "b_y",
    *(f"bx_{f}" for f in BOUNDED_FIELDS),
    *(f"by_{f}" for f in BOUNDED_FIELDS),
)
#: What ``position_loop`` returns after ``Cxy``: the attitude references (rad, rad/s) the
#: attitude loop takes, then the position loop's ``UDESignals`` (d_x = -u_d_x: D_hat, eq 25).
POSITION_OUTPUT_FIELDS = (
    "phi_r",
    "theta_r",
    "phi_r_dot",
    "theta_r_dot",
    "u_xi1",
    "u_xi2",
    "u_b1",
    "u_b2",
    "k_b1",
    "k_b2",
    "eps_x",
    "eps_y",
    "u_d_x",
    "u_d_y",
)
#: What ``attitude_loop`` returns after ``Ceta``: the torques (N m, FRD), then its signals.
ATTITUDE_OUTPUT_FIELDS = (
    "tau_phi",
    "tau_theta",
    "tau_psi",
    "eps_phi",
    "eps_theta",
    "eps_psi",
    "u_d_phi",
    "u_d_theta",
    "u_d_psi",
)


def remainder_2pi(x: float) -> float:
    """``math.remainder(x, 2 pi)`` exactly (IEEE remainder, |result| <= pi).

    r = fmod(x, 2 pi) is exact; for x > 0 it is ``x % 2pi`` (numba has no ``math.fmod``,
    and ``%`` on positive operands is fmod in CPython and numba alike), for x < 0
    -((-x) % 2pi), and x itself for zeros (and NaN).  r -+ 2 pi is exact for
    pi < |r| < 2 pi (Sterbenz).  On an exact tie
    (|r| == pi) the even quotient decides: x - r is q 2pi exactly in the reals, so the
    rounded quotient is q.
    """
    if x > 0.0:
        r = x % _TWO_PI
    elif x < 0.0:
        r = -((-x) % _TWO_PI)
    else:
        r = x
    if r > _PI:
        return r - _TWO_PI
    if r < -_PI:
        return r + _TWO_PI
    if r == _PI or r == -_PI:
        q = round((x - r) / _TWO_PI)
        if q % 2 != 0:
            return -r
    return r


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


def altitude_start(P: CascadeParams, state: tuple, ref: tuple) -> tuple[tuple[float, float], float]:
    """``(Cz, F0)`` at t0: the z channel's UDE state and the thrust (N) of eq (40) with
    u_d(t0) = 0, which the position loop's references at t0 take as B = F0/m."""
    _, _, z, _, _, vz, _, _, _, _, _, _, _, _, _ = state
    _, _, z_r, _, _, vz_r, _, _, az_r, _, _, _ = ref
    evz = vz_r - vz
    eps_z = P.lam_z * (z_r - z) + evz  # eq (33)
    F0 = P.m * (P.g - (1.0 * P.k_z * eps_z + P.lam_z * evz + az_r + 0.0))
    return ude_start(P.literal, eps_z), F0


def altitude_loop(
    P: CascadeParams, Cz: tuple, state: tuple, ref: tuple
) -> tuple[tuple[float, float], float, float, float]:
    """Eq (40) with k_b = 1, B = 1/m, g_hat = g: returns (Cz, F, eps_z, u_d_z).

    F (N) is the thrust along -z_B; eps_z (m/s) is eq (33), D_hat_z = -u_d_z (m/s^2)."""
    a_z, b_z = Cz
    _, _, z, _, _, vz, _, _, _, _, _, _, _, _, _ = state
    _, _, z_r, _, _, vz_r, _, _, az_r, _, _, _ = ref
    e_dot_z = vz_r - vz
    eps_z = P.lam_z * (z_r - z) + e_dot_z  # eq (33)
    a_z, b_z, u_d_z, F = position_axis(
        P.literal, a_z, b_z, P.lam_z, P.c_z, eps_z, P.k_z * eps_z, e_dot_z, az_r, P.m, P.g, P.dt
    )
    return (a_z, b_z), F, eps_z, u_d_z


def position_start(P: CascadeParams, state: tuple, ref: tuple, F0: float) -> tuple[tuple, tuple]:
    """``(Cxy, (phi_r, theta_r, phi_r_dot, theta_r_dot))`` at t0: UDE terms at zero with
    eps(t0) from this state (eq 29), the bounded integrators on the ellipse at
    (u_b, k_b) = (0, 1) (findings sec 4), the references of the laws at t0 with u_d = 0 and
    B = F0/m (``altitude_start``)."""
    x, y, _, vx, vy, _, _, _, psi, _, _, _, _, _, _ = state
    x_r, y_r, _, vx_r, vy_r, _, ax_r, ay_r, _, _, _, _ = ref
    ex, ey = x_r - x, y_r - y
    evx, evy = vx_r - vx, vy_r - vy
    eps_x = P.lam_x * ex + evx  # eq (33)
    eps_y = P.lam_y * ey + evy
    inv_B = P.m / (F0 if P.F_floor < F0 else P.F_floor)
    u_xi1 = -inv_B * (1.0 * P.k_x * eps_x + P.lam_x * evx + ax_r + 0.0)
    u_xi2 = -inv_B * (1.0 * P.k_y * eps_y + P.lam_y * evy + ay_r + 0.0)
    if P.rotate != 0.0:
        u_xi1, u_xi2 = body_from_world(math.cos(psi), math.sin(psi), u_xi1, u_xi2)
    prm_x = bounded_x_params(P)
    prm_y = bounded_y_params(P)
    stx = bounded_reset(prm_x, 0.0, 1.0)
    sty = bounded_reset(prm_y, 0.0, 1.0)
    if P.bounded != 0.0:
        theta_r = stx[4] / P.K_x
        phi_r = -sty[4] / P.K_y
        if P.ref_rate != 0.0:
            theta_r_dot = bounded_rate(prm_x, stx, u_xi1) / P.K_x
            phi_r_dot = -bounded_rate(prm_y, sty, u_xi2) / P.K_y
        else:
            theta_r_dot = 0.0
            phi_r_dot = 0.0
    else:
        theta_r = u_xi1 / P.K_x
        phi_r = -u_xi2 / P.K_y
        if P.clip != 0.0:
            theta_r = min(P.theta_max, max(-P.theta_max, theta_r))
            phi_r = min(P.phi_max, max(-P.phi_max, phi_r))
        theta_r_dot = 0.0
        phi_r_dot = 0.0
    a_x, b_x = ude_start(P.literal, eps_x)
    a_y, b_y = ude_start(P.literal, eps_y)
    return (a_x, b_x, a_y, b_y, *stx, *sty), (phi_r, theta_r, phi_r_dot, theta_r_dot)


def position_loop(
    P: CascadeParams, Cxy: tuple, state: tuple, ref: tuple, F: float
) -> tuple[tuple, tuple]:
    """The paper's position loop: returns (``Cxy``, ``POSITION_OUTPUT_FIELDS``).

    Eq (35) for x and y with B = F/m (F of this step, floored at 0.1 m g), k -> k_b k with
    k_b the integrators' value at t_n; then, bounded, the integrators (38)-(39) advance over
    dt with u_xi(t_n) held and theta_r = u_b1 / K_x (36), phi_r = -u_b2 / K_y (37); plain,
    theta_r = u_xi1 / K_x, phi_r = -u_xi2 / K_y, clipped to the bounds when saturated.  The
    reference rates are 0 unless ``attitude_ref_rate`` (bounded: the closed form from eq 38).
    yaw_map rotate: ``controllers.cascade``'s docstring.
    """
    (a_x, b_x, a_y, b_y, sx0, sx1, sx2, sx3, sx4, sx5, sx6, sy0, sy1, sy2, sy3, sy4, sy5, sy6) = Cxy
    x, y, _, vx, vy, _, _, _, psi, _, _, _, _, _, _ = state
    x_r, y_r, _, vx_r, vy_r, _, ax_r, ay_r, _, _, _, _ = ref
    stx = (sx0, sx1, sx2, sx3, sx4, sx5, sx6)
    sty = (sy0, sy1, sy2, sy3, sy4, sy5, sy6)

    # Eq (35): B = F/m (floored), k -> k_b k, g_hat = 0.
    inv_B = P.m / (F if P.F_floor < F else P.F_floor)
    if P.bounded != 0.0:
        k_b1 = sx5
        k_b2 = sy5
    else:
        k_b1 = 1.0
        k_b2 = 1.0
    e_dot_x = vx_r - vx
    eps_x = P.lam_x * (x_r - x) + e_dot_x
    e_dot_y = vy_r - vy
    eps_y = P.lam_y * (y_r - y) + e_dot_y
    c_psi = 1.0
    s_psi = 0.0
    if P.rotate != 0.0:
        c_psi = math.cos(psi)
        s_psi = math.sin(psi)
    if P.rotate != 0.0 and P.bounded != 0.0:
        # k_b k eps with K_b = R diag(k_b1, k_b2) R^T (controllers.cascade's docstring).
        kxx, kxy, kyy = k_b_world(c_psi, s_psi, k_b1, k_b2)
        t_x = kxx * P.k_x * eps_x + kxy * P.k_x * eps_y
        t_y = kyy * P.k_y * eps_y + kxy * P.k_y * eps_x
    else:
        t_x = k_b1 * P.k_x * eps_x
        t_y = k_b2 * P.k_y * eps_y
    a_x, b_x, u_d_x, u_xi1 = position_axis(
        P.literal, a_x, b_x, P.lam_x, P.c_x, eps_x, t_x, e_dot_x, ax_r, inv_B, 0.0, P.dt
    )
    a_y, b_y, u_d_y, u_xi2 = position_axis(
        P.literal, a_y, b_y, P.lam_y, P.c_y, eps_y, t_y, e_dot_y, ay_r, inv_B, 0.0, P.dt
    )
    if P.rotate != 0.0:
        v1, v2 = body_from_world(c_psi, s_psi, u_xi1, u_xi2)
    else:
        v1 = u_xi1
        v2 = u_xi2

    # Position output -> attitude references.
    if P.bounded != 0.0:
        stx = bounded_advance(bounded_x_params(P), stx, v1, P.dt)  # (38)-(39)
        sty = bounded_advance(bounded_y_params(P), sty, v2, P.dt)
        u_b1 = stx[4]
        u_b2 = sty[4]
        k_b1 = stx[5]
        k_b2 = sty[5]
        theta_r = u_b1 / P.K_x  # eq (36)
        phi_r = -u_b2 / P.K_y  # eq (37)
        if P.ref_rate != 0.0:
            theta_r_dot = stx[6] / P.K_x  # closed form from eq (38)
            phi_r_dot = -sty[6] / P.K_y
        else:
            theta_r_dot = 0.0
            phi_r_dot = 0.0
    else:
        u_b1 = v1
        u_b2 = v2
        theta_r = v1 / P.K_x
        phi_r = -v2 / P.K_y
        if P.clip != 0.0:
            tm = P.theta_max
            pm = P.phi_max
            theta_r = tm if theta_r > tm else (-tm if theta_r < -tm else theta_r)
            phi_r = pm if phi_r > pm else (-pm if phi_r < -pm else phi_r)
        theta_r_dot = 0.0
        phi_r_dot = 0.0
    return (a_x, b_x, a_y, b_y, *stx, *sty), (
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
    )


def attitude_start(
    P: CascadeParams,
    state: tuple,
    ref: tuple,
    phi_r: float,
    theta_r: float,
    phi_r_dot: float,
    theta_r_dot: float,
) -> tuple:
    """``Ceta`` at t0: the three UDE terms at zero with eps(t0) of eq (21) from this state
    and these references (rad, rad/s)."""
    _, _, _, _, _, _, phi, theta, psi, phi_dot, theta_dot, psi_dot, _, _, _ = state
    _, _, _, _, _, _, _, _, _, psi_r, psi_r_dot, _ = ref
    eps_p = P.lam_phi * (phi_r - phi) + (phi_r_dot - phi_dot)  # eq (21)
    eps_t = P.lam_theta * (theta_r - theta) + (theta_r_dot - theta_dot)
    eps_s = P.lam_psi * remainder_2pi(psi_r - psi) + (psi_r_dot - psi_dot)
    a_p, b_p = ude_start(P.literal, eps_p)
    a_t, b_t = ude_start(P.literal, eps_t)
    a_s, b_s = ude_start(P.literal, eps_s)
    return (a_p, b_p, a_t, b_t, a_s, b_s)


def attitude_loop(
    P: CascadeParams,
    Ceta: tuple,
    state: tuple,
    ref: tuple,
    phi_r: float,
    theta_r: float,
    phi_r_dot: float,
    theta_r_dot: float,
) -> tuple[tuple, tuple]:
    """Eq (30) per axis: returns (``Ceta``, ``ATTITUDE_OUTPUT_FIELDS``).

    Roll and pitch track phi_r, theta_r (rad) with rates phi_r_dot, theta_r_dot (rad/s) and
    second derivatives 0; yaw tracks the reference's psi, psi_dot, psi_ddot, its error
    wrapped to [-pi, pi].  Torques in N m about the FRD body axes."""
    a_p, b_p, a_t, b_t, a_s, b_s = Ceta
    _, _, _, _, _, _, phi, theta, psi, phi_dot, theta_dot, psi_dot, _, _, _ = state
    _, _, _, _, _, _, _, _, _, psi_r, psi_r_dot, psi_r_ddot = ref
    a_p, b_p, eps_p, u_d_p, tau_phi = attitude_axis(
        P.literal,
        a_p,
        b_p,
        P.lam_phi,
        P.k_phi,
        P.c_phi,
        P.I_x,
        phi_r - phi,
        phi_r_dot - phi_dot,
        0.0,
        P.dt,
    )
    a_t, b_t, eps_t, u_d_t, tau_theta = attitude_axis(
        P.literal,
        a_t,
        b_t,
        P.lam_theta,
        P.k_theta,
        P.c_theta,
        P.I_y,
        theta_r - theta,
        theta_r_dot - theta_dot,
        0.0,
        P.dt,
    )
    a_s, b_s, eps_s, u_d_s, tau_psi = attitude_axis(
        P.literal,
        a_s,
        b_s,
        P.lam_psi,
        P.k_psi,
        P.c_psi,
        P.I_z,
        remainder_2pi(psi_r - psi),
        psi_r_dot - psi_dot,
        psi_r_ddot,
        P.dt,
    )
    return (a_p, b_p, a_t, b_t, a_s, b_s), (
        tau_phi,
        tau_theta,
        tau_psi,
        eps_p,
        eps_t,
        eps_s,
        u_d_p,
        u_d_t,
        u_d_s,
    )
