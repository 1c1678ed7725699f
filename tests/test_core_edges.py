"""Edges of ``formation_marl.core`` that mutation testing found unguarded (docs/testing.md),
with closed-form expectations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from formation_marl.configio import ConfigError
from formation_marl.core.angles import body_to_world, rotation, world_to_body, wrap_angle
from formation_marl.core.apfm import (
    APFMParams,
    apfm_force,
    apfm_waypoint,
    apfm_waypoint_from_hits,
    repulsive_force,
    repulsive_magnitude,
)
from formation_marl.core.controllers import (
    AdaptiveTrackingController,
    KinematicGains,
    TorqueGains,
    lyapunov_v1,
    lyapunov_v2,
    max_stable_control_period,
)
from formation_marl.core.robot import PAPER_SIM_ROBOT as ROBOT
from formation_marl.core.robot import parameter_vector
from formation_marl.core.sensing import Intersections
from formation_marl.core.trajectories import paper_leader_reference


# ---------------------------------------------------------------------- angles
def test_rotation_matrix_closed_form_and_agrees_with_body_to_world():
    np.testing.assert_allclose(rotation(math.pi / 2), [[0.0, -1.0], [1.0, 0.0]], atol=1e-15)
    th = 0.3
    np.testing.assert_allclose(rotation(th), [[math.cos(th), -math.sin(th)],
                                              [math.sin(th), math.cos(th)]], rtol=0, atol=0)
    v = np.array([0.7, -0.2])
    pose = (1.0, 2.0, th)
    np.testing.assert_allclose(body_to_world(v, pose), rotation(th) @ v + pose[:2], atol=1e-15)


def test_single_points_and_batches_keep_their_shapes():
    pose = (1.0, -2.0, math.pi / 2)
    # a world point 1 m ahead (+y) and 2 m to the left (-x) of a robot facing +y
    np.testing.assert_allclose(world_to_body((-1.0, -1.0), pose), [1.0, 2.0], atol=1e-12)
    assert world_to_body((0.0, 0.0), pose).shape == (2,)
    batch = np.zeros((4, 3, 2))
    assert world_to_body(batch, pose).shape == (4, 3, 2)
    assert body_to_world(batch, pose).shape == (4, 3, 2)
    np.testing.assert_allclose(world_to_body([[0.0, -2.0], [1.0, -1.0]], pose),
                               [[0.0, 1.0], [1.0, 0.0]], atol=1e-12)


def test_wrap_angle_returns_a_float_for_a_scalar_and_an_array_otherwise():
    assert type(wrap_angle(4.0)) is float and wrap_angle(4.0) == 4.0 - 2.0 * math.pi
    assert type(wrap_angle(np.float32(1.0))) is float
    out = wrap_angle(np.array([4.0]))
    assert isinstance(out, np.ndarray) and out.shape == (1,)
    assert wrap_angle(3) == 3.0 and wrap_angle([7]).tolist() == [7.0 - 2.0 * math.pi]


def test_wrap_angle_computes_in_float64_whatever_the_input_precision():
    a = np.array([3.5, -7.25, 100.1], dtype=np.float32)
    out = wrap_angle(a)
    assert out.dtype == np.float64
    np.testing.assert_array_equal(out, wrap_angle(a.astype(np.float64)))


# ---------------------------------------------------------------------- apfm
def test_apfm_points_accept_3_vectors_and_1x2_arrays_and_name_bad_arguments():
    p = APFMParams()
    flat = apfm_waypoint((0.5, 0.1), [], p)
    np.testing.assert_array_equal(apfm_waypoint((0.5, 0.1, 2.0), [], p), flat)  # (x, y, theta)
    np.testing.assert_array_equal(apfm_waypoint((0.5, 0.1, math.nan), [], p), flat)
    np.testing.assert_array_equal(apfm_waypoint(np.array([[0.5, 0.1]]), [], p), flat)
    np.testing.assert_array_equal(apfm_force((1, 2), [], p), [1.0, 2.0])  # integers
    obstacle = [((0.3, 0.05), (0.5, 0.1))]
    np.testing.assert_array_equal(apfm_force((0.5, 0.1, 2.0), obstacle, p),
                                  apfm_force((0.5, 0.1), obstacle, p))
    np.testing.assert_array_equal(apfm_waypoint((0.5, 0.1, 2.0), obstacle, p),
                                  apfm_waypoint((0.5, 0.1), obstacle, p))
    for call, name in ((lambda v: apfm_force(v, [], p), "goal_body_xy"),
                       (lambda v: apfm_waypoint(v, [], p), "goal_body_xy"),
                       (lambda v: repulsive_force(v, (1.0, 0.0), p), "nearest_point_body"),
                       (lambda v: repulsive_force((0.3, 0.0), v, p), "obstacle_center_body")):
        with pytest.raises(ValueError, match=rf"^{name}: expected a finite body-frame point"):
            call((math.nan, 0.0))
        with pytest.raises(ValueError):
            call(["a", "b"])


def test_apfm_repulsion_direction_is_the_unit_vector_from_the_centre():
    p = APFMParams()
    mag = repulsive_magnitude(0.3, p)
    f = repulsive_force((0.3, 0.0), (0.4, 0.1), p)
    np.testing.assert_allclose(f, -mag * np.array([0.4, 0.1]) / math.hypot(0.4, 0.1), atol=1e-15)
    # a centre 1e-12 m from the robot gives no direction: the nearest point's is used
    g = repulsive_force((0.0, 0.3), (1e-12, 0.0), p)
    np.testing.assert_allclose(g, [0.0, -mag], atol=1e-15)


def test_apfm_waypoint_when_the_goal_is_at_the_robot_or_tiny():
    p = APFMParams()
    # goal at the robot, an obstacle ahead: a full step straight back
    wp = apfm_waypoint((0.0, 0.0), [((0.3, 0.0), (0.5, 0.0))], p)
    np.testing.assert_allclose(wp, [-p.step, 0.0, math.pi], atol=1e-12)
    # a goal 1e-12 m ahead is still a step towards it (of that length)
    np.testing.assert_array_equal(apfm_waypoint((1e-12, 0.0), [], p), [1e-12, 0.0, 0.0])


def test_apfm_from_hits_uses_the_fitted_circle_centre_when_the_radius_is_known():
    B, rad = np.array([0.55, 0.25]), 0.3
    ang = np.linspace(-0.1, 0.9, 12)
    u = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    b = u @ B
    disc = b * b - (B @ B - rad**2)
    keep = disc > 0
    r = b[keep] - np.sqrt(disc[keep])
    inter = Intersections.from_polar(r, ang[keep])
    nearest = inter.points[int(np.argmin(inter.ranges))]
    p = APFMParams()
    want = apfm_waypoint((1.0, 0.0), [(nearest, B)], p)
    got = apfm_waypoint_from_hits((1.0, 0.0), [inter], p, radius=rad)
    np.testing.assert_allclose(got, want, atol=1e-6)
    centroid = apfm_waypoint_from_hits((1.0, 0.0), [inter], p)
    assert np.abs(centroid - want).max() > 1e-3  # the two centres really differ here


def test_apfm_params_reject_booleans_strings_and_a_clamp_at_the_influence_distance():
    for bad in (True, "1.0"):
        with pytest.raises(ConfigError, match=r"k_att: expected a number, got "):
            APFMParams(k_att=bad)
    with pytest.raises(ConfigError, match=r"rho_min: 0.5 must be smaller than rho_0 \(0.5\)"):
        APFMParams(rho_0=0.5, rho_min=0.5)


# ---------------------------------------------------------------------- controllers
def test_gains_errors_name_the_class_and_field_and_paper_gains_are_the_papers():
    with pytest.raises(ConfigError, match=r"KinematicGains\.K1"):
        KinematicGains(K1=0.0)
    with pytest.raises(ConfigError, match=r"TorqueGains\.gamma3"):
        TorqueGains(gamma3=-1.0)
    g = KinematicGains.paper()  # Sections 5 / 6
    assert (g.K1, g.K2, g.K3, g.gamma1, g.gamma2, g.a_rel_bound) == (0.1, 0.2, 0.28, 0.001,
                                                                      0.001, None)
    assert KinematicGains.paper(K3=0.5).K3 == 0.5


def test_max_stable_control_period_cases():
    """2 M_t / K with M_t = r^2 m / 2 + I_w and K = max(K_d) + A_max / phi only when the
    boundary layer and both projection bounds are set."""
    m_t = ROBOT.r ** 2 * (ROBOT.m_c + 2 * ROBOT.m_w) / 2 + ROBOT.I_w
    assert max_stable_control_period(ROBOT) == max_stable_control_period(ROBOT, TorqueGains())
    kd_only = 2 * m_t / 0.7
    for g in (TorqueGains(K_d=(0.7, 0.2), boundary_layer=0.0),
              TorqueGains(K_d=(0.2, 0.7), c0_max=None),
              TorqueGains(K_d=(0.7, 0.7), c1_max=None)):
        assert max_stable_control_period(ROBOT, g) == pytest.approx(kd_only, rel=1e-12)
    g = TorqueGains(K_d=(0.7, 0.7), boundary_layer=0.5, c0_max=2.0, c1_max=0.1)
    assert max_stable_control_period(ROBOT, g, wheel_speed_norm_max=10.0) == pytest.approx(
        2 * m_t / (0.7 + (2.0 + 0.1 * 10.0) / 0.5), rel=1e-12)


def test_tracking_controller_reset_is_a_fresh_start():
    ref = paper_leader_reference()
    fresh = AdaptiveTrackingController.from_params(ROBOT, 0.2)
    used = AdaptiveTrackingController.from_params(ROBOT, 0.2)
    for k in range(20):  # adapt the estimates and build up a previous v_c
        t = 0.02 * k
        used.step(ref.pose(t) + (0.3, -0.2, 0.1), ref.pose(t), *ref.unicycle(t), [3.0, 2.0],
                  0.1, 0.02)
    used.reset()
    np.testing.assert_array_equal(used.dv_c, np.zeros(2))
    args = (ref.pose(0.0) + (0.1, 0.1, 0.0), ref.pose(0.0), *ref.unicycle(0.0), [1.0, 1.0],
            0.0, 0.02)
    np.testing.assert_array_equal(used.step(*args), fresh.step(*args))
    np.testing.assert_array_equal(used.dv_c, np.zeros(2))  # no finite difference across reset


@pytest.mark.parametrize("bad", [dict(Gamma=(0.0, 0.01, 0.01)), dict(Gamma=(0.01, 0.01, 0.0)),
                                 dict(gamma3=0.0), dict(gamma4=0.0)])
def test_lyapunov_v2_needs_every_torque_adaptation_rate_positive(bad):
    args = (np.zeros(3), np.zeros(2), np.zeros(2), np.zeros(3), 0.0, 0.0, ROBOT,
            KinematicGains())
    assert lyapunov_v2(*args, TorqueGains()) == 0.0
    with pytest.raises(ValueError, match=r"^lyapunov_v2: Gamma, gamma3 and gamma4 must be > 0 "
                                         r"for eq\. \(38\)$"):
        lyapunov_v2(*args, TorqueGains(**bad))


@pytest.mark.parametrize("bad", [dict(gamma1=0.0), dict(gamma2=0.0)])
def test_lyapunov_v1_needs_both_kinematic_adaptation_rates_positive(bad):
    assert lyapunov_v1(np.zeros(3), np.zeros(2), ROBOT, KinematicGains()) == 0.0
    with pytest.raises(ValueError, match=r"^lyapunov_v1: gamma1 and gamma2 must be > 0"):
        lyapunov_v1(np.zeros(3), np.zeros(2), ROBOT, KinematicGains(**bad))


def test_tracking_controller_forwards_its_speed_and_torque_limits():
    """A waypoint 2 m ahead and 1 rad off: the kinematic command saturates at the given
    (v_max, w_max) (eq. (28) with exact estimates: v_c = (v +- b w) / r) and the torques at
    tau_max."""
    ctrl = AdaptiveTrackingController.from_params(ROBOT, 0.0)
    tau = ctrl.step((0.0, 0.0, 0.0), (2.0, 1.0, 1.0), 0.0, 0.0, [0.0, 0.0], 0.0, 0.02,
                    v_max=0.05, w_max=0.1, tau_max=0.3)
    v_f, w_f = ctrl.kinematic.v_f, ctrl.kinematic.w_f
    assert (v_f, w_f) == (0.05, 0.1)
    b, r = ROBOT.b, ROBOT.r
    np.testing.assert_allclose(ctrl.v_c, [(0.05 + b * 0.1) / r, (0.05 - b * 0.1) / r],
                               rtol=1e-12)
    assert np.abs(tau).max() <= 0.3 and np.abs(tau).max() == pytest.approx(0.3)


def test_tracking_controller_passes_its_initial_estimates_on():
    ctrl = AdaptiveTrackingController(a_hat0=(12.0, 1.5), P_hat0=(0.3, 0.2, 0.1),
                                      c0_hat0=1.25, c1_hat0=0.0625)
    assert (ctrl.torque.c0_hat, ctrl.torque.c1_hat) == (1.25, 0.0625)
    np.testing.assert_array_equal(ctrl.kinematic.a_hat, [12.0, 1.5])
    np.testing.assert_array_equal(ctrl.torque.P_hat, [0.3, 0.2, 0.1])


def test_tracking_controller_state_before_the_first_step_and_exact_default_estimates():
    ctrl = AdaptiveTrackingController.from_params(ROBOT)  # default: no estimate error
    np.testing.assert_array_equal(ctrl.kinematic.a_hat, [ROBOT.a1, ROBOT.a2])
    np.testing.assert_array_equal(ctrl.torque.P_hat, parameter_vector(ROBOT))
    for name, shape in (("E_q", (3,)), ("v_c", (2,)), ("dv_c", (2,))):
        np.testing.assert_array_equal(getattr(ctrl, name), np.zeros(shape))
