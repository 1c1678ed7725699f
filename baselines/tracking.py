"""The shared waypoint-tracking stack of the classical policies (paper Section 4).

Every classical policy (``expert``, ``apfm``, ``formation_only``) ends in the same cascade, so
that their comparison (paper Section 5.1, Table 1) differs only in the WAYPOINT they track:

1. kinematic loop: the body-frame tracking error ``E_q`` (24) of the waypoint and its inputs
   ``(v_w, w_w)`` (21)-(23) -> ``(v_f, w_f)`` (26), clipped to the robot's velocity constraints
   ``v_max``, ``w_max`` -> wheel-speed command ``v_c`` (28) with the adaptive estimates (32);
2. dynamic loop: the measured wheel speeds -> ``E_c = v - v_c`` (34) -> wheel torques ``tau``
   (37) with the adaptation (40) and the robust fixes of ``docs/controllers.md``;
3. the torques are clipped to ``tau_max`` and normalised: ``action = tau / tau_max`` in
   ``[-1, 1]^2`` (right, left), the ``formation_v0`` action convention.

The stack also keeps a dead-reckoning ODOMETRY pose (:class:`Odometry`) integrated from the
measured wheel speeds with the known ``r``, ``b`` of the robot (eq. (6)); policies use it to
hold a waypoint (e.g. a GOACM waypoint (14)/(20)) fixed in space between scans and to
compensate their own motion when tracking obstacles across scans. Nothing here reads
simulator state: inputs are the observation's ``E_q``, waypoint velocity and wheel speeds.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from formation_marl.baselines.base import BasePolicy, register_policy
from formation_marl.configio import bounds, validate
from formation_marl.core.angles import wrap_angle
from formation_marl.core.controllers import (
    KinematicGains,
    TorqueGains,
    kinematic_adaptation,
    kinematic_law,
    torque_adaptation,
    torque_law,
    wheel_command,
)
from formation_marl.core.robot import PAPER_SIM_ROBOT, RobotParams, parameter_vector

__all__ = ["POLICY_KINEMATIC_GAINS", "BatchObservation", "BatchTrackingStack",
           "FormationOnlyPolicy", "ObservationLayout", "Odometry", "ParsedObservation",
           "TrackingConfig", "TrackingStack", "WaypointPredictor", "cruise_speed",
           "formation_reference", "odometry_step", "parse_observation", "pursuit_inputs",
           "scaled_torque_gains", "translational_inertia"]


#: Kinematic gains of (26), (32) used by the classical policies (K1 1/s, K2 1/m^2, K3 1/s). The
#: paper's section 5/6 values (``KinematicGains.paper()``: K1 = 0.1, K2 = 0.2, K3 = 0.28) leave
#: the followers 0.2-0.3 m off the eq. (8) waypoint for more than 30 s on the eq. (42) path;
#: these regain the formation (5% of l, 0.1 rad) in 3-6 s there (docs/expert.md, "Gains"). The
#: adaptation rates are the paper's 0.001: the AgentSpec gives the nominal robot, so the
#: estimates start right, and faster rates let them drift under the torque noise.
POLICY_KINEMATIC_GAINS = KinematicGains(K1=1.0, K2=6.0, K3=2.0, gamma1=0.001, gamma2=0.001)


def _policy_gains() -> KinematicGains:
    return POLICY_KINEMATIC_GAINS


@dataclass(frozen=True)
class TrackingConfig:
    """Parameters of :class:`TrackingStack`.

    Attributes:
        kinematic: gains of (26), (32); default :data:`POLICY_KINEMATIC_GAINS` (the paper's
            adaptation rates, larger K1, K2, K3). ``KinematicGains()`` = the paper's values.
        torque: gains of (37), (40) with the robust fixes (``TorqueGains()`` defaults).
        estimate_error: relative error of the controller's initial parameter estimates
            (``a_hat0 = a (1 + e)``, ``P_hat0 = P (1 + e)`` with alternating signs, see
            ``AdaptiveTrackingController.from_params``); 0 = the nominal robot.
        dv_c_max: clip (rad/s^2) of the finite-difference derivative of the wheel-speed command
            fed to the regressor ``Y_c`` of (36): a waypoint switch (formation <-> GOACM)
            makes ``v_c`` jump, and the unclipped ``dv_c = jump / dt`` would saturate the
            torques for one period with a pure feed-forward spike.
        formation_heading: heading given to the eq. (8) waypoint when it is tracked with (26).
            ``"leader"``: ``theta_w = theta_L`` exactly as (8), with the projected inputs
            ``(v_w, w_w)`` of the observation. ``"velocity"`` (default): the waypoint is tracked
            as the unicycle that moves with its TRUE velocity, see :func:`formation_reference`;
            this removes the steady lateral error that (8)'s heading leaves while the leader
            turns.
        accel_max: slew-rate limit (m/s^2) of the wheel-speed command ``v_c`` (28), applied per
            wheel as ``accel_max / r`` rad/s^2 (None = off). A switch of the tracked waypoint
            (formation <-> GOACM, a new GOACM waypoint from the next scan) makes ``v_c`` jump;
            without the limit the regressor feed-forward ``Y_c P_hat`` of (37) with
            ``dv_c = jump / dt`` saturates the torques in alternating directions.
        scale_torque_gains: the torque-side gains (``K_d``, ``Gamma``, ``gamma3``, ``gamma4``,
            ``c0_max``, ``c1_max``) are given for the Section 5 robot; True multiplies them by
            ``rho = m_t(robot) / m_t(paper robot)``, ``m_t = r^2 m / 2 + I_w`` the translational
            eigenvalue of ``Mbar`` (kg m^2), so every robot gets the same closed-loop wheel-speed
            bandwidth ``K_d / m_t`` (~21 1/s). Without it the Section 6 robot (``rho ~ 0.004``)
            has ``K_d dt / m_t ~ 100`` at ``dt = 0.02`` s: the discrete loop is unstable and
            the torques chatter at their limits. ``rho = 1`` for the Section 5 robot.
        regain_enter, regain_exit: formation REGAIN mode, as fractions of the link distance
            ``l``. (26) corrects a lateral offset only through ``K2 v_w y_E``, i.e. slowly when
            the waypoint is slow (the Section 6 leader drives at 0.02 m/s: a 0.1 m offset left
            by an avoidance manoeuvre stays for minutes). When the follower is farther than
            ``regain_enter * l`` from its formation waypoint it drives TO the waypoint position
            (pure pursuit, :func:`pursuit_inputs`, at ``|v_w| + K1 d``, ``d`` the distance,
            clipped to ``v_max``) until it is closer than ``regain_exit * l``; then (26) tracks
            it again. None disables the mode.
        lateral_omega_min: lower bound (rad/s) on the natural frequency ``sqrt(K2) |v_w|`` of
            the linearised lateral mode of (26) while the eq. (8) waypoint is tracked
            (``y_E, theta_E``: ``s^2 + K3 s + K2 v_w^2``). With a constant ``K2`` the lateral
            error decays at ``~K2 v_w^2 / K3``: 0.2-1 /s at the Section 5 speeds (0.25-0.6
            m/s) but ``0.0012 /s`` (an 800 s time constant) at the Section 6 leader's 0.02 m/s,
            so a 3-4 cm lateral offset left after an avoidance manoeuvre (below the regain
            pursuit's ``regain_enter``) stayed for the rest of the episode. The gain is
            scheduled on the waypoint speed: ``K2_eff = max(K2, omega^2 / max(|v_w|, v_floor)^2)``
            (1/m^2), ``v_floor = lateral_speed_floor * v_max`` (at a standing waypoint no
            lateral correction by (26) is possible and the term must stay bounded). With the
            default 0.7 rad/s the slow lateral pole is >= 0.29 /s at any speed above the floor
            and the Section 5 robots are unaffected while ``|v_w| >= 0.29`` m/s (``K2 = 6``).
            None = the constant ``K2`` of ``kinematic``.
        lateral_speed_floor: ``v_floor / v_max`` of ``lateral_omega_min`` (dimensionless).
    """

    kinematic: KinematicGains = field(default_factory=_policy_gains)
    torque: TorqueGains = field(default_factory=TorqueGains)
    estimate_error: float = field(default=0.0, metadata=bounds(-0.9, 0.9))
    dv_c_max: float = field(default=200.0, metadata=bounds(0.0, None, lo_open=True))
    formation_heading: Literal["velocity", "leader"] = "velocity"
    accel_max: float | None = field(default=3.0, metadata=bounds(0.0, None, lo_open=True))
    scale_torque_gains: bool = True
    regain_enter: float | None = field(default=0.4, metadata=bounds(0.0, None, lo_open=True))
    regain_exit: float = field(default=0.1, metadata=bounds(0.0, None, lo_open=True))
    lateral_omega_min: float | None = field(default=0.7,
                                            metadata=bounds(0.0, None, lo_open=True))
    lateral_speed_floor: float = field(default=0.1, metadata=bounds(0.0, 1.0, lo_open=True))

    def __post_init__(self) -> None:
        validate(self, "TrackingConfig")


def translational_inertia(params: RobotParams) -> float:
    """``m_t = r^2 m / 2 + I_w`` (kg m^2): eigenvalue of ``Mbar`` (7) for equal wheel speeds."""
    return params.r ** 2 * params.m / 2.0 + params.I_w


def scaled_torque_gains(gains: TorqueGains, params: RobotParams) -> TorqueGains:
    """``gains`` (given for the Section 5 robot) rescaled to ``params`` by
    ``rho = m_t(params) / m_t(PAPER_SIM_ROBOT)`` (see ``TrackingConfig.scale_torque_gains``)."""
    rho = translational_inertia(params) / translational_inertia(PAPER_SIM_ROBOT)
    return dataclasses.replace(
        gains, K_d=tuple(rho * k for k in gains.K_d), Gamma=tuple(rho * g for g in gains.Gamma),
        gamma3=rho * gains.gamma3, gamma4=rho * gains.gamma4,
        c0_max=None if gains.c0_max is None else rho * gains.c0_max,
        c1_max=None if gains.c1_max is None else rho * gains.c1_max)


def odometry_step(pose, wheel_vel, dt: float, params: RobotParams) -> np.ndarray:
    """Advance a dead-reckoning pose ``(x, y, theta)`` (m, m, rad) by ``dt`` s with constant
    wheel speeds ``(v_1, v_2)`` (rad/s), integrating eq. (6) exactly (circular arc).

    ``v = r (v_1 + v_2) / 2``, ``w = r (v_1 - v_2) / (2 b)`` (inverse of (2)); for ``w dt``
    below 1e-9 the straight-line limit is used. Broadcasts over robots: ``pose`` ``(..., 3)``,
    ``wheel_vel`` ``(..., 2)``.
    """
    q = np.asarray(pose, dtype=float)
    wv = np.asarray(wheel_vel, dtype=float)
    v = 0.5 * params.r * (wv[..., 0] + wv[..., 1])
    w = 0.5 * params.r * (wv[..., 0] - wv[..., 1]) / params.b
    th = q[..., 2]
    dth = w * dt
    arc = np.abs(dth) >= 1e-9
    rad = v / np.where(arc, w, 1.0)
    dx = np.where(arc, rad * (np.sin(th + dth) - np.sin(th)), v * dt * np.cos(th + 0.5 * dth))
    dy = np.where(arc, -rad * (np.cos(th + dth) - np.cos(th)), v * dt * np.sin(th + 0.5 * dth))
    return np.stack([q[..., 0] + dx, q[..., 1] + dy, wrap_angle(th + dth)], -1)


class Odometry:
    """Dead-reckoning poses in private frames (each robot's pose at :meth:`reset` is its origin).

    :meth:`update` is called once per control period with the wheel speeds just MEASURED; the
    motion since the previous call is integrated with the mean of the previous and current
    speeds (trapezoidal rule, exact arcs). The frame is local to the policy: it is only used to
    express body-frame quantities of different scans in one frame. ``n = None`` keeps one
    robot (``pose`` (3,)); an integer ``n`` keeps ``n`` robots (``pose`` (n, 3)).
    """

    def __init__(self, params: RobotParams, dt: float, n: int | None = None) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt: {dt!r} must be a finite number > 0 s")
        self.params = params
        self.dt = float(dt)
        self._shape = () if n is None else (int(n),)
        self.reset()

    def reset(self) -> None:
        self.pose = np.zeros(self._shape + (3,))
        self._last: np.ndarray | None = None

    def update(self, wheel_vel) -> np.ndarray:
        wv = np.array(wheel_vel, dtype=float)
        if self._last is not None:
            self.pose = odometry_step(self.pose, 0.5 * (wv + self._last), self.dt, self.params)
        self._last = wv
        return self.pose

    def to_frame(self, body_xy) -> np.ndarray:
        """Body-frame point(s) -> odometry frame: ``(..., 2)`` for one robot; ``(n, ..., 2)``
        (one leading entry per robot) for ``n`` robots."""
        p = np.asarray(body_xy, dtype=float)
        x0, y0, c, s = self._broadcast(p)
        return np.stack([c * p[..., 0] - s * p[..., 1] + x0,
                         s * p[..., 0] + c * p[..., 1] + y0], axis=-1)

    def to_body(self, frame_xy) -> np.ndarray:
        """Odometry-frame point(s) -> current body frame (shapes as :meth:`to_frame`)."""
        p = np.asarray(frame_xy, dtype=float)
        x0, y0, c, s = self._broadcast(p)
        dx, dy = p[..., 0] - x0, p[..., 1] - y0
        return np.stack([c * dx + s * dy, -s * dx + c * dy], axis=-1)

    def _broadcast(self, p: np.ndarray):
        q = self.pose
        extra = p.ndim - 1 - len(self._shape)  # point dimensions beyond the robot axis
        shape = q.shape[:-1] + (1,) * max(extra, 0)
        th = q[..., 2].reshape(shape)
        return (q[..., 0].reshape(shape), q[..., 1].reshape(shape), np.cos(th), np.sin(th))


def _finite(x) -> np.ndarray:
    """``x`` as a float array with non-finite entries replaced by 0 (a defensive guard: NaN
    never reaches the adaptive estimates or the action; the check costs one reduction)."""
    a = np.asarray(x, dtype=float)
    if np.isfinite(a).all():
        return a
    return np.nan_to_num(a, nan=0.0, posinf=0.0, neginf=0.0)


class BatchTrackingStack:
    """Kinematic (26)/(28)/(32) + torque (37)/(40) loops of ``n`` robots at once -> actions.

    All robots share ``params``, ``dt``, ``tau_max`` and ``config``; ``v_max``, ``w_max`` are
    per robot (m/s, rad/s, arrays ``(n,)``). One control period is two calls, so that a
    policy can filter the kinematic command in between (the expert's safety layer):

    1. :meth:`kinematic`: (26) on the waypoint errors ``E_q`` ``(n, 3)`` and inputs
       ``(v_w, w_w)`` -> ``(v_f, w_f)`` clipped to ``[-v_max, v_hi]``, ``[-w_max, w_max]``;
    2. :meth:`finish`: the commanded ``(v_f, w_f)`` -> (32) (where ``adapt``), (28), the slew
       limit ``accel_max``, the ``dv_c`` clip, (34)-(37) and (40) -> ``tau / tau_max`` ``(n, 2)``.

    :meth:`formation_inputs` gives the eq. (8) waypoint's ``E_q``, inputs and limits (velocity
    heading, regain pursuit, lateral gain schedule; see :class:`TrackingConfig`). Memory:
    adaptive estimates, the previous command, the regain flags and the odometry
    (:attr:`odometry`, ``n`` robots).
    """

    def __init__(self, params: RobotParams, dt: float, tau_max: float, v_max, w_max,
                 config: TrackingConfig | None = None) -> None:
        for name, value in (("dt", dt), ("tau_max", tau_max)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name}: {value!r} must be a finite number > 0")
        v_max = np.atleast_1d(np.asarray(v_max, dtype=float))
        w_max = np.atleast_1d(np.asarray(w_max, dtype=float))
        for name, value in (("v_max", v_max), ("w_max", w_max)):
            if not np.all(np.isfinite(value) & (value > 0.0)):
                raise ValueError(f"{name}: {value.tolist()!r} must be finite numbers > 0")
        if v_max.shape != w_max.shape or v_max.ndim != 1:
            raise ValueError(f"v_max {v_max.shape} and w_max {w_max.shape} must be (n,) arrays")
        self.n = v_max.size
        self.params = params
        self.dt = float(dt)
        self.tau_max = float(tau_max)
        self.v_max, self.w_max = v_max, w_max
        self.config = config if config is not None else TrackingConfig()
        e = self.config.estimate_error
        self.a0 = np.tile(np.array([params.a1, params.a2]) * (1.0 + e * np.array([1.0, -1.0])),
                          (self.n, 1))
        self.P0 = np.tile(parameter_vector(params) * (1.0 + e * np.array([1.0, -1.0, 1.0])),
                          (self.n, 1))
        self.kinematic_gains = self.config.kinematic
        self._frozen = dataclasses.replace(self.kinematic_gains, gamma1=0.0, gamma2=0.0)
        self.torque_gains = (scaled_torque_gains(self.config.torque, params)
                             if self.config.scale_torque_gains else self.config.torque)
        self._slew = (None if self.config.accel_max is None
                      else self.config.accel_max / params.r * self.dt)
        self.odometry = Odometry(params, dt, self.n)
        self.reset()

    @classmethod
    def from_specs(cls, specs, config: TrackingConfig | None = None) -> BatchTrackingStack:
        """One stack for the followers of ``specs`` (``AgentSpec`` s with the same robot,
        ``dt`` and ``tau_max``; ValueError naming the agent otherwise)."""
        specs = list(specs)
        ref = specs[0]
        for s in specs[1:]:
            if (s.robot, s.dt, s.tau_max) != (ref.robot, ref.dt, ref.tau_max):
                raise ValueError(f"{s.agent}: robot, dt or tau_max differ from {ref.agent}'s; "
                                 f"one batched stack drives robots of one kind")
        return cls(ref.robot, ref.dt, ref.tau_max, [s.v_max for s in specs],
                   [s.w_max for s in specs], config)

    def reset(self) -> None:
        """Restore the initial estimates and clear all memory (new episode)."""
        n = self.n
        self.a_hat = self.a0.copy()
        self.P_hat = self.P0.copy()
        self.c0_hat = np.zeros(n)
        self.c1_hat = np.zeros(n)
        self.odometry.reset()
        self._v_c_prev: np.ndarray | None = None
        self.E_q = np.zeros((n, 3))
        self.E_c = np.zeros((n, 2))
        self.v_c = np.zeros((n, 2))
        self.tau = np.zeros((n, 2))
        self.v_f = np.zeros(n)
        self.w_f = np.zeros(n)
        self.regaining = np.zeros(n, dtype=bool)

    def observe(self, wheel_vel) -> np.ndarray:
        """Update the odometry with this period's measured wheel speeds ``(n, 2)``; returns the
        poses ``(n, 3)``."""
        return self.odometry.update(wheel_vel)

    def lateral_gain(self, v_w) -> np.ndarray:
        """``K2`` (1/m^2) of (26) for references moving at ``v_w`` (m/s, ``(n,)``): the
        configured ``K2``, raised so that the lateral mode's natural frequency
        ``sqrt(K2) |v_w|`` is at least ``TrackingConfig.lateral_omega_min`` (floor speed
        ``lateral_speed_floor v_max``)."""
        c = self.config
        K2 = c.kinematic.K2
        v_w = np.asarray(v_w, dtype=float)
        if c.lateral_omega_min is None:
            return np.full(v_w.shape, K2)
        v = np.maximum(np.abs(v_w), c.lateral_speed_floor * self.v_max)
        return np.where(np.isfinite(v_w), np.maximum(K2, (c.lateral_omega_min / v) ** 2), K2)

    def formation_inputs(self, E_form, v_w, w_w, l, beta, regain_allowed=True):
        """Track the eq. (8) formation waypoints ``E_form`` ``(n, 3)``: returns ``(E_q, v_ref,
        w_ref, v_hi, K2, adapt)`` for :meth:`kinematic` / :meth:`finish`. Far from the waypoint
        (``TrackingConfig.regain_enter``, where ``regain_allowed``) the regain pursuit drives to
        its position (pursuit inputs at ``|v_w| + K1 d``, adaptation frozen); otherwise (26)
        tracks :func:`formation_reference` with the scheduled lateral gain."""
        c = self.config
        E_form = np.asarray(E_form, dtype=float)
        v_w = np.asarray(v_w, dtype=float)
        w_w = np.asarray(w_w, dtype=float)
        d = np.hypot(E_form[:, 0], E_form[:, 1])
        if c.regain_enter is None:
            self.regaining[:] = False
        else:
            allowed = np.broadcast_to(np.asarray(regain_allowed, dtype=bool), (self.n,))
            enter = d > c.regain_enter * np.asarray(l)
            leave = d < c.regain_exit * np.asarray(l)
            self.regaining = allowed & (enter | (self.regaining & ~leave))
        E_ref, v_ref, w_ref = formation_reference(E_form, v_w, w_w, l, beta,
                                                  c.formation_heading)
        K2 = self.lateral_gain(v_ref)
        v_hi = self.v_max.copy()
        adapt = ~self.regaining
        if np.any(self.regaining):
            g = self.regaining
            v = np.minimum(self.v_max, np.abs(v_w) + c.kinematic.K1 * d)
            E_p = np.stack([E_form[:, 0], E_form[:, 1], np.arctan2(E_form[:, 1], E_form[:, 0])],
                           -1)
            vp, wp = pursuit_inputs(E_p, v, self.w_max)
            E_ref = np.where(g[:, None], E_p, E_ref)
            v_ref = np.where(g, vp, v_ref)
            w_ref = np.where(g, wp, w_ref)
            v_hi = np.where(g, v, v_hi)
            K2 = np.where(g, c.kinematic.K2, K2)
        return E_ref, v_ref, w_ref, v_hi, K2, adapt

    def kinematic(self, E_q, v_w, w_w, v_hi=None, K2=None) -> tuple[np.ndarray, np.ndarray]:
        """(26) -> ``(v_f, w_f)`` (m/s, rad/s, ``(n,)``), clipped to ``[-v_max, min(v_max,
        v_hi)]`` and ``[-w_max, w_max]``. ``v_hi`` (m/s, per robot) keeps the robot below the
        intended cruise speed of a local waypoint (the ``K1 x_E`` term must not accelerate it
        toward a carrot kept ahead); ``K2`` (1/m^2, per robot) replaces the lateral gain.
        Non-finite inputs are replaced by zeros (NaN never reaches the estimates)."""
        E_q, v_w, w_w = _finite(E_q), _finite(v_w), _finite(w_w)
        v_f, w_f = kinematic_law(E_q, v_w, w_w, self.kinematic_gains, K2)
        hi = self.v_max if v_hi is None else np.minimum(self.v_max, np.maximum(
            _finite(v_hi), 0.0))
        v_f = np.minimum(np.maximum(v_f, -self.v_max), hi)
        w_f = np.minimum(np.maximum(w_f, -self.w_max), self.w_max)
        return v_f, w_f

    def finish(self, v_f, w_f, E_q, wheel_vel, K2=None, adapt=True) -> np.ndarray:
        """The commanded ``(v_f, w_f)`` ``(n,)`` -> actions ``(n, 2)`` float32 in ``[-1, 1]``
        (normalised torques, right then left): (32) where ``adapt`` (per robot), (28), slew
        limit, ``dv_c`` clip, (34)-(37), (40)."""
        E_q, wv, v_f, w_f = _finite(E_q), _finite(wheel_vel), _finite(v_f), _finite(w_f)
        self.E_q = E_q
        v_c = wheel_command(self.a_hat, v_f, w_f)
        a_new = kinematic_adaptation(self.a_hat, self.a0, E_q, v_f, w_f, self.dt,
                                     self.kinematic_gains, K2)
        adapt = np.broadcast_to(np.asarray(adapt, dtype=bool), (self.n,))
        self.a_hat = np.where(adapt[:, None], a_new, self.a_hat)
        if self._v_c_prev is None:
            dv_c = np.zeros_like(v_c)
        else:
            if self._slew is not None:
                v_c = self._v_c_prev + np.minimum(np.maximum(v_c - self._v_c_prev, -self._slew),
                                                  self._slew)
            lim = self.config.dv_c_max
            dv_c = np.minimum(np.maximum((v_c - self._v_c_prev) / self.dt, -lim), lim)
        self._v_c_prev = v_c
        theta_dot = 0.5 * self.params.r * (wv[:, 0] - wv[:, 1]) / self.params.b
        tau, E_c, Y = torque_law(self.P_hat, self.c0_hat, self.c1_hat, wv, v_c, dv_c,
                                 theta_dot, self.torque_gains, self.tau_max)
        self.P_hat, self.c0_hat, self.c1_hat = torque_adaptation(
            self.P_hat, self.P0, self.c0_hat, self.c1_hat, E_c, Y, wv, self.dt,
            self.torque_gains)
        self.v_c, self.E_c, self.tau = v_c, E_c, tau
        self.v_f, self.w_f = v_f, w_f
        action = np.minimum(np.maximum(tau / self.tau_max, -1.0), 1.0)
        return _finite(action).astype(np.float32)

    def step(self, E_q, v_w, w_w, wheel_vel, v_hi=None, K2=None, adapt=True) -> np.ndarray:
        """:meth:`kinematic` then :meth:`finish` (no filtering in between)."""
        v_f, w_f = self.kinematic(E_q, v_w, w_w, v_hi, K2)
        return self.finish(v_f, w_f, E_q, wheel_vel, K2, adapt)


class TrackingStack:
    """The cascade of :class:`BatchTrackingStack` for ONE robot (scalar inputs, (2,) action).

    Args:
        params: the robot's (nominal) parameters from its ``AgentSpec``.
        dt: control period (s).
        tau_max: wheel-torque limit (N m); actions are ``tau / tau_max``.
        v_max, w_max: velocity constraints (m/s, rad/s) applied to ``(v_f, w_f)`` of (26).
        config: :class:`TrackingConfig`.
    """

    def __init__(self, params: RobotParams, dt: float, tau_max: float, v_max: float,
                 w_max: float, config: TrackingConfig | None = None) -> None:
        for name, value in (("v_max", v_max), ("w_max", w_max)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name}: {value!r} must be a finite number > 0")
        self.batch = BatchTrackingStack(params, dt, tau_max, [v_max], [w_max], config)
        self.config = self.batch.config
        self.params, self.dt, self.tau_max = params, self.batch.dt, self.batch.tau_max
        self.v_max, self.w_max = float(v_max), float(w_max)

    @classmethod
    def from_spec(cls, spec, config: TrackingConfig | None = None) -> TrackingStack:
        """Build from an ``AgentSpec`` (robot, dt, tau_max, v_max, w_max)."""
        return cls(spec.robot, spec.dt, spec.tau_max, spec.v_max, spec.w_max, config)

    def reset(self) -> None:
        self.batch.reset()

    def __getattr__(self, name):
        # E_q, E_c, v_c, tau (first row) and v_f, w_f, regaining (scalars) of the batch
        if name in ("E_q", "E_c", "v_c", "tau"):
            return getattr(self.batch, name)[0]
        if name in ("v_f", "w_f"):
            return float(getattr(self.batch, name)[0])
        if name == "regaining":
            return bool(self.batch.regaining[0])
        raise AttributeError(name)

    @property
    def odometry(self) -> _OneOdometry:
        return _OneOdometry(self.batch.odometry)

    def observe(self, wheel_vel) -> np.ndarray:
        return self.batch.observe(np.asarray(wheel_vel, dtype=float)[None])[0]

    def lateral_gain(self, v_w: float) -> float:
        return float(self.batch.lateral_gain(np.array([float(v_w)]))[0])

    def track_formation(self, E_form, v_w: float, w_w: float, l: float, beta: float,
                        wheel_vel, regain_allowed: bool = True) -> np.ndarray:
        """Track the eq. (8) formation waypoint (:meth:`BatchTrackingStack.formation_inputs`)."""
        b = self.batch
        E_q, v, w, v_hi, K2, adapt = b.formation_inputs(
            np.asarray(E_form, dtype=float)[None], np.array([v_w]), np.array([w_w]),
            np.array([l]), np.array([beta]), regain_allowed)
        return b.step(E_q, v, w, np.asarray(wheel_vel, dtype=float)[None], v_hi, K2, adapt)[0]

    def step(self, E_q, v_w: float, w_w: float, wheel_vel, v_limit: float | None = None,
             adapt: bool = True, K2: float | None = None) -> np.ndarray:
        """One control period: waypoint error ``E_q`` (24) (m, m, rad), waypoint inputs
        ``(v_w, w_w)`` (m/s, rad/s), measured wheel speeds (rad/s) -> action (2,) float32 in
        ``[-1, 1]``. ``v_limit`` (m/s) tightens the linear-velocity constraint of this period,
        ``adapt=False`` freezes (32), ``K2`` replaces the lateral gain (see
        :class:`BatchTrackingStack`)."""
        v_w = float(v_w) if math.isfinite(v_w) else 0.0
        w_w = float(w_w) if math.isfinite(w_w) else 0.0
        v_hi = None if v_limit is None or not math.isfinite(v_limit) else np.array([v_limit])
        K2a = None if K2 is None or not (math.isfinite(K2) and K2 > 0) else np.array([K2])
        return self.batch.step(np.asarray(E_q, dtype=float)[None], np.array([v_w]),
                               np.array([w_w]), np.asarray(wheel_vel, dtype=float)[None],
                               v_hi, K2a, adapt)[0]


class _OneOdometry:
    """Row 0 of a batched :class:`Odometry` seen as a single robot's."""

    def __init__(self, odo: Odometry) -> None:
        self._odo = odo

    @property
    def pose(self) -> np.ndarray:
        return self._odo.pose[0]

    def to_frame(self, body_xy) -> np.ndarray:
        return self._odo.to_frame(np.asarray(body_xy, dtype=float)[None])[0]

    def to_body(self, frame_xy) -> np.ndarray:
        return self._odo.to_body(np.asarray(frame_xy, dtype=float)[None])[0]


# ---------------------------------------------------------------------------------------------
# observation access shared by the classical policies


@dataclass(frozen=True, eq=False)
class ParsedObservation:
    """One agent's ``formation_v0`` observation, decoded through ``AgentSpec.obs_slices``.

    Attributes:
        ranges: (N,) measured ranges (m) = normalised ranges * ``r_d`` (``r_d`` = no hit).
        E_q: (3,) eq. (24) error of the eq. (8) formation waypoint, body frame (m, m, rad).
        v_w, w_w: waypoint inputs (21)-(23) (m/s, rad/s).
        wheel_vel: (2,) own wheel speeds (right, left) (rad/s).
        comms: True while the link to the formation leader is up.
        neighbours: (K, 4) rows ``(dx, dy, dtheta, present)`` of the other followers (body
            frame of this agent), in ``AgentSpec.neighbours`` order.
    """

    ranges: np.ndarray
    E_q: np.ndarray
    v_w: float
    w_w: float
    wheel_vel: np.ndarray
    comms: bool
    neighbours: np.ndarray


def parse_observation(obs, spec) -> ParsedObservation:
    """Decode a flat observation with ``spec.obs_slices`` (names ``ranges``, ``error``,
    ``waypoint_velocity``, ``wheel_velocity``, ``comms``, ``neighbours``).

    Raises ``ValueError`` naming the agent if the vector has the wrong length. Non-finite
    entries (never produced by the env) are replaced by safe values: ranges by ``r_d``
    (no hit), everything else by 0.
    """
    o = np.asarray(obs, dtype=float).reshape(-1)
    if o.shape[0] != spec.obs_size:
        raise ValueError(f"observation of {spec.agent!r}: length {o.shape[0]}, expected "
                         f"{spec.obs_size} (AgentSpec.obs_size)")
    sl = spec.obs_slices
    ranges = np.nan_to_num(o[sl["ranges"]], nan=1.0, posinf=1.0, neginf=0.0)
    ranges = np.clip(ranges, 0.0, 1.0) * spec.r_d
    o = np.nan_to_num(o, nan=0.0, posinf=0.0, neginf=0.0)
    wv = o[sl["waypoint_velocity"]]
    nb = o[sl["neighbours"]].reshape(-1, 4) if "neighbours" in sl else np.zeros((0, 4))
    return ParsedObservation(
        ranges=ranges, E_q=o[sl["error"]].copy(), v_w=float(wv[0]), w_w=float(wv[1]),
        wheel_vel=o[sl["wheel_velocity"]].copy(), comms=bool(o[sl["comms"]][0] > 0.5),
        neighbours=nb.copy())


@dataclass(frozen=True, eq=False)
class BatchObservation:
    """The observations of a policy's agents decoded at once (rows in the policy's agent order).

    Attributes: ``ranges`` (n, N) m; ``E_q`` (n, 3); ``v_w``, ``w_w`` (n,); ``wheel_vel``
    (n, 2); ``comms`` (n,) bool; ``neighbours`` (n, K, 4) (see :class:`ParsedObservation`).
    """

    ranges: np.ndarray
    E_q: np.ndarray
    v_w: np.ndarray
    w_w: np.ndarray
    wheel_vel: np.ndarray
    comms: np.ndarray
    neighbours: np.ndarray


class ObservationLayout:
    """Decodes the flat observations of several followers of ONE env at once (the same
    ``obs_slices`` and sensor); per-robot constants (``l``, ``beta``, ``r_d``, ...) as arrays.

    Raises ``ValueError`` naming the agent if the specs do not share the layout and sensor.
    """

    def __init__(self, specs) -> None:
        specs = list(specs)
        ref = specs[0]
        for s in specs[1:]:
            if (dict(s.obs_slices) != dict(ref.obs_slices) or s.ray_angles != ref.ray_angles
                    or s.r_d != ref.r_d or s.obs_size != ref.obs_size or s.dt != ref.dt):
                raise ValueError(f"{s.agent}: observation layout, sensor or dt differ from "
                                 f"{ref.agent}'s; one policy instance plans followers of one env")
        self.specs = specs
        self.agents = tuple(s.agent for s in specs)
        self.size = ref.obs_size
        self.r_d = float(ref.r_d)
        sl = ref.obs_slices
        self._ranges, self._error = sl["ranges"], sl["error"]
        self._wv, self._wheel, self._comms = sl["waypoint_velocity"], sl["wheel_velocity"], \
            sl["comms"]
        self._nb = sl["neighbours"] if "neighbours" in sl else slice(0, 0)
        self.l = np.array([s.l for s in specs])
        self.beta = np.array([s.beta for s in specs])
        self._last = np.zeros((len(specs), self.size))
        self._last[:, self._ranges] = 1.0

    def parse(self, observations) -> BatchObservation:
        """``observations`` (agent -> flat vector) -> :class:`BatchObservation`. An agent
        missing from ``observations`` keeps its last vector. Wrong lengths raise ``ValueError``
        naming the agent; non-finite entries are replaced as in :func:`parse_observation`."""
        o = self._last
        for k, a in enumerate(self.agents):
            if a in observations:
                v = np.asarray(observations[a], dtype=float).reshape(-1)
                if v.shape[0] != self.size:
                    raise ValueError(f"observation of {a!r}: length {v.shape[0]}, expected "
                                     f"{self.size} (AgentSpec.obs_size)")
                o[k] = v
        if not np.all(np.isfinite(o)):
            rs = self._ranges
            o[:, rs] = np.nan_to_num(o[:, rs], nan=1.0, posinf=1.0, neginf=0.0)
            o[:] = np.nan_to_num(o, nan=0.0, posinf=0.0, neginf=0.0)
        n = len(self.agents)
        return BatchObservation(
            ranges=np.clip(o[:, self._ranges], 0.0, 1.0) * self.r_d, E_q=o[:, self._error].copy(),
            v_w=o[:, self._wv.start].copy(), w_w=o[:, self._wv.start + 1].copy(),
            wheel_vel=o[:, self._wheel].copy(), comms=o[:, self._comms.start] > 0.5,
            neighbours=o[:, self._nb].reshape(n, -1, 4).copy())


class WaypointPredictor:
    """Formation waypoint during a leader-link loss (Case 2 of Section 3.2).

    While the link is down, ``formation_v0`` re-expresses the LAST RECEIVED waypoint in the
    current body frame and repeats the last ``(v_w, w_w)``. The predictor moves that held
    waypoint along the waypoint model (21)-(23) with the held inputs for the time elapsed since
    the loss, ``tau = k dt``: in the held waypoint's own frame the displacement is the unicycle
    arc ``(v/w sin(w tau), v/w (1 - cos(w tau)))`` and the heading grows by ``w tau``; this is
    rotated into the body frame with the held ``theta_E``. With the link up it returns the
    observed ``E_q`` unchanged.
    """

    def __init__(self, dt: float) -> None:
        self.dt = float(dt)
        self.reset()

    def reset(self) -> None:
        self.steps_lost = 0

    def predict(self, E_q, v_w, w_w, comms) -> np.ndarray:
        """The formation waypoint to track: ``E_q`` while the link is up, else the held one
        moved along (21)-(23). Broadcasts over robots (``E_q`` ``(n, 3)``, the others ``(n,)``;
        the predictor then keeps one loss counter per robot)."""
        E_q = np.asarray(E_q, dtype=float)
        comms = np.asarray(comms, dtype=bool)
        self.steps_lost = np.where(comms, 0, np.asarray(self.steps_lost) + 1)
        if np.all(comms):
            return E_q.copy()
        tau = self.steps_lost * self.dt
        v_w, w_w = np.asarray(v_w, dtype=float), np.asarray(w_w, dtype=float)
        dth = w_w * tau
        turn = np.abs(dth) >= 1e-9
        w_safe = np.where(turn, w_w, 1.0)
        dx = np.where(turn, v_w / w_safe * np.sin(dth), v_w * tau)
        dy = np.where(turn, v_w / w_safe * (1.0 - np.cos(dth)), 0.0)
        c, s = np.cos(E_q[..., 2]), np.sin(E_q[..., 2])
        moved = np.stack([E_q[..., 0] + c * dx - s * dy, E_q[..., 1] + s * dx + c * dy,
                          wrap_angle(E_q[..., 2] + dth)], -1)
        return np.where(comms[..., None], E_q, moved)


# ---------------------------------------------------------------------------------------------
# the floor: formation tracking without any avoidance


class TrackingPolicy(BasePolicy):
    """Base of the policies driven by the shared stack: built from ``AgentSpec`` s only, one
    :class:`BatchTrackingStack` and one :class:`WaypointPredictor` for all its agents (rows in
    ``self.agents`` order), per-step diagnostics.

    Subclasses pass the :class:`TrackingConfig` their stack uses (``tracking``)."""

    def __init__(self, specs, tracking: TrackingConfig) -> None:
        specs = dict(specs)
        super().__init__(list(specs))
        self.specs = specs
        spec_list = [specs[a] for a in self.agents]
        self.stack = BatchTrackingStack.from_specs(spec_list, tracking)
        self.predictor = WaypointPredictor(spec_list[0].dt)
        self.layout = ObservationLayout(spec_list)
        self._diag: dict[str, dict] = {}

    @classmethod
    def from_env(cls, env, agents, config=None):
        """Build for ``agents`` of a formation_v0 ``env`` from their public specs."""
        return cls({a: env.agent_spec(a) for a in agents}, config)

    def reset(self, seed: int | None = None) -> None:
        self.stack.reset()
        self.predictor.reset()
        self._diag = {}

    def diagnostics(self) -> dict[str, dict]:
        return {a: dict(d) for a, d in self._diag.items()}

    def _rows(self, observations) -> tuple[list[str], BatchObservation]:
        """The agents present in ``observations`` and their decoded observations. All agents
        of a formation_v0 episode are present together; a policy asked for a subset still
        advances every robot's memory with the last observation it had (none before the first
        call), so the batched state stays aligned."""
        present = [a for a in self.agents if a in observations]
        return present, self.layout.parse(observations)


class FormationOnlyPolicy(TrackingPolicy):
    """Track the eq. (8) formation waypoint with the Section 4 cascade; NO obstacle avoidance.

    A floor for the avoidance policies: same controllers as ``expert`` and ``apfm``, the
    waypoint is always the formation waypoint (predicted by :class:`WaypointPredictor` while the
    leader link is down).
    """

    name = "formation_only"

    def __init__(self, specs, config: TrackingConfig | None = None) -> None:
        self.config = config if config is not None else TrackingConfig()
        super().__init__(specs, self.config)

    def act(self, observations, infos=None) -> dict[str, np.ndarray]:
        present, ob = self._rows(observations)
        if not present:
            return {}
        st = self.stack
        st.observe(ob.wheel_vel)
        E_form = self.predictor.predict(ob.E_q, ob.v_w, ob.w_w, ob.comms)
        L = self.layout
        E_q, v, w, v_hi, K2, adapt = st.formation_inputs(E_form, ob.v_w, ob.w_w, L.l, L.beta)
        actions = st.step(E_q, v, w, ob.wheel_vel, v_hi, K2, adapt)
        out = {}
        for k, a in enumerate(self.agents):
            if a not in observations:
                continue
            out[a] = actions[k]
            self._diag[a] = {"avoiding": False, "mode": "formation", "goacm_waypoint": None,
                             "tracking_error": st.E_q[k].copy(),
                             "velocity_error": st.E_c[k].copy(), "intersection": None,
                             "comms": bool(ob.comms[k])}
        return out


register_policy("formation_only", FormationOnlyPolicy.from_env)


def pursuit_inputs(waypoint_body, v_cruise, w_max):
    """Waypoint inputs ``(v_w, w_w)`` (m/s, rad/s) for reaching a LOCAL waypoint (GOACM (14)/(20)
    or an APFM step) with (26): ``v_w = v_cruise`` and ``w_w`` = the turn rate of the circular
    arc that is tangent to the robot's heading and passes through the waypoint (pure pursuit,
    curvature ``2 y / (x^2 + y^2)``), clipped to ``[-w_max, w_max]``. Broadcasts over robots
    (``waypoint_body`` ``(..., >=2)``); floats for one robot."""
    wp = np.asarray(waypoint_body, dtype=float)
    x, y = wp[..., 0], wp[..., 1]
    d2 = np.maximum(x * x + y * y, 1e-6)
    v = np.asarray(v_cruise, dtype=float)
    w = np.clip(2.0 * v * y / d2, -np.asarray(w_max), np.asarray(w_max))
    if np.ndim(w) == 0:
        return float(v), float(w)
    return np.broadcast_to(v, w.shape).astype(float), w


def cruise_speed(E_form, v_w, w_w, gains: KinematicGains, v_min, v_max):
    """Speed (m/s) for tracking a local avoidance waypoint (GOACM (14)/(20) or an APFM step).

    The pace the FORMATION asks for, whatever the robot's heading: ``|v_w| + K1 d`` with ``d``
    the distance (m) to the eq. (8) formation waypoint ``E_form`` when that waypoint is ahead of
    the robot along its own direction of travel (the robot lags behind: it must catch up, as
    in the regain pursuit of :meth:`BatchTrackingStack.formation_inputs`), else ``|v_w|``;
    clipped to ``[min(v_min, v_max), v_max]``. (The speed demand ``v_w cos theta_E + K1 x_E`` of
    (26) for the formation waypoint is not used: while the robot heads around an obstacle,
    across the formation's direction, ``cos theta_E ~ 0`` and ``x_E < 0`` make it crawl at
    ``v_min`` while the leader moves on.) ``w_w`` is unused (kept for the signature).
    Broadcasts over robots; a float for one robot."""
    E = np.asarray(E_form, dtype=float)
    d = np.hypot(E[..., 0], E[..., 1])
    along = E[..., 0] * np.cos(E[..., 2]) + E[..., 1] * np.sin(E[..., 2])
    v = np.abs(v_w) + np.where(along > 0.0, gains.K1 * d, 0.0)
    out = np.clip(v, np.minimum(v_min, v_max), v_max)
    return float(out) if np.ndim(out) == 0 else out


def formation_reference(E_q, v_w, w_w, l, beta, heading: str = "velocity"):
    """The eq. (8) formation waypoint as a reference unicycle for (26): ``(E_q, v_w, w_w)``.

    The waypoint of (8) is a point rigidly attached to the leader, so its velocity is
    ``v_L + l w_L sin(beta)`` ALONG the leader heading plus ``-l w_L cos(beta)`` ACROSS it
    (``formation.waypoint_velocity`` documents the projection the env reports as ``v_w``;
    ``w_w = w_L``). With ``heading="velocity"`` the reference unicycle is oriented along that
    true velocity: ``theta_w = theta_L + delta``, ``delta = atan2(-l w_w cos(beta), v_w)``,
    speed ``hypot(v_w, l w_w cos(beta))``, turn rate ``w_w`` (a point on a rigid body turning
    at ``w_L`` has a velocity direction that turns at ``w_L`` when ``v_L``, ``w_L`` are
    constant). (26) then tracks the point without the steady lateral offset of (8)'s heading;
    a reversing reference (``v_w < 0``) keeps its heading and only the speed changes sign.
    With ``heading="leader"`` the inputs are returned unchanged. ``E_q`` is (24), body frame.
    Broadcasts over robots (``E_q`` ``(..., 3)``, the others ``(...)``).
    """
    E_q = np.asarray(E_q, dtype=float)
    if heading == "leader":
        return E_q.copy(), v_w if np.ndim(v_w) else float(v_w), \
            w_w if np.ndim(w_w) else float(w_w)
    if heading != "velocity":
        raise ValueError(f"heading: {heading!r} is not one of ['velocity', 'leader']")
    v_w = np.asarray(v_w, dtype=float)
    w_w = np.asarray(w_w, dtype=float)
    lat = -np.asarray(l) * w_w * np.cos(beta)
    still = (np.abs(v_w) < 1e-6) & (np.abs(lat) < 1e-6)
    back = v_w < 0.0
    delta = np.where(still, 0.0, np.where(back, np.arctan2(-lat, -v_w), np.arctan2(lat, v_w)))
    speed = np.where(still, v_w, np.where(back, -1.0, 1.0) * np.hypot(v_w, lat))
    E = np.stack([E_q[..., 0], E_q[..., 1], wrap_angle(E_q[..., 2] + delta)], -1)
    if np.ndim(speed) == 0:
        return E, float(speed), float(w_w)
    return E, speed, w_w
