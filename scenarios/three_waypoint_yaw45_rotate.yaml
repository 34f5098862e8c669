# The paper's three-waypoint flight (three_waypoint.yaml) facing 45 deg from north the whole
# time (initial and reference yaw 45 deg: no yaw step), with controller.yaw_map: rotate.
#
# NOT the paper's design: eqs (36)-(37) ignore yaw, and with the paper's map (yaw_map: paper)
# this flight diverges: measured in docs/reproduction.md section 7, where the paper's map
# stops working past 32 deg (bounded_ude) and 42 deg (ude, saturated_ude). With
# yaw_map: rotate, u_xi is expressed in the yaw-rotated frame first and the bounded
# integrators run on it (controllers/cascade.py), so the bound holds on the body tilt.
name: three_waypoint_yaw45_rotate
description: >
  The three-waypoint flight at a constant 45 deg yaw with the yaw-rotated position map
  (controller.yaw_map rotate, not the paper's design); 12 deg bounds.
duration_s: 25
frame: paper
physics: {timestep_s: 0.001, integrator: RK4}
initial:
  position_m: [0, 0, -0.8]
  yaw_deg: 45
reference:
  profile: step
  yaw_deg: 45
  waypoints:
    - {t_s: 1, position_m: [-0.1, -0.1, -0.8]}
    - {t_s: 7, position_m: [-0.1, 0.9, -0.8]}
    - {t_s: 16, position_m: [-1.1, 0.9, -0.8]}
controller:
  type: bounded_ude
  gains: {preset: calibrated}
  bounds: {roll_deg: 12, pitch_deg: 12}
  yaw_map: rotate
expect:
  bounded_ude:              # every waypoint, references inside the bound
    max_abs_roll_ref_deg: {below: 12}
    max_abs_pitch_ref_deg: {below: 12}
    waypoint_errors_m: {below: 0.05}
    crashed: {equals: false}
  ude:                      # the traditional design converges too, and still breaks the bound
    max_abs_roll_ref_deg: {above: 12}
    waypoint_errors_m: {below: 0.05}
    crashed: {equals: false}
