"""The paper's controller as a policy: GOACM + adaptive kinematic + adaptive torque control.

``ExpertPolicy`` reproduces the control flow of Fig. 10 (Dai & Lee) for every follower it is
built for, acting ONLY on ``formation_v0`` observations (decoded through
``AgentSpec.obs_slices``) and the public ``AgentSpec``; it returns normalised wheel torques in
``[-1, 1]^2``. ``docs/expert.md`` is the long description; in short, each control period:

1. **Perception** (per follower): ranges -> per-obstacle intersection sets ``A_1..A_n``
   (Section 2.3, :func:`formation_marl.core.sensing.group_hits`); odometry from the measured
   wheel speeds (eq. (6)); circular obstacles of the known radius (Section 3.1.2, the
   ``AgentSpec.obstacle_radius`` sensor assumption) get a centre estimate ``B`` that is tracked
   across scans in the odometry frame, its velocity is the least-squares slope of the centre
   track (no simulator state is read).
2. **Block (A)** (Fig. 10, Section 3.2): the nearest obstacle decides the GOACM variant (dynamic
   (15)-(20) if it is a tracked circle moving faster than ``dynamic_speed``, else static
   (9)-(14) on the merged set of the obstacles that form one cluster, Section 3.1.3); the
   3.1.1 / 3.1.2 rule proposes ``A_1`` or ``A_n``; ``phi_wd`` (Case 1) and the leader link
   (Case 2) decide whether GOACM starts (:func:`formation_marl.core.goacm.block_a`).
3. **Team rule** (Section 3.1.4): the policy plans all its followers at once; a follower that
   starts GOACM next to a team-mate avoiding (case 2) or starting to avoid (case 3) the SAME
   obstacle takes the intersection given by their left/right relation.
4. **Waypoint reaching**: the GOACM waypoint (14)/(20) is stored in the odometry frame and
   tracked with (26) using ``v_w`` = the formation's catch-up pace (``tracking.cruise_speed``,
   clipped to ``[cruise_speed_min, v_cap]``), the heading ``theta_w = phi +- alpha`` of
   (14)/(20), and ``w_w`` = the turn rate of the circular arc tangent to the robot's heading
   through the waypoint (pure pursuit). A new scan with the obstacle inside the shell replaces the
   waypoint; after the obstacle leaves the shell the last waypoint is kept until reached
   (at most ``hold_max_s``). Otherwise the robot tracks the eq. (8) formation waypoint.
5. **Tracking stack** (:mod:`formation_marl.baselines.tracking`): (26) -> (28)/(32) ->
   (37)/(40) -> ``tau / tau_max``.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from formation_marl.baselines.base import BasePolicy, register_policy
from formation_marl.baselines.tracking import (
    ParsedObservation,
    TrackingConfig,
    TrackingStack,
    WaypointPredictor,
    cruise_speed,
    parse_observation,
    pursuit_inputs,
)
from formation_marl.configio import bounds, validate
from formation_marl.core import goacm
from formation_marl.core.angles import wrap_angle
from formation_marl.core.robot import body_velocity
from formation_marl.core.sensing import Intersections, group_hits

__all__ = ["ExpertConfig", "ExpertPolicy", "ObstacleTracker"]

_POS = bounds(0.0, None, lo_open=True)
_NONNEG = bounds(0.0, None)

MODES = ("formation", "goacm_static", "goacm_dynamic")


@dataclass(frozen=True)
class ExpertConfig:
    """Parameters of :class:`ExpertPolicy` (SI units). ``docs/expert.md`` explains each.

    Attributes:
        tracking: the shared tracking stack (paper gains by default).
        epsilon: deadlock angle of eq. (11) (rad).
        cruise_speed_min: lowest waypoint speed ``v_w`` (m/s) while tracking a GOACM waypoint.
        cruise_speed_max: highest GOACM waypoint speed (m/s); None = the robot's ``v_max``.
        hold_max_s: after the obstacle has left the protected shell, the last GOACM waypoint is
            kept until it is reached or for at most this long (s); 0 disables the hold.
        reach_tol: a held waypoint counts as reached when it is closer than this (m) or no
            longer ahead of the robot (``x_E <= 0``).
        cluster_gap: obstacles whose sensed points are closer than this (m) form one cluster
            for the merged static GOACM of Section 3.1.3 (the robot cannot pass between them);
            None = ``2 * body_radius + 0.1``.
        dynamic_speed: a tracked circular obstacle whose estimated speed exceeds this (m/s)
            uses the dynamic GOACM (15)-(20); slower or untracked ones the static (9)-(14).
        circle_fit_tol: RMS residual (m) under which a hit set is accepted as a circle of the
            known radius ``AgentSpec.obstacle_radius``.
        velocity_window_s: time window (s) of the least-squares centre-track slope.
        track_gate: largest centre displacement (m) between two scans for one track.
        track_timeout_s: a track not seen for this long (s) is dropped.
        same_obstacle_tol: two followers avoid the SAME obstacle (Section 3.1.4) when their
            sensed points (expressed in one frame via the neighbour pose) come this close (m).
        switch_hysteresis: the dynamic rule of 3.1.2 switches an already chosen intersection
            only if the other one is closer to the relative velocity by this margin (rad).
        predict_on_comms_loss: while the leader link is down, move the last received formation
            waypoint along (21)-(23) (``tracking.WaypointPredictor``).
        lookahead_s: Case 1 of block (A) measures ``phi_wd`` to the formation waypoint moved
            this far ahead (s) along the waypoint model (21)-(23): a follower that is ON its
            formation waypoint has no direction to it, while the waypoint's motion is what
            carries the robot into the obstacle. 0 = the paper's current waypoint.
        min_step: a GOACM waypoint closer than this (m) is moved along the obstacle surface
            until it is this far (see ``_goacm_waypoint``); None = the robot's ``r_s``.
        shell_margin: added (m) to ``r_p`` and ``r_s`` of the AgentSpec. The paper's robot is
            a point ``O``: its shells are clearances. Our robots have a hull of radius
            ``body_radius`` and ranges are measured from the axle midpoint, so ``r_p = 0.35``
            m leaves only 0.15 m of free space around a 0.2 m hull. None = ``body_radius``
            (shells measured from the hull); 0 = the paper's numbers from the centre.
        static_safe_factor: for a static obstacle (9)-(14) both shells use
            ``static_safe_factor * shell_margin`` (a moving obstacle (15)-(20) the full margin).
            A static obstacle does not come toward the robot, so its shells can be tighter:
            0.75 leaves 0.30 m of free space around a 0.2 m hull at ``r_p = r_s = 0.35`` m (full
            margin: 0.35 m; the paper's point robot: 0.15 m): shorter detours and smaller
            formation errors while passing (docs/expert.md).
        smooth_s: time constant (s) of the exponential smoothing of successive GOACM waypoints
            in the odometry frame (a coarse scan makes ``A_1``/``A_n`` jump between rays from
            one period to the next); 0 = use each scan's waypoint as is.
        ignore_leader: while the leader link is up, range hits within ``2 body_radius`` of the
            formation leader's position (known from the eq. (8) waypoint of the observation:
            ``P_L = P_w + l (cos, sin)(beta + theta_L)``) are not obstacles. The leader keeps
            its own distance ``l`` through the formation; without this, a follower whose shell
            reaches its leader (``r_p + margin`` close to ``l``, e.g. Section 5.2's 0.7 m shell
            with ``l = 1.2`` m) would run GOACM around the leader. Other followers stay
            obstacles.
        clearance_speed: cap the GOACM cruise speed (static obstacles) at this factor times
            ``w_max`` times the clearance ``r_m - body_radius`` (m/s), see ``_cruise_speed``;
            None = no cap.
        phi_hysteresis: Case 1 of block (A) with hysteresis (rad): a robot that is not
            avoiding starts GOACM only if ``|phi_wd| < pi/2 - phi_hysteresis``; once avoiding,
            the paper's ``|phi_wd| < pi/2`` keeps it going. Without it, a robot that passes
            an obstacle (``|phi_wd|`` crossing ``pi/2``) toggles GOACM on and off every step.
        side_tie: static obstacles (3.1.1): when ``|angle(OA_1)|`` and ``|angle(OA_n)|`` from
            the heading differ by less than this (rad) the paper's rule has no real preference
            (a 32-ray scan quantises angles to 0.2 rad); the intersection closer in angle to
            where the formation waypoint will be ``side_horizon_s`` ahead is chosen instead.
            0 = the paper's rule only.
        side_horizon_s: prediction time (s) of that tie-break: the formation waypoint moved
            along (21)-(23) with the received ``(v_w, w_w)`` (an arc).
    """

    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    epsilon: float = field(default=goacm.DEFAULT_EPSILON, metadata=bounds(0.0, 1.5, lo_open=True))
    cruise_speed_min: float = field(default=0.15, metadata=_NONNEG)
    cruise_speed_max: float | None = field(default=None, metadata=_POS)
    hold_max_s: float = field(default=0.0, metadata=_NONNEG)
    reach_tol: float = field(default=0.05, metadata=_POS)
    cluster_gap: float | None = field(default=None, metadata=_POS)
    dynamic_speed: float = field(default=0.05, metadata=_NONNEG)
    circle_fit_tol: float = field(default=0.03, metadata=_POS)
    velocity_window_s: float = field(default=0.3, metadata=_POS)
    track_gate: float = field(default=0.25, metadata=_POS)
    track_timeout_s: float = field(default=0.5, metadata=_POS)
    same_obstacle_tol: float = field(default=0.3, metadata=_POS)
    switch_hysteresis: float = field(default=0.2, metadata=_NONNEG)
    predict_on_comms_loss: bool = True
    lookahead_s: float = field(default=1.0, metadata=_NONNEG)
    min_step: float | None = field(default=None, metadata=_POS)
    shell_margin: float | None = field(default=None, metadata=_NONNEG)
    static_safe_factor: float = field(default=0.75, metadata=bounds(0.0, 1.0))
    smooth_s: float = field(default=0.15, metadata=_NONNEG)
    ignore_leader: bool = True
    clearance_speed: float | None = field(default=2.0, metadata=_POS)
    phi_hysteresis: float = field(default=0.3, metadata=bounds(0.0, 1.5))
    side_tie: float = field(default=0.35, metadata=bounds(0.0, math.pi))
    side_horizon_s: float = field(default=3.0, metadata=_POS)

    def __post_init__(self) -> None:
        validate(self, "ExpertConfig")


# ---------------------------------------------------------------------------------------------
# obstacle velocity from successive scans


class ObstacleTracker:
    """Tracks centres of circular obstacles across scans in the odometry frame (Section 3.1.2).

    Each scan's centre estimates ``B`` (odometry frame, m) are associated with the nearest
    existing track within ``gate`` (m), else they open a new track. The velocity of a track is
    the least-squares slope of its centre over the last ``window_s`` seconds (needs at least 3
    samples spanning ``>= window_s / 3``), in m/s, odometry frame. Own motion is compensated
    because the centres are stored in the odometry frame (dead reckoning, eq. (6)).
    """

    def __init__(self, dt: float, window_s: float, gate: float, timeout_s: float) -> None:
        self.dt = float(dt)
        self.window = max(3, int(round(window_s / dt)) + 1)
        self.gate = float(gate)
        self.timeout = max(1, int(round(timeout_s / dt)))
        self.reset()

    def reset(self) -> None:
        self.k = 0
        self._tracks: list[dict] = []

    def update(self, centres_odom: Sequence[np.ndarray]) -> list[np.ndarray | None]:
        """Feed this scan's centres; returns each centre's velocity estimate (or None)."""
        self.k += 1
        used: set[int] = set()
        out: list[np.ndarray | None] = []
        for c in centres_odom:
            c = np.asarray(c, dtype=float)
            best, best_d = None, self.gate
            for j, tr in enumerate(self._tracks):
                if j in used:
                    continue
                d = float(np.hypot(*(tr["c"][-1] - c)))
                if d < best_d:
                    best, best_d = j, d
            if best is None:
                self._tracks.append({"t": deque([self.k], maxlen=self.window),
                                     "c": deque([c], maxlen=self.window), "seen": self.k})
                used.add(len(self._tracks) - 1)
                out.append(None)
                continue
            tr = self._tracks[best]
            tr["t"].append(self.k)
            tr["c"].append(c)
            tr["seen"] = self.k
            used.add(best)
            out.append(self._velocity(tr))
        self._tracks = [tr for tr in self._tracks if self.k - tr["seen"] <= self.timeout]
        return out

    def _velocity(self, tr: dict) -> np.ndarray | None:
        t = np.asarray(tr["t"], dtype=float) * self.dt
        if t.size < 3 or t[-1] - t[0] < (self.window - 1) * self.dt / 3.0:
            return None
        c = np.asarray(tr["c"], dtype=float)
        tc = t - t.mean()
        den = float(tc @ tc)
        if den <= 0:
            return None
        v = (tc @ (c - c.mean(axis=0))) / den
        return v if np.all(np.isfinite(v)) else None


# ---------------------------------------------------------------------------------------------
# per-agent state


@dataclass
class _Memory:
    stack: TrackingStack
    predictor: WaypointPredictor
    tracker: ObstacleTracker
    avoiding: bool = False
    mode: str = "formation"
    use: str | None = None
    held: np.ndarray | None = None      # GOACM waypoint (x, y, theta) in the odometry frame
    held_steps: int = 0                 # steps since the obstacle left the shell (hold)

    def reset(self) -> None:
        self.stack.reset()
        self.predictor.reset()
        self.tracker.reset()
        self.avoiding, self.mode, self.use, self.held, self.held_steps = (
            False, "formation", None, None, 0)


@dataclass
class _Percept:
    ob: ParsedObservation
    groups: list[Intersections]
    r_m: float
    E_form: np.ndarray
    centres: list[np.ndarray | None]      # body-frame circle centre per group (or None)
    velocities: list[np.ndarray | None]   # body-frame obstacle velocity per group (or None)
    v_robot: float
    # candidate GOACM problem of this step
    kind: str | None = None               # "goacm_static" / "goacm_dynamic" / None
    inter: Intersections | None = None
    centre: np.ndarray | None = None
    own_use: str | None = None
    rel_velocity: np.ndarray | None = None
    decision: goacm.BlockADecision | None = None
    start: bool = False
    use: str | None = None
    team_case: int = 1


class ExpertPolicy(BasePolicy):
    """GOACM + adaptive controllers for a team of followers (one instance plans them all).

    Args:
        specs: agent -> ``AgentSpec`` (``env.agent_spec(agent)``), the only knowledge used.
        config: :class:`ExpertConfig`.
    """

    name = "expert"

    def __init__(self, specs: Mapping[str, object], config: ExpertConfig | None = None) -> None:
        specs = dict(specs)
        super().__init__(list(specs))
        self.specs = specs
        self.config = config if config is not None else ExpertConfig()
        c = self.config
        self.memory = {
            a: _Memory(stack=TrackingStack.from_spec(s, c.tracking),
                       predictor=WaypointPredictor(s.dt),
                       tracker=ObstacleTracker(s.dt, c.velocity_window_s, c.track_gate,
                                               c.track_timeout_s))
            for a, s in specs.items()}
        self._diag: dict[str, dict] = {}

    @classmethod
    def from_env(cls, env, agents: Sequence[str], config: ExpertConfig | None = None
                 ) -> ExpertPolicy:
        """Build from a ``formation_v0`` env's public ``agent_spec``."""
        return cls({a: env.agent_spec(a) for a in agents}, config)

    def reset(self, seed: int | None = None) -> None:
        """Clear all memory (odometry, tracks, held waypoints, adaptive estimates)."""
        for m in self.memory.values():
            m.reset()
        self._diag = {}

    def diagnostics(self) -> dict[str, dict]:
        """Per agent, for the last :meth:`act`: ``avoiding`` (bool), ``mode``
        (``formation`` / ``goacm_static`` / ``goacm_dynamic``), ``goacm_waypoint`` (body-frame
        (x, y, theta) being tracked while avoiding, else None), ``tracking_error`` (the E_q (24)
        fed to (26)), ``velocity_error`` (E_c (34)), ``intersection`` (``"first"``/``"last"``
        or None) and extras ``reason`` (block (A)), ``team_case``, ``r_m``, ``comms``,
        ``obstacle_velocity`` (body frame m/s of the GOACM obstacle, dynamic mode)."""
        return {a: dict(d) for a, d in self._diag.items()}

    # ----------------------------------------------------------------------- perception
    def _shells(self, spec, kind: str | None = None) -> tuple[float, float]:
        """Effective ``(r_p, r_s)`` (m): the spec's shells plus ``shell_margin`` (times
        ``static_safe_factor`` for a static GOACM problem, ``kind == "goacm_static"``)."""
        m = self.config.shell_margin
        m = spec.body_radius if m is None else m
        if kind == "goacm_static":
            m = m * self.config.static_safe_factor
        return spec.r_p + m, spec.r_s + m

    def _cluster_gap(self, spec) -> float:
        g = self.config.cluster_gap
        return 2.0 * spec.body_radius + 0.1 if g is None else g

    def _perceive(self, agent: str, obs) -> _Percept:
        spec = self.specs[agent]
        mem = self.memory[agent]
        c = self.config
        ob = parse_observation(obs, spec)
        odo = mem.stack.observe(ob.wheel_vel)
        v_robot = body_velocity(ob.wheel_vel, spec.robot)[0]
        ranges = ob.ranges
        if c.ignore_leader and ob.comms:
            ranges = self._mask_leader(spec, ob, self._shells(spec)[0])
        groups = group_hits(ranges, spec.ray_angles, spec.r_d)
        r_m = min((float(np.min(g.ranges)) for g in groups), default=float(spec.r_d))
        E_form = (mem.predictor.predict(ob.E_q, ob.v_w, ob.w_w, ob.comms)
                  if c.predict_on_comms_loss else ob.E_q.copy())
        centres: list[np.ndarray | None] = [None] * len(groups)
        velocities: list[np.ndarray | None] = [None] * len(groups)
        radius = spec.obstacle_radius
        if radius is not None:
            idx, odom_centres = [], []
            for k, g in enumerate(groups):
                if g.n < 3:
                    continue
                B = goacm.estimate_circle_center(g, radius)
                res = np.hypot(*(g.points - B).T) - radius
                if float(np.sqrt(np.mean(res ** 2))) < c.circle_fit_tol:
                    centres[k] = B
                    idx.append(k)
                    odom_centres.append(mem.stack.odometry.to_frame(B))
            vels = mem.tracker.update(odom_centres)
            cth, sth = math.cos(odo[2]), math.sin(odo[2])
            for k, v in zip(idx, vels, strict=True):
                if v is not None:  # odometry frame -> body frame
                    velocities[k] = np.array([cth * v[0] + sth * v[1], -sth * v[0] + cth * v[1]])
        return _Percept(ob=ob, groups=groups, r_m=r_m, E_form=E_form, centres=centres,
                        velocities=velocities, v_robot=v_robot)

    @staticmethod
    def _mask_leader(spec, ob: ParsedObservation, keep_within: float = 0.0) -> np.ndarray:
        """Ranges with the hits on the formation leader's hull replaced by ``r_d`` (no hit),
        except hits closer than ``keep_within`` (m, the protected shell): a leader that close
        is an obstacle like any other (e.g. while the follower avoids something else)."""
        E = ob.E_q
        a = spec.beta + float(E[2])
        leader = E[:2] + spec.l * np.array([math.cos(a), math.sin(a)])
        ang = spec.ray_angles_array
        pts = ob.ranges[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=-1)
        near = np.hypot(*(pts - leader).T) < 2.0 * spec.body_radius
        out = ob.ranges.copy()
        out[near & (ob.ranges < spec.r_d) & (ob.ranges >= keep_within)] = spec.r_d
        return out

    def _candidate(self, agent: str, p: _Percept) -> None:
        """Fill the GOACM problem of this step (variant, intersections, own 3.1.1/3.1.2 rule)
        and the block (A) decision."""
        spec = self.specs[agent]
        mem = self.memory[agent]
        c = self.config
        if p.groups:
            near = int(np.argmin([float(np.min(g.ranges)) for g in p.groups]))
            vel = p.velocities[near]
            if (p.centres[near] is not None and vel is not None
                    and float(np.hypot(*vel)) > c.dynamic_speed):
                p.kind = "goacm_dynamic"
                p.inter = p.groups[near]
                p.centre = p.centres[near]
                p.rel_velocity = np.array([p.v_robot, 0.0]) - vel
                p.own_use = goacm.choose_dynamic(p.inter, p.rel_velocity)
                if mem.avoiding and mem.mode == "goacm_dynamic" and mem.use is not None \
                        and mem.use != p.own_use:
                    # hysteresis on the 3.1.2 rule
                    psi = math.atan2(p.rel_velocity[1], p.rel_velocity[0])
                    d_keep = abs(wrap_angle(p.inter.angles[p.inter.index(mem.use)] - psi))
                    d_new = abs(wrap_angle(p.inter.angles[p.inter.index(p.own_use)] - psi))
                    if d_new > d_keep - c.switch_hysteresis:
                        p.own_use = mem.use
            else:
                cluster = self._cluster(p.groups, near, self._cluster_gap(spec))
                p.kind = "goacm_static"
                p.inter = goacm.merge_intersections([p.groups[k] for k in cluster])
                p.own_use = goacm.choose_static(p.inter)
                ang = p.inter.angles
                if abs(abs(float(ang[0])) - abs(float(ang[-1]))) < c.side_tie:
                    fut = self._future_waypoint(p, c.side_horizon_s)
                    psi = math.atan2(fut[1], fut[0])
                    d_first = abs(wrap_angle(float(ang[0]) - psi))
                    d_last = abs(wrap_angle(float(ang[-1]) - psi))
                    p.own_use = "first" if d_first <= d_last else "last"
                if mem.avoiding and mem.mode == "goacm_static" and mem.use is not None:
                    p.own_use = mem.use  # latched for the whole manoeuvre
            anchor = p.inter.angles[p.inter.index(p.own_use)]
            phi = goacm.phi_wd(float(anchor), self._lookahead(p))
        else:
            phi = None
        r_p, _ = self._shells(spec, p.kind)
        p.decision = goacm.block_a(p.r_m, spec.r_d, min(r_p, spec.r_d), phi, p.ob.comms)
        p.start = bool(p.decision.start and p.inter is not None)
        if (p.start and not mem.avoiding and p.decision.reason == "in_shell"
                and abs(phi) > math.pi / 2 - c.phi_hysteresis):
            # Case 1 with hysteresis: a robot that just stopped avoiding because the
            # obstacle fell behind (|phi_wd| ~ pi/2) does not restart on every flicker
            p.start = False
            p.decision = goacm.BlockADecision(False, False, "moving_away")
        p.use = p.own_use

    def _lookahead(self, p: _Percept) -> np.ndarray:
        """Body-frame formation waypoint ``lookahead_s`` ahead along (21)-(23) (Case 1)."""
        T = self.config.lookahead_s
        th = float(p.E_form[2])
        return p.E_form[:2] + T * p.ob.v_w * np.array([math.cos(th), math.sin(th)])

    @staticmethod
    def _future_waypoint(p: _Percept, T: float) -> np.ndarray:
        """Body-frame formation waypoint ``T`` (s) ahead along (21)-(23): an arc of speed
        ``v_w`` and turn rate ``w_w`` from the current waypoint pose ``E_form``."""
        th, v, w = float(p.E_form[2]), float(p.ob.v_w), float(p.ob.w_w)
        if abs(w) < 1e-6:
            step = v * T * np.array([math.cos(th), math.sin(th)])
        else:
            step = (v / w) * np.array([math.sin(th + w * T) - math.sin(th),
                                       -math.cos(th + w * T) + math.cos(th)])
        return p.E_form[:2] + step

    @staticmethod
    def _cluster(groups: list[Intersections], seed: int, gap: float) -> list[int]:
        """Indices of the groups connected to ``seed`` by point gaps below ``gap`` (3.1.3)."""
        members = [seed]
        todo = [seed]
        while todo:
            k = todo.pop()
            for j, g in enumerate(groups):
                if j in members:
                    continue
                d = np.min(np.hypot(*(groups[k].points[:, None, :] - g.points[None, :, :]).T))
                if float(d) < gap:
                    members.append(j)
                    todo.append(j)
        return sorted(members)

    # ----------------------------------------------------------------------- team rule
    def _same_obstacle(self, i: str, n: str, pi: _Percept, pn: _Percept) -> bool:
        spec = self.specs[i]
        if n not in spec.neighbours or pi.inter is None or pn.inter is None:
            return False
        row = pi.ob.neighbours[spec.neighbours.index(n)]
        if row[3] < 0.5:
            return False
        dx, dy, dth = float(row[0]), float(row[1]), float(row[2])
        cth, sth = math.cos(dth), math.sin(dth)
        pts = pn.inter.points
        pts_i = np.stack([cth * pts[:, 0] - sth * pts[:, 1] + dx,
                          sth * pts[:, 0] + cth * pts[:, 1] + dy], axis=-1)
        d = np.min(np.hypot(*(pi.inter.points[:, None, :] - pts_i[None, :, :]).T))
        return float(d) < self.config.same_obstacle_tol

    def _team_rule(self, percepts: dict[str, _Percept]) -> None:
        forced: dict[str, str] = {}
        for i, pi in percepts.items():
            if not pi.start:
                continue
            if i in forced:
                pi.use, pi.team_case = forced[i], 3
                continue
            mem_i = self.memory[i]
            if mem_i.avoiding and mem_i.mode == pi.kind and mem_i.use is not None:
                continue  # already avoiding: keeps its choice
            for n, pn in percepts.items():
                if n == i or not (self.memory[n].avoiding or pn.start):
                    continue
                if not self._same_obstacle(i, n, pi, pn):
                    continue
                row = pi.ob.neighbours[self.specs[i].neighbours.index(n)]
                choice = goacm.team_intersection_choice(
                    np.zeros(2), row[:2], n_needs_avoidance=pn.start,
                    n_avoiding=self.memory[n].avoiding, own_choice_i=pi.own_use,
                    obstacle_xy=pi.inter.points.mean(axis=0), heading_n=float(row[2]))
                pi.use, pi.team_case = choice.i, choice.case
                if choice.case == 3 and choice.n is not None:
                    forced[n] = choice.n
                break

    # ----------------------------------------------------------------------- acting
    def _goacm_waypoint(self, agent: str, p: _Percept) -> np.ndarray:
        """GOACM waypoint (14)/(20), body frame, extended along the surface when too close.

        (14)/(20) put the waypoint ``S`` at ``r_s`` from the surface point ``A`` on the safe
        line; when the robot itself is already about ``r_s`` from ``A`` (it starts GOACM at the
        shell ``r_p = r_s``), ``S`` lies at the robot and its direction is meaningless (the
        deadlock of Fig. 6 in general form). If ``|S| < min_step`` the waypoint is moved along
        the surface direction past ``A`` (static: the line ``A_2 -> A_1``; a single measured
        line or a circle: the tangent at ``A`` on the side of the +- of (14)/(20)) until it is
        ``min_step`` away; if it is then still behind the robot (the robot is closer than
        ``r_s`` to the surface), the waypoint is ``min_step`` along that surface direction from
        the robot itself, shifted by ``r_s - r_m`` away from the nearest sensed point. Its
        heading is the direction of ``OS`` as in (14)/(20).
        """
        spec = self.specs[agent]
        eps = self.config.epsilon
        _, r_s = self._shells(spec, p.kind)
        if p.kind == "goacm_dynamic":
            sol = goacm.dynamic_solution(p.inter, p.centre, p.use, r_s, eps)
            A = p.inter.points[sol.anchor]
            w = A - sol.center
            tangent = np.array([-w[1], w[0]])
            if float(tangent @ A) < 0:
                tangent = -tangent
            S = sol.waypoint[:2]
        else:
            sol = goacm.static_solution(p.inter, p.use, r_s, eps)
            A = p.inter.points[sol.anchor]
            if sol.neighbour is not None:
                tangent = A - p.inter.points[sol.neighbour]
            else:
                tangent = sol.sign * np.array([-math.sin(sol.phi_1), math.cos(sol.phi_1)])
            S = sol.waypoint[:2]
        L = r_s if self.config.min_step is None else self.config.min_step
        nt = float(np.hypot(*tangent))
        if nt > 1e-9 and (float(np.hypot(*S)) < L or S[0] < 0.0):
            u = tangent / nt
            su = float(S @ u)
            t = -su + math.sqrt(max(su * su - float(S @ S) + L * L, 0.0))
            S = S + max(t, 0.0) * u
            if S[0] < 0.0:  # still behind: the robot is inside r_s, move along the surface
                S = L * u
                if p.r_m < r_s:  # ... and back out to r_s from the nearest sensed point
                    near = p.inter.points[int(np.argmin(p.inter.ranges))]
                    nn = float(np.hypot(*near))
                    if nn > 1e-9:
                        S = S - (r_s - p.r_m) * near / nn
            return np.array([S[0], S[1], math.atan2(S[1], S[0])])
        return sol.waypoint.copy()

    def _cruise_speed(self, agent: str, p: _Percept) -> float:
        """GOACM waypoint speed (m/s). Static obstacle: the formation controller's (26) speed
        demand, clipped to ``[cruise_speed_min, v_cap]``, ``v_cap = min(v_max,
        cruise_speed_max, k w_max c)`` with ``c = r_m - body_radius`` the clearance and
        ``k = clearance_speed``: with ``k = 1`` a turn at ``w_max`` has a radius no larger than
        the clearance. Moving obstacle (15)-(20):
        ``min(v_max, cruise_speed_max)``: slowing down next to an obstacle that approaches
        gets the robot hit (the paper moves ``r_wp`` per 0.2 s step, i.e. at its limit)."""
        spec = self.specs[agent]
        c = self.config
        hi = spec.v_max if c.cruise_speed_max is None else min(spec.v_max, c.cruise_speed_max)
        if p.kind == "goacm_dynamic":
            return hi  # a moving obstacle: get out of its way at full speed (see docs)
        if c.clearance_speed is not None:
            clear = p.r_m - spec.body_radius
            hi = min(hi, max(c.clearance_speed * spec.w_max * clear, c.cruise_speed_min))
        return cruise_speed(p.E_form, p.ob.v_w, p.ob.w_w, c.tracking.kinematic,
                            c.cruise_speed_min, hi)

    def _act_one(self, agent: str, p: _Percept) -> tuple[np.ndarray, dict]:
        spec = self.specs[agent]
        mem = self.memory[agent]
        c = self.config
        odo = mem.stack.odometry
        if p.start:
            wp = self._goacm_waypoint(agent, p)
            xy = odo.to_frame(wp[:2])
            if mem.avoiding and mem.held is not None and mem.mode == p.kind and c.smooth_s > 0:
                a = min(1.0, spec.dt / c.smooth_s)
                xy = (1.0 - a) * mem.held[:2] + a * xy
            mem.held = np.array([xy[0], xy[1], 0.0])
            mem.held_steps = 0
            mem.avoiding, mem.mode, mem.use = True, p.kind, p.use
        elif mem.avoiding and mem.held is not None and p.decision is not None \
                and p.decision.reason in ("outside_shell", "nothing_sensed"):
            mem.held_steps += 1
            body = odo.to_body(mem.held[:2])
            reached = (float(np.hypot(*body)) < c.reach_tol or body[0] <= 0.0
                       or mem.held_steps * spec.dt > c.hold_max_s)
            if reached:
                mem.avoiding, mem.mode, mem.use, mem.held = False, "formation", None, None
        else:
            mem.avoiding, mem.mode, mem.use, mem.held = False, "formation", None, None

        st = mem.stack
        if mem.avoiding:
            body = odo.to_body(mem.held[:2])
            # (14)/(20): the waypoint heading is the direction of OS from the robot
            E_q = np.array([body[0], body[1], math.atan2(body[1], body[0])])
            v_cruise = self._cruise_speed(agent, p)
            v_w, w_w = pursuit_inputs(body, v_cruise, spec.w_max)
            action = st.step(E_q, v_w, w_w, p.ob.wheel_vel, v_limit=v_cruise, adapt=False)
            wp_body = E_q.copy()
        else:
            v_cruise = None
            action = st.track_formation(p.E_form, p.ob.v_w, p.ob.w_w, spec.l, spec.beta,
                                        p.ob.wheel_vel)
            wp_body = None
        obstacle_velocity = None
        if p.kind == "goacm_dynamic" and p.rel_velocity is not None:
            obstacle_velocity = np.array([p.v_robot, 0.0]) - p.rel_velocity
        diag = {
            "avoiding": bool(mem.avoiding),
            "mode": mem.mode,
            "goacm_waypoint": wp_body,
            "tracking_error": st.E_q.copy(),
            "velocity_error": st.E_c.copy(),
            "intersection": mem.use if mem.avoiding else None,
            "reason": None if p.decision is None else p.decision.reason,
            "team_case": p.team_case if p.start else None,
            "r_m": float(p.r_m),
            "comms": bool(p.ob.comms),
            "obstacle_velocity": obstacle_velocity,
            "command": np.array([st.v_f, st.w_f]),
            "cruise_speed": v_cruise,
        }
        return action, diag

    def act(self, observations, infos=None) -> dict[str, np.ndarray]:
        """One control period for every agent of this policy present in ``observations``."""
        percepts = {a: self._perceive(a, observations[a]) for a in self.agents
                    if a in observations}
        for a, p in percepts.items():
            self._candidate(a, p)
        self._team_rule(percepts)
        out: dict[str, np.ndarray] = {}
        for a, p in percepts.items():
            out[a], self._diag[a] = self._act_one(a, p)
        return out


register_policy("expert", ExpertPolicy.from_env)
