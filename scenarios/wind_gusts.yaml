# Gusts (1 - cos, 0.08 N peak, about 6 deg of tilt to reject) across each leg of the
# flight, on top of band-limited turbulence (0.01 N std per axis, 1 Hz, seeded).
name: wind_gusts
description: The three-waypoint flight through 1 - cos gusts and seeded turbulence.
duration_s: 25
seed: 7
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
  - {kind: force, vector: [0.08, 0, 0], shape: gust, start_s: 3, duration_s: 1.5}
  - {kind: force, vector: [0, -0.08, 0], shape: gust, start_s: 11, duration_s: 1.0}
  - {kind: force, vector: [0.06, 0.06, 0], shape: gust, start_s: 19, duration_s: 2.0}
  - {kind: force, vector: [0.01, 0.01, 0.005], shape: random, bandwidth_hz: 1.0}
expect:
  bounded_ude:
    max_abs_roll_ref_deg: {at_most: 12}
    max_abs_pitch_ref_deg: {at_most: 12}
    waypoint_errors_m: {below: 0.05}
    crashed: {equals: false}
  ude:
    max_abs_roll_ref_deg: {above: 12}
    crashed: {equals: false}
