# long_steps_2m.yaml with the optional latch-up remedy: k_b kept >= 0.05 (gain k_b_floor,
# off by default; controllers/bounded.py). The reference then stays at most
# sqrt(1 - 0.05^2) of the bound, and the vehicle no longer latches.
# Long steps: 2 m legs, each given as a step, 10 s apart. A step makes e jump by 2 m, so the
# traditional UDE's reference spike doubles (findings.md sec 3) and the bounded integrator
# sits far outside its ellipse at first.
name: long_steps_2m_kb_floor
description: (k_b floor remedy) Two 2 m steps and a 2 m diagonal, 10 s apart, at 0.8 m altitude.
duration_s: 30
frame: paper
physics: {timestep_s: 0.001, integrator: RK4}
initial:
  position_m: [0, 0, -0.8]
reference:
  waypoints:
    - {t_s: 1, position_m: [2, 0, -0.8]}
    - {t_s: 11, position_m: [2, 2, -0.8]}
    - {t_s: 21, position_m: [0, 0, -0.8]}
controller:
  type: bounded_ude
  gains: {preset: calibrated, k_b_floor: 0.05}
  bounds: {roll_deg: 12, pitch_deg: 12}
expect:
  bounded_ude:
    max_abs_roll_ref_deg: {below: 12}
    max_abs_pitch_ref_deg: {below: 12}
    waypoint_errors_m: {below: 0.05}
    min_k_b: {at_least: 0.05}
    crashed: {equals: false}
