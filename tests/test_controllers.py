"""Section 4 controllers: eqs. (24), (26), (28), (30), (32), (37), (38), (40)."""

import math

import numpy as np
import pytest

from formation_marl.configio import ConfigError, from_mapping
from formation_marl.core.controllers import (
    ADAPTIVE_KINEMATIC_GAINS,
    DEFAULT_CONTROL_DT,
    AdaptiveKinematicController,
    AdaptiveTorqueController,
    AdaptiveTrackingController,
    KinematicGains,
    TorqueGains,
    kinematic_error,
    kinematic_law,
    lyapunov_v1,
    lyapunov_v2,
    max_stable_control_period,
)
from formation_marl.core.robot import (
    PAPER_SIM_ROBOT,
    RobotParams,
    body_velocity,
    kinematics,
    mass_matrix,
    parameter_vector,
    regressor,
    wheel_speeds,
)
from formation_marl.core.trajectories import paper_leader_reference

P = PAPER_SIM_ROBOT


def test_kinematic_error_closed_form():
    # robot at (1, 2) heading +y; waypoint 1 m ahead of it
    E = kinematic_error([1.0, 2.0, math.pi / 2], [1.0, 3.0, math.pi / 2 + 0.1])
    np.testing.assert_allclose(E, [1.0, 0.0, 0.1], atol=1e-12)
    # waypoint to the robot's left (heading +x, waypoint at +y)
    np.testing.assert_allclose(kinematic_error([0, 0, 0], [0, 2.0, 0]), [0, 2.0, 0], atol=1e-12)
    # theta_E is wrapped
    E = kinematic_error([0, 0, 3.0], [0, 0, -3.0])
    assert E[2] == pytest.approx(2 * math.pi - 6.0)


def test_kinematic_law_closed_form():
    g = KinematicGains(K1=0.1, K2=0.2, K3=0.28)
    v_f, w_f = kinematic_law([0.5, -0.3, 0.2], 0.4, 0.05, g)
    assert v_f == pytest.approx(0.4 * math.cos(0.2) + 0.1 * 0.5)
    assert w_f == pytest.approx(0.05 + 0.2 * 0.4 * (-0.3) + 0.28 * math.sin(0.2))
    # zero error -> reference inputs
    assert kinematic_law([0, 0, 0], 0.4, 0.05, g) == pytest.approx((0.4, 0.05))


def test_kinematic_controller_eq28_and_eq32():
    g = KinematicGains(gamma1=0.5, gamma2=0.3)
    a0 = np.array([P.a1 * 1.2, P.a2 * 0.8])
    kc = AdaptiveKinematicController(a0, g)
    E = np.array([0.2, 0.1, 0.3])
    v_c = kc.step(E, 0.4, 0.1, dt=0.02)
    v_f, w_f = kinematic_law(E, 0.4, 0.1, g)
    np.testing.assert_allclose(v_c, [a0[0] * v_f + a0[1] * w_f, a0[0] * v_f - a0[1] * w_f])
    expected = a0 + 0.02 * np.array([0.5 * 0.2 * v_f, 0.3 * w_f * math.sin(0.3) / g.K2])
    np.testing.assert_allclose(kc.a_hat, expected)
    kc.reset()
    np.testing.assert_allclose(kc.a_hat, a0)


def test_kinematic_controller_exact_estimates_give_eq2():
    kc = AdaptiveKinematicController([P.a1, P.a2], KinematicGains(gamma1=0.0, gamma2=0.0))
    E = np.array([0.1, -0.2, 0.05])
    v_c = kc.step(E, 0.3, -0.1, dt=0.02)
    np.testing.assert_allclose(v_c, wheel_speeds(*kinematic_law(E, 0.3, -0.1, kc.gains), P))


def test_kinematic_controller_saturates_v_f_w_f():
    kc = AdaptiveKinematicController([P.a1, P.a2], KinematicGains(K1=10.0, K3=10.0))
    v_c = kc.step([5.0, 0.0, 1.5], 0.5, 0.0, dt=0.02, v_max=1.1, w_max=math.pi / 2)
    assert kc.v_f == pytest.approx(1.1)
    assert kc.w_f == pytest.approx(math.pi / 2)
    v, w = body_velocity(v_c, P)
    assert v == pytest.approx(1.1)
    assert w == pytest.approx(math.pi / 2)


def test_kinematic_controller_rejects_bad_input():
    with pytest.raises(ValueError, match="a_hat0"):
        AdaptiveKinematicController([0.0, 1.0])
    kc = AdaptiveKinematicController([P.a1, P.a2])
    with pytest.raises(ValueError, match="E_q"):
        kc.step([np.nan, 0, 0], 0.1, 0.0, 0.02)
    with pytest.raises(ValueError, match="dt"):
        kc.step([0, 0, 0], 0.1, 0.0, -0.02)


def test_gains_validation_names_field():
    with pytest.raises(ConfigError, match="K2"):
        KinematicGains(K2=0.0)
    with pytest.raises(ConfigError, match=r"K_d\[1\]"):
        from_mapping(TorqueGains, {"K_d": [0.5, -1.0]})
    with pytest.raises(ConfigError, match="boundary_layer"):
        TorqueGains(boundary_layer=-1.0)
    assert from_mapping(TorqueGains, {"c0_max": None}).c0_max is None
    paper = TorqueGains.paper()
    assert (paper.boundary_layer, paper.leakage, paper.c0_max, paper.P_rel_bound) == (
        0.0, 0.0, None, None)
    assert KinematicGains.paper().gamma1 == 0.001 and KinematicGains().gamma1 == 0.001
    assert KinematicGains.paper().a_rel_bound is None
    assert ADAPTIVE_KINEMATIC_GAINS.gamma1 == 1.0


def _inputs():
    v = np.array([5.0, 3.0])
    v_c = np.array([5.5, 2.0])
    dv_c = np.array([1.0, -2.0])
    return v, v_c, dv_c, 0.4


def test_torque_paper_law_closed_form_eq37_and_eq40():
    g = TorqueGains.paper()
    P0 = parameter_vector(P) * 1.1
    tc = AdaptiveTorqueController(P0, g, c0_hat0=0.3, c1_hat0=0.02)
    v, v_c, dv_c, thd = _inputs()
    dt = 0.01
    tau = tc.step(v, v_c, dv_c, thd, dt)
    E = v - v_c
    Y = regressor(dv_c, v_c, thd)
    A = 0.3 + 0.02 * np.linalg.norm(v)
    np.testing.assert_allclose(tau, -0.5 * E + Y @ P0 - A * np.sign(E))
    # eq. (40): dP_hat/dt = -Gamma Y^T E_c, dc0/dt = gamma3 |E_c|, dc1/dt = gamma4 |v| |E_c|
    np.testing.assert_allclose(tc.P_hat, P0 - dt * 0.01 * (Y.T @ E))
    assert tc.c0_hat == pytest.approx(0.3 + dt * 0.01 * np.linalg.norm(E))
    assert tc.c1_hat == pytest.approx(0.02 + dt * 0.01 * np.linalg.norm(v) * np.linalg.norm(E))
    np.testing.assert_allclose(tc.E_c, E)


def test_torque_tau_max_clips():
    tc = AdaptiveTorqueController(parameter_vector(P), TorqueGains.paper(), c0_hat0=10.0)
    v, v_c, dv_c, thd = _inputs()
    tau = tc.step(v, v_c, dv_c, thd, 0.01, tau_max=2.0)
    assert np.all(np.abs(tau) <= 2.0)


def test_adaptation_sign_reduces_feedforward_error():
    # P_hat underestimates the inertia, the wheel lags the accelerating command (E_c < 0):
    # the estimate must grow, as required by dV2/dt <= 0 in (39)
    P_true = parameter_vector(P)
    P0 = P_true * np.array([0.8, 1.0, 1.0])
    tc = AdaptiveTorqueController(P0, TorqueGains.paper(Gamma=(1.0, 1.0, 1.0)))
    tc.step([0.9, 0.9], [1.0, 1.0], [5.0, 5.0], 0.0, 0.01)
    assert tc.P_hat[0] > P0[0]
    assert abs(tc.P_hat[0] - P_true[0]) < abs(P0[0] - P_true[0])


def test_boundary_layer_saturation_dead_zone_and_projection():
    g = TorqueGains(boundary_layer=2.0, leakage=0.0, c0_max=0.35, c1_max=0.0, P_rel_bound=0.1)
    P0 = parameter_vector(P)
    tc = AdaptiveTorqueController(P0, g, c0_hat0=0.3)
    v = np.array([5.0, 3.0])
    # inside the layer: sat(E/phi) = E/phi and no adaptation at all
    v_c = v - np.array([1.0, -0.5])
    tau = tc.step(v, v_c, [0.0, 0.0], 0.0, 0.01)
    np.testing.assert_allclose(tau, -0.5 * np.array([1.0, -0.5])
                               + regressor([0, 0], v_c, 0.0) @ P0
                               - 0.3 * np.array([0.5, -0.25]))
    np.testing.assert_allclose(tc.P_hat, P0)
    assert tc.c0_hat == pytest.approx(0.3)
    # outside: adapts on E - phi sat(E/phi) = (3, 0), then projection caps c0_hat and P_hat
    for _ in range(200):
        tc.step(v, v - np.array([5.0, 0.0]), [100.0, 100.0], 0.0, 0.1)
    assert tc.c0_hat == pytest.approx(0.35)
    assert np.all(np.abs(tc.P_hat - P0) <= 0.1 * np.abs(P0) + 1e-15)


def test_leakage_pulls_estimates_back():
    g = TorqueGains(leakage=0.5, boundary_layer=1.0)
    P0 = parameter_vector(P)
    tc = AdaptiveTorqueController(P0, g, c0_hat0=2.0)
    tc.P_hat = P0 * 1.3
    for _ in range(100):
        tc.step([1.0, 1.0], [1.0, 1.0], [0.0, 0.0], 0.0, 0.1)   # E_c = 0
    assert tc.c0_hat == pytest.approx(2.0 * (1 - 0.05) ** 100)
    np.testing.assert_allclose(tc.P_hat, P0 + 0.3 * P0 * (1 - 0.05) ** 100, rtol=1e-9)


def test_torque_controller_rejects_nan():
    tc = AdaptiveTorqueController(parameter_vector(P))
    with pytest.raises(ValueError, match="wheel_vel"):
        tc.step([np.nan, 0.0], [0, 0], [0, 0], 0.0, 0.02)
    with pytest.raises(ValueError, match="P_hat0"):
        AdaptiveTorqueController([1.0, 2.0])


def test_tracking_controller_finite_difference_dv_c():
    ctrl = AdaptiveTrackingController.from_params(P, 0.0)
    ref = paper_leader_reference()
    q = ref.pose(0.0)
    ctrl.step(q, ref.pose(0.0), *ref.unicycle(0.0), [0.0, 0.0], 0.0, 0.02)
    np.testing.assert_allclose(ctrl.dv_c, 0.0)
    v_c0 = ctrl.v_c.copy()
    ctrl.step(q, ref.pose(0.02), *ref.unicycle(0.02), [0.0, 0.0], 0.0, 0.02)
    np.testing.assert_allclose(ctrl.dv_c, (ctrl.v_c - v_c0) / 0.02)


def test_from_params_estimate_errors():
    ctrl = AdaptiveTrackingController.from_params(P, 0.2)
    np.testing.assert_allclose(ctrl.kinematic.a_hat, [P.a1 * 1.2, P.a2 * 0.8])
    np.testing.assert_allclose(ctrl.torque.P_hat, parameter_vector(P) * [1.2, 0.8, 1.2])
    with pytest.raises(ValueError, match="estimate_error"):
        AdaptiveTrackingController.from_params(P, (0.1, 0.1, -1.0, 0.0, 0.0))


def test_lyapunov_closed_forms():
    g = KinematicGains(K2=0.2, gamma1=0.5, gamma2=0.25)
    E = [0.3, -0.4, 0.5]
    a_t = [0.1, -0.2]
    v1 = lyapunov_v1(E, a_t, P, g)
    assert v1 == pytest.approx(0.5 * 0.25 + (1 - math.cos(0.5)) / 0.2
                               + 0.01 / (2 * 0.5 * 12.5) + 0.04 / (2 * 0.25 * 1.5625))
    tg = TorqueGains(Gamma=(0.01, 0.02, 0.04), gamma3=0.1, gamma4=0.2)
    E_c, P_t = np.array([1.0, -2.0]), np.array([0.01, 0.02, -0.04])
    v2 = lyapunov_v2(E, a_t, E_c, P_t, 0.5, -0.1, P, g, tg)
    expect = (v1 + 0.5 * E_c @ mass_matrix(P) @ E_c
              + 0.5 * (0.01 ** 2 / 0.01 + 0.02 ** 2 / 0.02 + 0.04 ** 2 / 0.04)
              + 0.25 / 0.2 + 0.01 / 0.4)
    assert v2 == pytest.approx(expect)
    with pytest.raises(ValueError, match="gamma"):
        lyapunov_v1(E, a_t, P, KinematicGains(gamma1=0.0))


def _rk4_unicycle(q, v, w, h):
    def f(s):
        return kinematics(s, v, w)
    k1 = f(q)
    k2 = f(q + 0.5 * h * k1)
    k3 = f(q + 0.5 * h * k2)
    k4 = f(q + h * k3)
    return q + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def test_v1_non_increasing_kinematic_loop_alone():
    """Eq. (33): with wheel speeds equal to v_c (ideal dynamic loop), V1 (30) never increases.

    The command is held over dt = 5 ms (sampled controller), so each step may raise V1 by a
    discretisation error O(dt^2); tolerance 2e-6 per step, against a total decrease > 0.1.
    """
    g = ADAPTIVE_KINEMATIC_GAINS                             # gamma1 = gamma2 = 1
    a_true = np.array([P.a1, P.a2])
    kc = AdaptiveKinematicController(a_true * [1.2, 0.8], g)
    ref = paper_leader_reference()
    q = np.array([-0.3, -0.3, 0.0])
    dt = 0.005
    V = []
    for k in range(int(30.0 / dt)):
        t = k * dt
        E = kinematic_error(q, ref.pose(t))
        V.append(lyapunov_v1(E, kc.a_hat - a_true, P, g))
        v_c = kc.step(E, *ref.unicycle(t), dt, v_max=1.1, w_max=math.pi / 2)
        assert abs(kc.v_f) < 1.1 and abs(kc.w_f) < math.pi / 2   # saturation would void (33)
        q = _rk4_unicycle(q, *body_velocity(v_c, P), dt)
    dV = np.diff(V)
    assert dV.max() <= 2e-6
    assert V[0] - V[-1] > 0.1


def test_safe_control_period_bound():
    # paper K_d only: 2 M_t / K_d = 2 * 0.0242 / 0.5
    assert max_stable_control_period(P, TorqueGains.paper()) == pytest.approx(0.0968)
    g = TorqueGains()
    bound = max_stable_control_period(P, g)
    assert bound == pytest.approx(
        2 * 0.0242 / (0.5 + (g.c0_max + g.c1_max * 20.0) / g.boundary_layer))
    assert DEFAULT_CONTROL_DT < bound


def _kd_loop_peak(params, dt, steps=200):
    """Largest |E_c| of the sampled ``-K_d E_c`` loop from a rotation-mode error (1, -1)."""
    M_inv_K = np.linalg.inv(mass_matrix(params)) @ np.diag(TorqueGains.paper().K_d)
    E, peak = np.array([1.0, -1.0]), 1.0
    for _ in range(steps):
        E = E - dt * (M_inv_K @ E)
        peak = max(peak, float(np.abs(E).max()))
    return peak


def test_safe_control_period_is_bound_by_the_smallest_mode_of_mbar():
    light = RobotParams(d=0.0, I_c=0.01)  # rotation mode M_r = 0.0145 < M_t = 0.0242
    M = mass_matrix(light)
    assert M[0, 0] + M[0, 1] == pytest.approx(0.0242, abs=1e-4)
    assert M[0, 0] - M[0, 1] == pytest.approx(0.0145, abs=1e-4)
    bound = max_stable_control_period(light, TorqueGains.paper())
    assert bound == pytest.approx(2 * (M[0, 0] - M[0, 1]) / 0.5)  # 0.0579 s, not 0.0968 s
    assert bound == pytest.approx(0.0579, abs=1e-4)
    assert _kd_loop_peak(light, 0.95 * bound) <= 1.0  # stable just inside the bound
    assert _kd_loop_peak(light, 1.05 * bound) > 1e3  # diverges just outside it


def test_kinematic_projection_bounds_estimates():
    a0 = np.array([P.a1, P.a2])
    kc = AdaptiveKinematicController(a0, KinematicGains(gamma1=100.0, gamma2=100.0,
                                                        a_rel_bound=0.5))
    for _ in range(200):
        kc.step([1.0, 0.0, 1.0], 0.5, 0.0, dt=0.1)
    np.testing.assert_allclose(kc.a_hat, a0 * 1.5)
    free = AdaptiveKinematicController(a0, KinematicGains(gamma1=100.0, gamma2=100.0,
                                                          a_rel_bound=None))
    for _ in range(200):
        free.step([1.0, 0.0, 1.0], 0.5, 0.0, dt=0.1)
    assert np.all(free.a_hat > 1.5 * a0)
