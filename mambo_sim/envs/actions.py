"""The env's action spaces: normalised actions in [-1, 1] -> the wrench (F, tau) of eqs (1)-(4).

Three maps, chosen by name (docs/envs.md gives the table):

- ``rotor_thrusts``  (4): a_k -> commanded rotor thrust f_k = h + a_k df_k about the hover
  thrust h, df_k = min(hi_k - h, h - lo_k), lo..hi the rotor's thrust range (the actuator's
  ``ctrlrange``: w_min..w_max of the model);
- ``thrust_torques`` (4): collective thrust F = F_h + a_0 dF about the hover thrust
  F_h = sum_k h, dF = min(F_max - F_h, F_h - F_min) with F_min, F_max the sums of the
  rotors' limits, and body torques tau_i = a_i tau_max_i, with
  tau_max_i = sum_k |M_ik| (hi_k - lo_k) / 2 the largest torque the rotors make about that
  axis (M the mixer's allocation matrix); the mixer clips, as for any controller;
- ``attitude``       (4): references phi_r = a_0 max_tilt, theta_r = a_1 max_tilt, a yaw
  reference moved at a rate, psi_r <- psi_r + a_2 max_yaw_rate dt (from the yaw at reset),
  and the thrust F as above; the paper's UDE attitude loop (eq 30, the
  scenario's gains and nominal inertia, ``controllers.ude.attitude_axis``) turns them into
  torques at every env step.  ``max_tilt`` defaults to 30 deg, above the scenario's bound on
  purpose: a policy can break the bound, and the reward's ``tilt`` term says so.  Yaw is a
  rate, not an absolute angle a_2 pi: a Gaussian policy's noise on an absolute yaw is a
  step of tens of degrees every env step, which saturates the rotors (the Mambo's yaw
  authority is 0.0015 N m) and brings it down within 1.5 s; as a rate, noise is a small
  random walk of the reference.

Scaled about hover, a zero action holds hover: h is the plant's commanded hover thrust
(``Plant.hover_ctrl_N``: its weight over 4, its h_F mismatch included), and the range is
symmetric (|a| = 1 reaches the nearer rotor limit) so that a = 0 is the middle of a policy's
Gaussian, not 8 % above the bottom of the range.

Everything is in the paper's frame (FRD body, NED world, Z-Y-X Euler).  The per-step
``command`` methods take and return plain floats (this runs at the control rate).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controllers.base import State
from controllers.gains import Gains
from controllers.ude import attitude_axis, ude_start

ACTIONS = ("rotor_thrusts", "thrust_torques", "attitude")

_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class Scaling:
    """The physical range each normalised action maps onto (from the plant's mixer)."""

    thrust_min_N: tuple[float, float, float, float]  # per rotor, commanded
    thrust_max_N: tuple[float, float, float, float]
    F_min_N: float  # collective
    F_max_N: float
    tau_max_Nm: tuple[float, float, float]  # about x_B, y_B, z_B (FRD)
    max_tilt_rad: float  # attitude: |phi_r|, |theta_r| at |a| = 1
    max_yaw_rate_radps: float  # attitude: the rate of psi_r at |a_2| = 1
    hover_rotor_N: float  # h: commanded rotor thrust of hover (a = 0)
    rotor_span_N: tuple[float, float, float, float]  # df_k: rotor thrust change at |a_k| = 1
    F_hover_N: float  # F_h: collective thrust of hover (a = 0)
    F_span_N: float  # dF: collective thrust change at |a| = 1

    @classmethod
    def of_mixer(
        cls, mixer, *, hover_rotor_N: float, max_tilt_rad: float, max_yaw_rate_radps: float
    ) -> Scaling:
        lo, hi = mixer.thrust_min_N, mixer.thrust_max_N
        M = mixer.matrix
        h = float(hover_rotor_N)
        if not all(lo[k] < h < hi[k] for k in range(4)):
            raise ValueError(
                f"hover thrust {h:g} N a rotor is outside the rotors' range "
                f"{min(lo):g}..{max(hi):g} N: the plant cannot hover"
            )
        tau = tuple(
            float(sum(abs(M[i, k]) * (hi[k] - lo[k]) for k in range(4)) / 2.0) for i in (1, 2, 3)
        )
        F_min = float(sum(M[0, k] * lo[k] for k in range(4)))
        F_max = float(sum(M[0, k] * hi[k] for k in range(4)))
        F_h = float(sum(M[0, k] * h for k in range(4)))
        return cls(
            thrust_min_N=tuple(lo),  # type: ignore[arg-type]
            thrust_max_N=tuple(hi),  # type: ignore[arg-type]
            F_min_N=F_min,
            F_max_N=F_max,
            tau_max_Nm=tau,  # type: ignore[arg-type]
            max_tilt_rad=max_tilt_rad,
            max_yaw_rate_radps=max_yaw_rate_radps,
            hover_rotor_N=h,
            rotor_span_N=tuple(min(hi[k] - h, h - lo[k]) for k in range(4)),  # type: ignore[arg-type]
            F_hover_N=F_h,
            F_span_N=min(F_max - F_h, F_h - F_min),
        )

    def thrust(self, a: float) -> float:
        """Collective thrust (N) of a normalised action: F_h + a dF."""
        return self.F_hover_N + a * self.F_span_N

    def thrust_action(self, F: float) -> float:
        """The normalised action of a collective thrust (inverse of ``thrust``)."""
        return (F - self.F_hover_N) / self.F_span_N

    def rotor_thrust(self, k: int, a: float) -> float:
        """Commanded thrust (N) of rotor k for a normalised action: h + a df_k."""
        return self.hover_rotor_N + a * self.rotor_span_N[k]

    def rotor_action(self, k: int, f: float) -> float:
        """The normalised action of rotor k's commanded thrust (inverse of ``rotor_thrust``)."""
        return (f - self.hover_rotor_N) / self.rotor_span_N[k]


class RotorThrusts:
    """a -> four commanded rotor thrusts, straight to the actuators (no mixer)."""

    name = "rotor_thrusts"
    labels = ("f1", "f2", "f3", "f4")

    def __init__(self, scaling: Scaling) -> None:
        self.scaling = scaling

    def reset(self, seen: State) -> None:
        pass

    def thrusts(self, a: list[float]) -> list[float]:
        h, df = self.scaling.hover_rotor_N, self.scaling.rotor_span_N
        return [h + a[k] * df[k] for k in range(4)]


class ThrustTorques:
    """a -> (F, tau_phi, tau_theta, tau_psi), mixed by eqs (1)-(4) like any controller's."""

    name = "thrust_torques"
    labels = ("F", "tau_phi", "tau_theta", "tau_psi")

    def __init__(self, scaling: Scaling) -> None:
        self.scaling = scaling

    def reset(self, seen: State) -> None:
        pass

    def command(self, a: list[float], seen: State) -> tuple[float, ...]:
        """(F, tau_phi, tau_theta, tau_psi, phi_r, theta_r, psi_r); no references here."""
        tx, ty, tz = self.scaling.tau_max_Nm
        nan = math.nan
        return (self.scaling.thrust(a[0]), a[1] * tx, a[2] * ty, a[3] * tz, nan, nan, nan)


class Attitude:
    """a -> (phi_r, theta_r, psi_r, F); the paper's UDE attitude loop (eq 30) makes the torques.

    The references are held over the env step and their rates are taken as 0 (the
    traditional and saturated designs' choice, controllers/cascade.py step 4).  The yaw
    reference moves at a_2 max_yaw_rate from the yaw seen at reset (``yaw_reference``).
    """

    name = "attitude"
    labels = ("phi_r", "theta_r", "psi_r", "F")

    def __init__(self, scaling: Scaling, *, gains: Gains, nominal, dt_s: float) -> None:
        self.scaling = scaling
        self._fresh = True
        g = gains
        self._dt = dt_s
        # (lambda, k, 1/T, inertia) of each axis (eq 30, integral UDE form) and its UDE state
        self._axes = (
            (g.lambda_eta1, g.k_eta1, 1.0 / g.T_eta1, nominal.I_x_kgm2),
            (g.lambda_eta2, g.k_eta2, 1.0 / g.T_eta2, nominal.I_y_kgm2),
            (g.lambda_eta3, g.k_eta3, 1.0 / g.T_eta3, nominal.I_z_kgm2),
        )
        self._ude = [(0.0, 0.0)] * 3
        self._yaw_step = scaling.max_yaw_rate_radps * dt_s  # psi_r change at |a_2| = 1
        #: the yaw reference (rad, NED) of the last command (the seen yaw after reset)
        self.yaw_reference = 0.0
        #: eps (eq 21, rad/s) and D_hat (eq 25, rad/s^2) of (phi, theta, psi) after a command.
        self.eps = (0.0, 0.0, 0.0)
        self.d_hat = (0.0, 0.0, 0.0)

    def references(self, a: list[float]) -> tuple[float, float, float]:
        """(phi_r, theta_r, psi_r) of an action (psi_r from ``yaw_reference``; nothing kept)."""
        tilt = self.scaling.max_tilt_rad
        return (
            a[0] * tilt,
            a[1] * tilt,
            math.remainder(self.yaw_reference + a[2] * self._yaw_step, _TWO_PI),
        )

    def yaw_action(self, psi_r: float) -> float:
        """The a_2 that moves the yaw reference towards ``psi_r`` (rad), clipped to [-1, 1]."""
        a = math.remainder(psi_r - self.yaw_reference, _TWO_PI) / self._yaw_step
        return min(1.0, max(-1.0, a))

    def reset(self, seen: State) -> None:
        """The loops start at the first action, with its references (as the cascade's reset
        takes the reference at t0: eps(t0) of eq 29); the yaw reference starts at the seen yaw."""
        self._fresh = True
        self.yaw_reference = seen.psi

    def command(self, a: list[float], seen: State) -> tuple[float, ...]:
        phi_r, theta_r, psi_r = self.references(a)
        self.yaw_reference = psi_r
        errors = (
            (phi_r - seen.phi, -seen.phi_dot),
            (theta_r - seen.theta, -seen.theta_dot),
            (math.remainder(psi_r - seen.psi, _TWO_PI), -seen.psi_dot),
        )  # (19), (20)
        if self._fresh:
            self._fresh = False
            self._ude = [
                ude_start(0.0, lam * e + e_dot)  # eps(t0), eq (21)
                for (lam, _, _, _), (e, e_dot) in zip(self._axes, errors, strict=True)
            ]
        tau, eps, d_hat = [], [], []
        for j, ((lam, k, c, inertia), (e, e_dot)) in enumerate(
            zip(self._axes, errors, strict=True)
        ):
            a_j, b_j, eps_j, u_d, t_j = attitude_axis(
                0.0, *self._ude[j], lam, k, c, inertia, e, e_dot, 0.0, self._dt
            )  # eq (30)
            self._ude[j] = (a_j, b_j)
            tau.append(t_j)
            eps.append(eps_j)
            d_hat.append(-u_d)
        self.eps, self.d_hat = tuple(eps), tuple(d_hat)
        return (self.scaling.thrust(a[3]), *tau, phi_r, theta_r, psi_r)


def checked_actions(action, shape: tuple[int, ...], labels: tuple[str, ...], name: str = "action"):
    """``action`` as a float64 array of exactly ``shape``, clipped to [-1, 1].

    ValueError naming the argument for what the action space does not contain and clipping
    cannot mend: another shape (a (2, 2) array is not a (4,) one), a non-real dtype
    (complex, strings, objects), NaN or infinity.  Values outside [-1, 1] are clipped (the
    nearest point of the space), as stable-baselines3 and Gymnasium's ClipAction do."""
    a = np.asarray(action)
    if a.dtype.kind not in "fiub":
        raise ValueError(
            f"{name}: expected real numbers ({', '.join(labels)}), got dtype {a.dtype}"
        )
    if a.shape != shape:
        raise ValueError(f"{name}: expected shape {shape} ({', '.join(labels)}), got {a.shape}")
    a = a.astype(np.float64)
    # the sum is finite when every value is (a sum that overflows is checked in full)
    if not math.isfinite(a.sum()) and not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: expected finite values in [-1, 1], got {a.tolist()}")
    return np.clip(a, -1.0, 1.0, out=a)


def make_action_map(name: str, scaling: Scaling, *, gains: Gains, nominal, dt_s: float):
    """One of ``ACTIONS``; ValueError naming the argument for any other name."""
    if name == "rotor_thrusts":
        return RotorThrusts(scaling)
    if name == "thrust_torques":
        return ThrustTorques(scaling)
    if name == "attitude":
        return Attitude(scaling, gains=gains, nominal=nominal, dt_s=dt_s)
    raise ValueError(f"action: expected one of {', '.join(map(repr, ACTIONS))}, got {name!r}")
