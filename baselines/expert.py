"""The paper's controller as a policy: GOACM + adaptive kinematic + adaptive torque control.

``ExpertPolicy`` reproduces the control flow of Fig. 10 (Dai & Lee) for every follower it is
built for, acting ONLY on ``formation_v0`` observations (decoded through
``AgentSpec.obs_slices``) and the public ``AgentSpec``; it returns normalised wheel torques in
``[-1, 1]^2``. ``docs/expert.md`` is the long description; in short, each control period, for
all its followers at once (numpy over followers and rays):

1. **Perception**: ranges -> hit points and per-obstacle groups (Section 2.3,
   :class:`~formation_marl.core.sensing.ScanGeometry`, bridging single dropped rays); odometry
   from the measured wheel speeds (eq. (6)); every group's velocity from successive scans in
   the odometry frame (:class:`~formation_marl.core.sensing.ScanMotion`: scan-to-scan
   registration for any outline, the centre track of a circle of the known radius
   ``AgentSpec.obstacle_radius`` where one fits, Section 3.1.2). No simulator state is read.
2. **Block (A)** (Fig. 10, Section 3.2): the nearest obstacle decides the GOACM variant (dynamic
   (15)-(20) for a moving one, else static (9)-(14) on the merged set of the obstacles forming
   one cluster with it, Section 3.1.3); the 3.1.1 / 3.1.2 rule proposes ``A_1`` or ``A_n``;
   ``phi_wd`` (Case 1) and the leader link (Case 2) decide whether GOACM starts
   (:func:`formation_marl.core.goacm.block_a`), with hysteresis on ``phi_wd`` and on the shell.
3. **Team rule** (Section 3.1.4) for followers starting next to a team-mate that avoids the
   same obstacle.
4. **Waypoint reaching**: the GOACM waypoint (14)/(20), smoothed in the odometry frame, tracked
   with (26) at the formation's catch-up pace (``tracking.cruise_speed``) by pure pursuit.
   Otherwise the eq. (8) formation waypoint.
5. **Safety layer** (an extension, :mod:`formation_marl.baselines.safety`, ``safety=None``
   turns it off): the (26) command ``(v, w)`` is checked against the scan and replaced only if
   it would bring the hull within ``SafetyConfig.resolved_margin`` of a sensed point.
6. **Tracking stack** (:mod:`formation_marl.baselines.tracking`): (28) -> (37)/(40) ->
   ``tau / tau_max``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from formation_marl.baselines.base import BasePolicy, register_policy
from formation_marl.baselines.safety import SafetyConfig, SafetyFilter
from formation_marl.baselines.tracking import (
    BatchTrackingStack,
    ObservationLayout,
    TrackingConfig,
    WaypointPredictor,
    cruise_speed,
    pursuit_inputs,
)
from formation_marl.configio import bounds, validate
from formation_marl.core import goacm
from formation_marl.core.angles import wrap_angle
from formation_marl.core.sensing import Intersections, ScanGeometry, ScanMotion

__all__ = ["ExpertConfig", "ExpertPolicy"]

_POS = bounds(0.0, None, lo_open=True)
_NONNEG = bounds(0.0, None)

MODES = ("formation", "goacm_static", "goacm_dynamic")


@dataclass(frozen=True)
class ExpertConfig:
    """Parameters of :class:`ExpertPolicy` (SI units). ``docs/expert.md`` explains each.

    GOACM and block (A) (paper Sections 3.1-3.2):
        epsilon: deadlock angle of eq. (11) (rad).
        shell_margin: added (m) to ``r_p`` and ``r_s`` of the AgentSpec: the paper's robot is
            a point, ours a hull of radius ``body_radius`` with the ranges measured from its
            centre. None = ``body_radius`` (shells measured from the hull); 0 = the paper's
            numbers from the centre.
        static_safe_factor: a static obstacle (9)-(14) uses ``static_safe_factor *
            shell_margin`` (a moving one (15)-(20) the full margin): 0.75 leaves 0.30 m of free
            space around a 0.2 m hull at ``r_p = r_s = 0.35`` m.
        release_margin: hysteresis on release (m): GOACM that runs keeps running while the
            nearest obstacle is within ``r_p + release_margin`` and either the paper's rule
            holds (in the shell, ``|phi_wd| < pi/2``) or the straight way to the formation
            waypoint (look-ahead) still passes the obstacle's static shell; it stops when that
            way is clear or the obstacle is beyond the band (a robot passing along the safe line
            ``r_s = r_p`` sits on the shell boundary and sees ``|phi_wd|`` near ``pi/2`` for a
            while; with the paper's rule the flag flickers on and off there).
        release_confirm_s: a release (any reason but ``orbit`` and ``nothing_sensed``) takes
            effect only once its condition has held for this long (s) without a break; until
            then the robot keeps tracking its last GOACM waypoint (reason
            ``release_pending``; released early when that waypoint is reached or behind it).
            Each range reading is noisy on its own, so "the way is clear" or "outside the
            shell" read from one scan flips back and forth while the robot is near the
            boundary; 0 (the default) = release at once. Off by default: 0.5 s measured on
            held-out worlds (docs/expert.md) gave no gain in collision-free episodes and a
            larger formation RMS, and failed the paper_static heading-convergence test.
        phi_hysteresis: hysteresis on Case 1 (rad): a robot that is not avoiding starts only
            if ``|phi_wd| < pi/2 - phi_hysteresis`` (the paper: ``pi/2``).
        encounter_memory_s: GOACM that restarts within this time (s) on the obstacle it was
            released from (its nearest hit within ``same_obstacle_tol + 0.3`` m of the one at
            release, odometry frame) continues the same encounter on the same side, and only
            while that obstacle is in the straight way to the formation waypoint; 0 = off.
        max_turn: an avoidance in which the robot has turned by more than this (rad, odometry
            heading; the formation waypoint keeps behind the obstacle) is ended: the robot is
            circling the obstacle.
        held_back_s: a robot that the safety layer has held back for this long (s) while
            tracking its formation waypoint starts GOACM on the nearest obstacle even outside
            the shell (the waypoint is behind an obstacle the shell has not reached yet).
        closing_horizon_s: Case 1 does not start GOACM when the formation waypoint lies away
            from the obstacle (``|phi_wd| >= pi/2``: the robot is taken to move away from it);
            a MOVING obstacle inside the shell that closes in on the robot (relative velocity
            toward its nearest hit) with a time to contact ``(r_m - body_radius) / closing
            speed`` below this (s) starts dynamic GOACM all the same and keeps it while it
            closes in (reason ``"closing_in"``, ours; the paper's premise fails when the
            obstacle comes at the robot); 0 = the paper's Case 1.
        lookahead_s: Case 1 measures ``phi_wd`` to the formation waypoint moved this far ahead
            (s) along (21)-(23) (a follower ON its waypoint has no direction to it); 0 = the
            paper's current waypoint.
        cluster_gap: obstacles whose sensed points are closer than this (m) form one cluster
            for the merged static GOACM of 3.1.3 (passing between them would take the robot
            inside ``r_s`` of one of them); None = ``2 * r_s`` of the static shell.
        side_tie, side_horizon_s: 3.1.1 tie-break: when ``|angle(OA_1)|`` and
            ``|angle(OA_n)|`` differ by less than ``side_tie`` (rad) the intersection closer in
            angle to the formation waypoint ``side_horizon_s`` ahead is chosen; 0 = the paper's
            rule only. A static obstacle keeps its side for the whole manoeuvre.
        switch_hysteresis: the 3.1.2 rule switches an already chosen intersection of a moving
            obstacle only if the other is closer to the relative velocity by this margin (rad).
        same_obstacle_tol: two followers avoid the SAME obstacle (3.1.4) when their sensed
            points, put in one frame with the neighbour pose, come this close (m).
        ignore_leader: while the leader link is up, range hits within ``2 body_radius`` of the
            formation leader's position (from the eq. (8) waypoint of the observation) are not
            obstacles to PLAN around (the safety layer still sees them), except hits closer
            than the protected shell.
        predict_on_comms_loss: while the leader link is down, move the last received formation
            waypoint along (21)-(23).
    Waypoint reaching (our reading of [17]):
        min_step: a GOACM waypoint closer than this (m) is moved along the obstacle surface
            until it is this far; None = the robot's ``r_s`` (static shell).
        smooth_s: time constant (s) of the exponential smoothing of successive GOACM waypoints
            in the odometry frame; 0 = each scan's waypoint as is.
        hold_max_s, reach_tol: after release the last GOACM waypoint is kept until it is
            closer than ``reach_tol`` (m), behind the robot, or ``hold_max_s`` (s) passed;
            ``hold_max_s = 0`` disables the hold.
        cruise_speed_min, cruise_speed_max: bounds (m/s) of the GOACM waypoint speed (None =
            the robot's ``v_max``).
        clearance_speed: cap of the static cruise speed at ``clearance_speed * w_max * (r_a -
            body_radius)`` (m/s), ``r_a`` the shortest range within ``clearance_sector`` (rad)
            of the heading: with 1 a turn at ``w_max`` has a radius no larger than the gap
            ahead; None = no cap.
    Perception:
        dynamic_speed: an obstacle whose estimated speed exceeds this (m/s) is moving
            (dynamic GOACM); it stays moving until it drops below half of it.
        velocity_window_s: averaging time (s) of the velocity estimates.
        track_gate: largest point displacement (m) between matched scans.
        track_timeout_s: a track unseen for this long (s) is dropped.
        circle_fit_tol: RMS residual (m) under which a group of >= 3 hits counts as a circle of
            the known radius ``AgentSpec.obstacle_radius`` (its centre is then tracked).
        bridge_dropouts: a single no-hit ray between two close hits does not split a group.
    Safety layer:
        safety: :class:`~formation_marl.baselines.safety.SafetyConfig`, or None for the
            paper-pure GOACM without it.
    tracking: the shared tracking stack
        (:class:`~formation_marl.baselines.tracking.TrackingConfig`).
    """

    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    epsilon: float = field(default=goacm.DEFAULT_EPSILON, metadata=bounds(0.0, 1.5, lo_open=True))
    shell_margin: float | None = field(default=None, metadata=_NONNEG)
    static_safe_factor: float = field(default=0.75, metadata=bounds(0.0, 1.0))
    release_margin: float = field(default=0.1, metadata=_NONNEG)
    release_confirm_s: float = field(default=0.0, metadata=_NONNEG)
    phi_hysteresis: float = field(default=0.3, metadata=bounds(0.0, 1.5))
    encounter_memory_s: float = field(default=3.0, metadata=_NONNEG)
    max_turn: float = field(default=1.5 * math.pi, metadata=_POS)
    held_back_s: float = field(default=0.3, metadata=_NONNEG)
    closing_horizon_s: float = field(default=2.0, metadata=_NONNEG)
    lookahead_s: float = field(default=1.0, metadata=_NONNEG)
    cluster_gap: float | None = field(default=None, metadata=_POS)
    side_tie: float = field(default=0.35, metadata=bounds(0.0, math.pi))
    side_horizon_s: float = field(default=3.0, metadata=_POS)
    switch_hysteresis: float = field(default=0.2, metadata=_NONNEG)
    same_obstacle_tol: float = field(default=0.3, metadata=_POS)
    ignore_leader: bool = True
    predict_on_comms_loss: bool = True
    min_step: float | None = field(default=None, metadata=_POS)
    smooth_s: float = field(default=0.15, metadata=_NONNEG)
    hold_max_s: float = field(default=0.0, metadata=_NONNEG)
    reach_tol: float = field(default=0.05, metadata=_POS)
    cruise_speed_min: float = field(default=0.15, metadata=_NONNEG)
    cruise_speed_max: float | None = field(default=None, metadata=_POS)
    clearance_speed: float | None = field(default=1.0, metadata=_POS)
    clearance_sector: float = field(default=math.pi / 3, metadata=bounds(0.0, math.pi))
    dynamic_speed: float = field(default=0.1, metadata=_NONNEG)
    velocity_window_s: float = field(default=0.6, metadata=_POS)
    track_gate: float = field(default=0.15, metadata=_POS)
    track_timeout_s: float = field(default=0.5, metadata=_POS)
    circle_fit_tol: float = field(default=0.03, metadata=_POS)
    bridge_dropouts: bool = True
    safety: SafetyConfig | None = field(default_factory=SafetyConfig)

    def __post_init__(self) -> None:
        validate(self, "ExpertConfig")


#: The ablation of docs/expert.md: the paper's GOACM without the safety layer.
PAPER_PURE = ExpertConfig(safety=None)


# ---------------------------------------------------------------------------------------------
# per-follower state and per-period perception


@dataclass
class _Memory:
    avoiding: bool = False
    mode: str = "formation"
    use: str | None = None
    held: np.ndarray | None = None      # GOACM waypoint (x, y) in the odometry frame
    held_steps: int = 0                 # periods since release (hold)
    near: np.ndarray | None = None      # nearest hit of the GOACM obstacle, odometry frame
    heading0: float | None = None       # odometry heading at the last period of avoidance
    turned: float = 0.0                 # heading change since this encounter started (rad)
    # the last encounter: (period of release, side, nearest hit in the odometry frame)
    last: tuple | None = None

    def release(self, period: int | None = None) -> None:
        if period is not None and self.avoiding and self.use is not None \
                and self.near is not None:
            self.last = (period, self.use, self.near)
        self.avoiding, self.mode, self.use, self.held, self.held_steps = (
            False, "formation", None, None, 0)
        self.heading0, self.turned = None, 0.0

    def forget(self) -> None:
        self.release()
        self.near = self.last = None


@dataclass
class _Group:
    inter: Intersections                # clockwise A_1..A_n of one obstacle (body frame)
    r_min: float
    velocity: np.ndarray                # body frame m/s
    moving: bool
    centre: np.ndarray | None           # body-frame circle centre (known radius) or None


@dataclass
class _Plan:
    k: int
    r_mins: list[float]                 # shortest range of every planning group
    r_m: float
    groups: list[_Group] = field(default_factory=list)  # built by _candidate when needed
    kind: str | None = None
    inter: Intersections | None = None
    centre: np.ndarray | None = None
    velocity: np.ndarray | None = None
    own_use: str | None = None
    rel_velocity: np.ndarray | None = None
    decision: goacm.BlockADecision | None = None
    start: bool = False
    use: str | None = None
    team_case: int = 1


class ExpertPolicy(BasePolicy):
    """GOACM + adaptive controllers for a team of followers (one instance plans them all).

    Args:
        specs: agent -> ``AgentSpec`` (``env.agent_spec(agent)``), the only knowledge used; the
            agents must be followers of one env (same robot, sensor and observation layout).
        config: :class:`ExpertConfig`.
    """

    name = "expert"

    def __init__(self, specs: Mapping[str, object], config: ExpertConfig | None = None) -> None:
        specs = dict(specs)
        super().__init__(list(specs))
        self.specs = specs
        self.config = c = config if config is not None else ExpertConfig()
        sl = [specs[a] for a in self.agents]
        self.layout = ObservationLayout(sl)
        self.stack = BatchTrackingStack.from_specs(sl, c.tracking)
        self.predictor = WaypointPredictor(sl[0].dt)
        ref = sl[0]
        self.geometry = ScanGeometry(ref.ray_angles, ref.r_d, bridge=1 if c.bridge_dropouts
                                     else 0)
        dt = ref.dt
        self.motion = ScanMotion(self.geometry, len(sl), dt, gate=c.track_gate,
                                 moving_speed=c.dynamic_speed, timeout_s=c.track_timeout_s,
                                 window_s=c.velocity_window_s)
        self.hull = np.array([s.body_radius for s in sl])
        hint = ref.obstacle_radius
        self._radii = () if hint is None else (float(hint),)
        self._track_range = 0.8 * ref.r_d
        ang = np.asarray(ref.ray_angles)
        self._ray_spacing = float(np.max(np.diff(ang))) if ang.size > 1 else math.pi
        margin = self.hull if c.shell_margin is None else np.full(len(sl), c.shell_margin)
        self._r_p = {"goacm_dynamic": np.array([s.r_p for s in sl]) + margin,
                     "goacm_static": np.array([s.r_p for s in sl]) + c.static_safe_factor
                     * margin}
        self._r_s = {"goacm_dynamic": np.array([s.r_s for s in sl]) + margin,
                     "goacm_static": np.array([s.r_s for s in sl]) + c.static_safe_factor
                     * margin}
        self._keep_leader = self._r_p["goacm_dynamic"]
        # the safety margin never exceeds half the free space of the static shell: the layer
        # must not stop a robot before GOACM (the planner) sees the obstacle in its shell
        margin = (None if c.safety is None else
                  np.minimum(c.safety.resolved_margin,
                             0.5 * (self._r_p["goacm_static"] - self.hull)))
        self._held_back = np.zeros(len(sl), dtype=np.int64)  # periods the layer held it
        self.safety = (None if c.safety is None else
                       SafetyFilter([s.body_radius for s in sl], [s.v_max for s in sl],
                                    [s.w_max for s in sl], c.safety, margin=margin))
        self.memory = {a: _Memory() for a in self.agents}
        self._period = 0
        self._poses = np.zeros((len(sl), 3))
        self._diag: dict[str, dict] = {}
        self._raw: dict[str, tuple] = {}

    @classmethod
    def from_env(cls, env, agents: Sequence[str], config: ExpertConfig | None = None
                 ) -> ExpertPolicy:
        """Build from a ``formation_v0`` env's public ``agent_spec``."""
        return cls({a: env.agent_spec(a) for a in agents}, config)

    def reset(self, seed: int | None = None) -> None:
        """Clear all memory (odometry, tracks, held waypoints, adaptive estimates)."""
        self.stack.reset()
        self.predictor.reset()
        self.motion.reset()
        if self.safety is not None:
            self.safety.reset()
        self._held_back[:] = 0
        for m in self.memory.values():
            m.forget()
        self._period = 0
        self._diag = {}
        self._raw = {}

    def diagnostics(self) -> dict[str, dict]:
        """Per agent, for the last :meth:`act`: ``avoiding`` (bool), ``mode``
        (``formation`` / ``goacm_static`` / ``goacm_dynamic``), ``goacm_waypoint`` (body-frame
        (x, y, theta) being tracked while avoiding, else None), ``tracking_error`` (the E_q
        (24) fed to (26)), ``velocity_error`` (E_c (34)), ``intersection`` (``"first"`` /
        ``"last"`` or None) and extras ``reason`` (block (A)), ``team_case``, ``r_m``,
        ``comms``, ``obstacle_velocity`` (body frame m/s of the GOACM obstacle in dynamic
        mode), ``nearest_velocity`` (body-frame velocity estimate of the nearest sensed
        obstacle, or None), ``command`` (the (v, w) sent to (28)), ``nominal_command`` (the
        (26) output before the safety layer), ``safety_active`` and ``cruise_speed``."""
        for a, raw in self._raw.items():
            self._diag[a] = self._diag_of(*raw)
        self._raw = {}
        return {a: dict(d) for a, d in self._diag.items()}

    # ----------------------------------------------------------------------- perception
    def _shell(self, kind: str | None, k: int) -> tuple[float, float]:
        key = "goacm_dynamic" if kind == "goacm_dynamic" else "goacm_static"
        return float(self._r_p[key][k]), float(self._r_s[key][k])

    def _cluster_gap(self, k: int) -> float:
        g = self.config.cluster_gap
        return 2.0 * float(self._r_s["goacm_static"][k]) if g is None else g

    def _perceive(self, ob, poses, E_form):
        """Hit points, group labels, per-ray velocities (body frame), leader mask."""
        geo = self.geometry
        x, y = geo.points(ob.ranges)
        labels = geo.labels(ob.ranges, x, y)
        hit = labels >= 0
        rows = np.flatnonzero(hit.any(axis=1))
        leader = None
        if rows.size:
            L = self.layout
            a = L.beta + E_form[:, 2]
            lx = (E_form[:, 0] + L.l * np.cos(a))[:, None]
            ly = (E_form[:, 1] + L.l * np.sin(a))[:, None]
            leader = (((x - lx) ** 2 + (y - ly) ** 2 < (2.0 * self.hull[:, None]) ** 2)
                      & hit & ob.comms[:, None])
        c, s = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
        xy_odom = np.empty(x.shape + (2,))
        xy_odom[..., 0] = c * x - s * y + poses[:, :1]
        xy_odom[..., 1] = s * x + c * y + poses[:, 1:2]
        centres = self._circle_centres(rows, labels, x, y, ob.ranges, leader, poses)
        vel_odom, moving, _ = self.motion.update(xy_odom, labels, centres)
        vel = np.empty_like(vel_odom)
        vel[..., 0] = c * vel_odom[..., 0] + s * vel_odom[..., 1]
        vel[..., 1] = -s * vel_odom[..., 0] + c * vel_odom[..., 1]
        plan_labels = labels
        if self.config.ignore_leader and leader is not None:
            mask = leader & (ob.ranges >= self._keep_leader[:, None])
            if np.any(mask):
                plan_labels = geo.labels(np.where(mask, geo.max_range, ob.ranges), x, y)
        return x, y, labels, plan_labels, vel, moving, centres

    def _circle_centres(self, rows, labels, x, y, ranges, leader, poses) -> dict | None:
        """Centre candidates for a circle of the known radius ``AgentSpec.obstacle_radius``
        (Section 3.1.2) of every group that could be one: >= 2 hits, within ``track_range``,
        no wider than such a circle can look from there, not the formation leader:
        ``(robot, label) -> [(radius, x, y, confirmed, B, hits)]`` (odometry frame; ``B`` body
        frame; ``confirmed`` for >= 3 hits within ``circle_fit_tol``), for
        :meth:`ScanMotion.update`. All groups are fitted at once
        (:func:`~formation_marl.core.goacm.fit_known_circles`)."""
        if not rows.size or not self._radii:
            return None
        radius = self._radii[0]
        geo = self.geometry
        # per (robot, label) of the hit rows at once: hits, hits off the leader, shortest range
        sub = labels[rows]
        hit = sub >= 0
        G = int(sub.max()) + 1
        flat = (np.arange(rows.size)[:, None] * G + sub)[hit]
        count = np.bincount(flat, minlength=rows.size * G)
        off_leader = np.bincount(flat, weights=~leader[rows][hit], minlength=rows.size * G)
        r_min = np.full(rows.size * G, np.inf)
        np.minimum.at(r_min, flat, ranges[rows][hit])
        keys, ray_lists = [], []
        for i in np.flatnonzero((count >= 2) & (off_leader > 0)
                                & (r_min <= self._track_range)):
            f, g = int(rows[i // G]), int(i % G)
            # a circle of radius R at range r_min spans 2 asin(R / (r_min + R))
            span = 2.0 * math.asin(min(1.0, radius / (float(r_min[i]) + radius)))
            if count[i] > span / self._ray_spacing + 2.5:
                continue
            keys.append((f, g))
            ray_lists.append(geo.clockwise_rays(np.flatnonzero(labels[f] == g)))
        if not keys:
            return None
        M = max(r.size for r in ray_lists)
        G = len(keys)
        fidx = np.array([k[0] for k in keys])
        ridx = np.zeros((G, M), dtype=np.int64)
        mask = np.zeros((G, M), dtype=bool)
        for i, r in enumerate(ray_lists):
            ridx[i, :r.size] = r
            mask[i, :r.size] = True
        P = np.stack([x[fidx[:, None], ridx], y[fidx[:, None], ridx]], -1)
        B, rms = goacm.fit_known_circles(P, mask, radius)
        hits = mask.sum(axis=1)
        tol = self.config.circle_fit_tol
        confirmed = (hits >= 3) & (rms < tol)
        sub = np.flatnonzero(confirmed)
        if sub.size:
            # a circle of another size fits a short arc within the tolerance too, but its
            # centre then slides with the viewpoint: confirmed only if neither half nor twice
            # the known radius fits clearly better (both sizes in one batch)
            n = sub.size
            _, rms_o = goacm.fit_known_circles(
                np.concatenate((P[sub], P[sub])), np.concatenate((mask[sub], mask[sub])),
                np.repeat([0.5 * radius, 2.0 * radius], n))
            for o in range(2):
                confirmed[sub] &= ~(rms_o[o * n:(o + 1) * n] < 0.5 * rms[sub] - 0.002)
        th = poses[fidx, 2]
        ca, sa = np.cos(th), np.sin(th)
        ox = ca * B[:, 0] - sa * B[:, 1] + poses[fidx, 0]
        oy = sa * B[:, 0] + ca * B[:, 1] + poses[fidx, 1]
        return {key: [(radius, float(ox[i]), float(oy[i]), bool(confirmed[i]), B[i],
                       int(hits[i]))] for i, key in enumerate(keys)}

    @staticmethod
    def _group_ranges(ranges, lab) -> list[float]:
        """Shortest range of every group ``0..max(lab)`` of one follower's scan."""
        hit = lab >= 0
        if not np.any(hit):
            return []
        r_min = np.full(int(lab.max()) + 1, np.inf)
        np.minimum.at(r_min, lab[hit], ranges[hit])
        return [float(r) for r in r_min]

    def _group(self, k, g, ranges, labels, x, y, vel, moving, raw_labels) -> _Group:
        """Group ``g`` of follower ``k``'s scan (``labels``) as a :class:`_Group`."""
        geo = self.geometry
        rays = geo.clockwise_rays(np.flatnonzero(labels[k] == g))
        r = ranges[k, rays]
        pts = np.stack([x[k, rays], y[k, rays]], -1)
        inter = Intersections.trusted(pts, r, geo.angles[rays], rays, np.full(rays.size, g))
        near = int(rays[int(np.argmin(r))])
        chosen = self.motion.chosen.get((int(k), int(raw_labels[k, near])))
        centre = None if chosen is None else chosen[4]
        return _Group(inter, float(r.min()), vel[k, near], bool(moving[k, near]), centre)

    # ----------------------------------------------------------------------- block (A)
    def _candidate(self, p: _Plan, mem: _Memory, group: Callable[[int], _Group], E_form, v_w,
                   w_w, v_robot, comms) -> None:
        """The GOACM problem of this period (variant, intersections, own 3.1.1 / 3.1.2 rule)
        and the block (A) decision with its hystereses. ``group(g)`` builds group ``g`` of
        the scan (:meth:`_group`)."""
        c = self.config
        k = p.k
        phi = None
        blocked = blocked_start = recent = False
        r_d = self.layout.r_d
        held_back = self._held_back[k] * self.layout.specs[k].dt > c.held_back_s
        if p.r_mins:
            near = int(np.argmin(p.r_mins))
            g = group(near)
            if not mem.avoiding and comms and not held_back:
                r_p = self._shell("goacm_dynamic" if g.moving else "goacm_static", k)[0]
                if not p.r_m < min(r_p, r_d):
                    # nothing in the shell and no avoidance to continue: block (A) says
                    # "outside_shell" whatever the GOACM problem is, so it is not built
                    if g.moving:
                        p.kind, p.velocity = "goacm_dynamic", g.velocity
                    else:
                        p.kind = "goacm_static"
                    p.decision = goacm.block_a(p.r_m, r_d, min(r_p, r_d), None, comms)
                    return
            p.groups = [g if j == near else group(j) for j in range(len(p.r_mins))]
            if g.moving:
                p.kind = "goacm_dynamic"
                p.inter = g.inter
                p.velocity = g.velocity
                p.centre = g.centre if g.centre is not None else self._centre_guess(k, g)
                p.rel_velocity = np.array([v_robot, 0.0]) - g.velocity
                p.own_use = goacm.choose_dynamic(p.inter, p.rel_velocity)
                if mem.avoiding and mem.mode == "goacm_dynamic" and mem.use is not None \
                        and mem.use != p.own_use:
                    psi = math.atan2(p.rel_velocity[1], p.rel_velocity[0])
                    d_keep = abs(wrap_angle(p.inter.angles[p.inter.index(mem.use)] - psi))
                    d_new = abs(wrap_angle(p.inter.angles[p.inter.index(p.own_use)] - psi))
                    if d_new > d_keep - c.switch_hysteresis:
                        p.own_use = mem.use
            else:
                cluster = self._cluster(p.groups, near, self._cluster_gap(k))
                p.kind = "goacm_static"
                p.inter = (p.groups[near].inter if len(cluster) == 1 else
                           goacm.merge_intersections([p.groups[j].inter for j in cluster]))
                p.own_use = goacm.choose_static(p.inter)
                ang = p.inter.angles
                if abs(abs(float(ang[0])) - abs(float(ang[-1]))) < c.side_tie:
                    fut = _future_waypoint(E_form, v_w, w_w, c.side_horizon_s)
                    psi = math.atan2(fut[1], fut[0])
                    d_first = abs(wrap_angle(float(ang[0]) - psi))
                    d_last = abs(wrap_angle(float(ang[-1]) - psi))
                    p.own_use = "first" if d_first <= d_last else "last"
                if mem.avoiding and mem.mode == "goacm_static" and mem.use is not None:
                    p.own_use = mem.use  # latched for the whole manoeuvre
            if not mem.avoiding and mem.last is not None:
                # the obstacle released shortly before: the same encounter, the same side
                k_rel, side, point = mem.last
                if (self._period - k_rel) * self.layout.specs[k].dt < c.encounter_memory_s:
                    here = self._odom_point(k, p.inter.points[int(np.argmin(p.inter.ranges))])
                    if float(np.hypot(*(here - point))) < c.same_obstacle_tol + 0.3:
                        p.own_use, recent = side, True
            anchor = float(p.inter.angles[p.inter.index(p.own_use)])
            th = float(E_form[2])
            ahead = E_form[:2] + c.lookahead_s * v_w * np.array([math.cos(th), math.sin(th)])
            phi = goacm.phi_wd(anchor, ahead)
            r_ps = self._shell("goacm_static", k)[0]
            gap2 = _way_gap2(p.inter.points, ahead, r_ps)
            blocked_start = gap2 < r_ps * r_ps
            blocked = gap2 < (r_ps + c.release_margin) * (r_ps + c.release_margin)
        r_p, _ = self._shell(p.kind, k)
        if held_back:
            # the safety layer has held the robot back from this obstacle before it reached
            # the shell: the obstacle is in the way, GOACM plans around it (ours)
            r_p = max(r_p, p.r_m + 1e-6)
        p.decision = goacm.block_a(p.r_m, r_d, min(r_p, r_d), phi, comms)
        closing = self._closing_in(p)
        if closing and p.decision.reason == "moving_away":
            p.decision = goacm.BlockADecision(True, False, "closing_in")
        p.start = bool(p.decision.start and p.inter is not None)
        if mem.avoiding and comms and p.inter is not None:
            # release (ours): an avoiding robot keeps GOACM while the obstacle is within
            # release_margin beyond r_p and the paper's Case 1 holds (|phi_wd| < pi/2) or it is
            # within r_p + release_margin of the straight way to the formation waypoint
            # (look-ahead): once the way is clear (or the obstacle beyond the band) it goes to
            # its slot without meeting the obstacle again
            if mem.heading0 is not None:
                mem.turned += float(wrap_angle(self._poses[k, 2] - mem.heading0))
                mem.heading0 = float(self._poses[k, 2])
            if abs(mem.turned) > c.max_turn:
                p.start = False  # circling the obstacle: give up this encounter
                p.decision = goacm.BlockADecision(False, False, "orbit")
            elif p.r_m < r_p + c.release_margin and (blocked or closing
                                                      or abs(phi) < math.pi / 2):
                if not p.start:
                    p.decision = goacm.BlockADecision(True, False, "in_the_way")
                p.start = True
            elif p.start or p.decision.reason == "moving_away":
                p.start = False
                p.decision = goacm.BlockADecision(False, False, "way_clear")
        if (p.start and not mem.avoiding and p.decision.reason == "in_shell" and not closing
                and (abs(phi) > math.pi / 2 - c.phi_hysteresis or (recent and not blocked_start))):
            # Case 1 with hysteresis; an obstacle released moments ago (the same encounter)
            # restarts GOACM only while it is in the straight way to the formation waypoint
            p.start = False
            p.decision = goacm.BlockADecision(False, False, "moving_away")
        self._confirm_release(p, mem)
        p.use = p.own_use

    def _confirm_release(self, p: _Plan, mem: _Memory) -> None:
        """Debounce of the release (``release_confirm_s``): an avoiding robot whose release
        condition holds this period gets reason ``release_pending`` and keeps tracking its last
        GOACM waypoint (:meth:`act`) until the condition has held for ``release_confirm_s``,
        the waypoint is reached or behind it; a period in which GOACM runs again in between
        continues the same avoidance. Not for ``orbit`` (the encounter is given up) or when
        nothing is sensed (no obstacle to plan around)."""
        if mem.avoiding and not p.start and p.inter is not None and p.decision is not None \
                and p.decision.reason != "orbit" and self.config.release_confirm_s > 0:
            p.decision = goacm.BlockADecision(False, p.decision.obstacle_free,
                                              "release_pending")

    def _closing_in(self, p: _Plan) -> bool:
        """A moving GOACM obstacle closes in on the robot with a time to contact below
        ``closing_horizon_s`` (see :class:`ExpertConfig`)."""
        horizon = self.config.closing_horizon_s
        if horizon <= 0 or p.kind != "goacm_dynamic" or p.rel_velocity is None:
            return False
        pts = p.inter.points
        near = pts[int(np.argmin(p.inter.ranges))]
        dist = float(np.hypot(near[0], near[1]))
        speed = float(p.rel_velocity @ near) / max(dist, 1e-9)  # robot toward the hit
        gap = max(p.r_m - float(self.hull[p.k]), 0.0)
        return speed > 0.0 and gap < horizon * speed

    def _centre_guess(self, k: int, g: _Group) -> np.ndarray:
        """A moving obstacle without a fitted circle: its centre behind the nearest hit by the
        known radius (or half the group's extent)."""
        radius = self.specs[self.agents[k]].obstacle_radius
        pts = g.inter.points
        if radius is None:
            radius = max(0.5 * float(np.hypot(*(pts[0] - pts[-1]))), 0.1)
        j = int(np.argmin(g.inter.ranges))
        u = pts[j] / max(float(np.hypot(*pts[j])), 1e-9)
        return pts[j] + radius * u

    @staticmethod
    def _cluster(groups: list[_Group], seed: int, gap: float) -> list[int]:
        """Indices of the groups connected to ``seed`` by point gaps below ``gap`` (3.1.3)."""
        members = [seed]
        todo = [seed]
        while todo:
            i = todo.pop()
            a = groups[i].inter.points
            for j, g in enumerate(groups):
                if j in members:
                    continue
                b = g.inter.points
                d2 = (a[:, None, 0] - b[None, :, 0]) ** 2 + (a[:, None, 1] - b[None, :, 1]) ** 2
                if float(d2.min()) < gap * gap:
                    members.append(j)
                    todo.append(j)
        return sorted(members)

    # ----------------------------------------------------------------------- team rule
    def _same_obstacle(self, i: str, n: str, pi: _Plan, pn: _Plan, nb) -> bool:
        spec = self.specs[i]
        if n not in spec.neighbours or pi.inter is None or pn.inter is None:
            return False
        row = nb[spec.neighbours.index(n)]
        if row[3] < 0.5:
            return False
        dx, dy, dth = float(row[0]), float(row[1]), float(row[2])
        cth, sth = math.cos(dth), math.sin(dth)
        pts = pn.inter.points
        px = cth * pts[:, 0] - sth * pts[:, 1] + dx
        py = sth * pts[:, 0] + cth * pts[:, 1] + dy
        a = pi.inter.points
        d2 = (a[:, None, 0] - px[None, :]) ** 2 + (a[:, None, 1] - py[None, :]) ** 2
        return float(d2.min()) < self.config.same_obstacle_tol ** 2

    def _team_rule(self, plans: dict[str, _Plan], neighbours) -> None:
        forced: dict[str, str] = {}
        for i, pi in plans.items():
            if not pi.start:
                continue
            if i in forced:
                pi.use, pi.team_case = forced[i], 3
                continue
            mem_i = self.memory[i]
            if mem_i.avoiding and mem_i.mode == pi.kind and mem_i.use is not None:
                continue  # already avoiding: keeps its choice
            for n, pn in plans.items():
                if n == i or not (self.memory[n].avoiding or pn.start):
                    continue
                nb = neighbours[pi.k]
                if not self._same_obstacle(i, n, pi, pn, nb):
                    continue
                row = nb[self.specs[i].neighbours.index(n)]
                choice = goacm.team_intersection_choice(
                    np.zeros(2), row[:2], n_needs_avoidance=pn.start,
                    n_avoiding=self.memory[n].avoiding, own_choice_i=pi.own_use,
                    obstacle_xy=pi.inter.points.mean(axis=0), heading_n=float(row[2]))
                pi.use, pi.team_case = choice.i, choice.case
                if choice.case == 3 and choice.n is not None:
                    forced[n] = choice.n
                break

    # ----------------------------------------------------------------------- waypoint
    def _goacm_waypoint(self, p: _Plan) -> np.ndarray:
        """GOACM waypoint (14)/(20), body frame, extended along the surface when too close.

        (14)/(20) put the waypoint ``S`` at ``r_s`` from the surface point ``A`` on the safe
        line; when the robot itself is already about ``r_s`` from ``A`` (it starts GOACM at the
        shell ``r_p = r_s``), ``S`` lies at the robot and its direction is meaningless (the
        deadlock of Fig. 6 in general form). If ``|S| < min_step`` or ``S`` is behind the robot
        the waypoint is moved along the surface direction past ``A`` (static: the line
        ``A_2 -> A_1``; a single measured line or a circle: the tangent at ``A`` on the side of
        the +- of (14)/(20)) until it is ``min_step`` away; if it is then still behind the
        robot (the robot is closer than ``r_s`` to the surface), the waypoint is ``min_step``
        along that surface direction from the robot itself, shifted by ``r_s - r_m`` away from
        the nearest sensed point. Its heading is the direction of ``OS`` as in (14)/(20).
        """
        eps = self.config.epsilon
        _, r_s = self._shell(p.kind, p.k)
        if p.kind == "goacm_dynamic":
            sol = goacm.dynamic_solution(p.inter, p.centre, p.use, r_s, eps)
            A = p.inter.points[sol.anchor]
            w = A - sol.center
            tangent = np.array([-w[1], w[0]])
            if float(tangent @ A) < 0:
                tangent = -tangent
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
        return S

    def _cruise_speed(self, p: _Plan, E_form, v_w, w_w) -> float:
        """GOACM waypoint speed (m/s). Static obstacle: the formation's catch-up pace
        (``tracking.cruise_speed``) clipped to ``[cruise_speed_min, v_cap]``, ``v_cap =
        min(v_max, cruise_speed_max, clearance_speed w_max (r_a - body_radius))`` with ``r_a``
        the shortest range within ``clearance_sector`` of the heading (no cap without a hit
        there: a robot passing along or leaving an obstacle need not slow down). Moving
        obstacle (15)-(20): ``min(v_max, cruise_speed_max)``: slowing down next to an
        approaching obstacle gets the robot hit (the paper moves ``r_wp`` per 0.2 s step)."""
        spec = self.specs[self.agents[p.k]]
        c = self.config
        hi = spec.v_max if c.cruise_speed_max is None else min(spec.v_max, c.cruise_speed_max)
        if p.kind == "goacm_dynamic":
            return hi
        if c.clearance_speed is not None:
            ahead = [float(g.inter.ranges[np.abs(g.inter.angles) < c.clearance_sector].min())
                     for g in p.groups if np.any(np.abs(g.inter.angles) < c.clearance_sector)]
            if ahead:  # an obstacle ahead of the robot: turn radius no larger than its gap
                clear = min(ahead) - spec.body_radius
                hi = min(hi, max(c.clearance_speed * spec.w_max * clear, c.cruise_speed_min))
        return cruise_speed(E_form, v_w, w_w, c.tracking.kinematic, c.cruise_speed_min, hi)

    # ----------------------------------------------------------------------- acting
    def act(self, observations, infos=None) -> dict[str, np.ndarray]:
        """One control period for every agent of this policy present in ``observations``."""
        present = [a for a in self.agents if a in observations]
        if not present:
            return {}
        c = self.config
        L = self.layout
        ob = L.parse(observations)
        st = self.stack
        poses = st.observe(ob.wheel_vel)
        self._poses = poses
        self._period += 1
        E_form = (self.predictor.predict(ob.E_q, ob.v_w, ob.w_w, ob.comms)
                  if c.predict_on_comms_loss else ob.E_q.copy())
        x, y, labels, plan_labels, vel, moving, centres = self._perceive(ob, poses, E_form)
        v_robot = 0.5 * st.params.r * (ob.wheel_vel[:, 0] + ob.wheel_vel[:, 1])

        plans: dict[str, _Plan] = {}
        for k, a in enumerate(self.agents):
            if a not in observations:
                continue
            mem = self.memory[a]
            if not (mem.avoiding or np.any(plan_labels[k] >= 0) or not ob.comms[k]):
                continue  # nothing to plan: formation tracking
            r_mins = self._group_ranges(ob.ranges[k], plan_labels[k])
            p = _Plan(k, r_mins, min(r_mins, default=L.r_d))

            def group(g, k=k):
                return self._group(k, g, ob.ranges, plan_labels, x, y, vel, moving, labels)

            self._candidate(p, mem, group, E_form[k], float(ob.v_w[k]), float(ob.w_w[k]),
                            float(v_robot[k]), bool(ob.comms[k]))
            plans[a] = p
        self._team_rule(plans, ob.neighbours)

        E_q, v_ref, w_ref, v_hi, K2, adapt = st.formation_inputs(E_form, ob.v_w, ob.w_w, L.l,
                                                                L.beta)
        cruise = {}
        for a, p in plans.items():
            k = p.k
            mem = self.memory[a]
            if p.start:
                S = self._goacm_waypoint(p)
                ca, sa = math.cos(poses[k, 2]), math.sin(poses[k, 2])
                xy = np.array([ca * S[0] - sa * S[1] + poses[k, 0],
                               sa * S[0] + ca * S[1] + poses[k, 1]])
                if mem.avoiding and mem.held is not None and mem.mode == p.kind \
                        and c.smooth_s > 0:
                    al = min(1.0, L.specs[k].dt / c.smooth_s)
                    xy = (1.0 - al) * mem.held + al * xy
                mem.held, mem.held_steps = xy, 0
                if not mem.avoiding:
                    mem.heading0, mem.turned = float(self._poses[k, 2]), 0.0
                mem.avoiding, mem.mode, mem.use = True, p.kind, p.use
                mem.near = self._odom_point(k, p.inter.points[int(np.argmin(p.inter.ranges))])
            elif mem.avoiding and mem.held is not None and p.decision is not None \
                    and p.decision.reason in ("outside_shell", "nothing_sensed",
                                              "release_pending"):
                # hold the last GOACM waypoint (hold_max_s; release_confirm_s while a release
                # waits for confirmation) until it is reached or behind the robot
                mem.held_steps += 1
                body = self._to_body(poses[k], mem.held)
                limit = (max(c.hold_max_s, c.release_confirm_s)
                         if p.decision.reason == "release_pending" else c.hold_max_s)
                if (float(np.hypot(*body)) < c.reach_tol or body[0] <= 0.0
                        or mem.held_steps * L.specs[k].dt >= limit):
                    mem.release(self._period)
            else:
                mem.release(self._period)
            if mem.avoiding:
                body = self._to_body(poses[k], mem.held)
                v_c = self._cruise_speed(p, E_form[k], float(ob.v_w[k]), float(ob.w_w[k]))
                E_q[k] = (body[0], body[1], math.atan2(body[1], body[0]))
                v_ref[k], w_ref[k] = pursuit_inputs(body, v_c, L.specs[k].w_max)
                v_hi[k], K2[k], adapt[k] = v_c, c.tracking.kinematic.K2, False
                cruise[a] = v_c
        for a, mem in self.memory.items():  # agents without a plan this period
            if a in observations and a not in plans and mem.avoiding:
                mem.release(self._period)

        v_f, w_f = st.kinematic(E_q, v_ref, w_ref, v_hi, K2)
        nominal = (v_f.copy(), w_f.copy())
        active = np.zeros(len(self.agents), dtype=bool)
        if self.safety is not None:
            points = np.stack([x, y], -1)
            v_f, w_f, active = self.safety.filter(v_f, w_f, v_robot, points, labels >= 0, vel)
            adapt = adapt & ~active
            held = active & ~np.array([self.memory[a].avoiding for a in self.agents])
            self._held_back = np.where(held, self._held_back + 1, 0)
        actions = st.finish(v_f, w_f, E_q, ob.wheel_vel, K2, adapt)

        out: dict[str, np.ndarray] = {}
        for k, a in enumerate(self.agents):
            if a not in observations:
                continue
            out[a] = actions[k]
            self._raw[a] = (k, plans.get(a), bool(ob.comms[k]), labels, vel, ob.ranges,
                            cruise.get(a), nominal, bool(active[k]))
        return out

    def _odom_point(self, k: int, body_xy) -> np.ndarray:
        """A body-frame point of follower ``k`` in its odometry frame (this period)."""
        q = self._poses[k]
        c, s = math.cos(q[2]), math.sin(q[2])
        return np.array([c * body_xy[0] - s * body_xy[1] + q[0],
                         s * body_xy[0] + c * body_xy[1] + q[1]])

    @staticmethod
    def _to_body(pose, xy) -> np.ndarray:
        c, s = math.cos(pose[2]), math.sin(pose[2])
        dx, dy = xy[0] - pose[0], xy[1] - pose[1]
        return np.array([c * dx + s * dy, -s * dx + c * dy])

    def _diag_of(self, k, p, comms, labels, vel, ranges, cruise, nominal, active) -> dict:
        a = self.agents[k]
        mem = self.memory[a]
        st = self.stack
        hit = labels[k] >= 0
        nearest_velocity = None
        if np.any(hit):
            j = int(np.argmin(np.where(hit, ranges[k], np.inf)))
            nearest_velocity = vel[k, j].copy()
        obstacle_velocity = None
        if p is not None and p.kind == "goacm_dynamic" and p.velocity is not None:
            obstacle_velocity = p.velocity.copy()
        return {
            "avoiding": bool(mem.avoiding),
            "mode": mem.mode,
            "goacm_waypoint": st.E_q[k].copy() if mem.avoiding else None,
            "tracking_error": st.E_q[k].copy(),
            "velocity_error": st.E_c[k].copy(),
            "intersection": mem.use if mem.avoiding else None,
            "reason": None if p is None or p.decision is None else p.decision.reason,
            "team_case": p.team_case if p is not None and p.start else None,
            "r_m": float(self.layout.r_d if p is None else p.r_m),
            "comms": comms,
            "obstacle_velocity": obstacle_velocity,
            "nearest_velocity": nearest_velocity,
            "command": np.array([st.v_f[k], st.w_f[k]]),
            "nominal_command": np.array([nominal[0][k], nominal[1][k]]),
            "safety_active": active,
            "cruise_speed": cruise,
        }


def _way_gap2(points, target, occupied: float) -> float:
    """How far an obstacle (body-frame ``points`` ``(m, 2)``) is from the straight way from
    the robot to ``target``: the smallest squared distance (m^2) from the segment of a point
    ahead along it (beyond 2 % of it); inf when no point is ahead, when the target is at the
    robot, or when the target itself is within ``occupied`` (m) of a point (a target on or
    next to the obstacle cannot be reached anyway: the way is then not "blocked"). The way
    is blocked at clearance ``clear`` when the result is below ``clear * clear``."""
    t = np.asarray(target, dtype=float)[:2]
    L2 = float(t @ t)
    if L2 < 1e-12:
        return math.inf
    dt = points - t
    if float(np.min(dt[:, 0] ** 2 + dt[:, 1] ** 2)) < occupied * occupied:
        return math.inf
    u = (points @ t) / L2
    d = points - np.minimum(u, 1.0)[:, None] * t
    ahead = (u > 0.02) & (u <= 1.0)
    if not np.any(ahead):
        return math.inf
    return float(np.min((d[:, 0] ** 2 + d[:, 1] ** 2)[ahead]))


def _future_waypoint(E_form, v_w: float, w_w: float, T: float) -> np.ndarray:
    """Body-frame formation waypoint ``T`` (s) ahead along (21)-(23): an arc of speed ``v_w``
    and turn rate ``w_w`` from the current waypoint pose ``E_form``."""
    th = float(E_form[2])
    if abs(w_w) < 1e-6:
        step = v_w * T * np.array([math.cos(th), math.sin(th)])
    else:
        step = (v_w / w_w) * np.array([math.sin(th + w_w * T) - math.sin(th),
                                       -math.cos(th + w_w * T) + math.cos(th)])
    return E_form[:2] + step


register_policy("expert", ExpertPolicy.from_env)
register_policy("goacm", lambda env, agents: ExpertPolicy.from_env(env, agents, PAPER_PURE))
