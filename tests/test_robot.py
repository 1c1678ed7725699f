"""Robot model of section 2.1: eqs. (1), (2), (6), (7), (36); Properties 1-2."""

import numpy as np
import pytest

from formation_marl.configio import ConfigError, from_mapping
from formation_marl.core.robot import (
    PAPER_EXPERIMENT_ROBOT,
    PAPER_SIM_ROBOT,
    RobotParams,
    S_matrix,
    body_velocity,
    coriolis_matrix,
    integrate_dynamics,
    kinematics,
    mass_matrix,
    parameter_vector,
    regressor,
    state_derivative,
    wheel_acceleration,
    wheel_speeds,
)

ROBOTS = [PAPER_SIM_ROBOT, PAPER_EXPERIMENT_ROBOT]


def test_section5_values_and_derived_quantities():
    p = PAPER_SIM_ROBOT
    assert p.m == pytest.approx(6.0)
    # I = m_c d^2 + 2 m_w b^2 + I_c + 2 I_m = 0.09 + 0.03125 + 2.325 + 0.005
    assert p.I == pytest.approx(2.45125)
    assert p.a1 == pytest.approx(12.5)
    assert p.a2 == pytest.approx(1.5625)


def test_translational_mode_of_mass_matrix_section5():
    M = mass_matrix(PAPER_SIM_ROBOT)
    e = np.array([1.0, 1.0]) / np.sqrt(2.0)
    # r^2 m / 2 + I_w = 0.0064 * 6 / 2 + 0.005 = 0.0242 kg m^2
    assert float(e @ M @ e) == pytest.approx(0.0242, rel=1e-12)
    lo, hi = np.linalg.eigvalsh(M)
    assert lo == pytest.approx(0.0242)
    # rotation mode r^2 I / (2 b^2) + I_w
    assert hi == pytest.approx(0.0064 * 2.45125 / (2 * 0.015625) + 0.005)


def test_mass_matrix_entries_closed_form():
    M = mass_matrix(PAPER_SIM_ROBOT)
    k = (0.08 / 0.25) ** 2
    assert M[0, 0] == pytest.approx(k * (6 * 0.015625 + 2.45125) + 0.005)
    assert M[0, 1] == pytest.approx(k * (6 * 0.015625 - 2.45125))


@pytest.mark.parametrize("p", ROBOTS)
def test_property1_mass_matrix_symmetric_positive_definite(p):
    M = mass_matrix(p)
    np.testing.assert_allclose(M, M.T)
    assert np.all(np.linalg.eigvalsh(M) > 0.0)


@pytest.mark.parametrize("theta_dot", [-2.0, 0.0, 0.7, 3.1])
def test_property2_vbar_skew(theta_dot):
    # Mbar is constant, so dMbar/dt - 2 Vbar = -2 Vbar must be skew-symmetric
    V = coriolis_matrix(PAPER_SIM_ROBOT, theta_dot)
    np.testing.assert_allclose(V + V.T, np.zeros((2, 2)), atol=1e-15)
    assert V[0, 1] == pytest.approx(0.08 ** 2 / 0.25 * 4 * 0.15 * theta_dot)
    # skew => no power: v^T Vbar v = 0 for every v
    v = np.array([3.0, -1.5])
    assert float(v @ V @ v) == pytest.approx(0.0, abs=1e-14)


@pytest.mark.parametrize("p", ROBOTS)
def test_wheel_speeds_closed_form_and_round_trip(p):
    wr, wl = wheel_speeds(0.4, 0.3, p)
    assert wr == pytest.approx((0.4 + p.b * 0.3) / p.r)
    assert wl == pytest.approx((0.4 - p.b * 0.3) / p.r)
    rng = np.random.default_rng(1)
    for v, w in rng.uniform(-2, 2, size=(20, 2)):
        vv, ww = body_velocity(wheel_speeds(v, w, p), p)
        assert vv == pytest.approx(v, abs=1e-12)
        assert ww == pytest.approx(w, abs=1e-12)


@pytest.mark.parametrize("p", ROBOTS)
def test_S_equals_kinematics_composed_with_inverse_of_eq2(p):
    rng = np.random.default_rng(2)
    for theta, v1, v2 in rng.uniform(-4, 4, size=(20, 3)):
        q = np.array([0.3, -0.2, theta])
        v, w = body_velocity((v1, v2), p)
        np.testing.assert_allclose(S_matrix(theta, p) @ [v1, v2], kinematics(q, v, w), atol=1e-12)


def test_kinematics_closed_form():
    np.testing.assert_allclose(kinematics([0, 0, np.pi / 2], 2.0, 0.5), [0.0, 2.0, 0.5],
                               atol=1e-15)


@pytest.mark.parametrize("p", ROBOTS)
def test_regressor_identity(p):
    P = parameter_vector(p)
    M = mass_matrix(p)
    rng = np.random.default_rng(3)
    for _ in range(50):
        dv, v = rng.normal(size=2) * 10, rng.normal(size=2) * 10
        th_dot = float(rng.normal())
        lhs = M @ dv + coriolis_matrix(p, th_dot) @ v
        np.testing.assert_allclose(regressor(dv, v, th_dot) @ P, lhs, rtol=1e-12, atol=1e-12)


def test_wheel_acceleration_solves_eq7():
    p = PAPER_SIM_ROBOT
    v = np.array([4.0, 2.0])
    tau = np.array([0.3, -0.1])
    tau_d = np.array([0.05, 0.02])
    dv = wheel_acceleration(p, v, tau, tau_d)
    th_dot = p.r * (v[0] - v[1]) / (2 * p.b)
    np.testing.assert_allclose(mass_matrix(p) @ dv + coriolis_matrix(p, th_dot) @ v + tau_d, tau)


def test_equal_torques_at_rest_accelerate_straight():
    p = PAPER_SIM_ROBOT
    dv = wheel_acceleration(p, [0.0, 0.0], [0.1, 0.1])
    # translational mode: dv = tau / (r^2 m / 2 + I_w) per wheel, equal on both wheels
    np.testing.assert_allclose(dv, [0.1 / 0.0242, 0.1 / 0.0242])


def test_integrate_dynamics_matches_state_derivative_and_energy():
    p = PAPER_SIM_ROBOT
    q0, v0 = np.array([0.0, 0.0, 0.3]), np.array([5.0, 3.0])
    # zero torque: kinetic energy 1/2 v^T Mbar v is conserved (Vbar is skew, no damping)
    q1, v1 = integrate_dynamics(q0, v0, [0.0, 0.0], 2.0, p, max_substep=0.002)
    M = mass_matrix(p)
    assert 0.5 * v1 @ M @ v1 == pytest.approx(0.5 * v0 @ M @ v0, rel=1e-8)
    # short step agrees with one explicit Euler step of state_derivative to first order
    h = 1e-5
    q2, v2 = integrate_dynamics(q0, v0, [0.2, -0.1], h, p)
    d = state_derivative(np.r_[q0, v0], [0.2, -0.1], p)
    np.testing.assert_allclose((np.r_[q2, v2] - np.r_[q0, v0]) / h, d, rtol=1e-4, atol=1e-6)


def test_integrate_dynamics_rejects_bad_dt():
    with pytest.raises(ValueError, match="dt"):
        integrate_dynamics([0, 0, 0], [0, 0], [0, 0], 0.0, PAPER_SIM_ROBOT)


def test_params_validation_names_field():
    with pytest.raises(ConfigError, match="r"):
        RobotParams(r=0.0)
    with pytest.raises(ConfigError, match="I_c"):
        from_mapping(RobotParams, {"I_c": -1.0})
    with pytest.raises(ConfigError, match="unknown"):
        from_mapping(RobotParams, {"mass": 3.0})
    assert from_mapping(RobotParams, {}) == PAPER_SIM_ROBOT


def test_experiment_robot_printed_values():
    p = PAPER_EXPERIMENT_ROBOT
    assert p.r == pytest.approx(0.043 / 2)
    assert 2 * p.b == pytest.approx(0.069)
    assert p.m == pytest.approx(0.4)


def test_drive_forces_make_the_rigid_body_obey_eq7():
    """r F = Mbar_rigid dv/dt + Vbar v with dv/dt of eq. (7): the rigid body driven by
    drive_forces accelerates its wheels as eq. (7) says (the spin inertia I_w included)."""
    from formation_marl.core.robot import (
        coriolis_matrix,
        drive_forces,
        rigid_body_mass_matrix,
        spin_inertia_gain,
        wheel_acceleration,
        wheel_speed_pair,
    )

    P = PAPER_SIM_ROBOT
    K, c = spin_inertia_gain(P), P.r ** 2 / (2.0 * P.b) * P.m_c * P.d
    rng = np.random.default_rng(3)
    for v, w, u1, u2 in rng.uniform(-2.0, 2.0, (50, 4)):
        wheels = np.array(wheel_speed_pair(v, w, P.b, P.r))
        dv = wheel_acceleration(P, wheels, (u1, u2))
        rhs = rigid_body_mass_matrix(P) @ dv + coriolis_matrix(P, w) @ wheels
        np.testing.assert_allclose(P.r * np.array(drive_forces(v, w, u1, u2, P.b, P.r, c, K)),
                                   rhs, rtol=1e-9, atol=1e-12)
