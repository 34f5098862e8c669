"""UDE terms and the per-axis UDE laws: attitude eq (30), position eq (35), altitude eq (40).

The UDE term.  With the paper's filter G(s) = 1/(T s + 1) (eqs 49-50),
G / (1 - G) = 1 / (T s), so eq (29) is an integral (findings sec 1)::

    u_d(t) = (1/T) [eps(t) - eps(t0) + integral_{t0}^{t} k eps dt],      D_hat = -u_d (25)

with k -> k_b k in the position loop (eq 35; k_b varies in time, so k_b k eps is what is
integrated).  ``ude_term`` implements exactly that, the integral by the right-endpoint
rectangle rule (S_n = S_{n-1} + k_n eps_n dt): it uses the newest sample and is exactly the
discrete D_hat recursion D_hat_n = D_hat_{n-1} - ((eps_n - eps_{n-1}) + k_n eps_n dt) / T.

The literal filtered form, eq (28), is the reference (``ude_term`` with ``literal`` 1):
D_hat = G * (-eps_dot - k eps - u_d), with eps_dot the backward difference, G discretised
exactly for a zero-order-held input (y_n = y_{n-1} + (1 - exp(-dt/T)) (w_n - y_{n-1})) and
the algebraic loop u_d = -D_hat broken by one sample (u_d_{n-1} inside w_n).  It reduces to
D_hat_n = D_hat_{n-1} - c ((eps_n - eps_{n-1}) + k_n eps_n dt) / T with
c = (1 - exp(-dt/T)) T / dt = 1 - dt/(2T) + O((dt/T)^2): the two forms are the same discrete
filter up to that gain factor, and agree as dt -> 0 (tests/test_controllers_ude.py).

The laws (B_eta = 1/I; B_xi1 = B_xi2 = F/m, B_xi3 = 1/m; g_hat = (0, 0, g))::

    u_eta = B^-1 [k eps + lambda e_dot + eta_r_ddot + u_d]                          (30)
    u_xi  = B^-1 g_hat - B^-1 [k_b k eps + lambda e_dot + xi_r_ddot + u_d]          (35), (40)

Eq (35) is printed with ``lambda * eps_dot``; "following the similar design process" of
eqs (22)-(24) gives ``lambda * e_dot`` (the term that cancels lambda e_dot in
eps_dot = lambda e_dot + xi_r_ddot - xi_ddot).  We implement lambda * e_dot and treat the
print as a misprint (docs/gains.md).

Per-step code is pure functions on plain floats (state in, new state out), compiled by
``mambo_sim.fast`` when numba is there and the same bits as plain CPython: see
``controllers.cascade``.
"""

from __future__ import annotations


def ude_term(
    literal: float, a: float, b: float, eps: float, k_eps: float, dt: float, c: float
) -> tuple[float, float, float]:
    """One sample of a UDE channel: returns the channel's new (a, b) and u_d (D_hat = -u_d).

    ``k_eps`` is the product k eps (k_b k eps in the position loop, eq 35, where yaw_map
    rotate couples the axes).  Integral form (``literal`` 0): a = S, b = eps(t0), c = 1/T;
    S_n = S_{n-1} + k eps_n dt and u_d = (eps - eps0 + S) / T (eq 29, G = 1/(Ts + 1)).
    Literal eq (28) form (``literal`` 1, a reference): a = eps_{n-1}, b = D_hat,
    c = 1 - exp(-dt/T); D_hat += c (w - D_hat) with w = -eps_dot - k eps - u_d_{n-1}.
    """
    if literal == 0.0:
        S = a + k_eps * dt
        return S, b, c * (eps - b + S)
    eps_dot = (eps - a) / dt  # backward difference
    w = -eps_dot - k_eps - (-b)  # eq (28) input, u_d of the previous sample (= -D_hat)
    d_hat = b + c * (w - b)
    return eps, d_hat, -d_hat  # eq (25)


def ude_start(literal: float, eps0: float) -> tuple[float, float]:
    """A channel's (a, b) at t0 (u_d(t0) = 0): (0, eps0) integral, (eps0, 0) literal."""
    if literal == 0.0:
        return 0.0, eps0
    return eps0, 0.0


def attitude_axis(
    literal: float,
    a: float,
    b: float,
    lam: float,
    k: float,
    c: float,
    inertia: float,
    e: float,
    e_dot: float,
    eta_r_ddot: float,
    dt: float,
) -> tuple:
    """One axis of the UDE attitude controller, eq (30): returns (a, b, eps, u_d, u_eta).

    e = eta_r - eta (19), e_dot = eta_r_dot - eta_dot (20); ``inertia`` is B_eta^-1 (eq 11);
    (a, b) the channel's UDE state (``ude_term``); eps is eq (21), D_hat = -u_d (25).
    """
    eps = lam * e + e_dot  # eq (21)
    a, b, u_d = ude_term(literal, a, b, eps, k * eps, dt, c)  # eq (29)
    return a, b, eps, u_d, inertia * (k * eps + lam * e_dot + eta_r_ddot + u_d)  # eq (30)


def position_axis(
    literal: float,
    a: float,
    b: float,
    lam: float,
    c: float,
    eps: float,
    k_eps: float,
    e_dot: float,
    xi_r_ddot: float,
    inv_B: float,
    g_hat: float,
    dt: float,
) -> tuple:
    """One axis of the UDE position controller, eq (35) (j = 1, 2) or eq (40) (j = 3).

    eps = lambda e + e_dot (33) with e = xi_r - xi (31), e_dot = xi_r_dot - xi_dot (32);
    ``k_eps`` = k_b k eps (k_b = 1 for z and the traditional design; a coupled sum under
    yaw_map rotate), ``inv_B`` = B_xi^-1 (m/F for x, y; m for z), ``g_hat`` = 0 for x, y and
    g for z.  Returns (a, b, u_d, u_xi); D_hat = -u_d (25).
    """
    a, b, u_d = ude_term(literal, a, b, eps, k_eps, dt, c)  # eq (29) with k -> k_b k
    # eq (35) with lambda * e_dot (the print's lambda * eps_dot is a misprint), eq (40) for z.
    return a, b, u_d, inv_B * (g_hat - (k_eps + lam * e_dot + xi_r_ddot + u_d))
