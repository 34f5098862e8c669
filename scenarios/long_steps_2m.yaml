# Long steps: 2 m legs, each given as a step, 10 s apart. A step makes e jump by 2 m, so the
# traditional UDE's reference spike doubles (findings.md sec 3) and the bounded integrator
# sits far outside its ellipse at first.
name: long_steps_2m
description: Two 2 m steps and a 2 m diagonal, 10 s apart, at 0.8 m altitude.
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
  gains: {preset: calibrated}
  bounds: {roll_deg: 12, pitch_deg: 12}
#
# Measured (docs/reproduction.md): the bounded design keeps its references inside 12 deg but
# latches on the first 2 m leg (k_b -> 0, findings.md sec 7) and flies past the waypoint; it
# never reaches the later ones. The traditional UDE's references reach 59 deg and it flips
# on the 2.8 m diagonal. Only the plain clip flies the course. The expect block states what
# happens; long_steps_2m_kb_floor.yaml shows the remedy.
expect:
  bounded_ude:
    max_abs_roll_ref_deg: {at_most: 12}
    max_abs_pitch_ref_deg: {at_most: 12}
    final_position_error_m: {above: 0.05}   # FAILS the paper's tracking claim: latch-up
    crashed: {equals: false}
  ude:
    max_abs_roll_ref_deg: {above: 12}
    max_abs_pitch_ref_deg: {above: 12}
    crashed: {equals: true}                  # flips on the third leg
  saturated_ude:
    max_abs_roll_ref_deg: {at_most: 12}
    waypoint_errors_m: {below: 0.05}
    crashed: {equals: false}
