"""What an ``expect`` block may name: the summary metrics and the relations of a condition.

Declared here so that ``scenario/`` validates a scenario without importing ``run/``;
``mambo_sim.run.metrics`` checks at import that each name is a field of its ``Summary``.
"""

from __future__ import annotations

#: Summary metrics a scenario's ``expect`` block may put a condition on.
EXPECTABLE_METRICS = frozenset(
    {
        "max_abs_roll_ref_deg",
        "max_abs_pitch_ref_deg",
        "max_abs_roll_deg",
        "max_abs_pitch_deg",
        "final_position_error_m",
        "waypoint_errors_m",
        "waypoint_reach_times_s",
        "waypoint_settle_times_s",
        "max_overshoot_m",
        "max_departure_m",
        "max_actual_over_bound_deg",
        "time_outside_bound_s",
        "max_position_error_after_s",
        "rotor_saturation_s",
        "min_k_b",
        "max_ref_rate_dps",
        "max_body_rate_dps",
        "max_image_motion_px",
        "crashed",
        "failed",
        "max_tilt_deg",
        "max_tilt_ref_deg",
        "tracking_lost_frames",
        "tracking_lost_s",
        "min_tracking_inliers",
        "max_tracking_gap_s",
        "wrong_model_frames",
        "max_vo_error_m",
    }
)

#: Relations of a condition, in the order they are evaluated and printed.
RELATIONS = ("below", "at_most", "above", "at_least", "equals")
