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
    AdaptiveKinematicController,
    AdaptiveTorqueController,
    KinematicGains,
    TorqueGains,
)
from formation_marl.core.robot import (
    PAPER_SIM_ROBOT,
    RobotParams,
    body_velocity,
    parameter_vector,
)

__all__ = ["POLICY_KINEMATIC_GAINS", "FormationOnlyPolicy", "Odometry", "ParsedObservation",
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
    below 1e-9 the straight-line limit is used.
    """
    x, y, th = (float(c) for c in pose)
    v, w = body_velocity(wheel_vel, params)
    dth = w * dt
    if abs(dth) < 1e-9:
        dx, dy = v * dt * math.cos(th + 0.5 * dth), v * dt * math.sin(th + 0.5 * dth)
    else:
        rad = v / w
        dx = rad * (math.sin(th + dth) - math.sin(th))
        dy = -rad * (math.cos(th + dth) - math.cos(th))
    return np.array([x + dx, y + dy, wrap_angle(th + dth)])


class Odometry:
    """Dead-reckoning pose in a private frame (the robot's pose at :meth:`reset` is the origin).

    :meth:`update` is called once per control period with the wheel speeds just MEASURED; the
    motion since the previous call is integrated with the mean of the previous and current
    speeds (trapezoidal rule, exact arcs). The frame is local to the policy: it is only used to
    express body-frame quantities of different scans in one frame.
    """

    def __init__(self, params: RobotParams, dt: float) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt: {dt!r} must be a finite number > 0 s")
        self.params = params
        self.dt = float(dt)
        self.reset()

    def reset(self) -> None:
        self.pose = np.zeros(3)
        self._last: np.ndarray | None = None

    def update(self, wheel_vel) -> np.ndarray:
        wv = np.asarray(wheel_vel, dtype=float)
        if self._last is not None:
            self.pose = odometry_step(self.pose, 0.5 * (wv + self._last), self.dt, self.params)
        self._last = wv.copy()
        return self.pose

    def to_frame(self, body_xy) -> np.ndarray:
        """Body-frame point(s) ``(..., 2)`` -> odometry frame."""
        p = np.asarray(body_xy, dtype=float)
        c, s = math.cos(self.pose[2]), math.sin(self.pose[2])
        return np.stack([c * p[..., 0] - s * p[..., 1] + self.pose[0],
                         s * p[..., 0] + c * p[..., 1] + self.pose[1]], axis=-1)

    def to_body(self, frame_xy) -> np.ndarray:
        """Odometry-frame point(s) ``(..., 2)`` -> current body frame."""
        p = np.asarray(frame_xy, dtype=float) - self.pose[:2]
        c, s = math.cos(self.pose[2]), math.sin(self.pose[2])
        return np.stack([c * p[..., 0] + s * p[..., 1], -s * p[..., 0] + c * p[..., 1]], axis=-1)


class TrackingStack:
    """Kinematic (26)/(28)/(32) + torque (37)/(40) loops of one robot -> normalised action.

    Args:
        params: the robot's (nominal) parameters from its ``AgentSpec``.
        dt: control period (s).
        tau_max: wheel-torque limit (N m); actions are ``tau / tau_max``.
        v_max, w_max: velocity constraints (m/s, rad/s) applied to ``(v_f, w_f)`` of (26).
        config: :class:`TrackingConfig`.
    """

    def __init__(self, params: RobotParams, dt: float, tau_max: float, v_max: float,
                 w_max: float, config: TrackingConfig | None = None) -> None:
        for name, value in (("dt", dt), ("tau_max", tau_max), ("v_max", v_max),
                            ("w_max", w_max)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name}: {value!r} must be a finite number > 0")
        self.params = params
        self.dt = float(dt)
        self.tau_max = float(tau_max)
        self.v_max = float(v_max)
        self.w_max = float(w_max)
        self.config = config if config is not None else TrackingConfig()
        e = self.config.estimate_error
        a0 = np.array([params.a1, params.a2]) * (1.0 + e * np.array([1.0, -1.0]))
        P0 = parameter_vector(params) * (1.0 + e * np.array([1.0, -1.0, 1.0]))
        self.kinematic = AdaptiveKinematicController(a0, self.config.kinematic)
        self._frozen = dataclasses.replace(self.config.kinematic, gamma1=0.0, gamma2=0.0)
        self.torque = AdaptiveTorqueController(P0, scaled_torque_gains(
            self.config.torque, params) if self.config.scale_torque_gains else self.config.torque)
        self.odometry = Odometry(params, dt)
        self.reset()

    @classmethod
    def from_spec(cls, spec, config: TrackingConfig | None = None) -> TrackingStack:
        """Build from an ``AgentSpec`` (robot, dt, tau_max, v_max, w_max)."""
        return cls(spec.robot, spec.dt, spec.tau_max, spec.v_max, spec.w_max, config)

    def reset(self) -> None:
        """Restore the initial estimates and clear all memory (new episode)."""
        self.kinematic.reset()
        self.torque.reset()
        self.odometry.reset()
        self._v_c_prev: np.ndarray | None = None
        self.E_q = np.zeros(3)
        self.E_c = np.zeros(2)
        self.v_c = np.zeros(2)
        self.tau = np.zeros(2)
        self.v_f = 0.0
        self.w_f = 0.0
        self.regaining = False

    def track_formation(self, E_form, v_w: float, w_w: float, l: float, beta: float,
                        wheel_vel, regain_allowed: bool = True) -> np.ndarray:
        """Track the eq. (8) formation waypoint: (26) on :func:`formation_reference`, or the
        regain pursuit of ``TrackingConfig.regain_enter`` when the follower is far from it
        (and ``regain_allowed``: the straight pursuit line is only used in free space)."""
        c = self.config
        E_form = np.asarray(E_form, dtype=float)
        d = float(np.hypot(E_form[0], E_form[1]))
        if c.regain_enter is None or not regain_allowed:
            self.regaining = False
        elif d > c.regain_enter * l:
            self.regaining = True
        elif d < c.regain_exit * l:
            self.regaining = False
        if self.regaining:
            v = min(self.v_max, abs(v_w) + c.kinematic.K1 * d)
            E_q = np.array([E_form[0], E_form[1], math.atan2(E_form[1], E_form[0])])
            vp, wp = pursuit_inputs(E_q, v, self.w_max)
            return self.step(E_q, vp, wp, wheel_vel, v_limit=v, adapt=False)
        E_q, vr, wr = formation_reference(E_form, v_w, w_w, l, beta, c.formation_heading)
        return self.step(E_q, vr, wr, wheel_vel, K2=self.lateral_gain(vr))

    def lateral_gain(self, v_w: float) -> float:
        """``K2`` (1/m^2) of (26) for a reference moving at ``v_w`` (m/s): the configured
        ``K2``, raised so that the lateral mode's natural frequency ``sqrt(K2) |v_w|`` is at
        least ``TrackingConfig.lateral_omega_min`` (floor speed ``lateral_speed_floor v_max``)."""
        c = self.config
        K2 = c.kinematic.K2
        if c.lateral_omega_min is None or not math.isfinite(v_w):
            return K2
        v = max(abs(float(v_w)), c.lateral_speed_floor * self.v_max)
        return max(K2, (c.lateral_omega_min / v) ** 2)

    def observe(self, wheel_vel) -> np.ndarray:
        """Update the odometry with this period's measured wheel speeds; returns the pose."""
        return self.odometry.update(wheel_vel)

    def step(self, E_q, v_w: float, w_w: float, wheel_vel, v_limit: float | None = None,
             adapt: bool = True, K2: float | None = None) -> np.ndarray:
        """One control period: waypoint error ``E_q`` (24) (m, m, rad), waypoint inputs
        ``(v_w, w_w)`` (m/s, rad/s), measured wheel speeds (rad/s) -> action (2,) float32 in
        ``[-1, 1]`` (normalised torques, right then left).

        ``v_limit`` (m/s), if given, tightens the linear-velocity constraint of this period to
        ``min(v_max, v_limit)`` (a local waypoint is a carrot ahead of the robot: the ``K1 x_E``
        term of (26) must not push the robot faster than the intended cruise speed).
        ``adapt=False`` freezes the kinematic adaptation (32) for this period: (32) assumes
        ``E_q`` is the error to a reference trajectory, while a local avoidance waypoint is a
        carrot kept ahead of the robot (its ``x_E > 0`` would drive ``a1_hat`` up steadily).
        ``K2`` (1/m^2), if given, replaces the lateral gain of (26) (and its ``1/K2`` in (32))
        for this period (:meth:`lateral_gain`).
        Non-finite inputs are replaced by zeros (a defensive guard: NaN never reaches the
        adaptive estimates or the action).
        """
        E_q = np.nan_to_num(np.asarray(E_q, dtype=float), nan=0.0, posinf=0.0, neginf=0.0)
        wv = np.nan_to_num(np.asarray(wheel_vel, dtype=float), nan=0.0, posinf=0.0,
                           neginf=0.0)
        v_w = float(v_w) if math.isfinite(v_w) else 0.0
        w_w = float(w_w) if math.isfinite(w_w) else 0.0
        self.E_q = E_q
        v_lim = self.v_max
        if v_limit is not None and math.isfinite(v_limit):
            v_lim = min(v_lim, max(float(v_limit), 0.0))
        gains = self.kinematic.gains
        if not adapt:
            self.kinematic.gains = self._frozen
        if K2 is not None and math.isfinite(K2) and K2 > 0.0 and K2 != gains.K2:
            self.kinematic.gains = dataclasses.replace(self.kinematic.gains, K2=float(K2))
        try:
            v_c = self.kinematic.step(E_q, v_w, w_w, self.dt, v_lim, self.w_max)
        finally:
            self.kinematic.gains = gains
        if self._v_c_prev is None:
            dv_c = np.zeros(2)
        else:
            if self.config.accel_max is not None:
                step = self.config.accel_max / self.params.r * self.dt
                v_c = self._v_c_prev + np.clip(v_c - self._v_c_prev, -step, step)
            lim = self.config.dv_c_max
            dv_c = np.clip((v_c - self._v_c_prev) / self.dt, -lim, lim)
        self._v_c_prev = v_c
        theta_dot = body_velocity(wv, self.params)[1]
        tau = self.torque.step(wv, v_c, dv_c, theta_dot, self.dt, self.tau_max)
        self.v_c = v_c
        self.E_c = self.torque.E_c.copy()
        self.tau = tau
        self.v_f, self.w_f = self.kinematic.v_f, self.kinematic.w_f
        action = np.clip(tau / self.tau_max, -1.0, 1.0)
        return np.nan_to_num(action, nan=0.0).astype(np.float32)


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

    def predict(self, E_q, v_w: float, w_w: float, comms: bool) -> np.ndarray:
        E_q = np.asarray(E_q, dtype=float)
        if comms:
            self.steps_lost = 0
            return E_q.copy()
        self.steps_lost += 1
        tau = self.steps_lost * self.dt
        dth = w_w * tau
        if abs(dth) < 1e-9:
            dx, dy = v_w * tau, 0.0
        else:
            dx, dy = v_w / w_w * math.sin(dth), v_w / w_w * (1.0 - math.cos(dth))
        c, s = math.cos(E_q[2]), math.sin(E_q[2])
        return np.array([E_q[0] + c * dx - s * dy, E_q[1] + s * dx + c * dy,
                         wrap_angle(E_q[2] + dth)])


# ---------------------------------------------------------------------------------------------
# the floor: formation tracking without any avoidance


class TrackingPolicy(BasePolicy):
    """Base of the policies driven by the shared stack: built from ``AgentSpec`` s only, one
    :class:`TrackingStack` and one :class:`WaypointPredictor` per agent, per-step diagnostics.

    Subclasses pass the :class:`TrackingConfig` their stacks use (``tracking``)."""

    def __init__(self, specs, tracking: TrackingConfig) -> None:
        specs = dict(specs)
        super().__init__(list(specs))
        self.specs = specs
        self.stacks = {a: TrackingStack.from_spec(s, tracking) for a, s in specs.items()}
        self.predictors = {a: WaypointPredictor(s.dt) for a, s in specs.items()}
        self._diag: dict[str, dict] = {}

    @classmethod
    def from_env(cls, env, agents, config=None):
        """Build for ``agents`` of a formation_v0 ``env`` from their public specs."""
        return cls({a: env.agent_spec(a) for a in agents}, config)

    def reset(self, seed: int | None = None) -> None:
        for a in self.agents:
            self.stacks[a].reset()
            self.predictors[a].reset()
        self._diag = {}

    def diagnostics(self) -> dict[str, dict]:
        return {a: dict(d) for a, d in self._diag.items()}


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
        out = {}
        for a in self.agents:
            if a not in observations:
                continue
            ob = parse_observation(observations[a], self.specs[a])
            st = self.stacks[a]
            st.observe(ob.wheel_vel)
            E_q = self.predictors[a].predict(ob.E_q, ob.v_w, ob.w_w, ob.comms)
            spec = self.specs[a]
            out[a] = st.track_formation(E_q, ob.v_w, ob.w_w, spec.l, spec.beta, ob.wheel_vel)
            self._diag[a] = {"avoiding": False, "mode": "formation", "goacm_waypoint": None,
                             "tracking_error": st.E_q.copy(), "velocity_error": st.E_c.copy(),
                             "intersection": None, "comms": ob.comms}
        return out


register_policy("formation_only", FormationOnlyPolicy.from_env)


def pursuit_inputs(waypoint_body, v_cruise: float, w_max: float) -> tuple[float, float]:
    """Waypoint inputs ``(v_w, w_w)`` (m/s, rad/s) for reaching a LOCAL waypoint (GOACM (14)/(20)
    or an APFM step) with (26): ``v_w = v_cruise`` and ``w_w`` = the turn rate of the circular
    arc that is tangent to the robot's heading and passes through the waypoint (pure pursuit,
    curvature ``2 y / (x^2 + y^2)``), clipped to ``[-w_max, w_max]``."""
    x, y = float(waypoint_body[0]), float(waypoint_body[1])
    d2 = max(x * x + y * y, 1e-6)
    return float(v_cruise), float(np.clip(2.0 * v_cruise * y / d2, -w_max, w_max))


def cruise_speed(E_form, v_w: float, w_w: float, gains: KinematicGains, v_min: float,
                 v_max: float) -> float:
    """Speed (m/s) for tracking a local avoidance waypoint (GOACM (14)/(20) or an APFM step).

    The pace the FORMATION asks for, whatever the robot's heading: ``|v_w| + K1 d`` with ``d``
    the distance (m) to the eq. (8) formation waypoint ``E_form`` when that waypoint is ahead of
    the robot along its own direction of travel (the robot lags behind: it must catch up, as
    in the regain pursuit of :meth:`TrackingStack.track_formation`), else ``|v_w|``; clipped to
    ``[min(v_min, v_max), v_max]``. (The speed demand ``v_w cos theta_E + K1 x_E`` of (26) for
    the formation waypoint is not used: while the robot heads around an obstacle, across the
    formation's direction, ``cos theta_E ~ 0`` and ``x_E < 0`` make it crawl at ``v_min`` while
    the leader moves on.) ``w_w`` is unused (kept for the signature)."""
    E = np.asarray(E_form, dtype=float)
    d = float(np.hypot(E[0], E[1]))
    along = float(E[0] * math.cos(E[2]) + E[1] * math.sin(E[2]))
    v = abs(float(v_w)) + (gains.K1 * d if along > 0.0 else 0.0)
    return float(np.clip(v, min(v_min, v_max), v_max))


def formation_reference(E_q, v_w: float, w_w: float, l: float, beta: float,
                        heading: str = "velocity") -> tuple[np.ndarray, float, float]:
    """The eq. (8) formation waypoint as a reference unicycle for (26): ``(E_q, v_w, w_w)``.

    The waypoint of (8) is a point rigidly attached to the leader, so its velocity is
    ``v_L + l w_L sin(beta)`` ALONG the leader heading plus ``-l w_L cos(beta)`` ACROSS it
    (``formation.waypoint_velocity`` documents the projection the env reports as ``v_w``;
    ``w_w = w_L``). With ``heading="velocity"`` the reference unicycle is oriented along that
    true velocity: ``theta_w = theta_L + delta``, ``delta = atan2(-l w_w cos(beta), v_w)``,
    speed ``hypot(v_w, l w_w cos(beta))``, turn rate ``w_w`` (a point on a rigid body turning
    at ``w_L`` has a velocity direction that turns at ``w_L`` when ``v_L``, ``w_L`` are
    constant). (26) then tracks the point without the steady lateral offset of (8)'s heading.
    With ``heading="leader"`` the inputs are returned unchanged. ``E_q`` is (24), body frame.
    """
    E_q = np.asarray(E_q, dtype=float)
    if heading == "leader":
        return E_q.copy(), float(v_w), float(w_w)
    if heading != "velocity":
        raise ValueError(f"heading: {heading!r} is not one of ['velocity', 'leader']")
    lat = -l * w_w * math.cos(beta)
    if abs(v_w) < 1e-6 and abs(lat) < 1e-6:
        return E_q.copy(), float(v_w), float(w_w)
    if v_w < 0.0:  # reversing reference: keep the heading, only the speed sign changes
        delta = math.atan2(-lat, -v_w)
        speed = -math.hypot(v_w, lat)
    else:
        delta = math.atan2(lat, v_w)
        speed = math.hypot(v_w, lat)
    return (np.array([E_q[0], E_q[1], wrap_angle(E_q[2] + delta)]), float(speed), float(w_w))
