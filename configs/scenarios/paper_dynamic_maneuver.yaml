# paper_dynamic_maneuver -- Section 5.2, Fig. 31: the wedge meets two manoeuvring obstacles:
# obstacle 1 moves on a sinusoid, obstacle 2 turns 180 degrees and accelerates.
#
# From the paper: l = 1.2 m, beta = -pi/6 and pi/3 (text under Fig. 31); the rest as Section 5.2
# (r_s = r_p = 0.7 m, initial states (0, 1, 0), (-1.5, 1.2, 0), (-1, -1, pi/6), velocity limits,
# |tau_d| <= 3 N m).
#
# Assumed (Fig. 31's obstacle paths are not given in the text): obstacle 1 (radius 0.2 m) drifts
# in -y at 0.2 m/s while oscillating 0.3 m in x (omega 0.6 rad/s) and crosses follower 1's
# (follower_0's) nominal path at t = 9 s at (2.40, 3.13). Obstacle 2 (radius 0.2 m) approaches
# follower 2 (follower_1) along heading 150 deg, decelerating from 0.3 m/s to rest at t = 6 s at
# (3.00, 1.45) just ahead of follower_1's nominal path, turns 180 degrees and accelerates at
# 0.1 m/s^2 along -30 deg to 0.5 m/s (t = 11 s), then keeps that speed: follower_1 sees it
# first approaching, then receding, so GOACM switches intersections. Both stay >= 0.5 m (surface
# to leader hull) from the leader at all times (tests/test_scenarios.py). Leader as in
# paper_dynamic (eq. (42) + 1 m in y, tangent initial heading). Episode 25 s.
name: paper_dynamic_maneuver
version: 1
description: "Sec. 5.2 / Fig. 31: sinusoid obstacle and an obstacle that turns 180 deg and accelerates"
robot: {preset: paper_sim, tau_max: 10.0, body_radius: 0.2}
sensor: {n_rays: 32, fov_deg: 360.0, max_range: 1.5}
leader:
  trajectory: {kind: sinusoid, vx: 0.38, amplitude: 1.5, omega: 0.18, y0: 1.0}
  v_max: 0.6
  w_max: 1.5707963267948966
followers:
  - {leader: leader, l: 1.2, beta: -0.5235987755982988, initial_pose: [-1.5, 1.2, 0.0],
     v_max: 1.1, w_max: 1.5707963267948966, r_p: 0.7, r_s: 0.7}
  - {leader: leader, l: 1.2, beta: 1.0471975511965976, initial_pose: [-1.0, -1.0, 0.5235987755982988],
     v_max: 0.7, w_max: 1.5707963267948966, r_p: 0.7, r_s: 0.7}
obstacles:
  - shape: circle
    radius: 0.2
    label: "dynamic obstacle 1 (sinusoid)"
    motion: {kind: sinusoid, x0: 2.6318, y0: 4.93, vx: 0.2, amplitude: 0.3, omega: 0.6,
             heading: -1.5707963267948966}
  - shape: circle
    radius: 0.2
    label: "dynamic obstacle 2 (180-degree turn, accelerates)"
    motion:
      kind: piecewise
      x0: 3.7794
      y0: 1.0
      segments:
        - {duration: 6.0, heading: 2.6179938779914944, speed: 0.3, accel: -0.05}
        - {duration: 5.0, heading: -0.5235987755982988, speed: 0.0, accel: 0.1}
        - {duration: 1.0, heading: -0.5235987755982988, speed: 0.5, accel: 0.0}
arena: {bounds: null, walls: false}
disturbance: {kind: uniform, max_torque: 3.0}
comms: {range_m: 100.0}
control_dt: 0.02
substeps: 4
max_cycles: 1250
