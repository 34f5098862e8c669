"""A testbed controller as the env's policy: the baseline a learned policy is compared with.

``ControllerPolicy(env, controller)`` takes what ``simulate(controller=...)`` takes: None (the
scenario's), a built-in name (``bounded_ude``, ``pid``, ...), a plug-in type
``"package.module:ClassName"``, a controller class, or a controller object; names and
classes are built by ``mambo_sim.run.controllers`` with the scenario's params and a
``ControllerContext`` whose ``dt_s`` is the env's step.  It reads the seen state from the
observation (times ``observation_scale``) and the reference from the env
(``MamboEnv.current_reference``: the observation holds only its position), runs the
controller at the env's rate, and maps its ``Command`` onto the env's action space, the
inverse of ``mambo_sim.envs.actions``:

- ``rotor_thrusts``: the mixer's thrusts (eqs 1-4, clipped to the rotor range), normalised
  (the env clips |a| > 1: near the bottom of a rotor's range, below h - df);
- ``thrust_torques``: F and the torques, normalised (the env clips |a| > 1);
- ``attitude``: the controller's phi_r, theta_r, F and the yaw rate that moves the env's yaw
  reference to its psi_r in one step (clipped to max_yaw_rate); the env's own UDE attitude
  loop then flies them (the controller's torques are not used; a controller that gives no
  attitude references cannot fly this action space).
"""

from __future__ import annotations

import dataclasses
import inspect
from typing import Any

import numpy as np

from controllers.base import State
from mambo_sim.run.controllers import (
    build_controller,
    build_from,
    check_controller,
    controller_context,
    scenario_params,
)

_NS = len(State._fields)


class ControllerPolicy:
    """``policy(obs) -> action`` from a testbed controller; ``reset()`` after ``env.reset``."""

    def __init__(self, env, controller: Any = None) -> None:
        u = env.unwrapped
        self.env = u
        sc = u.scenario
        cfg = sc.controller
        # built as simulate() builds it (mambo_sim.run.controllers), stepped at the env's rate
        context = controller_context(dataclasses.replace(sc, control_rate_hz=u.control_rate_hz))
        if controller is None or isinstance(controller, str):
            type_ = controller or cfg.type
            controller = build_controller(
                type_, context, scenario_params(sc, type_), where="controller"
            )
        elif inspect.isclass(controller):
            name = f"{controller.__module__}:{controller.__qualname__}"
            controller = build_from(controller, name, context, {}, where="controller")
        else:
            check_controller(controller, type(controller).__name__, where="controller")
        self.controller = controller
        self.last_command = None
        self._thrusts = [0.0] * 4

    def reset(self, obs: np.ndarray | None = None) -> None:
        u = self.env
        state = u.seen_state if obs is None else self._state(obs)
        reset = getattr(self.controller, "reset", None)  # optional (controllers.base.Controller)
        if reset is not None:
            reset(u.time_s, state, u.current_reference())

    def _state(self, obs: np.ndarray) -> State:
        """The seen state of an observation (normalised or not: ``observation_scale``)."""
        o = np.asarray(obs, dtype=float)[:_NS] * self.env.observation_scale[:_NS]
        return State(*o.tolist())

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        u = self.env
        state = self._state(obs)
        c = self.controller.update(u.time_s, state, u.current_reference())
        self.last_command = c
        s = u.scaling
        name = u.action_name
        if name == "attitude":
            if c.phi_r is None or c.theta_r is None:
                raise ValueError(
                    "controller: gives no attitude references (phi_r, theta_r); "
                    "fly it with action='thrust_torques' or 'rotor_thrusts'"
                )
            tilt = s.max_tilt_rad
            psi_r = c.psi_r if c.psi_r is not None else u.current_reference().psi
            return np.array(
                [c.phi_r / tilt, c.theta_r / tilt, u.yaw_action(psi_r), s.thrust_action(c.F)]
            )
        if name == "thrust_torques":
            tx, ty, tz = s.tau_max_Nm
            return np.array(
                [s.thrust_action(c.F), c.tau_phi / tx, c.tau_theta / ty, c.tau_psi / tz]
            )
        thr = self._thrusts
        u.plant.mixer.mix(c.F, c.tau_phi, c.tau_theta, c.tau_psi, thr)
        return np.array([s.rotor_action(k, thr[k]) for k in range(4)])
