name: realistic_three_waypoint
description: >-
  The paper's three-waypoint flight (Sec. IV-B, Figs. 5-6) on a plant that differs from the
  controller's model the way a real Mambo does: first-order motor lag, propeller gyroscopic
  torque, a noisy and delayed measured state with a 30 Hz held pose estimate. Values that
  are choices, not identified on the vehicle, are marked so in docs/plant.md.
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
# Measured with this file (seed 0; docs/plant.md has the per-option table and a motor-lag
# sweep):
#   bounded_ude: |phi_r|, |theta_r| <= 12.00 deg; |phi|, |theta| up to 12.31 / 12.33 deg;
#                waypoint errors 0.8, 1.0, 0.5 cm; no rotor saturation; no crash.
#   ude:         |phi_r| up to 31.5 deg; |phi| up to 26.4 deg; waypoint errors 0.8, 1.0, 0.5 cm.
# The paper's claim that the actual roll and pitch stay inside (-12, 12) deg (Sec. III-C)
# does NOT hold here: the bounded references do, the vehicle overshoots them by about
# 0.3 deg with a 20 ms motor lag (1.5-4 deg at 30 ms). The expect block states that failure
# (max_abs_*_deg above 12), so a change that fixes or worsens it shows in CI. With
# motor_tau_s: 0.03 both controllers flip at seed 0 (bounded_ude at t = 8.9 s, ude at 7.8 s).
expect:
  bounded_ude:
    max_abs_roll_ref_deg: {below: 12}
    max_abs_pitch_ref_deg: {below: 12}
    max_abs_roll_deg: {above: 12}       # FAILS Sec. III-C's claim: the actual angle overshoots
    max_abs_pitch_deg: {above: 12}
    waypoint_errors_m: {below: 0.02}
    rotor_saturation_s: {below: 0.01}
    crashed: {equals: false}
  ude:
    max_abs_roll_ref_deg: {above: 12}   # the traditional design leaves the bound (Fig. 5)
    max_abs_pitch_ref_deg: {above: 12}
    waypoint_errors_m: {below: 0.02}
    crashed: {equals: false}
