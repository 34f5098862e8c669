name: realistic_three_waypoint
description: >-
  The paper's three-waypoint flight (Sec. IV-B, Figs. 5-6) on a plant that differs from the
  controller's model the way a real Mambo does: first-order motor lag, propeller gyroscopic
  torque, a noisy and delayed measured state with a 30 Hz held pose estimate. Values that
  are choices, not identified on the vehicle, are marked so in docs/plant.md.
duration_s: 25
frame: paper
control_rate_hz: 200
seed: 0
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
  motor_tau_s: 0.02        # choice: not identified (Simulink models none); see below
  gyroscopic: true         # J Omega terms, J from the model numeric propeller_inertia
sensors:
  delay_s: 0.005           # one 200 Hz sample (Simulink sensorsVars.m)
  pose_rate_hz: 30         # choice: a 30 Hz vision pose (Simulink processes images at 5 Hz)
  position_noise_m: 0.005  # choice
  velocity_noise_mps: 0.02 # choice
  attitude_noise_deg: 0.1  # choice
  rate_noise_degps: 0.2    # choice
