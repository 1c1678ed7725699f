"""Scenario configuration: frozen dataclasses read strictly with :mod:`formation_marl.configio`.

A :class:`ScenarioConfig` fully describes one simulated world: the robots (paper eq. (7)
parameters via a preset or explicit values), the range finder (Section 2.3), the leader's scripted
reference (eq. (42) by default), the followers' formation links (eq. (8): ``l``, ``beta``) and
shells (``r_p``, ``r_s``, Section 3), the obstacles (static circles / boxes / polygons, moving
obstacles on eqs. (43)-(44), sinusoids or piecewise paths), arena walls, disturbances
(Section 5: ``|tau_d| <= 3`` N m), communication and the control period with physics substeps.

All values are SI (m, s, rad, kg, N m) unless a field name says otherwise (``fov_deg``).
Build from YAML with ``configio.from_mapping(ScenarioConfig, data)`` or, more conveniently,
:func:`formation_marl.sim.scenarios.load_scenario`. Unknown keys, wrong types and out-of-range
values raise :class:`~formation_marl.configio.ConfigError` naming the field, e.g.
``followers[1].l: -1.0 is outside the allowed range (0.0, inf]``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from formation_marl.configio import ConfigError, bounds, from_mapping, to_dict
from formation_marl.core import trajectories as tr

_POS = bounds(0.0, None, lo_open=True)
_NONNEG = bounds(0.0, None)
_ANGLE = bounds(-2.0 * math.pi, 2.0 * math.pi)

#: Longest physics substep allowed (s). The semi-implicit Euler integration of the rigid bodies and
#: the post-step no-slip projection are validated at this step (docs/scenarios.md).
MAX_SUBSTEP_S = 0.005


# --------------------------------------------------------------------------- trajectories
@dataclass(frozen=True)
class SegmentConfig:
    """One straight piece of a piecewise path (:class:`formation_marl.core.trajectories.Segment`):
    move along ``heading`` (rad) starting at ``speed`` (m/s) with constant ``accel`` (m/s^2) for
    ``duration`` (s)."""

    duration: float = field(metadata=_POS)
    heading: float = field(default=0.0, metadata=_ANGLE)
    speed: float = 0.0
    accel: float = 0.0


_TRAJ_FIELDS: dict[str, tuple[str, ...]] = {
    "static": ("x0", "y0"),
    "linear": ("x0", "y0", "vx", "vy"),
    "sinusoid": ("x0", "y0", "vx", "amplitude", "omega", "phase", "heading"),
    "piecewise": ("x0", "y0", "segments"),
}


@dataclass(frozen=True)
class TrajectoryConfig:
    """A scripted planar trajectory (leader reference or moving obstacle centre).

    ``kind`` selects the class in :mod:`formation_marl.core.trajectories`; only that kind's
    fields may be set (the others stay ``null``):

    * ``static``: ``x0, y0`` (m) -> :class:`~formation_marl.core.trajectories.Stationary`.
    * ``linear``: ``x0, y0`` (m), ``vx, vy`` (m/s) -> ``Linear`` (eqs. (43)-(44)).
    * ``sinusoid``: ``x0, y0`` (m), ``vx`` (m/s), ``amplitude`` (m), ``omega`` (rad/s),
      ``phase`` (rad), ``heading`` (rad) -> ``Sinusoid``; the defaults are eq. (42):
      ``x = 0.38 t, y = 1.5 sin(0.18 t)``.
    * ``piecewise``: ``x0, y0`` (m), ``segments`` -> ``Piecewise`` (Fig. 31's 180-degree turn).
    """

    kind: Literal["sinusoid", "linear", "piecewise", "static"] = "sinusoid"
    x0: float | None = None
    y0: float | None = None
    vx: float | None = None
    vy: float | None = None
    amplitude: float | None = None
    omega: float | None = None
    phase: float | None = None
    heading: float | None = None
    segments: tuple[SegmentConfig, ...] | None = None

    def __post_init__(self) -> None:
        allowed = _TRAJ_FIELDS[self.kind]
        for name in ("x0", "y0", "vx", "vy", "amplitude", "omega", "phase", "heading",
                     "segments"):
            if name not in allowed and getattr(self, name) is not None:
                raise ConfigError(f"{name}: not used by trajectory kind {self.kind!r} "
                                  f"(allowed fields: {list(allowed)})")
        if self.kind == "piecewise" and not self.segments:
            raise ConfigError("segments: a piecewise trajectory needs at least one segment")

    def build(self) -> tr.Trajectory:
        """The :mod:`formation_marl.core.trajectories` object this config describes."""
        x0 = 0.0 if self.x0 is None else self.x0
        y0 = 0.0 if self.y0 is None else self.y0
        if self.kind == "static":
            return tr.Stationary(x0=x0, y0=y0)
        if self.kind == "linear":
            return tr.Linear(x0=x0, y0=y0, vx=self.vx or 0.0, vy=self.vy or 0.0)
        if self.kind == "sinusoid":
            d = tr.Sinusoid()
            return tr.Sinusoid(
                vx=d.vx if self.vx is None else self.vx,
                amplitude=d.amplitude if self.amplitude is None else self.amplitude,
                omega=d.omega if self.omega is None else self.omega,
                x0=x0, y0=y0,
                phase=d.phase if self.phase is None else self.phase,
                heading=d.heading if self.heading is None else self.heading)
        return tr.Piecewise(x0=x0, y0=y0, segments=tuple(
            tr.Segment(duration=s.duration, heading=s.heading, speed=s.speed, accel=s.accel)
            for s in self.segments or ()))


# --------------------------------------------------------------------------- robot / sensor
@dataclass(frozen=True)
class RobotParamsConfig:
    """Explicit eq. (7) parameters (see :class:`formation_marl.core.robot.RobotParams`)."""

    b: float = field(metadata=_POS)
    d: float = field(metadata=_NONNEG)
    r: float = field(metadata=_POS)
    m_c: float = field(metadata=_POS)
    m_w: float = field(metadata=_POS)
    I_c: float = field(metadata=_POS)
    I_w: float = field(metadata=_POS)
    I_m: float = field(metadata=_POS)


@dataclass(frozen=True)
class RobotConfig:
    """The (homogeneous) robots: eq. (7) parameters, torque limit and collision hull.

    Attributes:
        preset: ``paper_sim`` (Section 5 robot), ``paper_experiment`` (Section 6.1 robot) or
            ``custom`` (then ``params`` is required).
        params: explicit parameters, only with ``preset: custom``.
        tau_max: per-wheel torque limit (N m); commands are clipped to ``[-tau_max, tau_max]``.
        body_radius: radius (m) of the circular collision hull centred on the axle midpoint M.
    """

    preset: Literal["paper_sim", "paper_experiment", "custom"] = "paper_sim"
    params: RobotParamsConfig | None = None
    tau_max: float = field(default=10.0, metadata=_POS)
    body_radius: float = field(default=0.2, metadata=_POS)

    def __post_init__(self) -> None:
        if self.preset == "custom" and self.params is None:
            raise ConfigError("params: required when preset is 'custom'")
        if self.preset != "custom" and self.params is not None:
            raise ConfigError(f"params: only allowed with preset 'custom' (got preset "
                              f"{self.preset!r})")

    def robot_params(self):
        """The :class:`formation_marl.core.robot.RobotParams` of this config."""
        from formation_marl.core import robot

        if self.preset == "paper_sim":
            return robot.PAPER_SIM_ROBOT
        if self.preset == "paper_experiment":
            return robot.PAPER_EXPERIMENT_ROBOT
        p = self.params
        return robot.RobotParams(b=p.b, d=p.d, r=p.r, m_c=p.m_c, m_w=p.m_w, I_c=p.I_c,
                                 I_w=p.I_w, I_m=p.I_m)


@dataclass(frozen=True)
class SensorConfig:
    """Onboard range finder (Section 2.3, Fig. 3/4): ``n_rays`` rays spread over ``fov_deg``
    (body frame, centred on the heading), maximum range ``max_range`` = ``r_d`` (m). Optional
    Gaussian range noise (std, m, on hits) and per-ray dropout probability (a dropped ray reads
    ``max_range``); both default off, as the paper's sensor is noiseless."""

    n_rays: int = field(default=32, metadata=bounds(1, 4096))
    fov_deg: float = field(default=360.0, metadata=bounds(0.0, 360.0, lo_open=True))
    max_range: float = field(default=1.5, metadata=_POS)
    noise_std: float = field(default=0.0, metadata=_NONNEG)
    dropout_prob: float = field(default=0.0, metadata=bounds(0.0, 1.0))

    def ray_angles(self) -> np.ndarray:
        """Body-frame ray angles (rad, ascending). A full circle uses ``-pi + 2 pi k / n``;
        a partial field of view spans ``[-fov/2, fov/2]`` with both ends included."""
        n = self.n_rays
        if self.fov_deg >= 360.0:
            return -math.pi + 2.0 * math.pi * np.arange(n) / n
        if n == 1:
            return np.zeros(1)
        half = math.radians(self.fov_deg) / 2.0
        return np.linspace(-half, half, n)


# --------------------------------------------------------------------------- agents
@dataclass(frozen=True)
class LeaderConfig:
    """The leader ``R_0``: a kinematic body that follows ``trajectory`` exactly (Section 5).

    ``v_max`` (m/s) and ``w_max`` (rad/s) bound the reference (checked over the episode)."""

    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    v_max: float = field(default=1.0, metadata=_POS)
    w_max: float = field(default=math.pi / 2, metadata=_POS)


@dataclass(frozen=True)
class FollowerConfig:
    """One follower ``R_i``: formation link of eq. (8) and its limits.

    Attributes:
        leader: its formation leader ``R_{i-1}``: ``"leader"`` or an earlier follower's name.
        l: desired distance ``l_i0`` (m).
        beta: desired bearing ``beta_i0`` (rad).
        initial_pose: ``(x, y, theta)`` of the axle midpoint M at t = 0 (m, m, rad).
        v_max: linear velocity constraint (m/s).
        w_max: angular velocity constraint (rad/s).
        r_p: protected-shell radius (m), Section 3 / Fig. 4.
        r_s: safe-line length (m), Section 3.1.1; the paper requires ``r_s >= r_p``.
    """

    l: float = field(metadata=_POS)
    beta: float = field(metadata=bounds(-math.pi, math.pi))
    initial_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
    leader: str = "leader"
    v_max: float = field(default=1.1, metadata=_POS)
    w_max: float = field(default=math.pi / 2, metadata=_POS)
    r_p: float = field(default=0.35, metadata=_POS)
    r_s: float = field(default=0.35, metadata=_POS)

    def __post_init__(self) -> None:
        if self.r_s < self.r_p:
            raise ConfigError(f"r_s: {self.r_s!r} must be >= r_p {self.r_p!r} (Section 3.1.1)")


# --------------------------------------------------------------------------- environment
@dataclass(frozen=True)
class ObstacleConfig:
    """A static or moving obstacle.

    Attributes:
        shape: ``circle`` (``radius``), ``box`` (``size = (width, height)``) or ``polygon``
            (``vertices``: convex, relative to ``position``, counter-clockwise or clockwise).
        position: centre (m) for a static obstacle; omit it when ``motion`` is given.
        radius: circle radius (m).
        size: box (width along x, height along y) before rotation (m).
        vertices: polygon vertices relative to ``position`` (m), at least 3.
        angle: rotation of a box / polygon (rad, CCW).
        motion: scripted trajectory of the centre (absolute coordinates); ``null`` = static.
        label: free text for plots and logs.
    """

    shape: Literal["circle", "box", "polygon"] = "circle"
    position: tuple[float, float] | None = None
    radius: float | None = field(default=None, metadata=_POS)
    size: tuple[float, float] | None = field(default=None, metadata=_POS)
    vertices: tuple[tuple[float, float], ...] | None = None
    angle: float = field(default=0.0, metadata=_ANGLE)
    motion: TrajectoryConfig | None = None
    label: str = ""

    def __post_init__(self) -> None:
        need = {"circle": "radius", "box": "size", "polygon": "vertices"}[self.shape]
        for name in ("radius", "size", "vertices"):
            value = getattr(self, name)
            if name == need and value is None:
                raise ConfigError(f"{name}: required for shape {self.shape!r}")
            if name != need and value is not None:
                raise ConfigError(f"{name}: not used by shape {self.shape!r} (it needs {need})")
        if self.motion is None and self.position is None:
            raise ConfigError("position: required for a static obstacle (no motion given)")
        if self.motion is not None and self.position is not None:
            raise ConfigError("position: omit it for a moving obstacle; motion gives the centre")
        if self.shape == "polygon":
            v = np.asarray(self.vertices, dtype=float)
            if len(v) < 3:
                raise ConfigError(f"vertices: a polygon needs at least 3 vertices, got {len(v)}")
            e = np.roll(v, -1, axis=0) - v
            cross = e[:, 0] * np.roll(e[:, 1], -1) - e[:, 1] * np.roll(e[:, 0], -1)
            area = 0.5 * float(np.sum(v[:, 0] * np.roll(v[:, 1], -1)
                                      - np.roll(v[:, 0], -1) * v[:, 1]))
            if abs(area) < 1e-9:
                raise ConfigError("vertices: polygon has zero area")
            if not (np.all(cross >= -1e-12) or np.all(cross <= 1e-12)):
                raise ConfigError("vertices: polygon must be convex")

    @property
    def is_moving(self) -> bool:
        return self.motion is not None

    def local_vertices(self) -> np.ndarray | None:
        """Box / polygon vertices in the obstacle frame, before ``angle`` rotation (m)."""
        if self.shape == "box":
            w, h = self.size
            return np.array([[-w / 2, -h / 2], [w / 2, -h / 2], [w / 2, h / 2], [-w / 2, h / 2]])
        if self.shape == "polygon":
            return np.asarray(self.vertices, dtype=float)
        return None

    def bounding_radius(self) -> float:
        """Radius (m) of the smallest origin-centred circle containing the shape."""
        if self.shape == "circle":
            return float(self.radius)
        return float(np.max(np.hypot(*self.local_vertices().T)))

    def centre(self, t: float = 0.0) -> np.ndarray:
        """Centre (m) at time ``t`` (s)."""
        if self.motion is None:
            return np.asarray(self.position, dtype=float)
        return np.asarray(self.motion.build().position(t), dtype=float)


@dataclass(frozen=True)
class ArenaConfig:
    """Rectangular field ``bounds = (xmin, xmax, ymin, ymax)`` (m); ``walls`` adds static wall
    segments on its border (robot-wall contacts are counted)."""

    bounds: tuple[float, float, float, float] | None = None
    walls: bool = False

    def __post_init__(self) -> None:
        if self.walls and self.bounds is None:
            raise ConfigError("bounds: required when walls is true")
        if self.bounds is not None:
            xmin, xmax, ymin, ymax = self.bounds
            if not (xmin < xmax and ymin < ymax):
                raise ConfigError(f"bounds: need xmin < xmax and ymin < ymax, got {self.bounds}")


@dataclass(frozen=True)
class DisturbanceConfig:
    """Bounded wheel-torque disturbance ``tau_d`` of eq. (7) (Assumption 1), drawn from the env's
    generator once per control period per follower wheel and held (zero-order hold).

    ``uniform``: ``U[-max_torque, max_torque]``; ``gaussian``: ``N(0, (max_torque/3)^2)`` clipped
    to ``+-max_torque``. ``max_torque = 0`` (default) disables it; Section 5 uses 3 N m."""

    kind: Literal["uniform", "gaussian"] = "uniform"
    max_torque: float = field(default=0.0, metadata=_NONNEG)


@dataclass(frozen=True)
class CommsConfig:
    """Leader links. A follower's link to its formation leader is up when the two are at most
    ``range_m`` (m) apart and, if a loss window ``[loss_start_s, loss_end_s)`` (s) is set, the
    follower is not listed in ``loss_followers`` while it is active."""

    range_m: float = field(default=100.0, metadata=_POS)
    loss_start_s: float | None = field(default=None, metadata=_NONNEG)
    loss_end_s: float | None = field(default=None, metadata=_NONNEG)
    loss_followers: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if (self.loss_start_s is None) != (self.loss_end_s is None):
            raise ConfigError("loss_end_s: loss_start_s and loss_end_s must be given together")
        if self.loss_start_s is not None:
            if self.loss_end_s <= self.loss_start_s:
                raise ConfigError(f"loss_end_s: {self.loss_end_s!r} must be > loss_start_s "
                                  f"{self.loss_start_s!r}")
            if not self.loss_followers:
                raise ConfigError("loss_followers: name the followers whose link is cut")


@dataclass(frozen=True)
class RewardWeights:
    """Weights (>= 0) of the env's reward terms: formation error, collision, shell intrusion
    (obstacle inside ``r_p``), control effort (torque)."""

    formation: float = field(default=1.0, metadata=_NONNEG)
    collision: float = field(default=10.0, metadata=_NONNEG)
    intrusion: float = field(default=1.0, metadata=_NONNEG)
    effort: float = field(default=0.001, metadata=_NONNEG)


# --------------------------------------------------------------------------- scenario
def _int_or_none(value: Any, minimum: int) -> bool:
    return value is None or (isinstance(value, (int, np.integer))
                             and not isinstance(value, (bool, np.bool_)) and value >= minimum)


def check_count(value: Any, where: str, minimum: int = 1, allow_none: bool = False) -> int | None:
    """``value`` as an ``int``: an integer >= ``minimum`` (or ``None`` when ``allow_none``),
    else a :class:`ValueError` naming ``where``, the value and the allowed values. The integer
    rule of every entry point's counts (episodes, jobs, step caps)."""
    if value is None and allow_none:
        return None
    if value is None or not _int_or_none(value, minimum):
        allowed = f"an integer >= {minimum}" + (" or None" if allow_none else "")
        raise ValueError(f"{where}: {value!r} must be {allowed}")
    return int(value)


def check_seed(seed: Any, where: str = "seed", allow_none: bool = True) -> int | None:
    """``seed`` as an ``int`` (or ``None``): an integer >= 0, or ``None`` when
    ``allow_none``, else a :class:`ValueError` naming ``where``, the value and the allowed
    values."""
    if (seed is None and not allow_none) or not _int_or_none(seed, 0):
        allowed = "None or an integer >= 0" if allow_none else "an integer >= 0"
        raise ValueError(f"{where}: {seed!r} is not allowed; expected {allowed}")
    return None if seed is None else int(seed)


def check_max_cycles(value: Any, where: str = "max_cycles") -> int | None:
    """``value`` as an ``int`` (or ``None``): ``None`` or an integer >= 1 (episode steps), else
    a :class:`ValueError` naming ``where``. The one rule every caller that takes an episode
    length applies (``ScenarioConfig.max_cycles`` has the same bounds)."""
    return check_count(value, where, minimum=1, allow_none=True)


def follower_name(i: int) -> str:
    """Name of the ``i``-th follower (0-based): ``follower_i``."""
    return f"follower_{i}"


@dataclass(frozen=True)
class ScenarioConfig:
    """One complete world description (see module docstring and ``docs/scenarios.md``).

    Attributes (beyond the nested configs):
        control_dt: control period (s): one env step, torques held constant. The paper's 0.2 s
            makes the torque loop of eq. (40) diverge (``K_d = 0.5`` against the translational
            mode of ``Mbar``), so the default is 0.02 s.
        substeps: physics substeps per control period; ``control_dt / substeps`` must be
            <= :data:`MAX_SUBSTEP_S` (0.005 s).
        max_cycles: episode length in control periods (the env truncates there).
        seed_jitter: half-width (m) of the uniform jitter added to each follower's initial x, y.
        seed_jitter_theta: half-width (rad) of the jitter added to each follower's heading.
        enforce_velocity_limits: clip each follower's (v, w) to its (v_max, w_max) after every
            substep (a motor speed limit); torques remain the only input.
        terminate_on_collision: the env ends an episode at a follower's first contact.
    """

    name: str = "unnamed"
    version: int = field(default=1, metadata=bounds(1, None))
    description: str = ""
    robot: RobotConfig = field(default_factory=RobotConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    leader: LeaderConfig = field(default_factory=LeaderConfig)
    followers: tuple[FollowerConfig, ...] = ()
    obstacles: tuple[ObstacleConfig, ...] = ()
    arena: ArenaConfig = field(default_factory=ArenaConfig)
    disturbance: DisturbanceConfig = field(default_factory=DisturbanceConfig)
    comms: CommsConfig = field(default_factory=CommsConfig)
    control_dt: float = field(default=0.02, metadata=bounds(0.0, 1.0, lo_open=True))
    substeps: int = field(default=4, metadata=bounds(1, 10000))
    max_cycles: int = field(default=2000, metadata=bounds(1, None))
    seed_jitter: float = field(default=0.0, metadata=_NONNEG)
    seed_jitter_theta: float = field(default=0.0, metadata=bounds(0.0, math.pi))
    enforce_velocity_limits: bool = True
    terminate_on_collision: bool = False
    reward: RewardWeights = field(default_factory=RewardWeights)

    def __post_init__(self) -> None:
        if not self.followers:
            raise ConfigError("followers: at least one follower is required")
        names = self.follower_names
        for i, f in enumerate(self.followers):
            allowed = ("leader",) + names[:i]
            if f.leader not in allowed:
                raise ConfigError(f"followers[{i}].leader: {f.leader!r} is not one of "
                                  f"{list(allowed)} (the leader or an earlier follower)")
            if self.sensor.max_range < f.r_p:
                raise ConfigError(f"sensor.max_range: {self.sensor.max_range!r} m is shorter "
                                  f"than followers[{i}].r_p {f.r_p!r} m")
        h = self.control_dt / self.substeps
        if h > MAX_SUBSTEP_S * (1.0 + 1e-9):
            raise ConfigError(f"substeps: control_dt / substeps = {h:.4g} s exceeds the "
                              f"{MAX_SUBSTEP_S} s physics step limit; use substeps >= "
                              f"{math.ceil(self.control_dt / MAX_SUBSTEP_S - 1e-9)}")
        for name in self.comms.loss_followers:
            if name not in names:
                raise ConfigError(f"comms.loss_followers: {name!r} is not one of {list(names)}")
        if self.arena.bounds is not None:
            xmin, xmax, ymin, ymax = self.arena.bounds
            for i, f in enumerate(self.followers):
                x, y = f.initial_pose[:2]
                if not (xmin < x < xmax and ymin < y < ymax):
                    raise ConfigError(f"followers[{i}].initial_pose: ({x}, {y}) lies outside "
                                      f"arena.bounds {self.arena.bounds}")
        self._check_leader_limits()
        self._check_layout()

    def _check_leader_limits(self) -> None:
        traj = self.leader.trajectory.build()
        horizon = self.max_cycles * self.control_dt
        for t in np.linspace(0.0, horizon, 201):
            v, w = traj.unicycle(float(t))
            if v > self.leader.v_max * (1 + 1e-9):
                raise ConfigError(f"leader.v_max: reference speed {v:.4g} m/s at t = {t:.4g} s "
                                  f"exceeds leader.v_max {self.leader.v_max!r}")
            if abs(w) > self.leader.w_max * (1 + 1e-9):
                raise ConfigError(f"leader.w_max: reference turn rate {w:.4g} rad/s at t = "
                                  f"{t:.4g} s exceeds leader.w_max {self.leader.w_max!r}")

    def _check_layout(self) -> None:
        """Reject worlds that cannot start: two robots' hulls overlapping at t = 0 (a follower
        on the leader or on another follower), an obstacle on a start pose (within the hull
        radius plus the start jitter ``seed_jitter``, both axes), or two obstacles overlapping
        at t = 0. Each error names the items (``obstacles[i]``, ``followers[j].initial_pose``,
        ``leader``) and the distances."""
        from formation_marl.sim.geometry import obstacle_gap, surface_distance

        hull = self.robot.body_radius
        x0, y0, _ = self.leader.trajectory.build().pose(0.0)
        starts = [("leader (trajectory at t = 0)", np.array([x0, y0]), 0.0)]
        reach = self.seed_jitter * math.sqrt(2.0)
        starts += [(f"followers[{i}].initial_pose", np.asarray(f.initial_pose[:2], dtype=float),
                    reach) for i, f in enumerate(self.followers)]
        for j, (name_j, p_j, r_j) in enumerate(starts):
            for name_i, p_i, r_i in starts[:j]:
                d = float(np.hypot(*(p_j - p_i)))
                need = 2.0 * hull + r_i + r_j
                if d < need:
                    raise ConfigError(f"{name_j}: the robot starts on {name_i} (centres "
                                      f"{d:.3g} m apart; two hulls of radius {hull} m"
                                      f"{' plus the start jitter' if r_i + r_j else ''} need "
                                      f">= {need:.3g} m)")
        for k, o in enumerate(self.obstacles):
            label = f"obstacles[{k}]" + (f" ({o.label!r})" if o.label else "")
            for name, p, r in starts:
                gap = float(surface_distance(o, p, 0.0))
                if gap < hull + r:
                    raise ConfigError(f"{label}: lies on the start pose of {name} ({gap:.3g} m "
                                      f"from its centre at t = 0; the hull of radius {hull} m"
                                      f"{' plus the start jitter' if r else ''} needs "
                                      f">= {hull + r:.3g} m)")
            for m in range(k):
                gap = obstacle_gap(o, self.obstacles[m], 0.0)
                if gap < -1e-9:
                    raise ConfigError(f"{label}: overlaps obstacles[{m}] at t = 0 (by "
                                      f"{-gap:.3g} m); move one of them or merge them into a "
                                      f"polygon")

    @property
    def follower_names(self) -> tuple[str, ...]:
        """``("follower_0", "follower_1", ...)`` in config order."""
        return tuple(follower_name(i) for i in range(len(self.followers)))

    @property
    def substep_dt(self) -> float:
        """Physics step (s) = ``control_dt / substeps``."""
        return self.control_dt / self.substeps

    def follower(self, name: str) -> FollowerConfig:
        """The config of follower ``name`` (``follower_i``)."""
        try:
            return self.followers[self.follower_names.index(name)]
        except ValueError:
            raise KeyError(f"unknown follower {name!r}; followers: "
                           f"{list(self.follower_names)}") from None

    def to_dict(self) -> dict[str, Any]:
        """Plain mapping (YAML-ready) that ``from_mapping`` reads back to an equal config."""
        return to_dict(self)

    def with_overrides(self, **dotted: Any) -> ScenarioConfig:
        """A copy with fields replaced by dotted paths, re-validated.

        Keys are dotted (pass them as ``**{"sensor.n_rays": 64}``) or use ``__`` in place of the
        dots (``sensor__n_rays=64``); list items are addressed by index
        (``"followers.1.l": 1.0``). Values may be plain mappings for nested configs.
        """
        data = self.to_dict()
        for key, value in dotted.items():
            parts = [p for p in re.split(r"\.|__", key) if p]
            if not parts:
                raise ConfigError(f"{key!r}: empty override key")
            node: Any = data
            for depth, part in enumerate(parts):
                last = depth == len(parts) - 1
                where = ".".join(parts[:depth + 1])
                if isinstance(node, list):
                    if not part.isdigit() or int(part) >= len(node):
                        raise ConfigError(f"{where}: index {part!r} is out of range "
                                          f"(list has {len(node)} items)")
                    idx = int(part)
                    if last:
                        node[idx] = value
                    else:
                        node = node[idx]
                elif isinstance(node, dict):
                    if part not in node:
                        raise ConfigError(f"{where}: unknown key; allowed keys: {sorted(node)}")
                    if last:
                        node[part] = value
                    else:
                        if node[part] is None:
                            node[part] = {}
                        node = node[part]
                else:
                    raise ConfigError(f"{where}: cannot descend into {node!r}")
        return from_mapping(ScenarioConfig, data)
