# experiment_dynamic -- Section 6.2.2, Figs. 44-45: one follower keeps formation with the leader
# and avoids another robot acting as a moving obstacle (at about 70 s), in the walled field.
#
# From the paper: Section 6.1 robot; initial states leader (20 cm, 90 cm, 0 deg), follower
# (0 cm, 120 cm, 0 deg); l = 0.36 m, beta = -56 deg; protected shell 8 cm.
#
# Assumed: leader x = 0.2 + 0.018 t, y = 0.7 + 0.2 cos(2 pi t / 60) (starts at (0.2, 0.9) with
# heading 0, covers 1.62 m in 90 s). Field x in [-0.2, 2.05], y in [0, 1.85] with walls. The
# moving obstacle is robot-sized (circle, radius 0.045 m) and drives straight down (-y) at
# 0.008 m/s from (1.53, 1.713), crossing the follower's nominal path at t = 70 s at
# (1.53, 1.153); it never comes within 0.3 m (surface to hull) of the leader. Other values as
# experiment_static.
name: experiment_dynamic
version: 1
description: "Sec. 6.2.2 / Fig. 44: one follower avoids a robot-sized moving obstacle, walled field"
robot: {preset: paper_experiment, tau_max: 0.05, body_radius: 0.045}
sensor: {n_rays: 32, fov_deg: 360.0, max_range: 0.3}
leader:
  trajectory: {kind: sinusoid, vx: 0.018, amplitude: 0.2, omega: 0.10471975511965977,
               phase: 1.5707963267948966, x0: 0.2, y0: 0.7}
  v_max: 0.05
  w_max: 1.5707963267948966
followers:
  - {leader: leader, l: 0.36, beta: -0.9773843811168246, initial_pose: [0.0, 1.2, 0.0],
     v_max: 0.1, w_max: 1.5707963267948966, r_p: 0.08, r_s: 0.08}
obstacles:
  - shape: circle
    radius: 0.045
    label: "robot acting as a moving obstacle"
    motion: {kind: linear, x0: 1.53, y0: 1.713, vx: 0.0, vy: -0.008}
arena: {bounds: [-0.2, 2.05, 0.0, 1.85], walls: true}
disturbance: {kind: uniform, max_torque: 0.0}
comms: {range_m: 100.0}
control_dt: 0.02
substeps: 4
max_cycles: 4500
