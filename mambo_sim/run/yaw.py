"""Yaws the paper's position map (eqs 36-37) was measured not to fly: the limits and the warnings.

Here, in the run package, because ``simulate`` gives the warnings: the scenario package
imports from ``run`` (metrics, controllers), never the other way round.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from mambo_sim.scenario.spec import Scenario

#: Largest constant yaw (deg, either sign) at which each design still reached every waypoint
#: of the three-waypoint path (5 cm before the next is given) with the paper's yaw map
#: (eqs 36-37) and the calibrated gains.  Measured, docs/reproduction.md section 7: bounded
#: diverges from 32.5 deg; ude and saturated_ude miss waypoint 2 from 43 deg and stop
#: converging at 44 and 43.5 deg.
PAPER_YAW_MAP_LIMIT_DEG = {"bounded_ude": 32.25, "ude": 42.0, "saturated_ude": 42.0}
#: Largest yaw step (reference - initial, deg) every design survived at t = 0 (calibrated
#: gains; 40.5 survived, 41 flipped ude and saturated_ude, 41.5 crashed all three), with
#: either yaw map: the yaw loop asks for more torque than the rotors give.
YAW_STEP_LIMIT_DEG = 40.0


def yaw_warnings(scenario: Scenario, controller: str | None = None) -> list[str]:
    """One-line warnings for yaws this scenario flies past what was measured to work.

    The flight's yaw is ``reference.yaw_deg`` (the initial yaw alone does not destabilise:
    the yaw loop turns to the reference within the first second, docs/reproduction.md).
    No yaw-map warning with ``controller.yaw_map: rotate``; the yaw-step one holds for both.
    """
    name = controller or scenario.controller.type
    out = []
    yaw = scenario.reference.yaw_deg
    wrapped = abs(math.remainder(yaw, 360.0))
    limit = PAPER_YAW_MAP_LIMIT_DEG.get(name)
    if scenario.controller.yaw_map == "paper" and limit is not None and wrapped > limit:
        out.append(
            f"{scenario.name}: reference.yaw_deg = {yaw:g} is past {limit:g} deg, beyond which "
            f"the paper's yaw map (eqs 36-37) no longer flew {name} to its waypoints "
            "(docs/reproduction.md section 7); set controller.yaw_map: rotate (not the "
            "paper's design) to fly at this yaw"
        )
    step = abs(math.remainder(yaw - scenario.initial.yaw_deg, 360.0))
    if step > YAW_STEP_LIMIT_DEG:
        out.append(
            f"{scenario.name}: the yaw steps by {step:g} deg at t = 0 (initial.yaw_deg "
            f"{scenario.initial.yaw_deg:g} -> reference.yaw_deg {yaw:g}); steps beyond "
            f"{YAW_STEP_LIMIT_DEG:g} deg saturated the rotors and crashed with the "
            "calibrated gains (docs/reproduction.md section 7)"
        )
    return out
