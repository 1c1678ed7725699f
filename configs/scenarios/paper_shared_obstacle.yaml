# paper_shared_obstacle -- Section 5.3, Fig. 36: two followers avoid the same obstacle at the same
# time; follower 1 (on the left of follower 2) passes it on the left (A_11), follower 2 on the
# right (A_2n), then the formation re-forms.
#
# Assumed (Fig. 36's layout is not in our copy): a leader on eq. (42) with both followers abreast
# on its left (beta = -pi/2), follower 1 (follower_0) at l = 2.4 m and follower 2 (follower_1)
# at l = 1.2 m, so one obstacle can sit between the followers while the leader's path stays free.
# (With the wedge of Section 5.1 an obstacle between the followers lies on the leader's own path.)
# The obstacle (circle, radius 0.4 m) is centred on the mid line (l = 1.8 m) at the nominal time
# t = 12 s; both followers' nominal paths pass 0.2 m from its surface, inside r_p = 0.35 m; its
# surface is 1.4 m from the leader's path. Initial poses are near the t = 0 waypoints with heading
# 0; Section 5 robot, limits (1.1 / 0.7 m/s, pi/2 rad/s) and |tau_d| <= 3 N m. Episode 30 s.
name: paper_shared_obstacle
version: 1
description: "Sec. 5.3 / Fig. 36: two followers abreast on the leader's left avoid one shared obstacle"
robot: {preset: paper_sim, tau_max: 10.0, body_radius: 0.2}
sensor: {n_rays: 32, fov_deg: 360.0, max_range: 1.5}
leader:
  trajectory: {kind: sinusoid, vx: 0.38, amplitude: 1.5, omega: 0.18}
  v_max: 0.6
  w_max: 1.5707963267948966
followers:
  - {leader: leader, l: 2.4, beta: -1.5707963267948966, initial_pose: [-1.5, 2.1, 0.0],
     v_max: 1.1, w_max: 1.5707963267948966, r_p: 0.35, r_s: 0.35}
  - {leader: leader, l: 1.2, beta: -1.5707963267948966, initial_pose: [-0.8, 0.9, 0.0],
     v_max: 0.7, w_max: 1.5707963267948966, r_p: 0.35, r_s: 0.35}
obstacles:
  - {shape: circle, position: [5.221, 2.921], radius: 0.4, label: "shared obstacle"}
arena: {bounds: null, walls: false}
disturbance: {kind: uniform, max_torque: 3.0}
comms: {range_m: 100.0}
control_dt: 0.02
substeps: 4
max_cycles: 1500
