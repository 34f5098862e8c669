"""Importing this module loads the compiled kernels' machine code (from the cache, or
compiled once): what a campaign's worker pool preloads, so that every worker forked from it
starts with the machine code in memory instead of loading it again (a second or so
each: docs/performance.md, "Figures behind the code")."""

from __future__ import annotations

_TINY = """\
name: warm-up
duration_s: 0.002
frame: paper
physics: {timestep_s: 0.001, integrator: RK4}
initial: {position_m: [0, 0, -0.8]}
reference:
  waypoints:
    - {t_s: 0.0, position_m: [0, 0, -0.8]}
controller: {type: bounded_ude, gains: {preset: calibrated}}
"""


def warm_up() -> None:
    """Fly two steps through the compiled loop and one batch controller step (no-op when the
    kernels are unavailable)."""
    from mambo_sim.fast.jit import jit_unavailable

    if jit_unavailable() is not None:
        return
    import numpy as np

    from controllers import PRESETS, Bounds, NominalModel, make_controller
    from mambo_sim.fast.jit import kernels
    from mambo_sim.run.simulate import simulate
    from mambo_sim.scenario.spec import parse_scenario

    simulate(parse_scenario(_TINY, source="<warm-up>"))
    c = make_controller(
        "bounded_ude",
        gains=PRESETS["calibrated"],
        bounds=Bounds(0.2, 0.2),
        nominal=NominalModel(),
        dt_s=0.005,
    )
    kernels().cascade_variants(
        np.array([c.params]),
        np.array([c.controller_state]),
        np.zeros((15, 1)),
        np.zeros((12, 1)),
        np.zeros((25, 1)),
        np.zeros(1, dtype=bool),
    )


warm_up()
