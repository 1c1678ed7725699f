"""Differential-drive robot model of the paper, section 2.1 (pure numpy).

Conventions (see ``docs/architecture.md`` and ``docs/controllers.md``):

* The pose ``q = (x, y, theta)`` is the pose of the **axle midpoint M**: the point that obeys the
  kinematics (1) and the no-slip constraint (3) exactly. The body's mass centre O lies ``d`` ahead
  of M along the heading (body only); the whole robot's mass centre lies ``m_c d / m`` ahead.
* Wheel order is (right, left): ``wheel_vel = (v_1, v_2)`` in rad/s and ``tau = (tau_1, tau_2)``
  in N m, as in eqs. (2) and (7).
* Dynamics (7) in wheel coordinates: ``Mbar dv/dt + Vbar v + tau_d = Bbar tau`` with ``Bbar = I``.

Two typos of the paper are resolved here in favour of the standard Lagrangian model (Fukao et al.
2000, the paper's ref. [16]); ``docs/controllers.md`` gives the derivation:

* ``I = m_c d^2 + 2 m_w b^2 + I_c + 2 I_m`` (the paper prints ``2 I_w``; ``I_m`` is the wheel's
  inertia about a diameter, which is what a wheel contributes when the robot spins about the
  vertical axis; with the paper's text ``I_m`` would be unused).
* ``Mbar_11 = (r/2b)^2 (m b^2 + I) + I_w`` (the paper's eq. (7) prints ``I_w`` inside the
  ``(r/2b)^2`` factor; eq. (36) and the Lagrangian put it outside: each wheel's spin inertia acts
  directly on its own wheel speed).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from formation_marl.configio import bounds, validate
from formation_marl.core.angles import wrap_angle

_POS = bounds(0.0, None, lo_open=True)
_NONNEG = bounds(0.0, None)


@dataclass(frozen=True)
class RobotParams:
    """Physical parameters of one robot (SI). Defaults are the section 5 simulation robot.

    Attributes:
        b: half of the axle length (wheel separation is ``2 b``), m.
        d: distance from the axle midpoint M to the body's mass centre O (ahead of M), m.
        r: driving-wheel radius, m.
        m_c: mass of the body without the driving wheels and motors, kg.
        m_w: mass of one driving wheel with its motor, kg.
        I_c: body's moment of inertia about the vertical axis through O, kg m^2.
        I_w: one wheel-with-motor's moment of inertia about the wheel axis, kg m^2.
        I_m: one wheel-with-motor's moment of inertia about a wheel diameter, kg m^2.
    """

    b: float = field(default=0.125, metadata=_POS)
    d: float = field(default=0.15, metadata=_NONNEG)
    r: float = field(default=0.08, metadata=_POS)
    m_c: float = field(default=4.0, metadata=_POS)
    m_w: float = field(default=1.0, metadata=_POS)
    I_c: float = field(default=2.325, metadata=_POS)
    I_w: float = field(default=0.005, metadata=_POS)
    I_m: float = field(default=0.0025, metadata=_POS)

    def __post_init__(self) -> None:
        validate(self, "RobotParams")

    @property
    def m(self) -> float:
        """Total mass ``m = m_c + 2 m_w`` (kg), eq. (7)."""
        return self.m_c + 2.0 * self.m_w

    @property
    def I(self) -> float:  # noqa: E743 - the paper's symbol
        """Inertia about the vertical axis through M (kg m^2):
        ``I = m_c d^2 + 2 m_w b^2 + I_c + 2 I_m`` (eq. (7) with the ``I_w -> I_m`` typo fixed)."""
        return self.m_c * self.d ** 2 + 2.0 * self.m_w * self.b ** 2 + self.I_c + 2.0 * self.I_m

    @property
    def a1(self) -> float:
        """``a_1 = 1 / r`` (1/m), the kinematic parameter estimated by eq. (32)."""
        return 1.0 / self.r

    @property
    def a2(self) -> float:
        """``a_2 = b / r`` (dimensionless), the kinematic parameter estimated by eq. (32)."""
        return self.b / self.r

    @property
    def mass_centre_offset(self) -> float:
        """Distance (m) of the whole robot's mass centre ahead of M: ``m_c d / m``."""
        return self.m_c * self.d / self.m


#: Section 5 simulation robot (all values printed in the paper).
PAPER_SIM_ROBOT = RobotParams(b=0.125, d=0.15, r=0.08, m_c=4.0, m_w=1.0, I_c=2.325, I_w=0.005,
                              I_m=0.0025)

#: Section 6.1 experiment robot. Printed: wheel diameter 4.3 cm (r = 0.0215 m), wheel separation
#: 6.9 cm (b = 0.0345 m), total mass 0.4 kg. Estimated (documented in docs/controllers.md):
#: m_w = 0.04 kg per wheel+motor (so m_c = 0.32 kg), d = 0.01 m, I_c of a uniform 8 cm x 8 cm box
#: ``m_c (0.08^2 + 0.08^2) / 12``, I_w of a uniform disc ``m_w r^2 / 2``, I_m ``m_w r^2 / 4``.
PAPER_EXPERIMENT_ROBOT = RobotParams(
    b=0.0345, d=0.01, r=0.0215, m_c=0.32, m_w=0.04,
    I_c=0.32 * (0.08 ** 2 + 0.08 ** 2) / 12.0,
    I_w=0.5 * 0.04 * 0.0215 ** 2,
    I_m=0.25 * 0.04 * 0.0215 ** 2,
)


def kinematics(q, v: float, w: float) -> np.ndarray:
    """Eq. (1): ``qdot = (v cos theta, v sin theta, w)`` for pose ``q = (x, y, theta)`` of M.

    ``v`` in m/s, ``w`` in rad/s; returns (m/s, m/s, rad/s).
    """
    theta = float(q[2])
    return np.array([v * np.cos(theta), v * np.sin(theta), w])


def wheel_speed_pair(v, w, b: float, r: float):
    """Eq. (2) on floats or arrays (no checks): ``(w_right, w_left)`` (rad/s) from ``v``
    (m/s), ``w`` (rad/s), half axle ``b`` and wheel radius ``r`` (m)."""
    bw = b * w
    return (v + bw) / r, (v - bw) / r


def wheel_speeds(v, w, params: RobotParams) -> np.ndarray:
    """Eq. (2): wheel angular speeds (rad/s)
    ``(w_right, w_left) = ((v + b w) / r, (v - b w) / r)``. Batched: arrays ``v``, ``w`` of
    shape ``(...)`` give ``(..., 2)``."""
    return np.stack(wheel_speed_pair(v, w, params.b, params.r), axis=-1)


def body_velocity(wheel_vel, params: RobotParams) -> tuple[float, float]:
    """Inverse of eq. (2): ``v = r (v_1 + v_2) / 2`` (m/s),
    ``w = r (v_1 - v_2) / (2 b)`` (rad/s)."""
    v1, v2 = float(wheel_vel[0]), float(wheel_vel[1])
    return 0.5 * params.r * (v1 + v2), 0.5 * params.r * (v1 - v2) / params.b


def S_matrix(theta: float, params: RobotParams) -> np.ndarray:
    """Eq. (6): ``qdot = S(q) v`` with wheel speeds ``v`` (rad/s); ``S`` is 3x2.

    ``S = (r/2) [[cos, cos], [sin, sin], [1/b, -1/b]]`` = eq. (1) composed with the inverse of (2).
    """
    c, s = np.cos(theta), np.sin(theta)
    return 0.5 * params.r * np.array([[c, c], [s, s], [1.0 / params.b, -1.0 / params.b]])


def rigid_body_mass_matrix(params: RobotParams) -> np.ndarray:
    """``Mbar`` of eq. (7) without the wheels' spin inertia ``I_w Id`` (kg m^2): the part a
    single rigid body (mass ``m``, inertia ``I`` about M) holds,
    ``(r/2b)^2 [[m b^2 + I, m b^2 - I], [m b^2 - I, m b^2 + I]]``."""
    k = (params.r / (2.0 * params.b)) ** 2
    mb2 = params.m * params.b ** 2
    return k * np.array([[mb2 + params.I, mb2 - params.I], [mb2 - params.I, mb2 + params.I]])


def mass_matrix(params: RobotParams) -> np.ndarray:
    """``Mbar`` of eq. (7) (kg m^2), constant, symmetric positive definite (Property 1).

    ``Mbar = (r/2b)^2 [[m b^2 + I, m b^2 - I], [m b^2 - I, m b^2 + I]] + I_w Id``
    (``I_w`` outside the factor, as in eq. (36)). Eigen-modes: translation ``(1, 1)`` with
    ``r^2 m / 2 + I_w`` and rotation ``(1, -1)`` with ``r^2 I / (2 b^2) + I_w``.
    """
    return rigid_body_mass_matrix(params) + params.I_w * np.eye(2)


def coupling_coefficient(params: RobotParams) -> float:
    """``(r^2 / 2b) m_c d`` (kg m^2): the Coriolis coefficient of ``Vbar`` in eq. (7) = ``P_3``."""
    return params.r ** 2 / (2.0 * params.b) * params.m_c * params.d


def coriolis_matrix(params: RobotParams, theta_dot: float) -> np.ndarray:
    """``Vbar`` of eq. (7) (kg m^2 / s): ``[[0, c thetadot], [-c thetadot, 0]]``,
    ``c = (r^2/2b) m_c d``. Skew-symmetric, so with constant ``Mbar`` Property 2 holds."""
    cw = coupling_coefficient(params) * float(theta_dot)
    return np.array([[0.0, cw], [-cw, 0.0]])


def spin_inertia_gain(params: RobotParams) -> tuple[float, float, float, float]:
    """``K = (Mbar - Mbar_rigid) Mbar^-1`` (row-major): with eq. (7) solved for the wheel
    accelerations, ``dv/dt = Mbar^-1 g`` and ``g = u - Vbar v``, the wheels' spin inertia takes
    ``(Mbar - Mbar_rigid) dv/dt = K g`` of the input torque ``u`` (:func:`drive_forces`)."""
    m_bar = mass_matrix(params)
    return tuple(map(float, ((m_bar - rigid_body_mass_matrix(params))
                             @ np.linalg.inv(m_bar)).ravel()))


def drive_forces(v, w, u1, u2, b, r, coupling, K):
    """Wheel forces (N, right, left) that make a rigid body without the wheels' spin inertia
    obey eq. (7) (the physics, ``sim/physics.py``): ``F = (u - K g) / r`` with
    ``g = u - Vbar v`` (``Vbar = [[0, c w], [-c w, 0]]``, ``c`` =
    :func:`coupling_coefficient`), ``u = tau - tau_d`` (N m), wheel speeds ``v`` of eq. (2)
    from the forward speed ``v`` and yaw rate ``w``, ``K`` = :func:`spin_inertia_gain`. On
    Python floats (no checks): the physics evaluates it per follower and substep."""
    v1, v2 = wheel_speed_pair(v, w, b, r)
    cw = coupling * w
    g1, g2 = u1 - cw * v2, u2 + cw * v1  # Mbar dv/dt = g
    k11, k12, k21, k22 = K
    return (u1 - (k11 * g1 + k12 * g2)) / r, (u2 - (k21 * g1 + k22 * g2)) / r


def yaw_rate(wheel_vel, params: RobotParams) -> float:
    """``thetadot = r (v_1 - v_2) / (2 b)`` (rad/s), third row of eq. (6)."""
    return 0.5 * params.r * (float(wheel_vel[0]) - float(wheel_vel[1])) / params.b


def wheel_acceleration(params: RobotParams, wheel_vel, tau, tau_d=0.0) -> np.ndarray:
    """Solve eq. (7) for ``dv/dt`` (rad/s^2): ``Mbar^-1 (Bbar tau - Vbar v - tau_d)``.

    ``wheel_vel`` (rad/s, (right, left)), ``tau`` and ``tau_d`` (N m; ``tau_d`` may be a scalar).
    ``thetadot`` inside ``Vbar`` is computed from ``wheel_vel`` by eq. (6).
    """
    v = np.asarray(wheel_vel, dtype=float)
    rhs = (np.asarray(tau, dtype=float)
           - coriolis_matrix(params, yaw_rate(v, params)) @ v
           - np.broadcast_to(np.asarray(tau_d, dtype=float), (2,)))
    return np.linalg.solve(mass_matrix(params), rhs)


def parameter_vector(params: RobotParams) -> np.ndarray:
    """``P`` of eq. (36): ``(Mbar_11, Mbar_12, (r^2/2b) m_c d)`` (kg m^2), shape (3,)."""
    M = mass_matrix(params)
    return np.array([M[0, 0], M[0, 1], coupling_coefficient(params)])


def regressor(dv_c, v_c, theta_dot: float) -> np.ndarray:
    """``Y_c`` of eq. (36) (2x3), with ``Mbar dv_c + Vbar v_c = Y_c P``:

    ``Y_c = [[dv_1c, dv_2c, thetadot v_2c], [dv_2c, dv_1c, -thetadot v_1c]]``.

    Broadcasts over leading dimensions: ``dv_c``, ``v_c`` of shape ``(..., 2)`` and
    ``theta_dot`` of shape ``(...)`` give ``(..., 2, 3)`` (one regressor per robot).
    """
    dv_c = np.asarray(dv_c, dtype=float)
    v_c = np.asarray(v_c, dtype=float)
    Y = np.empty(dv_c.shape[:-1] + (2, 3))
    Y[..., 0, :2] = dv_c
    Y[..., 1, 0], Y[..., 1, 1] = dv_c[..., 1], dv_c[..., 0]
    Y[..., 0, 2] = theta_dot * v_c[..., 1]
    Y[..., 1, 2] = -theta_dot * v_c[..., 0]
    return Y


def state_derivative(state, tau, params: RobotParams, tau_d=0.0) -> np.ndarray:
    """Right-hand side of eqs. (6)-(7) for ``state = (x, y, theta, v_1, v_2)`` (5,)."""
    s = np.asarray(state, dtype=float)
    qdot = S_matrix(s[2], params) @ s[3:5]
    return np.concatenate([qdot, wheel_acceleration(params, s[3:5], tau, tau_d)])


def integrate_dynamics(q, wheel_vel, tau, dt: float, params: RobotParams, tau_d=0.0,
                       max_substep: float = 0.005) -> tuple[np.ndarray, np.ndarray]:
    """Advance eqs. (6)-(7) by ``dt`` s with ``tau`` and ``tau_d`` held constant (zero-order hold).

    Classical RK4 with substeps no longer than ``max_substep`` s (same equations as
    :func:`state_derivative`, written with scalars for speed). Returns ``(q, wheel_vel)`` with
    ``theta`` wrapped to ``[-pi, pi)``.
    """
    dt = float(dt)
    if not (np.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt: {dt!r} must be a finite number > 0 s")
    if not (np.isfinite(max_substep) and max_substep > 0.0):
        raise ValueError(f"max_substep: {max_substep!r} must be a finite number > 0 s")
    n = max(1, int(np.ceil(dt / max_substep - 1e-9)))
    h = dt / n
    Minv = np.linalg.inv(mass_matrix(params))
    i11, i12, i21, i22 = float(Minv[0, 0]), float(Minv[0, 1]), float(Minv[1, 0]), float(Minv[1, 1])
    cc = coupling_coefficient(params)
    hr, rb = 0.5 * params.r, 0.5 * params.r / params.b
    td = np.broadcast_to(np.asarray(tau_d, dtype=float), (2,))
    f1 = float(tau[0]) - float(td[0])
    f2 = float(tau[1]) - float(td[1])

    def deriv(th, v1, v2):
        w = rb * (v1 - v2)
        u = hr * (v1 + v2)
        g1 = f1 - cc * w * v2
        g2 = f2 + cc * w * v1
        return (u * np.cos(th), u * np.sin(th), w, i11 * g1 + i12 * g2, i21 * g1 + i22 * g2)

    x, y, th = float(q[0]), float(q[1]), float(q[2])
    v1, v2 = float(wheel_vel[0]), float(wheel_vel[1])
    for _ in range(n):
        k1 = deriv(th, v1, v2)
        k2 = deriv(th + 0.5 * h * k1[2], v1 + 0.5 * h * k1[3], v2 + 0.5 * h * k1[4])
        k3 = deriv(th + 0.5 * h * k2[2], v1 + 0.5 * h * k2[3], v2 + 0.5 * h * k2[4])
        k4 = deriv(th + h * k3[2], v1 + h * k3[3], v2 + h * k3[4])
        x += h / 6.0 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
        y += h / 6.0 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
        th += h / 6.0 * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2])
        v1 += h / 6.0 * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3])
        v2 += h / 6.0 * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4])
    return np.array([x, y, wrap_angle(th)]), np.array([v1, v2])
