# The three-waypoint flight of Sec. IV-B with Table I exactly as printed (preset table1:
# lambda = 0.01, k_eta = 0.22, k_xi = 0.02, T = 0.01 / 0.02, c1 = 100, c2 = 50, Kx = Ky = 1).
# Read as continuous-time gains of eqs (30), (35), (40) they make the position loop's error
# decay with a time constant of about 1/lambda = 100 s (findings.md sec 2): the vehicle
# barely moves in 25 s. The expect block says exactly that; it is not the paper's result.
name: three_waypoint_table1
description: The paper's flight with Table I as printed; shows that it does not reproduce Fig. 6.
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
  gains: {preset: table1}
  bounds: {roll_deg: 12, pitch_deg: 12}
expect:
  bounded_ude:
    max_abs_roll_ref_deg: {below: 12}
    max_abs_pitch_ref_deg: {below: 12}
    waypoint_errors_m: {above: 0.05}     # never within 5 cm of any waypoint in time
    crashed: {equals: false}
  ude:
    max_abs_roll_ref_deg: {below: 12}    # no Fig. 5 violation either: the gains are too small
    max_abs_pitch_ref_deg: {below: 12}
    waypoint_errors_m: {above: 0.05}
    crashed: {equals: false}
