"""Robust adaptive tracking controllers of the paper, section 4 (pure numpy).

Cascade, per robot:

1. kinematic loop (section 4.1): pose error ``E_q`` (24) -> auxiliary velocities ``(v_f, w_f)``
   (26) -> wheel-speed command ``v_c = [[a1h, a2h], [a1h, -a2h]] (v_f, w_f)`` (28) with the
   estimates ``a_hat`` of ``a1 = 1/r``, ``a2 = b/r`` adapted by (32);
2. dynamic loop (section 4.2): wheel-speed error ``E_c = v - v_c`` (34) -> torque
   ``tau = Bbar^-1 (-K_d E_c + Y_c P_hat - A s(E_c))`` (37), ``A = c0h + c1h |v|``, with
   ``P_hat``, ``c0_hat``, ``c1_hat`` adapted by (40).

``s(E_c)`` is ``sgn(E_c)`` in the paper. The defaults of :class:`TorqueGains` add the robust
fixes documented (with the numbers that justify them) in ``docs/controllers.md``: a boundary
layer ``s = sat(E_c / phi)`` with adaptation stopped inside it (dead zone), sigma-leakage and
projection bounds on the estimates. ``TorqueGains.paper()`` is the paper's exact law.

Sign of (40), derived from (39) with ``P_tilde = P_hat - P`` and the ``+Y_c P_hat`` in (37):
``d/dt P_hat = -Gamma Y_c^T E_c``, ``d/dt c0_hat = gamma3 |E_c|``,
``d/dt c1_hat = gamma4 |v| |E_c|`` (the paper's printed (40) is right once (39) is read this way;
(41) calls gamma3, gamma4 "alpha_i0, alpha_i1").

All estimates are integrated with forward Euler over the control period ``dt``. ``dv_c`` (the
derivative of the wheel-speed command needed by ``Y_c``) is the backward finite difference of
successive commands (:class:`AdaptiveTrackingController`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from formation_marl.configio import bounds, validate
from formation_marl.core.angles import ARRAY
from formation_marl.core.robot import RobotParams, mass_matrix, parameter_vector, regressor

#: Default control period of the whole project (s): 50 Hz. The paper's torque loop with the
#: robust fixes is stable here with margin; see docs/controllers.md ("Safe control period").
DEFAULT_CONTROL_DT = 0.02

_POS = bounds(0.0, None, lo_open=True)
_NONNEG = bounds(0.0, None)
_RIGHT_LEFT = np.array([1.0, -1.0])


@dataclass(frozen=True)
class KinematicGains:
    """Gains of eqs. (26) and (32).

    ``K1`` (1/s), ``K2`` (1/m^2; missing from section 5, section 6 uses 0.2, which also makes the
    eq. (42) tracking converge, see docs/controllers.md), ``K3`` (1/s), adaptation rates
    ``gamma1``, ``gamma2`` (the paper's 0.001 by default; with them 20 % wrong estimates of
    ``1/r, b/r`` leave a ~0.6 m error for hours, see :data:`ADAPTIVE_KINEMATIC_GAINS`).
    ``a_rel_bound``: projection of ``a_hat`` onto ``a_hat0 (1 +- a_rel_bound)``; it stops the
    drift of ``a2_hat`` under torque noise (to 2-3x its true value in 100 s with ``gamma2 = 1``
    unprojected). ``None`` = the paper (only a positivity floor ``1e-3 a_hat0`` is kept).
    """

    K1: float = field(default=0.1, metadata=_POS)
    K2: float = field(default=0.2, metadata=_POS)
    K3: float = field(default=0.28, metadata=_POS)
    gamma1: float = field(default=0.001, metadata=_NONNEG)
    gamma2: float = field(default=0.001, metadata=_NONNEG)
    a_rel_bound: float | None = field(default=0.5, metadata=bounds(0.0, 1.0, hi_open=True))

    def __post_init__(self) -> None:
        validate(self, "KinematicGains")

    @classmethod
    def paper(cls, **overrides) -> KinematicGains:
        """Section 5/6 values ``K1=0.1, K2=0.2, K3=0.28, gamma1=gamma2=0.001``, no projection."""
        base = dict(K1=0.1, K2=0.2, K3=0.28, gamma1=0.001, gamma2=0.001, a_rel_bound=None)
        base.update(overrides)
        return cls(**base)


#: Kinematic gains with adaptation rates that actually learn 20 % wrong ``1/r, b/r`` on the
#: eq. (42) path within ~60-90 s (``gamma1 = gamma2 = 1``, projection +-50 %); used by
#: :func:`formation_marl.core.tracking.simulate_tracking` and ``formation-marl track``.
ADAPTIVE_KINEMATIC_GAINS = KinematicGains(gamma1=1.0, gamma2=1.0)


@dataclass(frozen=True)
class TorqueGains:
    """Gains of eqs. (37) and (40) plus the robust fixes (``paper()`` turns the fixes off).

    Attributes:
        K_d: diagonal of ``K_d`` (N m s / rad).
        Gamma: diagonal of the ``P_hat`` adaptation gain ``Gamma``.
        gamma3, gamma4: adaptation rates of ``c0_hat`` and ``c1_hat``.
        boundary_layer: ``phi`` (rad/s). 0 = the paper's ``sgn(E_c)``; > 0 uses
            ``sat(E_c / phi)`` and adapts only on ``E_c - phi sat(E_c / phi)`` (dead zone).
        leakage: sigma-modification rate (1/s): ``c_hat`` leak towards 0, ``P_hat`` towards its
            initial estimate. 0 = the paper.
        c0_max: projection bound (N m) on ``c0_hat`` in ``[0, c0_max]``; None = unbounded.
        c1_max: projection bound (N m s / rad) on ``c1_hat`` in ``[0, c1_max]``; None = unbounded.
        P_rel_bound: ``P_hat`` is kept within ``P_hat0 +- P_rel_bound |P_hat0|`` (per component);
            None = unbounded.
    """

    K_d: tuple[float, float] = field(default=(0.5, 0.5), metadata=_POS)
    Gamma: tuple[float, float, float] = field(default=(0.01, 0.01, 0.01), metadata=_NONNEG)
    gamma3: float = field(default=0.01, metadata=_NONNEG)
    gamma4: float = field(default=0.01, metadata=_NONNEG)
    boundary_layer: float = field(default=3.0, metadata=_NONNEG)
    leakage: float = field(default=0.01, metadata=_NONNEG)
    c0_max: float | None = field(default=4.5, metadata=_NONNEG)
    c1_max: float | None = field(default=0.05, metadata=_NONNEG)
    P_rel_bound: float | None = field(default=0.5, metadata=bounds(0.0, 1.0))

    def __post_init__(self) -> None:
        validate(self, "TorqueGains")

    @classmethod
    def paper(cls, **overrides) -> TorqueGains:
        """The paper's exact law (37), (40): ``sgn``, no leakage, no projection."""
        base = dict(boundary_layer=0.0, leakage=0.0, c0_max=None, c1_max=None, P_rel_bound=None)
        base.update(overrides)
        return cls(**base)


def _check_dt(dt: float) -> float:
    dt = float(dt)
    if not (math.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt: {dt!r} must be a finite number > 0 s")
    return dt


def _finite(name: str, value, shape: tuple[int, ...]) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: {arr.tolist()} contains NaN or inf")
    return arr


def body_frame_error(x, y, th, x_w, y_w, th_w, ops=ARRAY):
    """Eq. (24) kernel (no checks): ``(x_E, y_E, theta_E)`` of waypoint ``(x_w, y_w, th_w)``
    seen from pose ``(x, y, th)``; on arrays (``ops=ARRAY``) or Python floats
    (``ops=SCALAR``, :mod:`formation_marl.core.angles`)."""
    c, s = ops.cos(th), ops.sin(th)
    dx, dy = x_w - x, y_w - y
    return c * dx + s * dy, -s * dx + c * dy, ops.wrap(th_w - th)


def kinematic_error(q, q_w) -> np.ndarray:
    """Eq. (24): ``E_q = (x_E, y_E, theta_E)``, the waypoint ``q_w`` in the body frame of ``q``.

    ``x_E = cos(th)(x_w - x) + sin(th)(y_w - y)``, ``y_E = -sin(th)(x_w - x) + cos(th)(y_w - y)``,
    ``theta_E = wrap(theta_w - theta)`` (m, m, rad). Batched: ``(..., 3)`` poses give
    ``(..., 3)`` errors.
    """
    q = np.asarray(q, dtype=float)
    q_w = np.asarray(q_w, dtype=float)
    return np.stack(body_frame_error(q[..., 0], q[..., 1], q[..., 2], q_w[..., 0], q_w[..., 1],
                                     q_w[..., 2]), axis=-1)


def kinematic_law(E_q, v_w, w_w, gains: KinematicGains, K2=None):
    """Eq. (26): ``v_f = v_w cos(theta_E) + K1 x_E`` (m/s),
    ``w_f = w_w + K2 v_w y_E + K3 sin(theta_E)`` (rad/s).

    Broadcasts over robots: ``E_q`` of shape ``(..., 3)`` with ``v_w``, ``w_w`` (and an optional
    per-robot ``K2`` replacing ``gains.K2``) of shape ``(...)``; floats for a single robot."""
    E = np.asarray(E_q, dtype=float)
    K2 = gains.K2 if K2 is None else K2
    v_f = v_w * np.cos(E[..., 2]) + gains.K1 * E[..., 0]
    w_f = w_w + K2 * v_w * E[..., 1] + gains.K3 * np.sin(E[..., 2])
    if np.ndim(v_f) == 0:
        return float(v_f), float(w_f)
    return v_f, w_f


def wheel_command(a_hat, v_f, w_f) -> np.ndarray:
    """Eq. (28): ``v_c = [[a1_hat, a2_hat], [a1_hat, -a2_hat]] (v_f, w_f)`` (rad/s), shape
    ``(..., 2)`` for ``a_hat`` of shape ``(..., 2)``."""
    a = np.asarray(a_hat, dtype=float)
    v = np.asarray(v_f, dtype=float)[..., None] * a[..., :1]
    w = np.asarray(w_f, dtype=float)[..., None] * a[..., 1:] * _RIGHT_LEFT
    return v + w


def kinematic_adaptation(a_hat, a_hat0, E_q, v_f, w_f, dt: float, gains: KinematicGains,
                         K2=None) -> np.ndarray:
    """Eq. (32), forward Euler over ``dt``: ``d/dt a1_hat = gamma1 x_E v_f``,
    ``d/dt a2_hat = gamma2 w_f sin(theta_E) / K2``, then the projection of
    ``KinematicGains.a_rel_bound`` and a positivity floor ``1e-3 a_hat0``. Broadcasts like
    :func:`kinematic_law`."""
    E = np.asarray(E_q, dtype=float)
    a0 = np.asarray(a_hat0, dtype=float)
    K2 = gains.K2 if K2 is None else K2
    a_new = np.array(a_hat, dtype=float)  # a copy
    a_new[..., 0] += dt * gains.gamma1 * E[..., 0] * v_f
    a_new[..., 1] += dt * gains.gamma2 * w_f * np.sin(E[..., 2]) / K2
    if gains.a_rel_bound is not None:
        a_new = np.minimum(np.maximum(a_new, a0 * (1.0 - gains.a_rel_bound)),
                           a0 * (1.0 + gains.a_rel_bound))
    return np.maximum(a_new, 1e-3 * a0)


def robust_switch(E_c, boundary_layer: float) -> np.ndarray:
    """``sgn(E_c)`` (the paper, ``boundary_layer = 0``) or ``sat(E_c / phi)``."""
    if boundary_layer > 0.0:
        return np.minimum(np.maximum(np.asarray(E_c, dtype=float) / boundary_layer, -1.0), 1.0)
    return np.sign(E_c)


def torque_law(P_hat, c0_hat, c1_hat, wheel_vel, v_c, dv_c, theta_dot, gains: TorqueGains,
               tau_max: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eqs. (34), (36), (37): ``E_c = v - v_c``, ``Y_c`` and
    ``tau = -K_d E_c + Y_c P_hat - (c0_hat + c1_hat |v|) s(E_c)`` (``Bbar = I``), clipped to
    ``+-tau_max`` if given. Returns ``(tau, E_c, Y_c)``; broadcasts over robots (wheel arrays
    ``(..., 2)``, ``P_hat`` ``(..., 3)``, ``c0_hat``, ``c1_hat``, ``theta_dot`` ``(...)``)."""
    v = np.asarray(wheel_vel, dtype=float)
    E_c = v - v_c
    Y = regressor(dv_c, v_c, theta_dot)
    A = c0_hat + c1_hat * np.sqrt(v[..., 0] ** 2 + v[..., 1] ** 2)
    tau = (-np.asarray(gains.K_d) * E_c + (Y @ np.asarray(P_hat)[..., None])[..., 0]
           - np.asarray(A)[..., None] * robust_switch(E_c, gains.boundary_layer))
    if tau_max is not None:
        tau = np.minimum(np.maximum(tau, -tau_max), tau_max)
    return tau, E_c, Y


def torque_adaptation(P_hat, P_hat0, c0_hat, c1_hat, E_c, Y, wheel_vel, dt: float,
                      gains: TorqueGains):
    """Eq. (40) with the robust fixes, forward Euler over ``dt``: ``d/dt P_hat = -Gamma Y_c^T
    E_a - sigma (P_hat - P_hat0)``, ``d/dt c0_hat = gamma3 |E_a| - sigma c0_hat``,
    ``d/dt c1_hat = gamma4 |v| |E_a| - sigma c1_hat`` with ``E_a`` the dead-zone error of the
    boundary layer, then the projections. Returns ``(P_hat, c0_hat, c1_hat)``; broadcasts like
    :func:`torque_law`."""
    g = gains
    phi = g.boundary_layer
    E_c = np.asarray(E_c, dtype=float)
    E_a = E_c - phi * robust_switch(E_c, phi) if phi > 0.0 else E_c
    e_norm = np.sqrt(E_a[..., 0] ** 2 + E_a[..., 1] ** 2)
    v = np.asarray(wheel_vel, dtype=float)
    v_norm = np.sqrt(v[..., 0] ** 2 + v[..., 1] ** 2)
    P_hat = np.asarray(P_hat, dtype=float)
    P0 = np.asarray(P_hat0, dtype=float)
    dP = (-np.asarray(g.Gamma) * (np.swapaxes(Y, -1, -2) @ E_a[..., None])[..., 0]
          - g.leakage * (P_hat - P0))
    dc0 = g.gamma3 * e_norm - g.leakage * c0_hat
    dc1 = g.gamma4 * v_norm * e_norm - g.leakage * c1_hat
    P_new = P_hat + dt * dP
    if g.P_rel_bound is not None:
        span = g.P_rel_bound * np.abs(P0)
        P_new = np.minimum(np.maximum(P_new, P0 - span), P0 + span)
    c0_new = np.maximum(0.0, c0_hat + dt * dc0)
    c1_new = np.maximum(0.0, c1_hat + dt * dc1)
    if g.c0_max is not None:
        c0_new = np.minimum(c0_new, g.c0_max)
    if g.c1_max is not None:
        c1_new = np.minimum(c1_new, g.c1_max)
    return P_new, c0_new, c1_new


class AdaptiveKinematicController:
    """Adaptive kinematic controller, eqs. (26), (28), (32).

    ``a_hat0 = (a1_hat, a2_hat)``: initial estimates of ``1/r`` (1/m) and ``b/r`` (-), > 0.
    """

    def __init__(self, a_hat0, gains: KinematicGains | None = None) -> None:
        self.gains = gains if gains is not None else KinematicGains()
        a0 = _finite("a_hat0", a_hat0, (2,))
        if np.any(a0 <= 0.0):
            raise ValueError(f"a_hat0: {a0.tolist()} must be > 0 (estimates of 1/r and b/r)")
        self._a0 = a0.copy()
        self.reset()

    def reset(self, a_hat0=None) -> None:
        """Restore the initial estimates (or set new ones)."""
        if a_hat0 is not None:
            a0 = _finite("a_hat0", a_hat0, (2,))
            if np.any(a0 <= 0.0):
                raise ValueError(f"a_hat0: {a0.tolist()} must be > 0")
            self._a0 = a0.copy()
        self.a_hat = self._a0.copy()
        self.v_f = 0.0
        self.w_f = 0.0

    def step(self, E_q, v_w: float, w_w: float, dt: float, v_max: float = math.inf,
             w_max: float = math.inf) -> np.ndarray:
        """One control period: returns the wheel-speed command ``v_c`` (2,) rad/s, eq. (28).

        ``(v_f, w_f)`` of (26) are clipped to ``[-v_max, v_max]`` m/s and ``[-w_max, w_max]``
        rad/s before (28); the estimates are then updated by (32) (forward Euler over ``dt``)
        with the clipped values, which are the ones actually commanded.
        """
        dt = _check_dt(dt)
        E_q = _finite("E_q", E_q, (3,))
        g = self.gains
        v_f, w_f = kinematic_law(E_q, float(v_w), float(w_w), g)
        v_f = min(max(v_f, -v_max), v_max)
        w_f = min(max(w_f, -w_max), w_max)
        v_c = wheel_command(self.a_hat, v_f, w_f)
        self.a_hat = kinematic_adaptation(self.a_hat, self._a0, E_q, v_f, w_f, dt, g)
        self.v_f, self.w_f = v_f, w_f
        return v_c


class AdaptiveTorqueController:
    """Robust adaptive torque controller, eqs. (37) and (40), with optional robust fixes.

    ``P_hat0``: initial estimate of ``P`` (3,) of eq. (36) (kg m^2); ``c0_hat0`` (N m) and
    ``c1_hat0`` (N m s/rad): initial estimates of the disturbance bound of Assumption 1.
    """

    def __init__(self, P_hat0, gains: TorqueGains | None = None, c0_hat0: float = 0.0,
                 c1_hat0: float = 0.0) -> None:
        self.gains = gains if gains is not None else TorqueGains()
        self._P0 = _finite("P_hat0", P_hat0, (3,)).copy()
        if c0_hat0 < 0.0 or c1_hat0 < 0.0:
            raise ValueError(f"c0_hat0, c1_hat0: ({c0_hat0}, {c1_hat0}) must be >= 0")
        self._c0 = (float(c0_hat0), float(c1_hat0))
        self.reset()

    def reset(self) -> None:
        """Restore the initial estimates."""
        self.P_hat = self._P0.copy()
        self.c0_hat, self.c1_hat = self._c0
        self.E_c = np.zeros(2)

    def robust_switch(self, E_c: np.ndarray) -> np.ndarray:
        """``sgn(E_c)`` (paper) or ``sat(E_c / phi)`` (boundary layer ``phi > 0``)."""
        return robust_switch(E_c, self.gains.boundary_layer)

    def step(self, wheel_vel, v_c, dv_c, theta_dot: float, dt: float,
             tau_max: float | None = None) -> np.ndarray:
        """One control period: returns the wheel torques ``tau`` (2,) N m, eq. (37).

        ``wheel_vel``: measured wheel speeds ``v`` (rad/s); ``v_c``, ``dv_c``: command (28) and
        its time derivative (rad/s, rad/s^2); ``theta_dot``: measured yaw rate (rad/s);
        ``tau_max``: optional symmetric actuator limit (N m, component-wise clip).
        Estimates are then updated by (40) (forward Euler over ``dt``).
        """
        dt = _check_dt(dt)
        v = _finite("wheel_vel", wheel_vel, (2,))
        v_c = _finite("v_c", v_c, (2,))
        dv_c = _finite("dv_c", dv_c, (2,))
        tau, E_c, Y = torque_law(self.P_hat, self.c0_hat, self.c1_hat, v, v_c, dv_c,
                                 float(theta_dot), self.gains, tau_max)
        P_new, c0_new, c1_new = torque_adaptation(self.P_hat, self._P0, self.c0_hat,
                                                  self.c1_hat, E_c, Y, v, dt, self.gains)
        self.P_hat, self.c0_hat, self.c1_hat = P_new, float(c0_new), float(c1_new)
        self.E_c = E_c
        return tau


class AdaptiveTrackingController:
    """The full cascade (24) -> (26), (28), (32) -> (37), (40) for one robot.

    ``dv_c`` is the backward finite difference ``(v_c[k] - v_c[k-1]) / dt`` (0 at the first
    step after ``reset``).
    """

    def __init__(self, a_hat0, P_hat0, kinematic_gains: KinematicGains | None = None,
                 torque_gains: TorqueGains | None = None, c0_hat0: float = 0.0,
                 c1_hat0: float = 0.0) -> None:
        self.kinematic = AdaptiveKinematicController(a_hat0, kinematic_gains)
        self.torque = AdaptiveTorqueController(P_hat0, torque_gains, c0_hat0, c1_hat0)
        self._v_c_prev: np.ndarray | None = None
        self.E_q = np.zeros(3)
        self.v_c = np.zeros(2)
        self.dv_c = np.zeros(2)

    @classmethod
    def from_params(cls, params: RobotParams, estimate_error=0.0, **kwargs
                    ) -> AdaptiveTrackingController:
        """Controller whose initial estimates are the values of ``params`` scaled by
        ``(1 + e)``: ``estimate_error`` is a scalar (applied as ``(+e, -e)`` to ``(a1, a2)`` and
        ``(+e, -e, +e)`` to ``P``) or a tuple of 5 relative errors ``(a1, a2, P1, P2, P3)``."""
        e = np.asarray(estimate_error, dtype=float)
        if e.ndim == 0:
            e = float(e) * np.array([1.0, -1.0, 1.0, -1.0, 1.0])
        e = _finite("estimate_error", e, (5,))
        if np.any(e <= -1.0):
            raise ValueError(f"estimate_error: {e.tolist()} must be > -1 (estimates stay > 0)")
        a0 = np.array([params.a1, params.a2]) * (1.0 + e[:2])
        P0 = parameter_vector(params) * (1.0 + e[2:])
        return cls(a0, P0, **kwargs)

    def reset(self) -> None:
        self.kinematic.reset()
        self.torque.reset()
        self._v_c_prev = None
        self.dv_c = np.zeros(2)

    def step(self, q, q_w, v_w: float, w_w: float, wheel_vel, theta_dot: float, dt: float,
             v_max: float = math.inf, w_max: float = math.inf,
             tau_max: float | None = None) -> np.ndarray:
        """Pose ``q`` (of M), waypoint ``q_w`` and its inputs ``(v_w, w_w)`` (eqs. 21-23),
        measured wheel speeds and yaw rate -> wheel torques ``tau`` (2,) N m."""
        dt = _check_dt(dt)
        self.E_q = kinematic_error(q, q_w)
        v_c = self.kinematic.step(self.E_q, v_w, w_w, dt, v_max, w_max)
        self.dv_c = np.zeros(2) if self._v_c_prev is None else (v_c - self._v_c_prev) / dt
        self._v_c_prev = v_c
        self.v_c = v_c
        return self.torque.step(wheel_vel, v_c, self.dv_c, theta_dot, dt, tau_max)


def max_stable_control_period(params: RobotParams, gains: TorqueGains | None = None,
                              wheel_speed_norm_max: float = 20.0) -> float:
    """Largest control period (s) for which the sampled torque loop is stable (linear bound).

    With ``tau`` held over ``dt`` the velocity error of the ``-K E_c`` loop obeys
    ``E[k+1] = (Id - dt Mbar^-1 K) E[k]`` with the effective gain ``K = max(K_d) + A_max / phi``
    (the boundary-layer slope of the robust term; ``A_max = c0_max + c1_max |v|_max``). ``Mbar``
    has two modes, translation ``(1, 1)`` with ``M_t = Mbar_11 + Mbar_12`` and rotation
    ``(1, -1)`` with ``M_r = Mbar_11 - Mbar_12``; each is stable while ``dt < 2 M / K``, so the
    binding one is the smallest eigenvalue ``lambda_min(Mbar) = min(M_t, M_r)``:
    ``dt < 2 lambda_min / K`` (also sufficient for unequal ``K_d`` entries, since the largest
    eigenvalue of ``Mbar^-1 K_d`` is at most ``max(K_d) / lambda_min``). For the paper's
    robot ``M_t = 0.0242 < M_r`` (translation binds); a light body (``d = 0``,
    ``I_c = 0.01``) has ``M_r = 0.0145 < M_t`` and the rotation mode binds.
    For the paper's ``sgn`` law (``phi = 0``) or unbounded ``c_hat`` only the ``K_d`` part is
    returned, a necessary condition (the ``sgn`` term then chatters with amplitude
    ``A dt / lambda_min`` and ``c_hat`` grows, see docs/controllers.md).
    """
    g = gains if gains is not None else TorqueGains()
    lam_min = float(np.linalg.eigvalsh(mass_matrix(params)).min())
    k = max(g.K_d)
    if g.boundary_layer > 0.0 and g.c0_max is not None and g.c1_max is not None:
        k += (g.c0_max + g.c1_max * wheel_speed_norm_max) / g.boundary_layer
    return 2.0 * lam_min / k


def lyapunov_v1(E_q, a_tilde, params: RobotParams, gains: KinematicGains) -> float:
    """Eq. (30): ``V1 = (x_E^2 + y_E^2)/2 + (1 - cos theta_E)/K2
    + a1t^2 / (2 gamma1 a1) + a2t^2 / (2 gamma2 a2)``, ``a_tilde = a_hat - a``.

    Requires ``gamma1, gamma2 > 0``.
    """
    if gains.gamma1 <= 0.0 or gains.gamma2 <= 0.0:
        raise ValueError("lyapunov_v1: gamma1 and gamma2 must be > 0 for eq. (30)")
    x_e, y_e, th_e = float(E_q[0]), float(E_q[1]), float(E_q[2])
    a1t, a2t = float(a_tilde[0]), float(a_tilde[1])
    return (0.5 * (x_e ** 2 + y_e ** 2) + (1.0 - math.cos(th_e)) / gains.K2
            + a1t ** 2 / (2.0 * gains.gamma1 * params.a1)
            + a2t ** 2 / (2.0 * gains.gamma2 * params.a2))


def lyapunov_v2(E_q, a_tilde, E_c, P_tilde, c0_tilde: float, c1_tilde: float,
                params: RobotParams, kinematic_gains: KinematicGains,
                torque_gains: TorqueGains) -> float:
    """Eq. (38): ``V2 = V1 + E_c^T Mbar E_c / 2 + P_tilde^T Gamma^-1 P_tilde / 2
    + c0t^2 / (2 gamma3) + c1t^2 / (2 gamma4)``; tildes are estimate minus true value.

    Requires all of ``Gamma``, ``gamma3``, ``gamma4`` > 0.
    """
    g = torque_gains
    if min(g.Gamma) <= 0.0 or g.gamma3 <= 0.0 or g.gamma4 <= 0.0:
        raise ValueError("lyapunov_v2: Gamma, gamma3 and gamma4 must be > 0 for eq. (38)")
    E_c = np.asarray(E_c, dtype=float)
    P_t = np.asarray(P_tilde, dtype=float)
    return (lyapunov_v1(E_q, a_tilde, params, kinematic_gains)
            + 0.5 * float(E_c @ mass_matrix(params) @ E_c)
            + 0.5 * float(np.sum(P_t ** 2 / np.asarray(g.Gamma)))
            + c0_tilde ** 2 / (2.0 * g.gamma3) + c1_tilde ** 2 / (2.0 * g.gamma4))


__all__ = [
    "ADAPTIVE_KINEMATIC_GAINS", "DEFAULT_CONTROL_DT", "KinematicGains", "TorqueGains",
    "AdaptiveKinematicController", "AdaptiveTorqueController", "AdaptiveTrackingController",
    "kinematic_adaptation", "kinematic_error", "kinematic_law", "lyapunov_v1", "lyapunov_v2",
    "max_stable_control_period", "robust_switch", "torque_adaptation", "torque_law",
    "wheel_command",
]
