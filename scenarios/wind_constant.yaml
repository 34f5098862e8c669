# A steady wind: 0.05 N from the south-west pushing north-east for the whole flight, about
# 4 deg of the 12 deg bound to hold position (atan(0.05 / (0.073 * 9.81))). The UDE has to
# learn it; the paper did not test this.
name: wind_constant
description: The three-waypoint flight in a constant 0.05 N horizontal wind.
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
  bounds: {roll_deg: 12, pitch_deg: 12}
disturbances:
  - {kind: force, frame: world, vector: [0.035, 0.035, 0], shape: constant}
expect:
  bounded_ude:
    max_abs_roll_ref_deg: {at_most: 12}
    max_abs_pitch_ref_deg: {at_most: 12}
    waypoint_errors_m: {below: 0.05}
    crashed: {equals: false}
  ude:
    max_abs_roll_ref_deg: {above: 12}
    waypoint_errors_m: {below: 0.05}
    crashed: {equals: false}
