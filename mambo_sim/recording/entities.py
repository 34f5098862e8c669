"""Names the writer, the blueprint and the reader of a recording share."""

from __future__ import annotations

APP_ID = "mambo-sim"
FORMAT = "mambo-sim recording 1"
TIMELINE = "sim_time"
PROPERTY = "mambo_sim"  # recording property /__properties/mambo_sim: format, runs, series

#: The UDE estimate plots: loop, channels, unit of D-hat and d.
UDE_GROUPS = (("attitude", ("phi", "theta", "psi"), "rad/s^2"),
              ("position", ("x", "y", "z"), "m/s^2"))  # fmt: skip
