"""Names the writer, the blueprint and the reader of a recording share."""

from __future__ import annotations

APP_ID = "mambo-sim"
FORMAT = "mambo-sim recording 1"
TIMELINE = "sim_time"
PROPERTY = "mambo_sim"  # recording property /__properties/mambo_sim: format, runs, series

#: A controller's declared signals: one entity each, ``<prefix>/controller/<name>``.
SIGNALS_ROOT = "/controller"

#: The signals of the bounded design's views (u_b, u_xi, k_b, Fig. 3 phase portrait).
BOUNDED_SIGNALS = ("u_xi1", "u_xi2", "u_b1", "u_b2", "k_b1", "k_b2")

#: The UDE estimate plots: loop, channels, unit of D-hat (signal d_hat_<channel>) and of the
#: injected d (entity /disturbance/<loop>).
UDE_GROUPS = (
    ("attitude", ("phi", "theta", "psi"), "rad/s^2"),
    ("position", ("x", "y", "z"), "m/s^2"),
)
