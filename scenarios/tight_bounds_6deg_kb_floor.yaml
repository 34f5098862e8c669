# tight_bounds_6deg.yaml with the optional latch-up remedy: k_b kept >= 0.05 (gain k_b_floor,
# off by default; controllers/bounded.py). The reference then stays at most
# sqrt(1 - 0.05^2) of the bound, and the vehicle no longer latches.
# The same flight with 6 deg bounds: u_xi max halves, so the bounded controller spends longer
# on its ellipse's edge (k_b near 0) and the 1 m legs take longer.
name: tight_bounds_6deg_kb_floor
description: (k_b floor remedy) The three-waypoint flight with roll and pitch bounded at 6 deg.
duration_s: 25
frame: paper
physics: {timestep_s: 0.001, integrator: RK4}
initial:
  position_m: [0, 0, -0.8]
reference:
  waypoints:
    - {t_s: 1, position_m: [-0.1, -0.1, -0.8]}
    - {t_s: 7, position_m: [-0.1, 0.9, -0.8]}
    - {t_s: 16, position_m: [-1.1, 0.9, -0.8]}
controller:
  type: bounded_ude
  gains: {preset: calibrated, k_b_floor: 0.05}
  bounds: {roll_deg: 6, pitch_deg: 6}
expect:
  bounded_ude:
    max_abs_roll_ref_deg: {below: 6}
    max_abs_pitch_ref_deg: {below: 6}
    waypoint_errors_m: {below: 0.05}
    min_k_b: {at_least: 0.05}
    crashed: {equals: false}
