# A payload of +25 % of the 73 g (18.25 g at the centre of mass) that the controller does
# not know about: its nominal model keeps m = 0.073 kg. Hover then needs 68 % of full thrust.
name: payload_25
description: The three-waypoint flight carrying an unmodelled +25 % mass.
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
plant:
  payload_kg: 0.01825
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
