name: realistic_three_waypoint_vision
description: >-
  realistic_three_waypoint (motor lag, gyroscopic torque, noisy delayed sensors, 200 Hz
  control) with the position loop on visual odometry from the down camera (vision: {},
  sensors.position: visual): a position lost in flight breaks the flight.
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
  type: bounded_ude
  gains: {preset: calibrated}
  bounds: {roll_deg: 12, pitch_deg: 12}
plant:
  motor_tau_s: 0.02        # choice: not identified (Simulink models none); see below
  gyroscopic: true         # J Omega terms, J from the model numeric propeller_inertia
sensors:
  delay_s: 0.005           # one 200 Hz sample (Simulink sensorsVars.m)
  pose_rate_hz: 30         # choice: a 30 Hz vision pose (Simulink processes images at 5 Hz)
  position_noise_m: 0.005  # choice
  velocity_noise_mps: 0.02 # choice
  attitude_noise_deg: 0.1  # choice
  rate_noise_degps: 0.2    # choice
  position: visual         # x, y, vx, vy from the camera (docs/vision.md)
vision: {}
# On the true position all three UDE designs fly this plant (docs/plant.md). On vision the
# flight is chaotic (a 1 nm change of the start flips crash and finish: docs/reproduction.md
# section 11), so it is judged over seeds, never on one.
ensemble:
  seeds: 10               # each seed draws the sensor noise (the floor is the same)
  # Not one seed: this flight is chaotic through the camera (docs/reproduction.md section
  # 11: over 20 seeds bounded_ude failed 20 (crashed 12), ude crashed 20, saturated_ude
  # failed 16 (crashed 13), pid failed none and lost at most 1 frame a seed). Rates are
  # decided through their 95 % Wilson interval
  # (docs/scenarios.md, Ensembles), quantiles with a margin over what 20 seeds showed.
  expect:
    bounded_ude:
      failure_rate: {at_least: 0.8}            # 20 of 20 failed
      tracking_lost_frames: {median: {at_least: 1}}   # 3-19 lost frames a seed
      max_abs_roll_ref_deg: {max: {at_most: 12}}      # the bound holds, crash or not
      max_abs_pitch_ref_deg: {max: {at_most: 12}}
    pid:
      failure_rate: {at_most: 0.1}             # 0 of 20 failed
      tracking_lost_frames: {median: {at_most: 0}, max: {at_most: 5}}   # 0-1 a seed
      final_position_error_m: {median: {below: 0.03}}                  # median 1.2 cm
      max_vo_error_m: {median: {below: 0.05}}                          # median 1.7 cm
