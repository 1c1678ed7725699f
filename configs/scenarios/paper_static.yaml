# paper_static -- Section 5.1, Fig. 11: three robots in a wedge on the eq. (42) sinusoid, the
# followers avoid static obstacles (GOACM); the leader's path is obstacle free.
#
# From the paper: leader reference eq. (42) x = 0.38 t, y = 1.5 sin(0.18 t); initial states
# leader (0, 0, 0), follower 1 (-1.5, 1.2, 0), follower 2 (-0.5, -2.2, pi/6); l = 1.2 m,
# beta = -pi/3 and pi/3; r_s = r_p = 0.35 m; v_max 1.1 / 0.7 m/s, w_max = pi/2 rad/s;
# |tau_d| <= 3 N m; Section 5 robot.
#
# Assumed (Fig. 11 is not in our copy): obstacles are centred on the followers' nominal formation
# paths (eq. (8) applied to eq. (42), theta_i = theta_leader) at the times noted below, so each
# follower must leave its path; every obstacle surface is >= 0.5 m from the leader's path
# (checked by tests/test_scenarios.py). Follower 1 (follower_0, left/upper, beta = -pi/3) meets a
# rectangle at t ~ 9 s and a cluster of two circles at t ~ 26 s; follower 2 (follower_1,
# right/lower) a rectangle at t ~ 14 s and a circle at t ~ 28 s (first assumed at t ~ 30 s,
# moved earlier so that the slower follower 2, v_max = 0.7 m/s, regains the formation before the
# episode ends; at t ~ 26 s neither policy regained between its rectangle and circle -- APFM was
# 0.06 m / 0.10 rad from regaining when the circle came -- so Table 1 could not separate the two
# obstacles of follower 2: each follower needs room to regain between its obstacles). Rectangles are 0.6 m along the path by 0.4 m across, aligned with the leader's heading at that time. The leader's initial
# heading is eq. (42)'s tangent (0.618 rad), not the listed 0 (the kinematic leader tracks the
# reference exactly). Episode 40 s (the sinusoid's period is 34.9 s). Hull radius 0.2 m and
# tau_max = 10 N m are our choices (the paper gives neither).
name: paper_static
version: 1
description: "Sec. 5.1 / Fig. 11: wedge on eq. (42), followers avoid two rectangles, a two-circle cluster and a circle"
robot: {preset: paper_sim, tau_max: 10.0, body_radius: 0.2}
sensor: {n_rays: 32, fov_deg: 360.0, max_range: 1.5}
leader:
  trajectory: {kind: sinusoid, vx: 0.38, amplitude: 1.5, omega: 0.18}
  v_max: 0.6
  w_max: 1.5707963267948966
followers:
  - {leader: leader, l: 1.2, beta: -1.0471975511965976, initial_pose: [-1.5, 1.2, 0.0],
     v_max: 1.1, w_max: 1.5707963267948966, r_p: 0.35, r_s: 0.35}
  - {leader: leader, l: 1.2, beta: 1.0471975511965976, initial_pose: [-0.5, -2.2, 0.5235987755982988],
     v_max: 0.7, w_max: 1.5707963267948966, r_p: 0.35, r_s: 0.35}
obstacles:
  # follower_0, t ~ 9 s: nominal waypoint (2.857, 2.558), leader heading -0.035 rad
  - {shape: box, position: [2.857, 2.558], size: [0.6, 0.4], angle: -0.035, label: "rectangle (follower_0)"}
  # follower_0, t ~ 26 s: nominal waypoint (9.304, -0.446); two circles 0.42 m apart along the path
  - {shape: circle, position: [9.094, -0.361], radius: 0.2, label: "cluster A (follower_0)"}
  - {shape: circle, position: [9.514, -0.451], radius: 0.2, label: "cluster B (follower_0)"}
  # follower_1, t ~ 14 s: nominal waypoint (4.281, 0.274), leader heading -0.524 rad
  - {shape: box, position: [4.281, 0.274], size: [0.6, 0.4], angle: -0.524, label: "rectangle (follower_1)"}
  # follower_1, t ~ 28 s: nominal waypoint (10.287, -2.567)
  - {shape: circle, position: [10.287, -2.567], radius: 0.3, label: "circle (follower_1)"}
arena: {bounds: null, walls: false}
disturbance: {kind: uniform, max_torque: 3.0}
comms: {range_m: 100.0}
control_dt: 0.02
substeps: 4
max_cycles: 2000
