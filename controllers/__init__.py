"""The paper's controller stack (Sec. III): UDE attitude and altitude, bounded/traditional position.

Pure Python (math, dataclasses, typing): never imports mujoco or mambo_sim.  Everything is in
the paper's frame (NED world, FRD body, Z-Y-X Euler), see ``controllers.base``.

    make_controller("bounded_ude", gains=PRESETS["calibrated"], bounds=Bounds(r, r),
                    nominal=NominalModel(), dt_s=0.001)
"""

from __future__ import annotations

import difflib

from controllers.base import (
    Bounds,
    Command,
    Controller,
    ControllerContext,
    NominalModel,
    Reference,
    State,
)
from controllers.cascade import CascadeUDE
from controllers.gains import PRESETS, Gains, gains_with

#: The paper's three designs.
PAPER_DESIGNS = ("bounded_ude", "ude", "saturated_ude")
#: The UDE cascades (``make_controller`` builds them; each has a vectorised port): the
#: paper's three and ``rate_bounded_ude`` (not the paper's: ``controllers.bounded``).
CONTROLLER_NAMES = (*PAPER_DESIGNS, "rate_bounded_ude")
UDE_NAMES = CONTROLLER_NAMES

#: Every built-in controller name -> the ``module:factory`` it is built from, as a plug-in
#: is (``mambo_sim.run.controllers``): ``factory(context=ControllerContext, **params)``.
#: ``pid`` is written against mambo_sim's public API only (imported when it is asked for).
BUILTIN_CONTROLLERS = {
    "bounded_ude": "controllers.cascade:bounded_ude",
    "ude": "controllers.cascade:ude",
    "saturated_ude": "controllers.cascade:saturated_ude",
    "rate_bounded_ude": "controllers.cascade:rate_bounded_ude",
    "pid": "controllers.pid:CascadedPID",
}

#: The ``CascadeUDE`` position output of each controller name.
POSITION_MODE_OF = {
    "bounded_ude": "bounded",
    "ude": "ude",
    "saturated_ude": "saturated",
    "rate_bounded_ude": "rate_bounded",
}

__all__ = [
    "BUILTIN_CONTROLLERS",
    "CONTROLLER_NAMES",
    "PAPER_DESIGNS",
    "POSITION_MODE_OF",
    "PRESETS",
    "UDE_NAMES",
    "Bounds",
    "CascadeUDE",
    "Command",
    "Controller",
    "ControllerContext",
    "Gains",
    "NominalModel",
    "Reference",
    "State",
    "gains_with",
    "make_controller",
]


def make_controller(
    name: str,
    *,
    gains: Gains,
    bounds: Bounds,
    nominal: NominalModel,
    dt_s: float,
    attitude_ref_rate: bool = False,
    yaw_map: str = "paper",
) -> CascadeUDE:
    """Build one of ``CONTROLLER_NAMES``; KeyError (with a suggestion) for any other name.

    ``rate_bounded_ude`` reads ``bounds.rate_max_radps`` and ``bounds.k_b_min`` too.
    ``attitude_ref_rate`` (bounded_ude, rate_bounded_ude): feed d(theta_r)/dt = u_b1_dot / K_x and
    d(phi_r)/dt = -u_b2_dot / K_y (closed form, eq 38) to the attitude loop (True), or 0
    (False, the default, as a scenario's ``reference_rate: zero``).  See docs/gains.md for
    what each does to torques and actual angles.
    ``yaw_map``: "paper" (eqs 36-37 as printed, correct at psi = 0 only) or "rotate" (not
    the paper's: u_xi in the yaw-rotated frame first; ``controllers.cascade`` docstring).
    """
    try:
        position = POSITION_MODE_OF[name]
    except KeyError:
        close = difflib.get_close_matches(str(name), CONTROLLER_NAMES, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise KeyError(
            f"unknown controller {name!r} (known: {', '.join(CONTROLLER_NAMES)})" + hint
        ) from None
    return CascadeUDE(
        name=name,
        position=position,
        gains=gains,
        bounds=bounds,
        nominal=nominal,
        dt_s=dt_s,
        attitude_ref_rate=attitude_ref_rate,
        yaw_map=yaw_map,
    )
