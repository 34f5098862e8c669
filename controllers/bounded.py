"""The bounded virtual output of eqs (38)-(39), integrated so the bound holds exactly.

Eqs (38)-(39), per horizontal axis j, with a = u_b / u_max and a_xi = u_xi / u_max::

    u_b'  = -c1 u_b (a^2 + k_b^2 - 1) - c2 k_b^2 (u_b - u_xi)            (38)
    k_b'  = -c1 k_b (a^2 + k_b^2 - 1) + c2 u_b k_b (u_b - u_xi) / u_max^2 (39)

Written for v = (a, k_b) they are exactly a radial logistic flow plus a pure rotation::

    v' = -c1 (|v|^2 - 1) v + omega * (-k_b, a),    omega = c2 k_b (a - a_xi)

so with v = r (cos alpha, sin alpha), alpha in [0, pi] (k_b >= 0 is invariant):

    r'     = -c1 r (r^2 - 1)                                  (closed form, logistic in r^2)
    alpha' = c2 r sin(alpha) (r cos(alpha) - a_xi)

The angular equation is stiff in alpha (rate c2 * a_xi, thousands per second for a 1 m step,
findings sec 4), and alpha = 0 is absorbing (findings sec 7).  Both problems go away in the
coordinate sigma defined by cos(alpha) = tanh(sigma), sin(alpha) = sech(sigma) (the
Gudermannian, sigma = atanh(a / r))::

    a = r tanh(sigma),   k_b = r sech(sigma),   sigma' = c2 r (a_xi - r tanh(sigma))

This is a scalar ODE on the whole real line whose right-hand side f is *decreasing* in
sigma (f' = -c2 r^2 sech^2 sigma, between -c2 r^2 and 0).  So:

* the bound is structural: |u_b| = u_max r |tanh sigma| <= u_max r and
  (u_b/u_max)^2 + k_b^2 = r^2 whatever sigma is; r follows its exact closed form, which
  never leaves [min(r0, 1), max(r0, 1)], so starting on the ellipse (u_b = 0, k_b = 1,
  r = 1) the state stays exactly on it;
* the stiffness left is at most c2 r^2 (50 /s with Table I), not c2 * a_xi: a huge input
  only makes sigma drift linearly, which any one-step method integrates well;
* latch-up is visible and exact: while a_xi > r, sigma grows like c2 r (a_xi - r) t, and
  k_b = r sech(sigma) is ~ 2 r exp(-|sigma|); sigma keeps the memory even when k_b
  underflows to 0.0 in floating point, so recovery takes the time exact arithmetic says
  it takes (findings sec 7) instead of never.

Discretisation of one step of length h with u_xi held (zero-order hold):

* r^2 from its closed form s(t) = s0 / (s0 + (1 - s0) exp(-2 c1 t)), evaluated at the
  half step (used in the angular step) and at the end (Strang-type splitting; exact when
  r = 1, which is the paper's case);
* sigma by one implicit-midpoint step, sigma1 = sigma0 + h f((sigma0 + sigma1) / 2),
  second order and A-stable; because f is decreasing the implicit equation has exactly one
  root, bracketed by sigma0 and the explicit-Euler point sigma0 + h f(sigma0), and a
  safeguarded Newton iteration (bisection if Newton leaves the bracket) finds it, usually
  with one new tanh per step;
* then clamped so it does not pass the fixed point sigma* = atanh(a_xi / r) when
  |a_xi| < r: the exact flow of a scalar autonomous ODE with decreasing f cannot cross it.
  When h c2 r^2 > 1 the step is split into equal sub-steps so that h_sub c2 r^2 <= 1
  (never with Table I's c2 = 50 at dt <= 20 ms), which keeps the midpoint rule's linear
  amplification in [1/3, 1] (no ringing around sigma*).

Accuracy against Radau (rtol 1e-10) with c1 = 100, c2 = 50, a 12 deg bound and step inputs
(tests/test_controllers_bounded.py): max |u_b error| 3e-4 u_max at 1 ms for inputs up to
2 u_max, 3e-3 u_max for inputs of 20 u_max (the sub-millisecond sweep through the bound),
second-order convergence.

Optional latch-up remedy ``k_b_floor`` (0.0 = the paper, off): sigma is kept in
[-sigma_f, sigma_f] with r sech(sigma_f) = k_b_floor, i.e. the state is rotated back along
the ellipse so that k_b >= k_b_floor.  That caps the memory of a saturation and so the
recovery time; it also caps |u_b| at u_max * sqrt(1 - k_b_floor^2) on the ellipse.

The rate-bounded design (``rate_bounded_ude``; not the paper's).  Two options change the
flow, both off (inf) for the paper's designs, where every operation above is unchanged:

* ``rate_max`` (u_b per second; the cascade sets w_max K_x, w_max K_y, so that
  |d theta_r/dt|, |d phi_r/dt| <= w_max): the rotation term of eqs (38)-(39) is scaled by
  rho in (0, 1], v' = -c1 (|v|^2 - 1) v + rho omega (-k_b, a), rho the largest value with
  |u_b'| <= rate_max.  On the ellipse the radial term is zero and u_b' = rho * (eq 38), so
  the rate bound is |u_b'| <= rate_max exactly, and the state stays on the ellipse.  In
  sigma: sigma' = rho c2 r (a_xi - r tanh sigma), the same fixed points, approached more
  slowly.  Discretised: the step above is taken, and if it moved u_b by more than
  rate_max dt the state is moved back along the ellipse to u_b0 +- rate_max dt
  (``bounded_rate_limit``): sigma = atanh(u_b / (u_max r)).  That is the exact flow while
  the limit is active over the whole step, a first-order one on the step where it ends.
  So both bounds hold at every step by construction: |u_b| = u_max r |tanh sigma| <= u_max
  and |u_b(t_n+1) - u_b(t_n)| <= rate_max dt; and what is flown is the state (u_b, k_b)
  itself: no clip after the integrator, so nothing winds up behind a limit (the k_b of
  eq 35 is the k_b of the reference that is flown).  ``u_b_dot`` (the closed-form
  reference rate fed to eq 30, findings sec 6) is rho * (eq 38) at the new state: eq (38)
  clipped to +-rate_max, the rate of the flow that is integrated.
* ``a_sat`` = sqrt(1 - k_b_min^2) (``k_b_min`` > 0), the anti-latch remedy of the
  rate-bounded design: the integrator follows u_xi clipped to +-a_sat u_max.  Argument
  from the sigma form: the latch is sigma's memory, which grows like c2 r (a_xi - r) t
  while a_xi > r.  With |a_xi| <= a_sat < 1 = r the right-hand side of sigma is negative
  beyond sigma* = atanh(a_sat) (and positive below -sigma*), and the step never crosses a
  fixed point, so |sigma| <= atanh(a_sat) for ever: k_b = sech(sigma) >= sqrt(1 - a_sat^2)
  = k_b_min, the same invariant set as the ``k_b_floor`` clamp, and the same bound on the
  recovery (sigma starts back from at most atanh(a_sat)).  Unlike the clamp, the state
  still follows eqs (38)-(39) exactly (with the clipped input), so eq (38)'s u_b_dot is
  the true derivative: at the clamp, u_b is held while eq (38) still reports
  c2 k_b_floor^2 (u_xi - u_b) (12 u_max/s for u_xi = 100 u_max), which the closed-form
  reference rate would feed to eq 30 and which breaks the rate bound's bookkeeping.  The
  limit is approached along the flow (no corner in u_b), and |u_b| <= a_sat u_max: the
  price is the same tilt margin as the floor's (11.985 deg for 12 deg at k_b_min = 0.05).
  The UDE integral of eq (35) still sees k_b >= k_b_min, so it keeps integrating slowly
  while the demand is beyond the bound (it is the paper's k_b-scaled anti-windup, weakened
  to k_b_min).

The per-step math is pure functions on float tuples (``bounded_reset``, ``bounded_advance``,
``bounded_rate``; state ``BOUNDED_FIELDS``, constants ``BOUNDED_PARAMS``), the one copy that
the cascade calls, ``mambo_sim.fast`` compiles and ``BoundedIntegrator`` wraps.
"""

from __future__ import annotations

import math

# |sigma| above which cosh overflows; sech(sigma) = 2 exp(-|sigma|) to double precision there.
SIGMA_COSH_MAX = 700.0

#: One axis's state: the coordinate sigma = atanh(a / r), tanh(sigma), s = r^2, the floor's
#: sigma limit, and the outputs u_b, k_b, u_b_dot (eq 38 at the state).
BOUNDED_FIELDS = ("sigma", "th", "s", "sigma_f", "u_b", "k_b", "u_b_dot")
#: One axis's constants.
#: ``rate_max`` (u_b units per second; inf: off) and ``a_sat`` (inf: off) are the
#: rate-bounded design's (``bounded_rate_limit``, ``bounded_input``).
BOUNDED_PARAMS = ("u_max", "inv_u_max", "c1", "c2", "k_b_floor", "rate_max", "a_sat")


def bounded_params(
    u_max: float,
    c1: float,
    c2: float,
    k_b_floor: float = 0.0,
    rate_max: float = math.inf,
    k_b_min: float = 0.0,
) -> tuple:
    """One axis's constants (``BOUNDED_PARAMS``); ``k_b_min`` > 0 turns into ``a_sat``."""
    a_sat = math.sqrt(1.0 - k_b_min * k_b_min) if k_b_min > 0.0 else math.inf
    return (
        float(u_max),
        1.0 / float(u_max),
        float(c1),
        float(c2),
        float(k_b_floor),
        float(rate_max),
        a_sat,
    )


def bounded_floor_limit(floor: float, r: float) -> float:
    """sigma_f with r sech(sigma_f) = k_b_floor (inf when there is no floor)."""
    if floor <= 0.0:
        return math.inf
    if r <= floor:
        return 0.0
    return math.acosh(r / floor)


def bounded_reset(prm: tuple, u_b0: float, k_b0: float) -> tuple:
    """The state (``BOUNDED_FIELDS``) at (u_b0, k_b0), with u_b_dot for u_xi = 0.

    ``prm`` is ``BOUNDED_PARAMS``; k_b0 > 0 (the caller checks).
    """
    u_max, inv_u_max, c1, c2, floor, _, _ = prm
    a0 = u_b0 * inv_u_max
    s0 = a0 * a0 + k_b0 * k_b0
    if s0 == 1.0 or abs(s0 - 1.0) <= 1e-15:
        s0 = 1.0  # on the ellipse: keep r exactly 1 so the radial part is the identity
    r0 = math.sqrt(s0)
    sigma = math.atanh(a0 / r0)
    sigma_f = bounded_floor_limit(floor, r0)
    if sigma > sigma_f:
        sigma = sigma_f
    elif sigma < -sigma_f:
        sigma = -sigma_f
    th = math.tanh(sigma)
    a_sig = abs(sigma)
    sech = 1.0 / math.cosh(sigma) if a_sig < SIGMA_COSH_MAX else 2.0 * math.exp(-a_sig)
    u_b = u_max * r0 * th
    k_b = r0 * sech
    u_b_dot = -c1 * u_b * (s0 - 1.0) - c2 * k_b * k_b * (u_b - 0.0)
    return sigma, th, s0, sigma_f, u_b, k_b, u_b_dot


def bounded_input(prm: tuple, u_xi: float) -> float:
    """The input the integrator follows: ``u_xi``, or with ``a_sat`` finite (the
    rate-bounded design's anti-latch remedy) ``u_xi`` clipped to +-a_sat u_max."""
    a_sat = prm[6]
    if a_sat < math.inf:
        lim = a_sat * prm[0]
        if u_xi > lim:
            return lim
        if u_xi < -lim:
            return -lim
    return u_xi


def bounded_rate(prm: tuple, st: tuple, u_xi: float) -> float:
    """Eq (38): d(u_b)/dt at state ``st`` for input ``u_xi`` (of the rate-bounded flow when
    ``rate_max`` or ``a_sat`` is finite: the input clipped, the rate clipped to +-rate_max)."""
    c1 = prm[2]
    c2 = prm[3]
    rate_max = prm[5]
    s = st[2]
    u_b = st[4]
    k_b = st[5]
    u_xi = bounded_input(prm, u_xi)
    rate = -c1 * u_b * (s - 1.0) - c2 * k_b * k_b * (u_b - u_xi)
    if rate_max < math.inf:
        if rate > rate_max:
            return rate_max
        if rate < -rate_max:
            return -rate_max
    return rate


def bounded_rate_limit(
    u_max: float, rate_max: float, dt: float, u_b0: float, r: float, sigma: float, th: float
) -> tuple:
    """(sigma, th) of a step whose u_b moved from ``u_b0`` to u_max r th, moved back along
    the ellipse so that |u_b - u_b0| <= rate_max dt (the rate-bounded design).

    The new tanh is (u_b0 +- rate_max dt) / (u_max r), between the old and the new one, so
    inside (-1, 1): the tilt bound still holds.  If rounding puts it on +-1 (a latched
    axis, tanh rounded to 1), the step is left as it was: it moved less than an ulp.
    """
    lim = rate_max * dt
    du = u_max * r * th - u_b0
    if du > lim:
        th_new = (u_b0 + lim) / (u_max * r)
    elif du < -lim:
        th_new = (u_b0 - lim) / (u_max * r)
    else:
        return sigma, th
    if -1.0 < th_new < 1.0:
        return math.atanh(th_new), th_new
    return sigma, th


def midpoint_sigma(sigma0: float, th0: float, f0: float, g: float, r: float, a_xi: float) -> float:
    """Implicit midpoint step of sigma' = c2 r (a_xi - r tanh sigma), f0 = a_xi - r tanh sigma0.

    g = h c2 r, th0 = tanh(sigma0).

    phi(x) = x - sigma0 - g (a_xi - r tanh((sigma0 + x) / 2)) is strictly increasing
    (phi' = 1 + g r sech^2 / 2 >= 1), so the root is unique, and it lies between sigma0 and
    the explicit-Euler point sigma0 + g f0 because the right-hand side is decreasing.
    |phi''| <= 0.2 g r, so once a Newton correction dx satisfies 0.1 g r dx^2 <= tol the
    next one would be below tol: accept then (usually after one tanh).
    """
    lo = sigma0
    hi = sigma0 + g * f0
    if hi < lo:
        lo, hi = hi, lo
    # First Newton step from x = sigma0 reuses tanh(sigma0): no new transcendental call.
    x = sigma0 + g * f0 / (1.0 + 0.5 * g * r * (1.0 - th0 * th0))
    tol = 1e-13 * (1.0 + abs(sigma0))
    quad = 0.1 * g * r
    for _ in range(64):
        th = math.tanh(0.5 * (sigma0 + x))
        res = x - sigma0 - g * (a_xi - r * th)
        if res > 0.0:
            hi = x
        elif res < 0.0:
            lo = x
        else:
            return x
        dx = res / (1.0 + 0.5 * g * r * (1.0 - th * th))
        x_new = x - dx
        if lo <= x_new <= hi:
            if quad * dx * dx <= tol or abs(dx) <= tol:
                return x_new
        else:
            x_new = 0.5 * (lo + hi)  # Newton left the bracket: bisect
            if hi - lo <= tol:
                return x_new
        x = x_new
    return x


def bounded_advance(prm: tuple, st: tuple, u_xi: float, dt: float) -> tuple:
    """Advance one axis of eqs (38)-(39) by ``dt`` with ``u_xi`` held; the new state."""
    u_max, inv_u_max, c1, c2, floor, rate_max, a_sat = prm
    sigma, th, s, sigma_f, u_b0, _, _ = st
    if a_sat < math.inf:
        u_xi = bounded_input(prm, u_xi)
    a_xi = u_xi * inv_u_max
    # Sub-steps only when the sigma-coordinate stiffness c2 r^2 exceeds 1/h.
    n_sub = 1
    hc2 = dt * c2 * (s if s > 1.0 else 1.0)
    if hc2 > 1.0:
        n_sub = math.ceil(hc2)
    elif s == 1.0:
        # The paper's case, one step on the ellipse (r = 1): the loop below with n_sub = 1,
        # h = dt and r = 1 written out, the same operations less the loop's overhead.
        f0 = a_xi - th
        if f0 != 0.0:
            sigma = midpoint_sigma(sigma, th, f0, hc2, 1.0, a_xi)
            th = math.tanh(sigma)
        if f0 * (a_xi - th) < 0.0:
            th = a_xi
            sigma = math.atanh(th)
        if sigma > sigma_f:
            sigma = sigma_f
            th = math.tanh(sigma)
        elif sigma < -sigma_f:
            sigma = -sigma_f
            th = math.tanh(sigma)
        if rate_max < math.inf:
            sigma, th = bounded_rate_limit(u_max, rate_max, dt, u_b0, 1.0, sigma, th)
        a_sig = abs(sigma)
        sech = 1.0 / math.cosh(sigma) if a_sig < SIGMA_COSH_MAX else 2.0 * math.exp(-a_sig)
        u_b = u_max * th
        u_b_dot = -c1 * u_b * 0.0 - c2 * sech * sech * (u_b - u_xi)  # eq (38)
        if rate_max < math.inf:
            u_b_dot = min(rate_max, max(-rate_max, u_b_dot))
        return sigma, th, s, sigma_f, u_b, sech, u_b_dot
    h = dt / n_sub
    for _ in range(n_sub):
        if s != 1.0:
            # Radial part, closed form of r^2' = -2 c1 r^2 (r^2 - 1): half and full step.
            e_half = math.exp(-c1 * h)
            s_mid = s / (s + (1.0 - s) * e_half)
            s = s / (s + (1.0 - s) * e_half * e_half)
            r = math.sqrt(s_mid)
            if floor > 0.0:
                sigma_f = bounded_floor_limit(floor, math.sqrt(s))
        else:
            r = 1.0
        f0 = a_xi - r * th  # sigma' / (c2 r) at the start of the step
        if f0 != 0.0:
            sigma = midpoint_sigma(sigma, th, f0, h * c2 * r, r, a_xi)
            th = math.tanh(sigma)
        # Exact-flow property: sigma cannot cross the fixed point atanh(a_xi / r).
        if f0 * (a_xi - r * th) < 0.0:
            th = a_xi / r
            sigma = math.atanh(th)
        # Optional remedy (off by default): keep k_b >= k_b_floor by rotating back.
        if sigma > sigma_f:
            sigma = sigma_f
            th = math.tanh(sigma)
        elif sigma < -sigma_f:
            sigma = -sigma_f
            th = math.tanh(sigma)
    r = math.sqrt(s) if s != 1.0 else 1.0
    if rate_max < math.inf:
        sigma, th = bounded_rate_limit(u_max, rate_max, dt, u_b0, r, sigma, th)
    a_sig = abs(sigma)
    sech = 1.0 / math.cosh(sigma) if a_sig < SIGMA_COSH_MAX else 2.0 * math.exp(-a_sig)
    u_b = u_max * r * th
    k_b = r * sech
    u_b_dot = -c1 * u_b * (s - 1.0) - c2 * k_b * k_b * (u_b - u_xi)  # eq (38)
    if rate_max < math.inf:
        u_b_dot = min(rate_max, max(-rate_max, u_b_dot))
    return sigma, th, s, sigma_f, u_b, k_b, u_b_dot


class BoundedIntegrator:
    """One axis of eqs (38)-(39) as an object: the pure functions above with their state.

    ``step(u_xi, dt)`` advances the state by ``dt`` with ``u_xi`` held and returns the new
    ``(u_b, k_b, u_b_dot)``, where ``u_b_dot`` is eq (38) evaluated at the new state with that
    ``u_xi``.  ``advance`` does the same without returning it.
    """

    __slots__ = ("_prm", "_st", "u_max")

    def __init__(
        self,
        *,
        u_max: float,
        c1: float,
        c2: float,
        k_b_floor: float = 0.0,
        rate_max: float = math.inf,
        k_b_min: float = 0.0,
        u_b0: float = 0.0,
        k_b0: float = 1.0,
    ) -> None:
        if not u_max > 0.0:
            raise ValueError(f"u_max must be > 0, got {u_max}")
        if not c1 > 0.0:
            raise ValueError(f"c1 must be > 0, got {c1}")
        if not c2 > 0.0:
            raise ValueError(f"c2 must be > 0, got {c2}")
        if not 0.0 <= k_b_floor < 1.0:
            raise ValueError(f"k_b_floor must be in [0, 1), got {k_b_floor}")
        if not rate_max > 0.0:
            raise ValueError(f"rate_max must be > 0 (inf: off), got {rate_max}")
        if not 0.0 <= k_b_min < 1.0:
            raise ValueError(f"k_b_min must be in [0, 1), got {k_b_min}")
        self.u_max = float(u_max)
        self._prm = bounded_params(self.u_max, c1, c2, k_b_floor, rate_max, k_b_min)
        self.reset(u_b0=u_b0, k_b0=k_b0)

    def reset(self, *, u_b0: float = 0.0, k_b0: float = 1.0) -> None:
        """Restart from (u_b0, k_b0); the paper starts on the ellipse at (0, 1)."""
        if not k_b0 > 0.0:
            # k_b = 0 is absorbing (findings sec 7) and has no finite sigma.
            raise ValueError(f"k_b0 must be > 0, got {k_b0}")
        self._st = bounded_reset(self._prm, u_b0, k_b0)

    @property
    def u_b(self) -> float:
        """The bounded virtual output (eq 38)."""
        return self._st[4]

    @property
    def k_b(self) -> float:
        """The time-varying gain (eq 39)."""
        return self._st[5]

    @property
    def u_b_dot(self) -> float:
        """Eq (38) at the state, for the last step's input (0 after a reset)."""
        return self._st[6]

    @property
    def sigma(self) -> float:
        """The internal coordinate atanh(a / r); |sigma| measures how latched the axis is."""
        return self._st[0]

    def rate(self, u_xi: float) -> float:
        """Eq (38): d(u_b)/dt at the current state for input ``u_xi`` (no state change)."""
        return bounded_rate(self._prm, self._st, u_xi)

    def advance(self, u_xi: float, dt: float) -> None:
        """Advance by ``dt`` with ``u_xi`` held; results in ``u_b``, ``k_b``, ``u_b_dot``."""
        self._st = bounded_advance(self._prm, self._st, u_xi, dt)

    def step(self, u_xi: float, dt: float) -> tuple[float, float, float]:
        """Advance by ``dt`` with ``u_xi`` held; return the new (u_b, k_b, u_b_dot)."""
        self.advance(u_xi, dt)
        return self.u_b, self.k_b, self.u_b_dot
