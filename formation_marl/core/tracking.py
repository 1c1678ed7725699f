"""Closed-loop tracking simulation of one robot with the section 4 controllers (pure numpy).

The TRUE dynamics (6)-(7) of ``params_true`` are integrated with RK4 substeps between control
updates (zero-order hold on ``tau`` and on the disturbance ``tau_d``). The controller only knows
estimates that are wrong by ``initial_estimate_error`` (see
:meth:`~formation_marl.core.controllers.AdaptiveTrackingController.from_params`).
The reference is a trajectory with ``pose(t)`` and ``unicycle(t)`` (eqs. 21-23), by default the
leader path of eq. (42).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from formation_marl.core.controllers import (
    ADAPTIVE_KINEMATIC_GAINS,
    DEFAULT_CONTROL_DT,
    AdaptiveTrackingController,
    KinematicGains,
    TorqueGains,
    lyapunov_v1,
    lyapunov_v2,
)
from formation_marl.core.robot import (
    PAPER_SIM_ROBOT,
    RobotParams,
    integrate_dynamics,
    parameter_vector,
    yaw_rate,
)
from formation_marl.core.trajectories import Trajectory, paper_leader_reference

#: Default initial pose of the robot (x, y, theta) (m, m, rad): 0.3 m behind-right of the eq. (42)
#: start point and heading along +x, while the reference heads at atan2(0.27, 0.38) = 0.62 rad.
DEFAULT_Q0 = (-0.3, -0.3, 0.0)

#: Wheel speed (rad/s) beyond which a run is declared diverged and stopped (no NaN leaks).
DIVERGENCE_WHEEL_SPEED = 1.0e4

DISTURBANCE_KINDS = ("uniform", "smooth")


@dataclass(frozen=True)
class TrackingResult:
    """Time series of :func:`simulate_tracking`, sampled at the control instants ``t_k``.

    Shapes: ``N`` samples; ``q``, ``q_ref``, ``E_q``: (N, 3); ``wheel_vel``, ``v_c``, ``E_c``,
    ``tau``, ``tau_d``, ``a_hat``: (N, 2); ``P_hat``: (N, 3); others (N,). ``tau`` is the torque
    held over ``[t_k, t_k + dt)``; estimates are the values used at ``t_k``. ``V1``/``V2`` are
    eqs. (30)/(38) with the true ``c0 = sqrt(2) disturbance_max``, ``c1 = 0``.
    ``diverged`` is True if the run stopped early (wheel speed above
    ``DIVERGENCE_WHEEL_SPEED`` or a non-finite state).
    """

    t: np.ndarray
    q: np.ndarray
    q_ref: np.ndarray
    E_q: np.ndarray
    wheel_vel: np.ndarray
    v_c: np.ndarray
    E_c: np.ndarray
    tau: np.ndarray
    tau_d: np.ndarray
    a_hat: np.ndarray
    P_hat: np.ndarray
    c0_hat: np.ndarray
    c1_hat: np.ndarray
    V1: np.ndarray
    V2: np.ndarray
    diverged: bool
    control_dt: float

    def position_error(self) -> np.ndarray:
        """|(x_E, y_E)| (m) per sample."""
        return np.hypot(self.E_q[:, 0], self.E_q[:, 1])

    def summary(self, last_s: float = 10.0) -> dict[str, float]:
        """Final and RMS errors; RMS over the last ``last_s`` seconds."""
        sel = self.t >= self.t[-1] - last_s
        pos = self.position_error()
        return {
            "final_position_error_m": float(pos[-1]),
            "final_heading_error_rad": float(abs(self.E_q[-1, 2])),
            "rms_position_error_last_m": float(np.sqrt(np.mean(pos[sel] ** 2))),
            "max_position_error_last_m": float(np.max(pos[sel])),
            "rms_heading_error_last_rad": float(np.sqrt(np.mean(self.E_q[sel, 2] ** 2))),
            "rms_wheel_speed_error_last_rad_s": float(
                np.sqrt(np.mean(np.sum(self.E_c[sel] ** 2, axis=1)))),
            "max_abs_torque_nm": float(np.max(np.abs(self.tau))),
            "duration_s": float(self.t[-1]),
        }


def _disturbance_source(kind: str, d_max: float, rng: np.random.Generator):
    """Return ``f(k, t) -> tau_d (2,)`` with ``|tau_d_i| <= d_max`` (N m)."""
    if kind == "uniform":
        # independent uniform noise in [-d_max, d_max]^2, redrawn every control period
        return lambda k, t: rng.uniform(-d_max, d_max, size=2)
    if kind == "smooth":
        # per wheel: sum of 3 sinusoids, 0.05-0.5 Hz, random phases, amplitudes summing to d_max
        freqs = rng.uniform(0.05, 0.5, size=(2, 3)) * 2.0 * np.pi
        phases = rng.uniform(0.0, 2.0 * np.pi, size=(2, 3))
        w = rng.uniform(0.5, 1.0, size=(2, 3))
        amps = d_max * w / w.sum(axis=1, keepdims=True)
        return lambda k, t: np.sum(amps * np.sin(freqs * t + phases), axis=1)
    raise ValueError(f"disturbance: {kind!r} is not one of {list(DISTURBANCE_KINDS)}")


def simulate_tracking(
    params_true: RobotParams = PAPER_SIM_ROBOT,
    initial_estimate_error=0.2,
    disturbance_max: float = 3.0,
    duration_s: float = 60.0,
    control_dt: float = DEFAULT_CONTROL_DT,
    seed: int | None = 0,
    reference: Trajectory | None = None,
    q0=DEFAULT_Q0,
    kinematic_gains: KinematicGains | None = None,
    torque_gains: TorqueGains | None = None,
    v_max: float = 1.1,
    w_max: float = math.pi / 2.0,
    tau_max: float | None = None,
    disturbance: str = "uniform",
    wheel_vel0=(0.0, 0.0),
    max_substep_s: float = 0.005,
) -> TrackingResult:
    """Simulate the closed loop (6)-(7) + (24)-(40) tracking ``reference`` (default eq. (42)).

    Args:
        params_true: the simulated (true) robot.
        initial_estimate_error: relative error of the controller's initial estimates of
            ``a1, a2, P`` (scalar ``e`` -> factors ``(1+e, 1-e)`` and ``(1+e, 1-e, 1+e)``;
            or 5 values).
        disturbance_max: bound (N m) of each component of ``tau_d`` (0 = none).
        duration_s, control_dt: run length and control period (s).
        seed: seed of the numpy Generator that draws the disturbance.
        reference: trajectory with ``pose(t)``, ``unicycle(t)``; default
            :func:`paper_leader_reference` (eq. 42).
        q0: initial pose of M (m, m, rad); ``wheel_vel0``: initial wheel speeds (rad/s).
        kinematic_gains: default :data:`ADAPTIVE_KINEMATIC_GAINS` (gamma1 = gamma2 = 1).
        torque_gains: default ``TorqueGains()`` (robust fixes on).
        v_max, w_max: saturation of ``(v_f, w_f)`` (m/s, rad/s); section 5 follower 1.
        tau_max: optional torque limit (N m).
        disturbance: ``"uniform"`` (i.i.d. per control period) or ``"smooth"`` (sum of slow
            sinusoids).
        max_substep_s: longest RK4 substep (s) of the true dynamics.
    """
    for name, val, lo in (("duration_s", duration_s, 0.0), ("control_dt", control_dt, 0.0)):
        if not (math.isfinite(val) and val > lo):
            raise ValueError(f"{name}: {val!r} must be a finite number > 0 s")
    if not (math.isfinite(disturbance_max) and disturbance_max >= 0.0):
        raise ValueError(f"disturbance_max: {disturbance_max!r} must be a finite number >= 0 N m")
    if control_dt > duration_s:
        raise ValueError(f"control_dt: {control_dt} s is longer than duration_s {duration_s} s")
    if disturbance not in DISTURBANCE_KINDS:
        raise ValueError(f"disturbance: {disturbance!r} is not one of {list(DISTURBANCE_KINDS)}")
    kin_g = kinematic_gains if kinematic_gains is not None else ADAPTIVE_KINEMATIC_GAINS
    tq_g = torque_gains if torque_gains is not None else TorqueGains()
    ref = reference if reference is not None else paper_leader_reference()
    rng = np.random.default_rng(seed)
    dist = _disturbance_source(disturbance, float(disturbance_max), rng)

    ctrl = AdaptiveTrackingController.from_params(
        params_true, initial_estimate_error, kinematic_gains=kin_g, torque_gains=tq_g)
    a_true = np.array([params_true.a1, params_true.a2])
    P_true = parameter_vector(params_true)
    c0_true, c1_true = math.sqrt(2.0) * float(disturbance_max), 0.0
    v2_ok = min(tq_g.Gamma) > 0.0 and tq_g.gamma3 > 0.0 and tq_g.gamma4 > 0.0
    v1_ok = kin_g.gamma1 > 0.0 and kin_g.gamma2 > 0.0

    n_steps = int(round(duration_s / control_dt))
    q = np.asarray(q0, dtype=float).copy()
    wv = np.asarray(wheel_vel0, dtype=float).copy()
    if q.shape != (3,) or wv.shape != (2,) or not (np.all(np.isfinite(q))
                                                    and np.all(np.isfinite(wv))):
        raise ValueError(f"q0 / wheel_vel0: need 3 and 2 finite values, got {q0!r}, {wheel_vel0!r}")

    rows: dict[str, list] = {k: [] for k in (
        "t", "q", "q_ref", "E_q", "wheel_vel", "v_c", "E_c", "tau", "tau_d", "a_hat", "P_hat",
        "c0_hat", "c1_hat", "V1", "V2")}
    diverged = False
    for k in range(n_steps + 1):
        t = k * control_dt
        q_w = ref.pose(t)
        v_w, w_w = ref.unicycle(t)
        a_hat = ctrl.kinematic.a_hat.copy()
        P_hat = ctrl.torque.P_hat.copy()
        c0_hat, c1_hat = ctrl.torque.c0_hat, ctrl.torque.c1_hat
        tau = ctrl.step(q, q_w, v_w, w_w, wv, yaw_rate(wv, params_true), control_dt,
                        v_max, w_max, tau_max)
        tau_d = dist(k, t) if disturbance_max > 0.0 else np.zeros(2)
        E_q, E_c = ctrl.E_q, ctrl.torque.E_c
        V1 = lyapunov_v1(E_q, a_hat - a_true, params_true, kin_g) if v1_ok else math.nan
        V2 = (lyapunov_v2(E_q, a_hat - a_true, E_c, P_hat - P_true, c0_hat - c0_true,
                          c1_hat - c1_true, params_true, kin_g, tq_g)
              if (v1_ok and v2_ok) else math.nan)
        for key, val in (("t", t), ("q", q.copy()), ("q_ref", q_w), ("E_q", E_q),
                         ("wheel_vel", wv.copy()), ("v_c", ctrl.v_c.copy()), ("E_c", E_c),
                         ("tau", tau), ("tau_d", tau_d), ("a_hat", a_hat), ("P_hat", P_hat),
                         ("c0_hat", c0_hat), ("c1_hat", c1_hat), ("V1", V1), ("V2", V2)):
            rows[key].append(val)
        if k == n_steps:
            break
        q_new, wv_new = integrate_dynamics(q, wv, tau, control_dt, params_true, tau_d,
                                           max_substep_s)
        if not (np.all(np.isfinite(q_new)) and np.all(np.isfinite(wv_new))
                and float(np.max(np.abs(wv_new))) < DIVERGENCE_WHEEL_SPEED):
            diverged = True
            break
        q, wv = q_new, wv_new
    arrays = {k: np.asarray(v, dtype=float) for k, v in rows.items()}
    return TrackingResult(**arrays, diverged=diverged, control_dt=float(control_dt))
