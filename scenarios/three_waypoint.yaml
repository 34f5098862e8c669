# Sec. IV-B of the paper: the three-waypoint flight, with the calibrated gains.
#
# Frame: the paper's own (NED: x north, y east, z down), so x and y read exactly like the
# paper's numbers. The paper prints altitude as z = +0.8 m with z up, while its model
# (eq 10: z'' = -(F/m) cos(theta) cos(phi) + g) has z down; in that frame 0.8 m of altitude
# is z = -0.8. That sign is the only conversion.
#
# Start: already hovering at [0, 0, 0.8] m (the paper's vehicle takes off first; the testbed
# starts after takeoff, so the flight begins at t = 0 in hover).
name: three_waypoint
description: >
  The paper's three-waypoint trajectory (Sec. IV-B, Fig. 5-6): hover at [0, 0, 0.8] m, then
  [-0.1, -0.1, 0.8] at 1 s, [-0.1, 0.9, 0.8] at 7 s, [-1.1, 0.9, 0.8] at 16 s; 12 deg bounds.
duration_s: 25
frame: paper
physics: {timestep_s: 0.001, integrator: RK4}
seed: 0
initial:
  position_m: [0, 0, -0.8]
reference:
  profile: step            # the paper's waypoints are steps
  waypoints:
    - {t_s: 1, position_m: [-0.1, -0.1, -0.8]}
    - {t_s: 7, position_m: [-0.1, 0.9, -0.8]}
    - {t_s: 16, position_m: [-1.1, 0.9, -0.8]}
controller:
  type: bounded_ude
  gains: {preset: calibrated}
  bounds: {roll_deg: 12, pitch_deg: 12}
expect:
  bounded_ude:              # the paper's claim (Fig. 5 left column, Fig. 6)
    max_abs_roll_ref_deg: {below: 12}
    max_abs_pitch_ref_deg: {below: 12}
    waypoint_errors_m: {below: 0.05}     # within 5 cm before the next waypoint, and at the end
    crashed: {equals: false}
  pid:                      # the fourth baseline (controllers/pid.py): a plain tilt clip
    max_abs_roll_ref_deg: {at_most: 12}  # clipped: the reference sits on the bound
    max_abs_roll_deg: {below: 12}
    max_abs_pitch_deg: {below: 12}
    waypoint_errors_m: {below: 0.05}
    crashed: {equals: false}
  ude:                      # Fig. 5 right column: the traditional UDE breaks the bound ...
    max_abs_roll_ref_deg: {above: 12}
    max_abs_pitch_ref_deg: {above: 12}
    waypoint_errors_m: {below: 0.05}     # ... and still converges (Fig. 6)
    crashed: {equals: false}
