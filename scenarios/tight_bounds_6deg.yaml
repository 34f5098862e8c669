# The same flight with 6 deg bounds: u_xi max halves, so the bounded controller spends longer
# on its ellipse's edge (k_b near 0) and the 1 m legs take longer.
name: tight_bounds_6deg
description: The three-waypoint flight with roll and pitch bounded at 6 deg.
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
  gains: {preset: calibrated}
  bounds: {roll_deg: 6, pitch_deg: 6}
#
# Measured (docs/reproduction.md): the bound holds, but the bounded design does NOT reach the
# second and third waypoints. u_xi stays far outside the 6 deg ellipse for the whole 1 m leg,
# k_b decays to 0 (an absorbing state of eqs 38-39, findings.md sec 7), u_b stays pinned at
# the bound after the vehicle arrives, and it flies past. The expect block states that
# failure; tight_bounds_6deg_kb_floor.yaml shows the optional remedy. The plain clip
# (saturated_ude) flies this one correctly.
expect:
  bounded_ude:
    max_abs_roll_ref_deg: {at_most: 6}
    max_abs_pitch_ref_deg: {at_most: 6}
    final_position_error_m: {above: 0.05}   # FAILS the paper's tracking claim: latch-up
    min_k_b: {below: 1.0e-100}               # ... because k_b collapsed
    crashed: {equals: false}
  saturated_ude:
    max_abs_roll_ref_deg: {at_most: 6}
    max_abs_pitch_ref_deg: {at_most: 6}
    waypoint_errors_m: {below: 0.05}
    crashed: {equals: false}
