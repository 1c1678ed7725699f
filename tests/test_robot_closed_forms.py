"""Section 2.1 robot model against motions with a closed-form answer: eqs. (6)-(7) integrated
from rest under constant torques (straight line, spin on the spot: polynomials that RK4
reproduces to rounding), constant wheel speeds on a circle, the disturbance cancelling the
torque, the batched eq. (2), and the derived quantities of ``RobotParams``."""

import math

import numpy as np
import pytest

from formation_marl.core.robot import (
    PAPER_SIM_ROBOT,
    RobotParams,
    S_matrix,
    body_velocity,
    coupling_coefficient,
    integrate_dynamics,
    kinematics,
    mass_matrix,
    regressor,
    rigid_body_mass_matrix,
    spin_inertia_gain,
    state_derivative,
    wheel_acceleration,
    wheel_speed_pair,
    wheel_speeds,
    yaw_rate,
)

P = PAPER_SIM_ROBOT
#: no offset of the mass centre (d = 0): no Coriolis coupling, the spin is a closed form too
CENTRED = RobotParams(d=0.0)


def test_derived_quantities_by_hand():
    p = RobotParams(b=0.2, d=0.1, r=0.05, m_c=3.0, m_w=0.5, I_c=1.0, I_w=0.01, I_m=0.02)
    assert p.m == pytest.approx(4.0)
    assert p.I == pytest.approx(3.0 * 0.01 + 2 * 0.5 * 0.04 + 1.0 + 2 * 0.02)
    assert (p.a1, p.a2) == pytest.approx((20.0, 4.0))
    assert p.mass_centre_offset == pytest.approx(3.0 * 0.1 / 4.0)
    assert coupling_coefficient(p) == pytest.approx(0.0025 / 0.4 * 3.0 * 0.1)
    k = (0.05 / 0.4) ** 2
    mb2, inertia = 4.0 * 0.04, p.I
    np.testing.assert_allclose(rigid_body_mass_matrix(p),
                               k * np.array([[mb2 + inertia, mb2 - inertia],
                                             [mb2 - inertia, mb2 + inertia]]))
    np.testing.assert_allclose(mass_matrix(p) - rigid_body_mass_matrix(p), 0.01 * np.eye(2),
                               atol=1e-15)
    # K = I_w Mbar^-1 (the wheels' share of the input torque)
    np.testing.assert_allclose(spin_inertia_gain(p),
                               (0.01 * np.linalg.inv(mass_matrix(p))).ravel(), rtol=1e-12)


def test_wheel_speeds_batched_and_single():
    v = np.array([0.4, -0.2, 0.0])
    w = np.array([0.3, 0.5, -1.0])
    got = wheel_speeds(v, w, P)
    assert got.shape == (3, 2)
    np.testing.assert_allclose(got, np.stack([(v + P.b * w) / P.r, (v - P.b * w) / P.r], -1))
    assert wheel_speeds(0.4, 0.3, P).shape == (2,)
    assert wheel_speed_pair(1.0, 2.0, 0.25, 0.5) == (3.0, 1.0)
    # inverse of eq. (2) and the yaw rate of eq. (6)
    assert body_velocity([3.0, 1.0], RobotParams(b=0.25, r=0.5)) == pytest.approx((1.0, 2.0))
    assert yaw_rate([3.0, 1.0], RobotParams(b=0.25, r=0.5)) == pytest.approx(2.0)
    assert yaw_rate([1.0, 3.0], RobotParams(b=0.25, r=0.5)) == pytest.approx(-2.0)


def test_S_matrix_and_kinematics_by_hand():
    p = RobotParams(b=0.25, r=0.5)
    np.testing.assert_allclose(S_matrix(0.0, p), [[0.25, 0.25], [0.0, 0.0], [1.0, -1.0]],
                               atol=1e-15)
    np.testing.assert_allclose(S_matrix(math.pi / 2, p), [[0.0, 0.0], [0.25, 0.25], [1.0, -1.0]],
                               atol=1e-15)
    np.testing.assert_allclose(kinematics([5.0, 5.0, math.pi], 2.0, -0.5), [-2.0, 0.0, -0.5],
                               atol=1e-15)


def test_regressor_batched_entries():
    dv = np.array([[1.0, 2.0], [3.0, 4.0]])
    v = np.array([[5.0, 6.0], [7.0, 8.0]])
    Y = regressor(dv, v, np.array([0.5, -1.0]))
    assert Y.shape == (2, 2, 3)
    np.testing.assert_array_equal(Y[0], [[1.0, 2.0, 3.0], [2.0, 1.0, -2.5]])
    np.testing.assert_array_equal(Y[1], [[3.0, 4.0, -8.0], [4.0, 3.0, 7.0]])


def test_disturbance_cancels_the_torque_and_a_scalar_disturbance_acts_on_both_wheels():
    v = np.array([2.0, 1.0])
    np.testing.assert_allclose(
        wheel_acceleration(CENTRED, v, [0.3, -0.2], [0.3, -0.2]), 0.0, atol=1e-15)
    # scalar tau_d: Mbar dv/dt + Vbar v + (tau_d, tau_d) = tau
    dv = wheel_acceleration(P, v, [0.3, -0.2], 0.05)
    th_dot = P.r * (v[0] - v[1]) / (2 * P.b)
    V = np.array([[0.0, 1.0], [-1.0, 0.0]]) * coupling_coefficient(P) * th_dot
    np.testing.assert_allclose(mass_matrix(P) @ dv + V @ v + 0.05, [0.3, -0.2], rtol=1e-12)
    q, wv = integrate_dynamics([1.0, 2.0, 0.5], v, [0.3, -0.2], 0.1, CENTRED,
                               tau_d=[0.3, -0.2])
    np.testing.assert_allclose(wv, v, atol=1e-13)  # coasting: constant wheel speeds


def test_equal_torques_from_rest_drive_a_straight_line():
    """Translation mode: each wheel accelerates at ``tau / (r^2 m / 2 + I_w)``; the robot moves
    ``r a t^2 / 2`` along its heading (exact for RK4: a polynomial of degree 2)."""
    tau, T, th = 0.1, 0.37, 0.6
    a = tau / (P.r ** 2 * P.m / 2 + P.I_w)
    q, wv = integrate_dynamics([1.0, -2.0, th], [0.0, 0.0], [tau, tau], T, P)
    np.testing.assert_allclose(wv, [a * T, a * T], rtol=1e-12)
    s = P.r * a * T ** 2 / 2
    np.testing.assert_allclose(q, [1.0 + s * math.cos(th), -2.0 + s * math.sin(th), th],
                               rtol=1e-12)
    # and with a constant disturbance: the net torque tau - tau_d accelerates
    q, wv = integrate_dynamics([0.0, 0.0, 0.0], [0.0, 0.0], [tau, tau], T, P, tau_d=0.04)
    np.testing.assert_allclose(wv, [(tau - 0.04) / tau * a * T] * 2, rtol=1e-12)


def test_opposite_torques_from_rest_spin_on_the_spot():
    """d = 0 (no Coriolis coupling), rotation mode: the wheels accelerate at
    ``-+tau / (r^2 I / (2 b^2) + I_w)`` and the heading turns by ``(r / b) a t^2 / 2``."""
    p = CENTRED
    tau, T = 0.05, 0.23
    a = tau / (p.r ** 2 * p.I / (2 * p.b ** 2) + p.I_w)
    q, wv = integrate_dynamics([0.5, 0.5, 0.0], [0.0, 0.0], [tau, -tau], T, p)
    np.testing.assert_allclose(wv, [a * T, -a * T], rtol=1e-12)
    np.testing.assert_allclose(q, [0.5, 0.5, p.r / p.b * a * T ** 2 / 2], rtol=1e-12,
                               atol=1e-15)
    # the spin the other way, wrapped into [-pi, pi)
    turn = p.r / p.b * a * 3.0 ** 2 / 2
    assert 3.0 + turn > math.pi
    q, _ = integrate_dynamics([0.0, 0.0, -3.0], [0.0, 0.0], [-tau, tau], 3.0, p)
    assert q[2] == pytest.approx(-3.0 - turn + 2 * math.pi)


def test_constant_wheel_speeds_drive_a_circle():
    """d = 0, no torque: the wheel speeds stay; M moves on a circle of radius ``v / w``."""
    p = CENTRED
    v, w = 0.5, 0.8
    wv0 = wheel_speeds(v, w, p)
    T = 1.3
    q, wv = integrate_dynamics([0.0, 0.0, 0.0], wv0, [0.0, 0.0], T, p, max_substep=0.01)
    np.testing.assert_allclose(wv, wv0, rtol=1e-12)
    R = v / w
    np.testing.assert_allclose(q, [R * math.sin(w * T), R * (1 - math.cos(w * T)), w * T],
                               rtol=1e-9, atol=1e-12)
    d = state_derivative([0.0, 0.0, math.pi / 2, *wv0], [0.0, 0.0], p)
    np.testing.assert_allclose(d, [0.0, v, w, 0.0, 0.0], atol=1e-12)


def test_substeps_and_argument_errors():
    # one long step equals many short ones up to RK4's error: the substep count follows dt
    args = ([0.0, 0.0, 0.0], wheel_speeds(0.5, 0.8, CENTRED), [0.0, 0.0])
    coarse, _ = integrate_dynamics(*args, 2.0, CENTRED, max_substep=2.0)
    fine, _ = integrate_dynamics(*args, 2.0, CENTRED, max_substep=0.005)
    exact = [0.625 * math.sin(1.6), 0.625 * (1 - math.cos(1.6)), 1.6]
    np.testing.assert_allclose(fine, exact, rtol=1e-10)
    assert np.abs(coarse - exact).max() > 1e-4  # one RK4 step of 2 s is visibly off
    with pytest.raises(ValueError, match=r"^dt: inf must be a finite number > 0 s$"):
        integrate_dynamics(*args, math.inf, CENTRED)
    with pytest.raises(ValueError, match=r"^max_substep: 0\.0 must be a finite number > 0 s$"):
        integrate_dynamics(*args, 0.1, CENTRED, max_substep=0.0)
    with pytest.raises(ValueError, match="max_substep"):
        integrate_dynamics(*args, 0.1, CENTRED, max_substep=math.nan)


def test_substeps_are_equal_parts_of_dt_and_the_default_is_5_ms():
    """dt = 2 s with max_substep = 1 s is two RK4 steps of 1 s (two calls of 1 s each give the
    same state); the default 5 ms substep is accurate to 1e-9 on a 1.3 s arc."""
    args = (wheel_speeds(0.5, 0.8, CENTRED), [0.0, 0.0])
    two, _ = integrate_dynamics([0.0, 0.0, 0.0], *args, 2.0, CENTRED, max_substep=1.0)
    half, w_half = integrate_dynamics([0.0, 0.0, 0.0], *args, 1.0, CENTRED, max_substep=1.0)
    again, _ = integrate_dynamics(half, w_half, [0.0, 0.0], 1.0, CENTRED, max_substep=1.0)
    one, _ = integrate_dynamics([0.0, 0.0, 0.0], *args, 2.0, CENTRED, max_substep=2.0)
    np.testing.assert_allclose(two, again, rtol=1e-13, atol=1e-15)
    assert np.abs(two - one).max() > 1e-4
    q, _ = integrate_dynamics([0.0, 0.0, 0.0], *args, 1.3, CENTRED)
    R, w = 0.5 / 0.8, 0.8
    np.testing.assert_allclose(q, [R * math.sin(w * 1.3), R * (1 - math.cos(w * 1.3)), w * 1.3],
                               rtol=1e-9, atol=1e-12)


def test_state_derivative_subtracts_the_disturbance_and_params_errors_name_the_class():
    from formation_marl.configio import ConfigError

    d = state_derivative([0.0, 0.0, 0.3, 2.0, 1.0], [0.3, -0.2], CENTRED, tau_d=[0.3, -0.2])
    np.testing.assert_allclose(d[3:], 0.0, atol=1e-15)
    with pytest.raises(ConfigError, match=r"RobotParams\.r"):
        RobotParams(r=0.0)
