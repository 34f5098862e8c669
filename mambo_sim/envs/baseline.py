"""A testbed controller as the env's policy: the baseline a learned policy is compared with.

``ControllerPolicy(env, "bounded_ude")`` (or any object with the ``Controller`` protocol's
``reset`` and ``update``, e.g. a plug-in) reads the seen state from the observation and the
reference from the env (``MamboEnv.current_reference``: the observation holds only its
position), runs the controller at the env's rate, and maps its ``Command`` onto the env's
action space, the inverse of ``mambo_sim.envs.actions``:

- ``rotor_thrusts``: the mixer's thrusts (eqs 1-4, clipped to the rotor range), normalised;
- ``thrust_torques``: F and the torques, normalised (the env clips |a| > 1);
- ``attitude``: the controller's phi_r, theta_r, psi_r and F; the env's own UDE attitude
  loop then flies them (the controller's torques are not used; a controller that gives no
  attitude references cannot fly this action space).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from controllers import make_controller
from controllers.base import Bounds, State

_NS = len(State._fields)


class ControllerPolicy:
    """``policy(obs) -> action`` from a testbed controller; ``reset()`` after ``env.reset``."""

    def __init__(self, env, controller: Any = None) -> None:
        u = env.unwrapped
        self.env = u
        sc = u.scenario
        cfg = sc.controller
        if controller is None or isinstance(controller, str):
            # the scenario's gains, bounds and nominal model, stepped at the env's rate
            bounds = Bounds(math.radians(cfg.bounds.roll_deg), math.radians(cfg.bounds.pitch_deg))
            controller = make_controller(
                controller or cfg.type, gains=cfg.gains_values(), bounds=bounds,
                nominal=cfg.nominal.model(), dt_s=1.0 / u.control_rate_hz,
                attitude_ref_rate=cfg.reference_rate == "closed_form", yaw_map=cfg.yaw_map,
            )  # fmt: skip
        elif not (callable(getattr(controller, "update", None))
                  and callable(getattr(controller, "reset", None))):  # fmt: skip
            raise ValueError(
                "controller: expected a controller name or an object with reset(t, state, "
                f"reference) and update(t, state, reference), got {controller!r}"
            )
        self.controller = controller
        self.last_command = None
        self._thrusts = [0.0] * 4

    def reset(self, obs: np.ndarray | None = None) -> None:
        u = self.env
        state = u.seen_state if obs is None else State(*np.asarray(obs)[:_NS].tolist())
        self.controller.reset(u.time_s, state, u.current_reference())

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        u = self.env
        state = State(*np.asarray(obs, dtype=float)[:_NS].tolist())
        c = self.controller.update(u.time_s, state, u.current_reference())
        self.last_command = c
        s = u.scaling
        name = u.action_name
        if name == "attitude":
            if c.phi_r is None or c.theta_r is None:
                raise ValueError("controller: gives no attitude references (phi_r, theta_r); "
                                 "fly it with action='thrust_torques' or 'rotor_thrusts'")
            tilt = s.max_tilt_rad
            psi_r = c.psi_r if c.psi_r is not None else u.current_reference().psi
            return np.array([c.phi_r / tilt, c.theta_r / tilt, psi_r / math.pi,
                             s.thrust_action(c.F)])  # fmt: skip
        if name == "thrust_torques":
            tx, ty, tz = s.tau_max_Nm
            return np.array([s.thrust_action(c.F), c.tau_phi / tx, c.tau_theta / ty,
                             c.tau_psi / tz])  # fmt: skip
        thr = self._thrusts
        u.plant.mixer.mix(c.F, c.tau_phi, c.tau_theta, c.tau_psi, thr)
        lo, hi = s.thrust_min_N, s.thrust_max_N
        return np.array([2.0 * (thr[k] - lo[k]) / (hi[k] - lo[k]) - 1.0 for k in range(4)])
