# The three-waypoint flight with roll bounded at 10 deg and pitch at 8 deg: where first
# arrival hides an oscillation (findings.md sec 9, re-measured in docs/reproduction.md).
#
# On the 1 m pitch leg (16 s) the bounded design latches (k_b ~ 1e-15), so u_b1 sits on its
# bound while the vehicle arrives; theta_r then swings fully between +8 and -8 deg and the
# vehicle leaves the 5 cm ball again, falling 25 cm back along the leg toward the previous
# waypoint (max_departure_m 0.251; it passes the waypoint by 1.2 cm only, max_overshoot_m
# 0.012), before it settles. Its *first* entry into
# the 5 cm ball (1.62 s after the waypoint) is the fastest of the three designs; the time
# until it stays inside (3.18 s) is the slowest. A stiff reference solver gives the same
# u_b (tests/test_controllers_bounded.py): this is the design's behaviour, not a numerical one.
name: bounds_10_8_oscillation
description: >
  The three-waypoint flight with 10 deg roll / 8 deg pitch bounds: the bounded design latches
  on the pitch leg, arrives first, swings out 25 cm and settles last.
duration_s: 25
frame: paper
physics: {timestep_s: 0.001, integrator: RK4}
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
  bounds: {roll_deg: 10, pitch_deg: 8}
expect:
  bounded_ude:
    max_abs_roll_ref_deg: {at_most: 10}     # latched: u_b rounds to u_max (at the bound exactly)
    max_abs_pitch_ref_deg: {at_most: 8}
    min_k_b: {below: 1.0e-12}               # the latch
    max_departure_m: {above: 0.2}           # leaves the 5 cm ball by 20+ cm after arriving
    max_overshoot_m: {below: 0.05}          # ... backwards: hardly past the waypoint
    waypoint_settle_times_s: {below: 3.5}   # ... and settles, later than it first arrived
    waypoint_errors_m: {below: 0.05}
    crashed: {equals: false}
  saturated_ude:                            # the plain clip: no latch, no swing
    max_abs_pitch_ref_deg: {at_most: 8}
    max_departure_m: {below: 0.06}
    waypoint_settle_times_s: {below: 2.5}
    crashed: {equals: false}
  ude:
    max_departure_m: {below: 0.06}
    waypoint_settle_times_s: {below: 2.6}
    crashed: {equals: false}
