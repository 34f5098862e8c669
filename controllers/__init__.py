"""The paper's controller stack (Sec. III): UDE attitude and altitude, bounded/traditional position.

Pure Python (math, dataclasses, typing): never imports mujoco or mambo_sim.  Everything is in
the paper's frame (NED world, FRD body, Z-Y-X Euler), see ``controllers.base``.

    make_controller("bounded_ude", gains=PRESETS["calibrated"], bounds=Bounds(r, r),
                    nominal=NominalModel(), dt_s=0.001)
"""

from __future__ import annotations

import difflib

from controllers.base import Bounds, Command, Controller, NominalModel, Reference, State
from controllers.cascade import CascadeUDE
from controllers.gains import PRESETS, Gains, gains_with

CONTROLLER_NAMES = ("bounded_ude", "ude", "saturated_ude")

#: The ``CascadeUDE`` position output of each controller name.
POSITION_MODE_OF = {"bounded_ude": "bounded", "ude": "ude", "saturated_ude": "saturated"}

__all__ = [
    "CONTROLLER_NAMES",
    "POSITION_MODE_OF",
    "PRESETS",
    "Bounds",
    "CascadeUDE",
    "Command",
    "Controller",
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
) -> Controller:
    """Build one of ``CONTROLLER_NAMES``; KeyError (with a suggestion) for any other name.

    ``attitude_ref_rate`` (bounded_ude only): feed d(theta_r)/dt = u_b1_dot / K_x and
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
