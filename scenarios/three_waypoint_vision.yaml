# The paper's three-waypoint flight flown on what the down camera sees (issue 19,
# docs/vision.md): the position loop gets x, y, vx, vy from visual odometry (ORB + RANSAC
# homography on the rendered 160 x 120, 30 Hz, 20 ms-exposure down camera over the seeded
# textured floor, scaled by the measured altitude); attitude and altitude stay true.
#
# Measured with this file (seed 0; docs/reproduction.md section 9, benchmarks/vision.py):
#   bounded_ude:   0 of 750 frames lost, fewest inliers 56, VO error <= 9 mm, end 5 mm.
#   ude:           0 lost (fewest 67) at 24.5 deg actual tilt and 245 deg/s: the
#                  traditional design does not lose tracking on this flight either.
#   saturated_ude: 0 lost (fewest 71), VO error <= 10 mm.
# The 12 deg bound is not what keeps this front end tracking here; realistic_three_waypoint_vision
# is where the flight on vision separates the designs.
name: three_waypoint_vision
description: >
  The paper's three-waypoint flight with the position loop on visual odometry from the
  down camera (vision: {}, sensors.position: visual).
duration_s: 25
frame: paper
physics: {timestep_s: 0.001, integrator: RK4}
seed: 0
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
sensors: {position: visual}
vision: {}
ensemble:
  seeds: 10
  # no noise in this scenario: the seed alone changes nothing, so each seed starts
  # 1 mm (sigma, per axis) off (an ensemble probes the chaos of the loop through the camera)
  jitter: {position_m: 0.001}
  # Over 20 seeds (docs/reproduction.md section 11) bounded_ude lost no frame and finished
  # every flight within 1.8 cm (median 7 mm). Rates are decided through their 95 % Wilson
  # interval (docs/scenarios.md, Ensembles), quantiles with a margin over what 20 seeds
  # showed.
  expect:
    bounded_ude:
      failure_rate: {at_most: 0.1}
      crash_rate: {at_most: 0.1}
      tracking_lost_frames: {median: {at_most: 0}}
      final_position_error_m: {median: {below: 0.02}, p95: {below: 0.05}}
      max_vo_error_m: {median: {below: 0.03}}
      max_abs_roll_ref_deg: {max: {at_most: 12}}
      max_abs_pitch_ref_deg: {max: {at_most: 12}}
      max_tilt_deg: {median: {below: 12.5}}   # the camera: 12.0-12.2 deg
