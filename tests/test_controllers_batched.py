"""The batched section 4 kernels (one call for many robots): eqs. (24), (26), (28), (32),
(34), (36), (37), (40), each row checked against a constructed case with a hand-known answer
(the robot model's own identities, eq. (2) and ``Y_c P = Mbar dv + Vbar v``, or numbers chosen
so that the answer is exact). Guards the broadcasting forms ``baselines/tracking.py`` calls
and that mutation testing of ``core.controllers`` would otherwise see only one robot at a
time."""

import math

import numpy as np
import pytest

from formation_marl.core.angles import ARRAY, SCALAR
from formation_marl.core.controllers import (
    KinematicGains,
    TorqueGains,
    body_frame_error,
    kinematic_adaptation,
    kinematic_law,
    robust_switch,
    torque_adaptation,
    torque_law,
    wheel_command,
)
from formation_marl.core.robot import (
    PAPER_SIM_ROBOT,
    coriolis_matrix,
    mass_matrix,
    parameter_vector,
    wheel_speeds,
)

P = PAPER_SIM_ROBOT
ONES = np.ones(2)


def test_body_frame_error_on_floats_and_arrays():
    # robot at (1, 2) heading +y, waypoint 1 m ahead and 0.5 m to its right, heading +x
    got = body_frame_error(1.0, 2.0, math.pi / 2, 1.5, 3.0, 0.0, SCALAR)
    assert all(type(v) is float for v in got)
    assert got == pytest.approx((1.0, -0.5, -math.pi / 2), abs=1e-12)
    # heading 3 rad, waypoint heading -3 rad: the wrap gives 2 pi - 6
    assert body_frame_error(0.0, 0.0, 3.0, 0.0, 0.0, -3.0, SCALAR)[2] == pytest.approx(
        2 * math.pi - 6.0)
    x = np.array([0.0, 1.0])
    y = np.array([0.0, 2.0])
    th = np.array([0.0, math.pi / 2])
    e = body_frame_error(x, y, th, np.array([2.0, 1.5]), np.array([1.0, 3.0]),
                         np.array([0.5, 0.0]), ARRAY)
    np.testing.assert_allclose(np.stack(e, -1), [[2.0, 1.0, 0.5], [1.0, -0.5, -math.pi / 2]],
                               atol=1e-12)


def test_kinematic_law_batched_rows_and_per_robot_K2():
    g = KinematicGains(K1=0.1, K2=0.2, K3=0.28)
    E = np.array([[0.5, 0.0, 0.0],           # only x_E: v_f = v_w + K1 x_E, w_f = w_w
                  [0.0, 2.0, math.pi / 2],   # cos = 0, sin = 1
                  [0.0, 0.0, 0.0]])
    v_w = np.array([0.4, 0.3, 0.2])
    w_w = np.array([0.05, -0.1, 0.7])
    v_f, w_f = kinematic_law(E, v_w, w_w, g)
    assert v_f.shape == w_f.shape == (3,)
    np.testing.assert_allclose(v_f, [0.4 + 0.05, 0.0, 0.2], atol=1e-15)
    np.testing.assert_allclose(w_f, [0.05, -0.1 + 0.2 * 0.3 * 2.0 + 0.28, 0.7], atol=1e-15)
    # a per-robot K2 replaces gains.K2 row by row
    _, w2 = kinematic_law(E, v_w, w_w, g, K2=np.array([1.0, 0.5, 3.0]))
    np.testing.assert_allclose(w2, [0.05, -0.1 + 0.5 * 0.3 * 2.0 + 0.28, 0.7], atol=1e-15)
    # one robot: Python floats
    one = kinematic_law(E[1], 0.3, -0.1, g)
    assert all(type(v) is float for v in one)
    assert one == pytest.approx((0.0, -0.1 + 0.2 * 0.3 * 2.0 + 0.28), abs=1e-15)


def test_wheel_command_with_exact_estimates_is_eq2_row_by_row():
    v_f = np.array([0.4, -0.2, 0.0])
    w_f = np.array([0.3, 0.5, -1.0])
    a = np.tile([P.a1, P.a2], (3, 1))
    v_c = wheel_command(a, v_f, w_f)
    assert v_c.shape == (3, 2)
    np.testing.assert_allclose(v_c, wheel_speeds(v_f, w_f, P), rtol=1e-12)
    # different estimates per robot: (a1 v + a2 w, a1 v - a2 w)
    v_c = wheel_command([[2.0, 3.0], [5.0, 0.5]], [1.0, 2.0], [0.5, -4.0])
    np.testing.assert_allclose(v_c, [[3.5, 0.5], [8.0, 12.0]])
    np.testing.assert_allclose(wheel_command([2.0, 3.0], 1.0, 0.5), [3.5, 0.5])


def test_kinematic_adaptation_batched_eq32_projection_and_floor():
    g = KinematicGains(K2=0.5, gamma1=2.0, gamma2=3.0, a_rel_bound=None)
    a0 = np.array([[10.0, 1.0], [10.0, 1.0]])
    E = np.array([[0.2, 0.7, 0.0],           # theta_E = 0: only a1 moves
                  [0.0, 0.3, math.pi / 2]])  # x_E = 0, sin = 1: only a2 moves
    v_f = np.array([0.5, 0.9])
    w_f = np.array([0.8, 0.25])
    a = kinematic_adaptation(a0, a0, E, v_f, w_f, 0.1, g)
    np.testing.assert_allclose(a, [[10.0 + 0.1 * 2.0 * 0.2 * 0.5, 1.0],
                                   [10.0, 1.0 + 0.1 * 3.0 * 0.25 / 0.5]], atol=1e-15)
    np.testing.assert_array_equal(a0, [[10.0, 1.0], [10.0, 1.0]])  # the input is not modified
    # per-robot K2
    a = kinematic_adaptation(a0, a0, E, v_f, w_f, 0.1, g, K2=np.array([1.0, 0.25]))
    np.testing.assert_allclose(a[1], [10.0, 1.0 + 0.1 * 3.0 * 0.25 / 0.25], atol=1e-15)
    # projection onto a0 (1 +- 0.5): a huge step up and a huge step down
    big = KinematicGains(K2=1.0, gamma1=1e4, gamma2=1e4, a_rel_bound=0.5)
    up = kinematic_adaptation(a0, a0, [[1.0, 0, math.pi / 2]] * 2, ONES, ONES, 1.0,
                              big)
    np.testing.assert_allclose(up, a0 * 1.5)
    down = kinematic_adaptation(a0, a0, [[-1.0, 0, -math.pi / 2]] * 2, ONES, ONES,
                                1.0, big)
    np.testing.assert_allclose(down, a0 * 0.5)
    # without projection only the positivity floor 1e-3 a0 is left
    free = KinematicGains(K2=1.0, gamma1=1e4, gamma2=1e4, a_rel_bound=None)
    floor = kinematic_adaptation(a0, a0, [[-1.0, 0, -math.pi / 2]] * 2, ONES,
                                 ONES, 1.0, free)
    np.testing.assert_allclose(floor, a0 * 1e-3)


def test_robust_switch_sign_and_saturation():
    E = np.array([-5.0, -0.5, 0.0, 1.0, 7.0])
    np.testing.assert_array_equal(robust_switch(E, 0.0), [-1.0, -1.0, 0.0, 1.0, 1.0])
    np.testing.assert_array_equal(robust_switch(E, 2.0), [-1.0, -0.25, 0.0, 0.5, 1.0])
    np.testing.assert_array_equal(robust_switch(E.reshape(5, 1), 2.0).ravel(),
                                  [-1.0, -0.25, 0.0, 0.5, 1.0])
    np.testing.assert_array_equal(robust_switch([-2.0, 2.0], 2.0), [-1.0, 1.0])  # the edges


def test_torque_law_batched_is_eq37_with_the_regressor_identity():
    """With ``P_hat = P``: ``Y_c P_hat = Mbar dv_c + Vbar(theta_dot) v_c`` (eq. (36)), so
    ``tau = -K_d E_c + Mbar dv_c + Vbar v_c - (c0 + c1 |v|) s(E_c)`` row by row."""
    g = TorqueGains(K_d=(0.5, 0.25), boundary_layer=2.0)
    v = np.array([[3.0, 4.0], [0.0, 0.0]])         # |v| = 5 and 0
    v_c = np.array([[2.0, 5.0], [1.0, -1.0]])      # E_c = (1, -1) and (-1, 1)
    dv_c = np.array([[1.0, -2.0], [0.5, 0.0]])
    thd = np.array([0.4, -1.5])
    P_hat = np.tile(parameter_vector(P), (2, 1))
    c0 = np.array([0.2, 0.3])
    c1 = np.array([0.02, 7.0])
    tau, E_c, Y = torque_law(P_hat, c0, c1, v, v_c, dv_c, thd, g)
    assert tau.shape == E_c.shape == (2, 2) and Y.shape == (2, 2, 3)
    np.testing.assert_array_equal(E_c, [[1.0, -1.0], [-1.0, 1.0]])
    M = mass_matrix(P)
    for k, A in enumerate([0.2 + 0.02 * 5.0, 0.3]):
        expect = (-np.array([0.5, 0.25]) * E_c[k] + M @ dv_c[k]
                  + coriolis_matrix(P, thd[k]) @ v_c[k] - A * E_c[k] / 2.0)
        np.testing.assert_allclose(tau[k], expect, rtol=1e-12, atol=1e-15)
    big, _, _ = torque_law(P_hat, c0, c1, v, v_c, dv_c * 1e3, thd, g)
    assert big.max() > 0.1 and big.min() < -0.1
    clipped, _, _ = torque_law(P_hat, c0, c1, v, v_c, dv_c * 1e3, thd, g, tau_max=0.1)
    np.testing.assert_array_equal(clipped, np.clip(big, -0.1, 0.1))
    # integer wheel speeds and commands: the errors are still float64
    _, E_int, _ = torque_law(P_hat, c0, c1, [[3, 4], [0, 0]], [[2, 5], [1, -1]], dv_c, thd, g)
    assert E_int.dtype == np.float64
    np.testing.assert_array_equal(E_int, E_c)
    # the paper's sgn law: the robust term is the full A
    tau_s, _, _ = torque_law(P_hat, c0, c1, v, v_c, dv_c, thd, TorqueGains.paper(K_d=g.K_d))
    np.testing.assert_allclose(tau_s - tau, [[-0.3 * 0.5, 0.3 * 0.5], [0.3 * 0.5, -0.3 * 0.5]],
                               atol=1e-12)


def _unit_regressor(n):
    """dv_c = (1, 0), theta_dot = 0: ``Y_c = [[1, 0, 0], [0, 1, 0]]`` (eq. (36))."""
    Y = np.zeros((n, 2, 3))
    Y[:, 0, 0] = Y[:, 1, 1] = 1.0
    return Y


def test_torque_adaptation_batched_dead_zone_rates_and_leakage():
    g = TorqueGains(Gamma=(0.1, 0.2, 0.3), gamma3=0.5, gamma4=0.25, boundary_layer=1.0,
                    leakage=0.0, c0_max=None, c1_max=None, P_rel_bound=None)
    P0 = np.array([[1.0, -0.5, 0.25], [1.0, -0.5, 0.25]])
    E_c = np.array([[4.0, -5.0],      # outside the layer: E_a = E - sat = (3, -4), |E_a| = 5
                    [0.5, -0.9]])     # inside: E_a = 0, nothing adapts
    v = np.array([[6.0, 8.0], [1.0, 1.0]])  # |v| = 10
    c0 = np.array([0.1, 0.1])
    c1 = np.array([0.2, 0.2])
    Pn, c0n, c1n = torque_adaptation(P0, P0, c0, c1, E_c, _unit_regressor(2), v, 0.01, g)
    np.testing.assert_allclose(Pn[0], P0[0] - 0.01 * np.array([0.1 * 3.0, 0.2 * -4.0, 0.0]))
    np.testing.assert_allclose(Pn[1], P0[1])
    np.testing.assert_allclose(c0n, [0.1 + 0.01 * 0.5 * 5.0, 0.1])
    np.testing.assert_allclose(c1n, [0.2 + 0.01 * 0.25 * 10.0 * 5.0, 0.2])
    # paper law (no boundary layer): adapts on E_c itself; |E_c| = 5 for (3, -4)
    paper = TorqueGains.paper(Gamma=(0.1, 0.2, 0.3), gamma3=0.5, gamma4=0.25)
    Pn, c0n, c1n = torque_adaptation(P0[:1], P0[:1], c0[:1], c1[:1], [[3.0, -4.0]],
                                     _unit_regressor(1), v[:1], 0.01, paper)
    np.testing.assert_allclose(Pn[0], P0[0] - 0.01 * np.array([0.3, -0.8, 0.0]))
    np.testing.assert_allclose(c0n, [0.1 + 0.01 * 2.5])
    np.testing.assert_allclose(c1n, [0.2 + 0.01 * 0.25 * 50.0])
    # leakage with E_c = 0: P_hat towards P0, c_hat towards 0, at rate sigma
    leak = TorqueGains(leakage=2.0, boundary_layer=1.0, c0_max=None, c1_max=None,
                       P_rel_bound=None)
    Pn, c0n, c1n = torque_adaptation(P0 + 1.0, P0, c0, c1, np.zeros((2, 2)),
                                     _unit_regressor(2), v, 0.1, leak)
    np.testing.assert_allclose(Pn, P0 + 1.0 * (1 - 0.2))
    np.testing.assert_allclose(c0n, c0 * 0.8)
    np.testing.assert_allclose(c1n, c1 * 0.8)
    # leakage over-stepping zero is floored at 0 (c_hat >= 0)
    _, c0n, c1n = torque_adaptation(P0, P0, c0, c1, np.zeros((2, 2)), _unit_regressor(2), v,
                                    1.0, leak)
    np.testing.assert_array_equal(c0n, [0.0, 0.0])
    np.testing.assert_array_equal(c1n, [0.0, 0.0])


def test_torque_adaptation_projections_use_the_magnitude_of_P0():
    """``P_hat0 +- P_rel_bound |P_hat0|``: Mbar_12 < 0 for the paper robot, so the band of that
    component must use |P_hat0|; c0_hat, c1_hat are capped at c0_max, c1_max."""
    g = TorqueGains(Gamma=(1.0, 1.0, 1.0), gamma3=1.0, gamma4=1.0, boundary_layer=0.0,
                    leakage=0.0, c0_max=0.35, c1_max=0.05, P_rel_bound=0.1)
    P0 = np.array([[1.0, -0.5, 0.25]])
    v = np.array([[6.0, 8.0]])
    Y = _unit_regressor(1)
    Y[:, 0, 2] = Y[:, 1, 2] = 1.0   # third column (1, 1): P3 moves too
    c0, c1 = np.array([0.3]), np.array([0.0])
    up, c0n, c1n = torque_adaptation(P0, P0, c0, c1, [[-100.0, -100.0]], Y, v, 1.0, g)
    np.testing.assert_allclose(up, [[1.1, -0.45, 0.275]])
    np.testing.assert_allclose(c0n, [0.35])
    np.testing.assert_allclose(c1n, [0.05])
    down, _, _ = torque_adaptation(P0, P0, c0, c1, [[100.0, 100.0]], Y, v, 1.0, g)
    np.testing.assert_allclose(down, [[0.9, -0.55, 0.225]])


# ------------------------------------------------------------- the controller classes' edges
def test_torque_controller_robust_switch_method_follows_its_boundary_layer():
    from formation_marl.core.controllers import AdaptiveTorqueController

    E = np.array([-5.0, -0.5, 0.0, 1.0])
    sat = AdaptiveTorqueController(parameter_vector(P), TorqueGains(boundary_layer=2.0))
    np.testing.assert_array_equal(sat.robust_switch(E), [-1.0, -0.25, 0.0, 0.5])
    sgn = AdaptiveTorqueController(parameter_vector(P), TorqueGains.paper())
    np.testing.assert_array_equal(sgn.robust_switch(E), [-1.0, -1.0, 0.0, 1.0])


def test_from_params_names_estimate_error_in_its_errors():
    from formation_marl.core.controllers import AdaptiveTrackingController

    with pytest.raises(ValueError, match=r"^estimate_error: expected shape \(5,\), got \(3,\)$"):
        AdaptiveTrackingController.from_params(P, (0.1, 0.2, 0.3))
    with pytest.raises(ValueError, match=r"^estimate_error: \[0\.0, nan, 0\.0, 0\.0, 0\.0\] "):
        AdaptiveTrackingController.from_params(P, (0.0, math.nan, 0.0, 0.0, 0.0))
    ctrl = AdaptiveTrackingController.from_params(P, (0.1, -0.2, 0.3, -0.4, 0.5))
    np.testing.assert_allclose(ctrl.kinematic.a_hat, [P.a1 * 1.1, P.a2 * 0.8])
    np.testing.assert_allclose(ctrl.torque.P_hat, parameter_vector(P) * [1.3, 0.6, 1.5])


def test_kinematic_error_of_a_batch_of_poses():
    from formation_marl.core.controllers import kinematic_error

    q = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, math.pi / 2]])
    q_w = np.array([[2.0, 1.0, 0.5], [1.5, 3.0, 0.0]])
    E = kinematic_error(q, q_w)
    assert E.shape == (2, 3)
    np.testing.assert_allclose(E, [[2.0, 1.0, 0.5], [1.0, -0.5, -math.pi / 2]], atol=1e-12)


def test_torque_controller_defaults_state_and_exact_errors():
    from formation_marl.core.controllers import AdaptiveTorqueController

    tc = AdaptiveTorqueController(parameter_vector(P))
    assert (tc.c0_hat, tc.c1_hat) == (0.0, 0.0)   # no disturbance bound assumed
    np.testing.assert_array_equal(tc.E_c, np.zeros(2))
    tc.step([1.0, 2.0], [0.5, 0.5], [0.0, 0.0], 0.0, 0.02)
    tc.reset()
    np.testing.assert_array_equal(tc.E_c, np.zeros(2))
    with pytest.raises(ValueError, match=r"^P_hat0: expected shape \(3,\), got \(2,\)$"):
        AdaptiveTorqueController([1.0, 2.0])
    for c0, c1 in ((-0.1, 0.0), (0.0, -0.1)):
        with pytest.raises(ValueError, match=r"^c0_hat0, c1_hat0: \(.*\) must be >= 0$"):
            AdaptiveTorqueController(parameter_vector(P), c0_hat0=c0, c1_hat0=c1)
    good = ([1.0, 2.0], [0.5, 0.5], [0.0, 0.0])
    for k, name in enumerate(("wheel_vel", "v_c", "dv_c")):
        args = list(good)
        args[k] = [1.0, math.inf]
        with pytest.raises(ValueError, match=rf"^{name}: \[1\.0, inf\] contains NaN or inf$"):
            tc.step(*args, 0.0, 0.02)
        args[k] = [1.0]
        with pytest.raises(ValueError, match=rf"^{name}: expected shape \(2,\), got \(1,\)$"):
            tc.step(*args, 0.0, 0.02)


def test_kinematic_controller_reset_with_new_estimates_and_exact_errors():
    from formation_marl.core.controllers import AdaptiveKinematicController

    kc = AdaptiveKinematicController([P.a1, P.a2], KinematicGains(gamma1=1.0, gamma2=1.0))
    assert (kc.v_f, kc.w_f) == (0.0, 0.0)
    kc.step([0.3, 0.2, 0.1], 0.4, 0.1, 0.02)
    assert kc.v_f != 0.0 and kc.w_f != 0.0
    kc.reset([20.0, 0.5])  # new estimates, one below 1 (a robot with b < r)
    np.testing.assert_array_equal(kc.a_hat, [20.0, 0.5])
    assert (kc.v_f, kc.w_f) == (0.0, 0.0)
    kc.step([0.3, 0.2, 0.1], 0.4, 0.1, 0.02)
    kc.reset()  # back to the new initial estimates, not the constructor's
    np.testing.assert_array_equal(kc.a_hat, [20.0, 0.5])
    np.testing.assert_array_equal(AdaptiveKinematicController([0.5, 0.25]).a_hat, [0.5, 0.25])
    for call in (AdaptiveKinematicController, kc.reset):
        with pytest.raises(ValueError, match=r"^a_hat0: \[0\.0, 1\.0\] must be > 0"):
            call([0.0, 1.0])
        with pytest.raises(ValueError, match=r"^a_hat0: expected shape \(2,\), got \(3,\)$"):
            call([1.0, 1.0, 1.0])
        with pytest.raises(ValueError, match=r"^a_hat0: \[nan, 1\.0\] contains NaN or inf$"):
            call([None, 1.0])  # None reads as NaN
    np.testing.assert_array_equal(kc.a_hat, [20.0, 0.5])  # failed resets changed nothing
    with pytest.raises(ValueError, match=r"^E_q: \[nan, 0\.0, 0\.0\] contains NaN or inf$"):
        kc.step([math.nan, 0.0, 0.0], 0.1, 0.0, 0.02)
    with pytest.raises(ValueError, match=r"^dt: 0\.0 must be a finite number > 0 s$"):
        kc.step([0.0, 0.0, 0.0], 0.1, 0.0, 0.0)


def test_kinematic_adaptation_of_integer_estimates_is_float():
    g = KinematicGains(K2=0.5, gamma1=2.0, gamma2=3.0, a_rel_bound=None)
    a = kinematic_adaptation([[10, 1]], [[10, 1]], [[0.2, 0.0, 0.0]], np.array([0.5]),
                             np.array([0.8]), 0.1, g)
    assert a.dtype == np.float64
    np.testing.assert_allclose(a, [[10.02, 1.0]])
