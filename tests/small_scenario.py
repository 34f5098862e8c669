"""A short hover-and-step scenario that tests extend with their own YAML sections."""

from __future__ import annotations

import textwrap

from mambo_sim.scenario.spec import Scenario, parse_scenario


def small_scenario(
    extra: str = "", *, duration: float = 1.0, t_waypoint: float = 0.2, integrator: str = "RK4"
) -> Scenario:
    """Hover at 0.8 m (paper frame), step 0.14 m sideways at ``t_waypoint``, control at 200 Hz."""
    return parse_scenario(small_scenario_text(extra, duration=duration, t_waypoint=t_waypoint,
                                              integrator=integrator))  # fmt: skip


def small_scenario_text(
    extra: str = "", *, duration: float = 1.0, t_waypoint: float = 0.2, integrator: str = "RK4"
) -> str:
    """The YAML text of ``small_scenario`` (for files and ``--set`` style overrides)."""
    text = textwrap.dedent(
        f"""\
        name: t
        duration_s: {duration}
        frame: paper
        physics: {{timestep_s: 0.001, integrator: {integrator}}}
        control_rate_hz: 200
        initial: {{position_m: [0, 0, -0.8]}}
        reference:
          waypoints:
            - {{t_s: {t_waypoint}, position_m: [-0.1, 0.1, -0.8]}}
        controller: {{type: bounded_ude, gains: {{preset: calibrated}}}}
        """
    )
    return text + textwrap.dedent(extra)
