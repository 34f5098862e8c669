name: realistic_three_waypoint_vision_rate_bounded
description: >-
  realistic_three_waypoint_vision flown by rate_bounded_ude (not the paper's design): the
  bounded UDE position loop with its tilt references' rate bounded at 60 deg/s inside the
  bounded integrator and the k_b_min anti-latch remedy (docs/gains.md), on the same plant,
  sensors and visual position estimate; judged over seeds (docs/reproduction.md section 10).
duration_s: 25
frame: paper
physics: {timestep_s: 0.001, integrator: RK4}
control_rate_hz: 200       # the Mambo's flight-control loop (Simulink Ts = 0.005 s)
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
  type: rate_bounded_ude
  gains: {preset: calibrated}
  bounds: {roll_deg: 12, pitch_deg: 12, rate_dps: 60, k_b_min: 0.05}
plant:
  motor_tau_s: 0.02        # as realistic_three_waypoint_vision
  gyroscopic: true
sensors:
  delay_s: 0.005
  pose_rate_hz: 30
  position_noise_m: 0.005
  velocity_noise_mps: 0.02
  attitude_noise_deg: 0.1
  rate_noise_degps: 0.2
  position: visual         # x, y, vx, vy from the camera (docs/vision.md)
vision: {}
ensemble:
  seeds: 10               # each seed draws the sensor noise (the floor is the same)
  # Not one seed: the flight through the camera is chaotic (docs/reproduction.md section 11).
  # benchmarks/beyond.py, seeds 0-49 (section 10): 1 of 50 failed at 60 deg/s (seed 43 missed
  # waypoint 2 by 0.124 m), 2 frames lost in all, peak reference rate 60 deg/s, largest
  # reference 11.72 deg; the paper's bounded_ude failed 49 of 50 on the same seeds. A rate fails only when its 95 % Wilson interval lies wholly
  # past the limit (docs/scenarios.md, Ensembles): here 3 failures of 10 fail the check. The
  # limit is 10 %, not the issue's 5 % target: at 1 failure in 50 a machine whose seeds fall
  # otherwise fails 2 of 10 about 1-9 % of the time; 3 of 10 stays under 1.2 % at a 5 % rate.
  expect:
    rate_bounded_ude:
      failure_rate: {at_most: 0.1}
      max_ref_rate_dps: {max: {at_most: 60.001}}      # the rate bound, every seed
      max_abs_roll_ref_deg: {max: {at_most: 12}}      # the tilt bound, every seed
      max_abs_pitch_ref_deg: {max: {at_most: 12}}
      max_tilt_deg: {median: {below: 12.5}}           # the camera's actual tilt
      tracking_lost_frames: {median: {at_most: 1}}
