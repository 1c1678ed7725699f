# paper_dynamic -- Section 5.2, Fig. 21: the wedge on the sinusoid meets two moving circles on
# straight lines (eqs. (43)-(44)).
#
# From the paper: initial states leader (0, 1, 0), follower 1 (-1.5, 1.2, 0), follower 2
# (-1, -1, pi/6); l = 1.2 m, beta = -pi/6 and pi/3; r_s = r_p = 0.7 m; obstacle 1
# x = 0.1 sqrt(2) t - 0.35, y = -0.1 sqrt(2) t + 2.42 (eq. 43); obstacle 2
# x = -0.1 sqrt(2) t + 1.15, y = 0.1 sqrt(2) t - 0.58 (eq. 44); velocity limits and disturbance
# as in Section 5.
#
# Assumed: the leader runs eq. (42) shifted by +1 m in y (so it starts at (0, 1)); its initial
# heading is the reference tangent (0.618 rad) rather than the listed 0. Obstacle radius 0.2 m
# (not given). Episode 20 s (Fig. 21 reports up to t = 13 s). The paper's "uncertainties added to
# the measured obstacle positions" belong to the controller's sensing, not to this world.
name: paper_dynamic
version: 1
description: "Sec. 5.2 / Fig. 21: wedge on eq. (42) (+1 m in y), two obstacles on eqs. (43)-(44)"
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
    label: "dynamic obstacle 1, eq. (43)"
    motion: {kind: linear, x0: -0.35, y0: 2.42, vx: 0.1414213562373095, vy: -0.1414213562373095}
  - shape: circle
    radius: 0.2
    label: "dynamic obstacle 2, eq. (44)"
    motion: {kind: linear, x0: 1.15, y0: -0.58, vx: -0.1414213562373095, vy: 0.1414213562373095}
arena: {bounds: null, walls: false}
disturbance: {kind: uniform, max_torque: 3.0}
comms: {range_m: 100.0}
control_dt: 0.02
substeps: 4
max_cycles: 1000
