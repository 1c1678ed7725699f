# experiment_static -- Section 6.2.1, Figs. 42-43: three small robots in a line formation on a
# sinusoid inside the 1.85 m x 2.25 m walled field; follower 2 avoids a circular obstacle at
# about 25 s, follower 1 another at about 70 s.
#
# From the paper: Section 6.1 robot (PAPER_EXPERIMENT_ROBOT: wheel diameter 4.3 cm, wheel
# separation 6.9 cm, 0.4 kg); initial states leader (0 cm, 60 cm, 0 deg), follower 1
# (0 cm, 90 cm, 0 deg), follower 2 (0 cm, 30 cm, 0 deg); l = 0.30 m, beta = -pi/2 and pi/2;
# protected shell 8 cm (r_s = r_p = 0.08 m).
#
# Assumed: leader x = 0.02 t, y = 0.35 + 0.25 cos(2 pi t / 60) (a sinusoid with phase pi/2, so
# it starts at (0, 0.6) with heading 0 as listed, and covers 1.8 m in the 90 s episode). Field
# x in [-0.2, 2.05], y in [-0.575, 1.275] (2.25 m x 1.85 m, centred on the robots' sweep), walls
# on its border. Obstacles: circles of radius 0.04 m centred on the followers' nominal paths at
# t = 25 s (follower_1) and t = 70 s (follower_0). Hull radius 0.045 m, tau_max = 0.05 N m,
# range finder r_d = 0.3 m (ultrasonic), v_max = 0.1 m/s, no disturbance: our choices.
name: experiment_static
version: 1
description: "Sec. 6.2.1 / Fig. 42: line formation of three small robots, two static circles, walled field"
robot: {preset: paper_experiment, tau_max: 0.05, body_radius: 0.045}
sensor: {n_rays: 32, fov_deg: 360.0, max_range: 0.3}
leader:
  trajectory: {kind: sinusoid, vx: 0.02, amplitude: 0.25, omega: 0.10471975511965977,
               phase: 1.5707963267948966, x0: 0.0, y0: 0.35}
  v_max: 0.05
  w_max: 1.5707963267948966
followers:
  - {leader: leader, l: 0.3, beta: -1.5707963267948966, initial_pose: [0.0, 0.9, 0.0],
     v_max: 0.1, w_max: 1.5707963267948966, r_p: 0.08, r_s: 0.08}
  - {leader: leader, l: 0.3, beta: 1.5707963267948966, initial_pose: [0.0, 0.3, 0.0],
     v_max: 0.1, w_max: 1.5707963267948966, r_p: 0.08, r_s: 0.08}
obstacles:
  - {shape: circle, position: [1.625, 0.6735], radius: 0.04, label: "circle (follower_0, ~70 s)"}
  - {shape: circle, position: [0.3357, -0.1175], radius: 0.04, label: "circle (follower_1, ~25 s)"}
arena: {bounds: [-0.2, 2.05, -0.575, 1.275], walls: true}
disturbance: {kind: uniform, max_torque: 0.0}
comms: {range_m: 100.0}
control_dt: 0.02
substeps: 4
max_cycles: 4500
