"""``CascadeUDE`` for many variants at once: the same equations on (nsim,) float64 arrays.

One object flies ``nsim`` variants in lock step (``mambo_sim.campaigns.batch`` steps them with one
``mujoco.batch.Batch``); every variant may have its own gains, bounds and nominal model.
This is a port of ``controllers/cascade.py``, ``controllers/ude.py`` (``UDEIntegral`` only)
and ``controllers/bounded.py``: each array operation is the scalar code's operation, in the
scalar code's order (``a * b * c`` is ``(a * b) * c`` in both), so a variant's numbers are
those of ``CascadeUDE`` up to what numpy's own transcendental functions do.  numpy's SIMD
``tanh``, ``exp``, ``arctan2``, ... differ from the C library's (``math``) by an ulp or so;
with numpy's runtime SIMD dispatch switched off (``NPY_DISABLE_CPU_FEATURES``, as the batch
workers of ``mambo_sim.campaigns.batch`` do) they are the C library's and the port is bit for bit.
Branches become masks; ``_midpoint_sigma`` iterates until every element has converged.

Layout: a state is a (15, nsim) array, one row per ``State`` field in its order; a reference
is (12, nsim) or (12, 1) (shared by every variant), rows in ``Reference`` order; a command
is (25, nsim), rows ``COMMAND_ROWS``: the ``Command`` fields before ``signals``, then the
``UDESignals`` (as a recorded step holds them).  ``STATE_ROWS`` etc. name the rows.  The
paper's frame throughout (NED world, FRD body), as ``controllers.base`` says.

Only ``literal_ude=False`` (the integral UDE form, what every run uses) is ported.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from controllers import POSITION_MODE_OF
from controllers.base import COMMAND_FIELDS, Bounds, NominalModel, Reference, State
from controllers.cascade import POSITION_MODES, YAW_MAPS, UDESignals
from controllers.gains import Gains

STATE_ROWS = {f: i for i, f in enumerate(State._fields)}
REFERENCE_ROWS = {f: i for i, f in enumerate(Reference._fields)}
COMMAND_ROWS = {f: i for i, f in enumerate(COMMAND_FIELDS + UDESignals._fields)}

_TWO_PI = 2.0 * math.pi
_PI = math.pi  # = _TWO_PI / 2 exactly
# |sigma| above which cosh overflows; as controllers.bounded._SIGMA_COSH_MAX.
_SIGMA_COSH_MAX = 700.0

# State rows.
_X, _Y, _Z, _VX, _VY, _VZ, _PHI, _THETA, _PSI, _PHID, _THETAD, _PSID = range(12)
# Reference rows.
_RX, _RY, _RZ, _RVX, _RVY, _RVZ, _RAX, _RAY, _RAZ, _RPSI, _RPSID, _RPSIDD = range(12)


def remainder_2pi(x: np.ndarray) -> np.ndarray:
    """``math.remainder(x, 2 pi)`` elementwise, exactly (IEEE remainder, |result| <= pi).

    fmod is exact, and r -+ 2 pi is exact for pi < |r| < 2 pi (Sterbenz); exact ties
    (|fmod| == pi, where the even quotient decides) go to ``math.remainder`` itself.
    """
    r = np.fmod(x, _TWO_PI)
    out = np.where(r > _PI, r - _TWO_PI, np.where(r < -_PI, r + _TWO_PI, r))
    tie = np.abs(r) == _PI
    if tie.any():
        flat_x, flat_o = np.broadcast_to(x, out.shape).ravel(), out.reshape(-1)
        for k in np.flatnonzero(tie.ravel()):
            flat_o[k] = math.remainder(float(flat_x[k]), _TWO_PI)
    return out


def _sech(sigma: np.ndarray) -> np.ndarray:
    """1 / cosh(sigma), or 2 exp(-|sigma|) beyond |sigma| = 700 (as bounded.py does)."""
    a_sig = np.abs(sigma)
    if a_sig.max(initial=0.0) < _SIGMA_COSH_MAX:  # NaN compares False: takes the where path
        return 1.0 / np.cosh(sigma)
    with np.errstate(over="ignore"):
        return np.where(a_sig < _SIGMA_COSH_MAX, 1.0 / np.cosh(sigma), 2.0 * np.exp(-a_sig))


def _floor_limit(r: np.ndarray, floor: np.ndarray) -> np.ndarray:
    """sigma_f with r sech(sigma_f) = k_b_floor; inf where there is no floor (floor = 0)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        lim = np.where(r <= floor, 0.0, np.arccosh(r / floor))
    return np.where(floor <= 0.0, math.inf, lim)


def midpoint_sigma(sigma0: np.ndarray, th0: np.ndarray, f0: np.ndarray, g: np.ndarray,
                   r: np.ndarray | None, a_xi: np.ndarray, *,
                   consts: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:  # fmt: skip
    """``controllers.bounded._midpoint_sigma`` on 1-d arrays: safeguarded Newton per element.

    ``r`` None means r = 1 (the multiplications by 1.0 are exact, so they are left out);
    ``consts`` is (0.5 g r, 0.1 g r) when the caller has them.  Every element iterates as
    the scalar code does (Newton, bisection when Newton leaves the bracket, the same
    acceptance tests); converged elements drop out, and the loop ends when all have
    converged (or after the scalar code's 64 iterations).
    """
    gf0 = g * f0
    lo = sigma0
    hi = sigma0 + gf0
    swap = hi < lo
    if swap.any():
        lo, hi = np.where(swap, hi, lo), np.where(swap, lo, hi)
    if consts is None:
        gr_half, quad = (0.5 * g, 0.1 * g) if r is None else (0.5 * g * r, 0.1 * g * r)
    else:
        gr_half, quad = consts
    x = sigma0 + gf0 / (1.0 + gr_half * (1.0 - th0 * th0))
    tol = 1e-13 * (1.0 + np.abs(sigma0))
    out = None
    idx = None  # positions in ``out`` of the elements still iterating (None: all)
    s0, a, rr = sigma0, a_xi, r
    for _ in range(64):
        th = np.tanh(0.5 * (s0 + x))
        res = x - s0 - g * (a - th if rr is None else a - rr * th)
        pos = res > 0.0
        neg = res < 0.0
        hi = np.where(pos, x, hi)
        lo = np.where(neg, x, lo)
        dx = res / (1.0 + gr_half * (1.0 - th * th))
        x_new = x - dx
        inside = (lo <= x_new) & (x_new <= hi)
        conv = (quad * dx * dx <= tol) | (np.abs(dx) <= tol)
        if inside.all():
            done = conv
        else:
            conv &= inside
            x_new = np.where(inside, x_new, 0.5 * (lo + hi))  # Newton left the bracket: bisect
            conv |= ~inside & (hi - lo <= tol)
            done = conv
        exact = ~(pos | neg)  # res == 0 (or NaN): the scalar code returns x itself
        if exact.any():
            x_new = np.where(exact, x, x_new)
            done = done | exact
        if done.all():
            if idx is None:
                return x_new
            out[idx] = x_new
            return out
        if idx is None:
            out = np.empty_like(x)
            idx = np.arange(x.size)
        out[idx[done]] = x_new[done]
        keep = ~done
        idx = idx[keep]
        x = x_new[keep]
        s0, a, g, lo, hi, tol, quad, gr_half = (
            v[keep] for v in (s0, a, g, lo, hi, tol, quad, gr_half)
        )
        if rr is not None:
            rr = rr[keep]
    out[idx] = x  # 64 iterations without convergence: the scalar code returns x
    return out


class VectorBoundedIntegrator:
    """``controllers.bounded.BoundedIntegrator`` for an array of axes (any shape).

    Parameters are arrays broadcastable to ``shape``.  ``advance(u_xi, dt)`` leaves ``u_b``,
    ``k_b`` and ``u_b_dot`` (arrays of ``shape``) as the scalar ``advance`` does.
    """

    def __init__(self, *, shape: tuple[int, ...], u_max, c1, c2, k_b_floor=0.0) -> None:
        self.shape = tuple(shape)
        self.u_max = np.broadcast_to(np.asarray(u_max, dtype=float), self.shape).copy()
        self._c1 = np.broadcast_to(np.asarray(c1, dtype=float), self.shape).copy()
        self._c2 = np.broadcast_to(np.asarray(c2, dtype=float), self.shape).copy()
        self._floor = np.broadcast_to(np.asarray(k_b_floor, dtype=float), self.shape).copy()
        for name, v in (("u_max", self.u_max), ("c1", self._c1), ("c2", self._c2)):
            if not np.all(v > 0.0):
                raise ValueError(f"{name} must be > 0, got {v[~(v > 0.0)].ravel()[0]}")
        if not np.all((self._floor >= 0.0) & (self._floor < 1.0)):
            bad = self._floor[~((self._floor >= 0.0) & (self._floor < 1.0))].ravel()[0]
            raise ValueError(f"k_b_floor must be in [0, 1), got {bad}")
        self._inv_u_max = 1.0 / self.u_max
        self._neg_c1 = -self._c1
        self._has_floor = bool(np.any(self._floor > 0.0))
        self._dt_cache: tuple[float, np.ndarray | None] = (math.nan, None)
        self._fast: tuple[float, np.ndarray, tuple] | None = None  # dt, g, (0.5 g, 0.1 g)
        self._s = np.ones(self.shape)
        self._sigma = np.zeros(self.shape)
        self._th = np.zeros(self.shape)
        self._sigma_floor = np.full(self.shape, math.inf)
        self.u_b = np.zeros(self.shape)
        self.k_b = np.ones(self.shape)
        self.u_b_dot = np.zeros(self.shape)
        self._unit = True  # every s == 1: the radial part is the identity everywhere
        self.reset()

    def reset(self, *, u_b0=0.0, k_b0=1.0, ids=None) -> None:
        """Restart from (u_b0, k_b0) (arrays or floats); ``ids`` indexes the last axis."""
        u_b0 = np.broadcast_to(np.asarray(u_b0, dtype=float), self.shape)
        k_b0 = np.broadcast_to(np.asarray(k_b0, dtype=float), self.shape)
        if not np.all(k_b0 > 0.0):
            raise ValueError(f"k_b0 must be > 0, got {k_b0[~(k_b0 > 0.0)].ravel()[0]}")
        a0 = u_b0 * self._inv_u_max
        s0 = a0 * a0 + k_b0 * k_b0
        s0 = np.where((s0 == 1.0) | (np.abs(s0 - 1.0) <= 1e-15), 1.0, s0)
        r0 = np.sqrt(s0)
        sigma = np.arctanh(a0 / r0)
        sf = _floor_limit(r0, self._floor)
        sigma = np.where(sigma > sf, sf, np.where(sigma < -sf, -sf, sigma))
        th = np.tanh(sigma)
        sech = _sech(sigma)
        u_b = self.u_max * r0 * th
        k_b = r0 * sech
        u_b_dot = self._neg_c1 * u_b * (s0 - 1.0) - self._c2 * k_b * k_b * (u_b - 0.0)
        sel = (Ellipsis,) if ids is None else (Ellipsis, ids)
        for dst, src in ((self._s, s0), (self._sigma, sigma), (self._th, th),
                         (self._sigma_floor, sf), (self.u_b, u_b), (self.k_b, k_b),
                         (self.u_b_dot, u_b_dot)):  # fmt: skip
            dst[sel] = src[sel]
        self._unit = bool(np.all(self._s == 1.0))

    def rate(self, u_xi: np.ndarray) -> np.ndarray:
        """Eq (38): d(u_b)/dt at the current state for input ``u_xi`` (no state change)."""
        k_b = self.k_b
        return self._neg_c1 * self.u_b * (self._s - 1.0) - self._c2 * k_b * k_b * (self.u_b - u_xi)

    @property
    def sigma(self) -> np.ndarray:
        return self._sigma

    def _n_sub(self, dt: float) -> np.ndarray | None:
        """Sub-steps per element (None: one everywhere), as the scalar ``advance`` decides."""
        if self._unit:
            if self._dt_cache[0] == dt:
                return self._dt_cache[1]
            hc2 = dt * self._c2 * 1.0  # s == 1: (s if s > 1 else 1) is 1
        else:
            hc2 = dt * self._c2 * np.where(self._s > 1.0, self._s, 1.0)
        big = hc2 > 1.0
        n_sub = np.where(big, np.ceil(hc2), 1.0) if big.any() else None
        if self._unit:
            self._dt_cache = (dt, n_sub)
        return n_sub

    def advance(self, u_xi: np.ndarray, dt: float) -> None:
        """Advance by ``dt`` with ``u_xi`` held; results in ``u_b``, ``k_b``, ``u_b_dot``."""
        c2 = self._c2
        a_xi = u_xi * self._inv_u_max
        n_sub = self._n_sub(dt)
        if n_sub is None and self._unit:
            # The common case (the paper's start on the ellipse, h c2 <= 1): one step, r = 1.
            if self._fast is None or self._fast[0] != dt:
                g = (dt * c2).ravel()  # h c2 r with h = dt / 1, r = 1
                self._fast = (dt, g, (0.5 * g, 0.1 * g))
            sigma, th = self._angular(self._sigma, self._th, a_xi, self._fast[1], None,
                                      self._sigma_floor, self._fast[2])  # fmt: skip
            s = self._s
        else:
            sigma, th, s = self._sigma, self._th, self._s
            sigma_f = self._sigma_floor
            h = dt / (n_sub if n_sub is not None else 1.0)
            steps = 1 if n_sub is None else int(n_sub.max())
            for k in range(steps):
                active = None if n_sub is None else k < n_sub
                if not self._unit:
                    off = s != 1.0
                    # Radial part, closed form of r^2' = -2 c1 r^2 (r^2 - 1): half and full step.
                    e_half = np.exp(self._neg_c1 * h)
                    s_mid = s / (s + (1.0 - s) * e_half)
                    s_end = s / (s + (1.0 - s) * e_half * e_half)
                    r = np.where(off, np.sqrt(s_mid), 1.0)
                    if self._has_floor:
                        sf_new = np.where(off & (self._floor > 0.0),
                                          _floor_limit(np.sqrt(s_end), self._floor), sigma_f)
                    else:
                        sf_new = sigma_f
                    s_new = np.where(off, s_end, s)
                    g = h * c2 * r
                else:
                    r, sf_new, s_new = None, sigma_f, s
                    g = h * c2
                sig_new, th_new = self._angular(sigma, th, a_xi, g, r, sf_new)
                if active is None:
                    sigma, th, s, sigma_f = sig_new, th_new, s_new, sf_new
                else:
                    sigma = np.where(active, sig_new, sigma)
                    th = np.where(active, th_new, th)
                    s = np.where(active, s_new, s)
                    sigma_f = np.where(active, sf_new, sigma_f)
            self._sigma_floor = sigma_f
            self._s = s
        self._sigma = sigma
        self._th = th
        # Outputs (as the scalar advance).
        r = 1.0 if self._unit else np.where(s != 1.0, np.sqrt(s), 1.0)
        u_b = self.u_max * r * th
        k_b = r * _sech(sigma)
        self.u_b = u_b
        self.k_b = k_b
        self.u_b_dot = self._neg_c1 * u_b * (s - 1.0) - c2 * k_b * k_b * (u_b - u_xi)  # eq (38)

    def _angular(self, sigma, th, a_xi, g, r, sigma_f, consts=None):
        """One angular step (implicit midpoint, fixed-point clamp, floor); r None means 1."""
        f0 = a_xi - th if r is None else a_xi - r * th  # sigma' / (c2 r) at the step start
        nz = f0 != 0.0
        g = np.broadcast_to(g, self.shape).ravel() if g.shape != (sigma.size,) else g
        if nz.all():
            sigma_new = midpoint_sigma(sigma.ravel(), th.ravel(), f0.ravel(), g,
                                       None if r is None else r.ravel(), a_xi.ravel(),
                                       consts=consts).reshape(self.shape)  # fmt: skip
            th_new = np.tanh(sigma_new)
        else:
            sigma_new = sigma.copy()
            th_new = th.copy()
            if nz.any():
                k = np.flatnonzero(nz.ravel())
                sv = midpoint_sigma(sigma.ravel()[k], th.ravel()[k], f0.ravel()[k], g[k],
                                    None if r is None else r.ravel()[k], a_xi.ravel()[k],
                                    consts=None if consts is None else
                                    (consts[0][k], consts[1][k]))  # fmt: skip
                sigma_new.reshape(-1)[k] = sv
                th_new.reshape(-1)[k] = np.tanh(sv)
        # Exact-flow property: sigma cannot cross the fixed point atanh(a_xi / r).
        cross = f0 * (a_xi - th_new if r is None else a_xi - r * th_new) < 0.0
        if cross.any():
            k = np.flatnonzero(cross.ravel())
            t = a_xi.ravel()[k] if r is None else a_xi.ravel()[k] / r.ravel()[k]
            th_new.reshape(-1)[k] = t
            sigma_new.reshape(-1)[k] = np.arctanh(t)
        # Optional remedy: keep k_b >= k_b_floor by rotating back.
        if self._has_floor:
            over = sigma_new > sigma_f
            under = sigma_new < -sigma_f
            if over.any() or under.any():
                sigma_new = np.where(over, sigma_f, np.where(under, -sigma_f, sigma_new))
                th_new = np.where(over | under, np.tanh(sigma_new), th_new)
        return sigma_new, th_new


def _column(values, name: str, nsim: int) -> np.ndarray:
    a = np.asarray(values, dtype=float)
    if a.shape != (nsim,):
        raise ValueError(f"{name}: expected {nsim} values, got shape {a.shape}")
    return a


def _per_variant(x, nsim: int, name: str) -> list:
    if (isinstance(x, tuple) and hasattr(x, "_fields")) or not isinstance(x, Sequence):
        return [x] * nsim
    if len(x) != nsim:
        raise ValueError(f"{name}: expected {nsim} values (one per variant), got {len(x)}")
    return list(x)


class VectorCascadeUDE:
    """``CascadeUDE`` (all three position modes) on ``nsim`` variants at once.

    ``gains``, ``bounds``, ``nominal`` are one record for every variant or a sequence of
    ``nsim`` records.  ``position`` and ``attitude_ref_rate`` are shared (the batch groups
    variants by them).  ``update(state, reference)`` returns the (25, nsim) command array,
    which the next ``update`` overwrites (copy what you keep).
    """

    def __init__(
        self,
        *,
        nsim: int,
        position: str,
        gains: Gains | Sequence[Gains],
        bounds: Bounds | Sequence[Bounds],
        nominal: NominalModel | Sequence[NominalModel],
        dt_s: float,
        literal_ude: bool = False,
        attitude_ref_rate: bool = False,
        yaw_map: str = "paper",
        name: str = "",
    ) -> None:
        if position not in POSITION_MODES:
            raise ValueError(f"position must be one of {POSITION_MODES}, got {position!r}")
        if yaw_map not in YAW_MAPS:
            raise ValueError(f"yaw_map must be one of {YAW_MAPS}, got {yaw_map!r}")
        if literal_ude:
            raise ValueError("literal_ude=True (the eq 28 reference filter) is not vectorised")
        if not 0.0 < dt_s <= 0.1:
            raise ValueError(f"dt_s must be in (0, 0.1] s, got {dt_s}")
        if nsim < 1:
            raise ValueError(f"nsim must be >= 1, got {nsim}")
        gl = _per_variant(gains, nsim, "gains")
        bl = _per_variant(bounds, nsim, "bounds")
        nl = _per_variant(nominal, nsim, "nominal")
        for b in bl:
            if not b.phi_max_rad > 0.0 or not b.theta_max_rad > 0.0:
                raise ValueError(f"bounds must be > 0, got {b}")
        for nm in nl:
            for field in ("m_kg", "I_x_kgm2", "I_y_kgm2", "I_z_kgm2", "g_mps2"):
                if not getattr(nm, field) > 0.0:
                    raise ValueError(f"nominal.{field} must be > 0, got {getattr(nm, field)}")
        for g in gl:
            g.check()
        self.name = name
        self.nsim = nsim
        self.position = position
        self._dt = float(dt_s)
        self._bounded = position == "bounded"
        self._clip = position == "saturated"
        self._ref_rate = bool(attitude_ref_rate) and self._bounded
        self.yaw_map = yaw_map
        self._rotate = yaw_map == "rotate"

        def col(attr, records):
            return _column([getattr(r, attr) for r in records], attr, nsim)

        def stack(*attrs, records=gl):
            return np.stack([col(a, records) for a in attrs])

        self._m = col("m_kg", nl)
        self._g = col("g_mps2", nl)
        self._thrust_floor = 0.1 * self._m * self._g
        self._K = stack("K_x", "K_y")  # (2, nsim): x loop -> theta_r, y loop -> phi_r
        self._K_x, self._K_y = self._K
        self._theta_max = col("theta_max_rad", bl)
        self._phi_max = col("phi_max_rad", bl)
        # Altitude (eq 40), x-y (eq 35, stacked: row 0 is x, row 1 y), attitude (eq 30,
        # stacked: phi, theta, psi).  inv_T = 1 / T as UDEIntegral computes it.
        self._lam_z, self._k_z = col("lambda_xi3", gl), col("k_xi3", gl)
        self._invT_z = 1.0 / col("T_xi3", gl)
        self._lam_p = stack("lambda_xi1", "lambda_xi2")
        self._k_p = stack("k_xi1", "k_xi2")
        self._invT_p = 1.0 / stack("T_xi1", "T_xi2")
        self._lam_a = stack("lambda_eta1", "lambda_eta2", "lambda_eta3")
        self._k_a = stack("k_eta1", "k_eta2", "k_eta3")
        self._invT_a = 1.0 / stack("T_eta1", "T_eta2", "T_eta3")
        self._I_a = np.stack([col("I_x_kgm2", nl), col("I_y_kgm2", nl), col("I_z_kgm2", nl)])
        u_max = np.stack([self._theta_max * self._K_x, self._phi_max * self._K_y])
        self._b = VectorBoundedIntegrator(
            shape=(2, nsim), u_max=u_max, c1=stack("c1_xi1", "c1_xi2"),
            c2=stack("c2_xi1", "c2_xi2"), k_b_floor=np.stack([col("k_b_floor", gl)] * 2),
        )  # fmt: skip
        # UDE integral states: eps(t0) and the running sum S of each channel.
        self._eps0_z = np.zeros(nsim)
        self._S_z = np.zeros(nsim)
        self._eps0_p = np.zeros((2, nsim))
        self._S_p = np.zeros((2, nsim))
        self._eps0_a = np.zeros((3, nsim))
        self._S_a = np.zeros((3, nsim))
        self._eta_r_ddot = np.zeros((3, nsim))  # row 2 is the reference's psi_ddot
        self._out = np.zeros((len(COMMAND_ROWS), nsim))
        self._ones2 = np.ones((2, nsim))

    # ------------------------------------------------------------------ reset
    def reset(self, state: np.ndarray, reference: np.ndarray, ids=None) -> None:
        """CascadeUDE.reset for every variant (or the variants ``ids``)."""
        S, R = state, _as_reference(reference)
        sel = (Ellipsis,) if ids is None else (Ellipsis, ids)
        m, g = self._m, self._g
        # UDE resets: eps0 = lambda e + e_dot (eqs 21, 33), S = 0, u_d = 0.
        ep = R[_RX:_RY + 1] - S[_X:_Y + 1]
        evp = R[_RVX:_RVY + 1] - S[_VX:_VY + 1]
        ez, evz = R[_RZ] - S[_Z], R[_RVZ] - S[_VZ]
        eps_p = self._lam_p * ep + evp
        eps_z = self._lam_z * ez + evz
        # The laws at t0 with u_d(t0) = 0, to get the attitude references at t0.
        F0 = m * (g - (1.0 * self._k_z * eps_z + self._lam_z * evz + R[_RAZ] + 0.0))
        inv_B = m / np.where(self._thrust_floor < F0, F0, self._thrust_floor)
        law_p = 1.0 * self._k_p * eps_p + self._lam_p * evp + R[_RAX:_RAY + 1] + 0.0
        u_xi = -inv_B * law_p
        if self._rotate:
            u_xi = _body_from_world(np.cos(S[_PSI]), np.sin(S[_PSI]), u_xi)
        self._b.reset(u_b0=0.0, k_b0=1.0, ids=ids)  # start on the ellipse (findings sec 4)
        if self._bounded:
            theta_r = self._b.u_b[0] / self._K_x
            phi_r = -self._b.u_b[1] / self._K_y
            if self._ref_rate:
                rate = self._b.rate(u_xi)
                theta_r_dot = rate[0] / self._K_x
                phi_r_dot = -rate[1] / self._K_y
            else:
                theta_r_dot = phi_r_dot = 0.0
        else:
            theta_r = u_xi[0] / self._K_x
            phi_r = -u_xi[1] / self._K_y
            if self._clip:
                tm, pm = self._theta_max, self._phi_max
                # min(tm, max(-tm, v)) with Python's min/max semantics (NaN -> -tm).
                theta_r = np.where(theta_r > -tm, theta_r, -tm)
                theta_r = np.where(theta_r < tm, theta_r, tm)
                phi_r = np.where(phi_r > -pm, phi_r, -pm)
                phi_r = np.where(phi_r < pm, phi_r, pm)
            theta_r_dot = phi_r_dot = 0.0
        e_a = np.stack([
            phi_r - S[_PHI],
            theta_r - S[_THETA],
            remainder_2pi(np.broadcast_to(R[_RPSI] - S[_PSI], (self.nsim,))),
        ])  # fmt: skip
        ed_a = np.stack([
            np.broadcast_to(phi_r_dot - S[_PHID], (self.nsim,)),
            np.broadcast_to(theta_r_dot - S[_THETAD], (self.nsim,)),
            np.broadcast_to(R[_RPSID] - S[_PSID], (self.nsim,)),
        ])  # fmt: skip
        eps_a = self._lam_a * e_a + ed_a
        self._eps0_p[sel] = eps_p[sel]
        self._S_p[sel] = 0.0
        self._eps0_z[sel] = eps_z[sel]
        self._S_z[sel] = 0.0
        self._eps0_a[sel] = eps_a[sel]
        self._S_a[sel] = 0.0

    # ----------------------------------------------------------------- update
    def update(self, state: np.ndarray, reference: np.ndarray) -> np.ndarray:
        """One control step for every variant: the (25, nsim) command array (reused)."""
        S, R = state, _as_reference(reference)
        out = self._out
        dt = self._dt
        m = self._m

        # 1. Altitude, eq (40): B_xi3 = 1/m, g_hat_3 = g; k_b = 1 so k_b k = k.
        evz = R[_RVZ] - S[_VZ]
        eps_z = self._lam_z * (R[_RZ] - S[_Z]) + evz  # eq (33)
        kz_eps = self._k_z * eps_z
        self._S_z += kz_eps * dt
        u_d_z = self._invT_z * (eps_z - self._eps0_z + self._S_z)  # eq (29)
        F = m * (self._g - (kz_eps + self._lam_z * evz + R[_RAZ] + u_d_z))
        out[0] = F
        out[18] = eps_z
        np.negative(u_d_z, out=out[24])  # eq (25)

        # 2. Horizontal, eq (35): B = F/m with this step's F (floored), g_hat = 0.
        inv_B = m / np.where(self._thrust_floor < F, F, self._thrust_floor)
        k_b = self._b.k_b if self._bounded else self._ones2
        evp = R[_RVX:_RVY + 1] - S[_VX:_VY + 1]
        eps_p = self._lam_p * (R[_RX:_RY + 1] - S[_X:_Y + 1]) + evp
        if self._rotate:
            c_psi, s_psi = np.cos(S[_PSI]), np.sin(S[_PSI])
        if self._rotate and self._bounded:
            # K_b = R diag(k_b1, k_b2) R^T (cascade.k_b_world), same operations and order.
            kb1, kb2 = k_b
            cc, ss = c_psi * c_psi, s_psi * s_psi
            kxx, kxy, kyy = cc * kb1 + ss * kb2, c_psi * s_psi * (kb1 - kb2), ss * kb1 + cc * kb2
            kx, ky = self._k_p
            t = np.stack([kxx * kx * eps_p[0] + kxy * kx * eps_p[1],
                          kyy * ky * eps_p[1] + kxy * ky * eps_p[0]])  # fmt: skip
        else:
            t = k_b * self._k_p * eps_p
        self._S_p += t * dt  # eq (29) with k -> k_b k
        u_d_p = self._invT_p * (eps_p - self._eps0_p + self._S_p)
        u_xi = inv_B * (0.0 - (t + self._lam_p * evp + R[_RAX:_RAY + 1] + u_d_p))
        out[7:9] = u_xi
        out[16:18] = eps_p
        np.negative(u_d_p, out=out[22:24])
        if self._rotate:
            u_xi = _body_from_world(c_psi, s_psi, u_xi)  # what eqs (36)-(39) see

        # 3.-4. Position output -> attitude references.
        e_a = np.empty((3, self.nsim))
        ed_a = np.empty((3, self.nsim))
        if self._bounded:
            b = self._b
            b.advance(u_xi, dt)  # eqs (38)-(39)
            out[9:11] = b.u_b
            out[11:13] = b.k_b
            theta_r = b.u_b[0] / self._K_x  # eq (36)
            phi_r = -b.u_b[1] / self._K_y  # eq (37)
            if self._ref_rate:
                np.subtract(b.u_b_dot[0] / self._K_x, S[_THETAD], out=ed_a[1])
                np.subtract(-b.u_b_dot[1] / self._K_y, S[_PHID], out=ed_a[0])
            else:
                np.subtract(0.0, S[_PHID:_THETAD + 1], out=ed_a[0:2])
        else:
            out[9:11] = u_xi
            out[11:13] = 1.0
            theta_r = u_xi[0] / self._K_x
            phi_r = -u_xi[1] / self._K_y
            if self._clip:
                tm, pm = self._theta_max, self._phi_max
                theta_r = np.where(theta_r > tm, tm, np.where(theta_r < -tm, -tm, theta_r))
                phi_r = np.where(phi_r > pm, pm, np.where(phi_r < -pm, -pm, phi_r))
            np.subtract(0.0, S[_PHID:_THETAD + 1], out=ed_a[0:2])
        out[4] = phi_r
        out[5] = theta_r

        # 5. Attitude, eq (30); second derivatives of phi_r, theta_r are 0.
        np.subtract(phi_r, S[_PHI], out=e_a[0])
        np.subtract(theta_r, S[_THETA], out=e_a[1])
        e_a[2] = remainder_2pi(R[_RPSI] - S[_PSI])
        np.subtract(R[_RPSID], S[_PSID], out=ed_a[2])
        out[6] = R[_RPSI]
        eta_r_ddot = self._eta_r_ddot
        eta_r_ddot[2] = R[_RPSIDD]
        eps_a = self._lam_a * e_a + ed_a  # eq (21)
        t = self._k_a * eps_a
        self._S_a += t * dt
        u_d_a = self._invT_a * (eps_a - self._eps0_a + self._S_a)
        out[1:4] = self._I_a * (t + self._lam_a * ed_a + eta_r_ddot + u_d_a)
        out[13:16] = eps_a
        np.negative(u_d_a, out=out[19:22])
        return out

    @property
    def integrator(self) -> VectorBoundedIntegrator:
        """The (2, nsim) bounded integrators: row 0 is the x loop, row 1 the y loop."""
        return self._b


def _body_from_world(c: np.ndarray, s: np.ndarray, u: np.ndarray) -> np.ndarray:
    """``controllers.cascade.body_from_world`` on a (2, nsim) array: R(psi)^T u."""
    return np.stack([c * u[0] + s * u[1], c * u[1] - s * u[0]])


def _as_reference(reference: np.ndarray) -> np.ndarray:
    R = np.asarray(reference, dtype=float)
    return R[:, None] if R.ndim == 1 else R


def make_vector_controller(
    name: str,
    *,
    nsim: int,
    gains: Gains | Sequence[Gains],
    bounds: Bounds | Sequence[Bounds],
    nominal: NominalModel | Sequence[NominalModel],
    dt_s: float,
    attitude_ref_rate: bool = False,
    yaw_map: str = "paper",
) -> VectorCascadeUDE:
    """``controllers.make_controller`` for ``nsim`` variants; KeyError for an unknown name."""
    if name not in POSITION_MODE_OF:
        raise KeyError(f"unknown controller {name!r} (known: {', '.join(POSITION_MODE_OF)})")
    return VectorCascadeUDE(nsim=nsim, position=POSITION_MODE_OF[name], gains=gains, bounds=bounds,
                            nominal=nominal, dt_s=dt_s, attitude_ref_rate=attitude_ref_rate,
                            yaw_map=yaw_map, name=name)  # fmt: skip
