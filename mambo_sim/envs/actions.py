"""The env's action spaces: normalised actions in [-1, 1] -> the wrench (F, tau) of eqs (1)-(4).

Three maps, chosen by name (docs/envs.md gives the table):

- ``rotor_thrusts``  (4): a_k -> commanded rotor thrust f_k = lo_k + (a_k + 1)/2 (hi_k - lo_k),
  lo..hi the rotor's thrust range (the actuator's ``ctrlrange``: w_min..w_max of the model);
- ``thrust_torques`` (4): collective thrust F = F_min + (a_0 + 1)/2 (F_max - F_min) with
  F_min, F_max the sums of the rotors' limits, and body torques tau_i = a_i tau_max_i, with
  tau_max_i = sum_k |M_ik| (hi_k - lo_k) / 2 the largest torque the rotors make about that
  axis (M the mixer's allocation matrix); the mixer clips, as for any controller;
- ``attitude``       (4): references phi_r = a_0 max_tilt, theta_r = a_1 max_tilt,
  psi_r = a_2 pi and the thrust F as above; the paper's UDE attitude loop (eq 30, the
  scenario's gains and nominal inertia, ``controllers.ude.attitude_axis``) turns them into
  torques at every env step.  ``max_tilt`` defaults to 30 deg, above the scenario's bound on
  purpose: a policy can break the bound, and the reward's ``tilt`` term says so.

Everything is in the paper's frame (FRD body, NED world, Z-Y-X Euler).  The per-step
``command`` methods take and return plain floats (this runs at the control rate).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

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

    @classmethod
    def of_mixer(cls, mixer, *, max_tilt_rad: float) -> Scaling:
        lo, hi = mixer.thrust_min_N, mixer.thrust_max_N
        M = mixer.matrix
        tau = tuple(float(sum(abs(M[i, k]) * (hi[k] - lo[k]) for k in range(4)) / 2.0)
                    for i in (1, 2, 3))  # fmt: skip
        return cls(
            thrust_min_N=tuple(lo),  # type: ignore[arg-type]
            thrust_max_N=tuple(hi),  # type: ignore[arg-type]
            F_min_N=float(sum(M[0, k] * lo[k] for k in range(4))),
            F_max_N=float(sum(M[0, k] * hi[k] for k in range(4))),
            tau_max_Nm=tau,  # type: ignore[arg-type]
            max_tilt_rad=max_tilt_rad,
        )

    def thrust(self, a: float) -> float:
        """Collective thrust (N) of a normalised action."""
        return self.F_min_N + 0.5 * (a + 1.0) * (self.F_max_N - self.F_min_N)

    def thrust_action(self, F: float) -> float:
        """The normalised action of a collective thrust (inverse of ``thrust``)."""
        return 2.0 * (F - self.F_min_N) / (self.F_max_N - self.F_min_N) - 1.0


class RotorThrusts:
    """a -> four commanded rotor thrusts, straight to the actuators (no mixer)."""

    name = "rotor_thrusts"
    labels = ("f1", "f2", "f3", "f4")

    def __init__(self, scaling: Scaling) -> None:
        self.scaling = scaling

    def reset(self, seen: State) -> None:
        pass

    def thrusts(self, a: list[float]) -> list[float]:
        lo, hi = self.scaling.thrust_min_N, self.scaling.thrust_max_N
        return [lo[k] + 0.5 * (a[k] + 1.0) * (hi[k] - lo[k]) for k in range(4)]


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
    traditional and saturated designs' choice, controllers/cascade.py step 4).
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
        #: eps (eq 21, rad/s) and D_hat (eq 25, rad/s^2) of (phi, theta, psi) after a command.
        self.eps = (0.0, 0.0, 0.0)
        self.d_hat = (0.0, 0.0, 0.0)

    def references(self, a: list[float]) -> tuple[float, float, float]:
        tilt = self.scaling.max_tilt_rad
        return a[0] * tilt, a[1] * tilt, a[2] * math.pi

    def reset(self, seen: State) -> None:
        """The loops start at the first action, with its references (as the cascade's reset
        takes the reference at t0: eps(t0) of eq 29)."""
        self._fresh = True

    def command(self, a: list[float], seen: State) -> tuple[float, ...]:
        phi_r, theta_r, psi_r = self.references(a)
        errors = ((phi_r - seen.phi, -seen.phi_dot), (theta_r - seen.theta, -seen.theta_dot),
                  (math.remainder(psi_r - seen.psi, _TWO_PI), -seen.psi_dot))  # (19), (20)
        if self._fresh:
            self._fresh = False
            self._ude = [ude_start(0.0, lam * e + e_dot)  # eps(t0), eq (21)
                         for (lam, _, _, _), (e, e_dot) in zip(self._axes, errors, strict=True)]
        tau, eps, d_hat = [], [], []
        for j, ((lam, k, c, inertia), (e, e_dot)) in enumerate(zip(self._axes, errors,
                                                                   strict=True)):  # fmt: skip
            a_j, b_j, eps_j, u_d, t_j = attitude_axis(0.0, *self._ude[j], lam, k, c, inertia, e,
                                                      e_dot, 0.0, self._dt)  # eq (30)  # fmt: skip
            self._ude[j] = (a_j, b_j)
            tau.append(t_j)
            eps.append(eps_j)
            d_hat.append(-u_d)
        self.eps, self.d_hat = tuple(eps), tuple(d_hat)
        return (self.scaling.thrust(a[3]), *tau, phi_r, theta_r, psi_r)


def make_action_map(name: str, scaling: Scaling, *, gains: Gains, nominal, dt_s: float):
    """One of ``ACTIONS``; ValueError naming the argument for any other name."""
    if name == "rotor_thrusts":
        return RotorThrusts(scaling)
    if name == "thrust_torques":
        return ThrustTorques(scaling)
    if name == "attitude":
        return Attitude(scaling, gains=gains, nominal=nominal, dt_s=dt_s)
    raise ValueError(f"action: expected one of {', '.join(map(repr, ACTIONS))}, got {name!r}")
