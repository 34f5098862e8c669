"""UDE terms and the per-axis UDE laws: attitude eq (30), position eq (35), altitude eq (40).

The UDE term.  With the paper's filter G(s) = 1/(T s + 1) (eqs 49-50),
G / (1 - G) = 1 / (T s), so eq (29) is an integral (findings sec 1)::

    u_d(t) = (1/T) [eps(t) - eps(t0) + integral_{t0}^{t} k eps dt],      D_hat = -u_d (25)

with k -> k_b k in the position loop (eq 35; k_b varies in time, so k_b k eps is what is
integrated).  ``UDEIntegral`` implements exactly that, the integral by the right-endpoint
rectangle rule (S_n = S_{n-1} + k_n eps_n dt): it uses the newest sample and is exactly the
discrete D_hat recursion D_hat_n = D_hat_{n-1} - ((eps_n - eps_{n-1}) + k_n eps_n dt) / T.

``UDELiteral`` is the reference implementation of the literal filtered form, eq (28):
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

Per-step code is plain floats: no numpy, no allocation beyond the floats themselves.
"""

from __future__ import annotations

import math


class UDEIntegral:
    """u_d = (1/T)(eps - eps0 + sum k eps dt), right-endpoint rectangles (eq 29, G = 1/(Ts+1))."""

    __slots__ = ("_S", "_dt", "_eps0", "_inv_T", "u_d")

    def __init__(self, *, T: float, dt_s: float) -> None:
        if not T > 0.0:
            raise ValueError(f"T must be > 0, got {T}")
        if not dt_s > 0.0:
            raise ValueError(f"dt_s must be > 0, got {dt_s}")
        self._inv_T = 1.0 / T
        self._dt = dt_s
        self.reset(0.0)

    def reset(self, eps0: float) -> None:
        """Start the integral at t0 with eps(t0) = eps0; u_d(t0) = 0."""
        self._eps0 = eps0
        self._S = 0.0
        self.u_d = 0.0

    def update(self, eps: float, k: float) -> float:
        """One sample: accumulate k eps dt and return u_d (k is k_b k in the position loop)."""
        self._S += k * eps * self._dt
        u_d = self._inv_T * (eps - self._eps0 + self._S)
        self.u_d = u_d
        return u_d

    def update_term(self, eps: float, k_eps: float) -> float:
        """``update`` with the product k eps given (a coupled k_b k eps, yaw_map rotate)."""
        self._S += k_eps * self._dt
        u_d = self._inv_T * (eps - self._eps0 + self._S)
        self.u_d = u_d
        return u_d


class UDELiteral:
    """Reference: the literal eq (28) filter with a discrete eps_dot (slower, for tests)."""

    __slots__ = ("_beta", "_d_hat", "_dt", "_eps_prev", "u_d")

    def __init__(self, *, T: float, dt_s: float) -> None:
        if not T > 0.0:
            raise ValueError(f"T must be > 0, got {T}")
        if not dt_s > 0.0:
            raise ValueError(f"dt_s must be > 0, got {dt_s}")
        self._beta = -math.expm1(-dt_s / T)  # exact ZOH discretisation of 1/(T s + 1)
        self._dt = dt_s
        self.reset(0.0)

    def reset(self, eps0: float) -> None:
        self._eps_prev = eps0
        self._d_hat = 0.0
        self.u_d = 0.0

    def update(self, eps: float, k: float) -> float:
        return self.update_term(eps, k * eps)

    def update_term(self, eps: float, k_eps: float) -> float:
        eps_dot = (eps - self._eps_prev) / self._dt  # backward difference
        self._eps_prev = eps
        w = -eps_dot - k_eps - self.u_d  # eq (28) input, u_d of the previous sample
        self._d_hat += self._beta * (w - self._d_hat)
        u_d = -self._d_hat  # eq (25)
        self.u_d = u_d
        return u_d


UDETerm = UDEIntegral | UDELiteral


def make_ude_term(*, T: float, dt_s: float, literal: bool = False) -> UDETerm:
    """The integral form (default) or the literal eq (28) reference."""
    return UDELiteral(T=T, dt_s=dt_s) if literal else UDEIntegral(T=T, dt_s=dt_s)


class AttitudeUDE:
    """One axis of the UDE attitude controller, eq (30): torque from the Euler-angle error.

    ``update(e, e_dot, eta_r_ddot)`` with e = eta_r - eta (19), e_dot = eta_r_dot - eta_dot
    (20) returns u_eta (N m) and leaves ``eps`` (21) and ``d_hat`` (= -u_d, rad/s^2) behind.
    """

    __slots__ = ("_I", "_k", "_lam", "_term", "d_hat", "eps")

    def __init__(
        self,
        *,
        lambda_: float,
        k: float,
        T: float,
        inertia: float,
        dt_s: float,
        literal: bool = False,
    ) -> None:
        self._lam = lambda_
        self._k = k
        self._I = inertia  # B_eta^-1 (eq 11)
        self._term = make_ude_term(T=T, dt_s=dt_s, literal=literal)
        self.eps = 0.0
        self.d_hat = 0.0

    def reset(self, e: float, e_dot: float) -> None:
        eps0 = self._lam * e + e_dot  # eq (21)
        self._term.reset(eps0)
        self.eps = eps0
        self.d_hat = 0.0

    def update(self, e: float, e_dot: float, eta_r_ddot: float) -> float:
        lam = self._lam
        k = self._k
        eps = lam * e + e_dot  # eq (21)
        u_d = self._term.update(eps, k)  # eq (29)
        self.eps = eps
        self.d_hat = -u_d  # eq (25)
        return self._I * (k * eps + lam * e_dot + eta_r_ddot + u_d)  # eq (30)


class PositionUDE:
    """One axis of the UDE position controller, eq (35) (j = 1, 2) or eq (40) (j = 3).

    ``update(e, e_dot, xi_r_ddot, k_b, inv_B, g_hat)`` with e = xi_r - xi (31),
    e_dot = xi_r_dot - xi_dot (32) returns u_xi and leaves ``eps`` (33) and ``d_hat``
    (= -u_d, m/s^2) behind.  ``inv_B`` is B_xi^-1: m/F for x, y; m for z.
    """

    __slots__ = ("_k", "_lam", "_term", "d_hat", "eps")

    def __init__(
        self, *, lambda_: float, k: float, T: float, dt_s: float, literal: bool = False
    ) -> None:
        self._lam = lambda_
        self._k = k
        self._term = make_ude_term(T=T, dt_s=dt_s, literal=literal)
        self.eps = 0.0
        self.d_hat = 0.0

    def reset(self, e: float, e_dot: float) -> None:
        eps0 = self._lam * e + e_dot  # eq (33)
        self._term.reset(eps0)
        self.eps = eps0
        self.d_hat = 0.0

    @property
    def k(self) -> float:
        return self._k

    def filtered_error(self, e: float, e_dot: float) -> float:
        """eps of eq (33), without updating anything."""
        return self._lam * e + e_dot

    def update_term(
        self, e: float, e_dot: float, xi_r_ddot: float, kbk_eps: float, inv_B: float,
        g_hat: float,
    ) -> float:
        """``update`` with the k_b k eps term given (coupled across axes under yaw_map rotate)."""
        eps = self._lam * e + e_dot  # eq (33)
        u_d = self._term.update_term(eps, kbk_eps)
        self.eps = eps
        self.d_hat = -u_d  # eq (25)
        return inv_B * (g_hat - (kbk_eps + self._lam * e_dot + xi_r_ddot + u_d))

    def law(self, eps: float, e_dot: float, xi_r_ddot: float, k_b: float, u_d: float) -> float:
        """The bracket of eqs (35)/(40) without B: k_b k eps + lambda e_dot + xi_r_ddot + u_d."""
        return k_b * self._k * eps + self._lam * e_dot + xi_r_ddot + u_d

    def update(
        self, e: float, e_dot: float, xi_r_ddot: float, k_b: float, inv_B: float, g_hat: float
    ) -> float:
        k_b_k = k_b * self._k
        eps = self._lam * e + e_dot  # eq (33)
        u_d = self._term.update(eps, k_b_k)  # eq (29) with k -> k_b k: integrates k_b k eps
        self.eps = eps
        self.d_hat = -u_d  # eq (25)
        # eq (35) with lambda * e_dot (the print's lambda * eps_dot is a misprint), eq (40) for z.
        return inv_B * (g_hat - (k_b_k * eps + self._lam * e_dot + xi_r_ddot + u_d))
