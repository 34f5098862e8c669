# The three-waypoint flight under a sinusoidal roll torque of 2e-3 N m (0.7 s period), in
# the body frame, for the whole flight (findings.md sec 10, re-measured in
# docs/reproduction.md section 8).
#
# Sec. III-C concludes that the actual phi and theta stay inside the bound. They do not
# here: phi_r stays inside 12 deg, but the attitude loop cannot reject a torque of this size
# (34 rad/s^2 on I_x) in time, so the actual roll goes past the bound. The reference bound
# does not bound the camera's tilt. The expect block states what was measured.
name: body_torque_sine
description: >
  The three-waypoint flight with a 2e-3 N m, 0.7 s sinusoidal body roll torque: the
  references stay inside 12 deg, the actual roll does not.
duration_s: 25
frame: paper
physics: {timestep_s: 0.001, integrator: RK4}
initial:
  position_m: [0, 0, -0.8]
reference:
  profile: step
  waypoints:
    - {t_s: 1, position_m: [-0.1, -0.1, -0.8]}
    - {t_s: 7, position_m: [-0.1, 0.9, -0.8]}
    - {t_s: 16, position_m: [-1.1, 0.9, -0.8]}
controller:
  type: bounded_ude
  gains: {preset: calibrated}
  bounds: {roll_deg: 12, pitch_deg: 12}
disturbances:
  - {kind: torque, frame: body, vector: [0.002, 0, 0], shape: sine, period_s: 0.7}
expect:
  bounded_ude:
    max_abs_roll_ref_deg: {below: 12}       # the paper's bound on the reference holds ...
    max_abs_pitch_ref_deg: {below: 12}
    max_actual_over_bound_deg: {above: 1.5} # ... the actual roll does not (FAILS Sec. III-C)
    time_outside_bound_s: {above: 0.1}
    waypoint_errors_m: {below: 0.05}
    crashed: {equals: false}
  saturated_ude:
    max_abs_roll_ref_deg: {at_most: 12}
    max_actual_over_bound_deg: {above: 1.5}
    crashed: {equals: false}
