# A wind that needs more tilt than the bound allows, then stops (findings.md sec 7).
# 0.26 N north for 6 s needs atan(0.26 / (0.073 * 9.81)) = 20 deg of pitch; the bound is 12.
# While u_xi stays far outside the ellipse, k_b decays towards 0, an absorbing state of
# eqs (38)-(39); after the wind stops, u_b moves at a rate proportional to k_b^2, so it stays
# pinned at the bound long after the wind is gone.
name: wind_exceeds_bound
description: Hover at the origin; a wind beyond what 12 deg can hold blows from 2 s to 8 s.
duration_s: 25
frame: paper
physics: {timestep_s: 0.001, integrator: RK4}
initial:
  position_m: [0, 0, -0.8]
reference:
  waypoints:
    - {t_s: 0.5, position_m: [0, 0, -0.8]}
controller:
  type: bounded_ude
  gains: {preset: calibrated}
  bounds: {roll_deg: 12, pitch_deg: 12}
disturbances:
  - {kind: force, vector: [0.26, 0, 0], shape: step, start_s: 2, end_s: 8}
#
# Measured (docs/reproduction.md): the bound holds, and that is all. At 12 deg the vehicle
# cannot hold against the wind and is blown about 50 m downwind while the UDE integral winds
# up; after the wind stops, theta_r stays at the bound (k_b = 0) until 24 s and drives the
# vehicle about 116 m past the origin by 25 s. The plain clip winds up the same way. The
# traditional UDE, allowed 27.5 deg, holds position throughout.
expect:
  bounded_ude:
    max_abs_pitch_ref_deg: {at_most: 12}
    final_position_error_m: {above: 1.0}    # FAILS: does not return after the wind stops
    min_k_b: {below: 1.0e-100}
    crashed: {equals: false}
  saturated_ude:
    max_abs_pitch_ref_deg: {at_most: 12}
    final_position_error_m: {above: 1.0}    # windup: does not return either
  ude:
    max_abs_pitch_ref_deg: {above: 12}
    final_position_error_m: {below: 0.05}
    crashed: {equals: false}
