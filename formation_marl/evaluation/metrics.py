"""Episode metrics for formation control (pure numpy; no env import).

All functions here work on an :class:`EpisodeRecord`: per-step numpy arrays, one
:class:`AgentTrace` per follower. Definitions, units and edge cases are documented in
``docs/metrics.md``; the short version:

* Sample ``k`` (``k = 0 .. T-1``) is the state *after* control step ``k`` at time ``time[k]`` (s).
  Per-step quantities (torque, the ``avoiding`` flag, the path increment) belong to the step
  interval ``(time[k-1], time[k]]``.
* Formation errors are the paper's relative distance / bearing errors (Figs. 17-20) with respect
  to the eq. (8) waypoint: ``distance_error = |P_L - P_F| - l`` (m), ``bearing_error`` (rad).
* An *avoidance segment* (Table 1, "path length while avoiding an obstacle") starts at the step
  where avoidance switches on and ends when the formation is regained: ``|distance_error| <
  distance_frac * l`` and ``|bearing_error| < bearing_tol_rad`` and not avoiding, held for
  ``hold_s`` seconds. Avoidance restarting before the formation is regained extends the segment.
* Tracking errors ``E_q = (x_E, y_E, theta_E)`` follow eq. (24); velocity errors
  ``E_c = v - v_c`` follow eq. (34) (only available from policies that compute ``v_c``).

Nothing here returns NaN or inf: missing values are ``None``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from formation_marl.core.angles import wrap_angle

__all__ = [
    "AgentTrace",
    "EpisodeRecord",
    "Segment",
    "Thresholds",
    "DEFAULT_THRESHOLDS",
    "CI",
    "avoidance_segments",
    "avoidance_switches",
    "bootstrap_ci",
    "agent_metrics",
    "episode_metrics",
    "summarize",
    "tracking_error_eq24",
    "in_formation",
    "regained_mask",
    "finite_or_none",
    "SUMMARY_METRICS",
]


# ----------------------------------------------------------------------------------------------
# Records
# ----------------------------------------------------------------------------------------------

def _arr(value, shape_tail: tuple[int, ...], name: str, dtype=float, n: int | None = None):
    a = np.asarray(value, dtype=dtype)
    if n is None:
        n = a.shape[0] if a.ndim else 0
    if a.size == 0 and n == 0:
        return np.zeros((0, *shape_tail), dtype=dtype)
    if a.shape != (n, *shape_tail):
        raise ValueError(f"{name}: expected shape {(n, *shape_tail)}, got {a.shape}")
    return a


@dataclass
class AgentTrace:
    """Per-step time series of one follower (arrays of length ``T``).

    Attributes (units):
        time: (T,) s, simulation time of each sample.
        pose: (T, 3) follower axle-midpoint pose (m, m, rad).
        leader_pose: (T, 3) pose of the team's root leader as reported by the env (m, m, rad).
        waypoint: (T, 3) eq. (8) formation waypoint (m, m, rad).
        distance_error: (T,) m, ``|P_L - P_F| - l``.
        bearing_error: (T,) rad.
        min_clearance: (T,) m, distance to the nearest obstacle surface (``inf`` = none in range).
        collision: (T,) bool, in contact during the step.
        torque: (T, 2) applied wheel torques (right, left), N m.
        avoiding: (T,) bool, obstacle-avoidance mode active during the step.
        path_length: (T,) m, cumulative path length at each sample (starts from
            ``path_length_start``).
        nearest_obstacle: (T,) int obstacle id nearest to the follower (-1: none).
        collisions: (T,) int cumulative collision count reported by the env, or None.
        comms: (T,) bool, leader link available, or None.
        wheel_velocity: (T, 2) rad/s, or None.
        tracking_error: (T, 3) eq. (24) ``(x_E, y_E, theta_E)`` (m, m, rad) from the policy, or
            None (then computed from ``pose`` and ``waypoint`` by :func:`tracking_error_eq24`).
        velocity_error: (T, 2) eq. (34) ``E_c`` (rad/s) from the policy, or None.
        goacm_waypoint: (T, 3) world-frame GOACM safe waypoint tracked during step ``k``
            (NaN rows when not avoiding), or None. (The expert's diagnostic is body-frame at
            decision time; the runner converts it with the pose before the step.)
        reward: (T,) per-step reward, or None.
        desired_distance: l of the formation link (m).
        desired_bearing: beta of the formation link (rad), or None.
        leader: name of the formation leader, or None.
        r_p: protected-shell radius (m), or None.
        avoidance_source: ``"policy"`` (flag from policy diagnostics) or ``"clearance"``
            (derived as ``min_clearance < r_p``).
        path_length_start: cumulative path length before the first step (m), normally 0.
        initial_pose: (3,) pose after reset, or None.
    """

    time: np.ndarray
    pose: np.ndarray
    leader_pose: np.ndarray
    waypoint: np.ndarray
    distance_error: np.ndarray
    bearing_error: np.ndarray
    min_clearance: np.ndarray
    collision: np.ndarray
    torque: np.ndarray
    avoiding: np.ndarray
    path_length: np.ndarray
    nearest_obstacle: np.ndarray
    desired_distance: float
    collisions: np.ndarray | None = None
    comms: np.ndarray | None = None
    wheel_velocity: np.ndarray | None = None
    tracking_error: np.ndarray | None = None
    velocity_error: np.ndarray | None = None
    goacm_waypoint: np.ndarray | None = None
    reward: np.ndarray | None = None
    desired_bearing: float | None = None
    leader: str | None = None
    r_p: float | None = None
    avoidance_source: str = "policy"
    path_length_start: float = 0.0
    initial_pose: np.ndarray | None = None

    def __post_init__(self) -> None:
        t = np.asarray(self.time, dtype=float)
        if t.ndim != 1:
            raise ValueError(f"time: expected a 1-D array, got shape {t.shape}")
        n = t.shape[0]
        self.time = t
        self.pose = _arr(self.pose, (3,), "pose", n=n)
        self.leader_pose = _arr(self.leader_pose, (3,), "leader_pose", n=n)
        self.waypoint = _arr(self.waypoint, (3,), "waypoint", n=n)
        self.distance_error = _arr(self.distance_error, (), "distance_error", n=n)
        self.bearing_error = _arr(self.bearing_error, (), "bearing_error", n=n)
        self.min_clearance = _arr(self.min_clearance, (), "min_clearance", n=n)
        self.collision = _arr(self.collision, (), "collision", dtype=bool, n=n)
        self.torque = _arr(self.torque, (2,), "torque", n=n)
        self.avoiding = _arr(self.avoiding, (), "avoiding", dtype=bool, n=n)
        self.path_length = _arr(self.path_length, (), "path_length", n=n)
        self.nearest_obstacle = _arr(self.nearest_obstacle, (), "nearest_obstacle",
                                     dtype=np.int64, n=n)
        opt = {"collisions": ((), np.int64), "comms": ((), bool),
               "wheel_velocity": ((2,), float), "tracking_error": ((3,), float),
               "velocity_error": ((2,), float), "goacm_waypoint": ((3,), float),
               "reward": ((), float)}
        for name, (tail, dtype) in opt.items():
            value = getattr(self, name)
            if value is not None:
                setattr(self, name, _arr(value, tail, name, dtype=dtype, n=n))
        if not (math.isfinite(self.desired_distance) and self.desired_distance > 0):
            raise ValueError(f"desired_distance: {self.desired_distance!r} must be a finite "
                             "number > 0 (m)")
        if self.avoidance_source not in ("policy", "clearance"):
            raise ValueError(f"avoidance_source: {self.avoidance_source!r} is not one of "
                             "['policy', 'clearance']")
        if self.initial_pose is not None:
            self.initial_pose = np.asarray(self.initial_pose, dtype=float).reshape(3)

    def __len__(self) -> int:
        return int(self.time.shape[0])

    ARRAY_FIELDS = ("time", "pose", "leader_pose", "waypoint", "distance_error", "bearing_error",
                    "min_clearance", "collision", "torque", "avoiding", "path_length",
                    "nearest_obstacle", "collisions", "comms", "wheel_velocity",
                    "tracking_error", "velocity_error", "goacm_waypoint", "reward")


@dataclass
class EpisodeRecord:
    """One evaluated episode: per-follower traces plus metadata.

    Attributes:
        agents: follower name -> :class:`AgentTrace` (insertion order = env agent order).
        dt: control period (s).
        seed: episode seed, or None.
        scenario: scenario name, or None.
        policies: agent -> policy name.
        obstacles: optional list of obstacle descriptions for plots: dicts with ``id`` (int),
            ``shape`` (``"circle"`` with ``radius`` m, or ``"polygon"`` with body-frame
            ``vertices`` (n, 2) m), ``static`` (bool) and ``poses`` ((T, 3) world pose of the
            obstacle per sample, or (1, 3) if static).
        leader_trajectory: optional (T, 3) pose of the team's root leader.
        terminated_early: True if the env ended the episode before the step limit for a reason
            other than truncation.
    """

    agents: dict[str, AgentTrace]
    dt: float
    seed: int | None = None
    scenario: str | None = None
    policies: dict[str, str] = field(default_factory=dict)
    obstacles: list[dict[str, Any]] | None = None
    leader_trajectory: np.ndarray | None = None
    terminated_early: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"dt: {self.dt!r} must be a finite number > 0 (s)")

    @property
    def n_steps(self) -> int:
        return max((len(tr) for tr in self.agents.values()), default=0)


@dataclass(frozen=True)
class Thresholds:
    """Formation-regained test (docs/metrics.md).

    Attributes:
        distance_frac: ``|distance_error| < distance_frac * l`` (dimensionless), default 5 %.
        bearing_tol_rad: ``|bearing_error| < bearing_tol_rad`` (rad), default 0.1.
        hold_s: the condition must hold (and avoidance stay off) for this long (s), default 1.
    """

    distance_frac: float = 0.05
    bearing_tol_rad: float = 0.1
    hold_s: float = 1.0

    def __post_init__(self) -> None:
        for name, strict in (("distance_frac", True), ("bearing_tol_rad", True),
                             ("hold_s", False)):
            v = getattr(self, name)
            ok = (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                  and (v > 0 if strict else v >= 0))
            if not ok:
                rng = "(0, inf)" if strict else "[0, inf)"
                raise ValueError(f"{name}: {v!r} is outside the allowed range {rng}")


DEFAULT_THRESHOLDS = Thresholds()


@dataclass(frozen=True)
class Segment:
    """One avoidance segment of a follower (sample indices into its trace).

    Attributes:
        start: index of the first avoiding step.
        last_avoid: index of the last avoiding step inside the segment.
        end: index of the sample at which the formation is regained, or of the last sample if
            never regained.
        regained: whether the formation was regained (held for ``hold_s``) within the episode.
        path_length_m: path travelled from the state before step ``start`` to sample ``end``.
        flag_path_length_m: path travelled during the segment's steps with the avoiding flag
            on only (excludes the return to formation; an alternative reading of Table 1).
        obstacle: id of the obstacle nearest at the closest approach of the segment, or None.
        obstacles_seen: sorted ids that were the nearest obstacle at some sample of the segment.
        min_clearance_m: minimum clearance during the segment, or None (nothing in range).
        start_time_s / end_time_s: times at the start of step ``start`` and at sample ``end``.
    """

    start: int
    last_avoid: int
    end: int
    regained: bool
    path_length_m: float
    flag_path_length_m: float
    obstacle: int | None
    obstacles_seen: tuple[int, ...]
    min_clearance_m: float | None
    start_time_s: float
    end_time_s: float

    @property
    def duration_s(self) -> float:
        return self.end_time_s - self.start_time_s

    def to_dict(self) -> dict[str, Any]:
        return {
            "start_step": self.start, "last_avoid_step": self.last_avoid, "end_step": self.end,
            "start_time_s": self.start_time_s, "end_time_s": self.end_time_s,
            "duration_s": self.duration_s, "regained": self.regained,
            "path_length_m": self.path_length_m,
            "flag_path_length_m": self.flag_path_length_m, "obstacle": self.obstacle,
            "obstacles_seen": list(self.obstacles_seen),
            "min_clearance_m": self.min_clearance_m,
        }


# ----------------------------------------------------------------------------------------------
# Helpers
# ----------------------------------------------------------------------------------------------

def finite_or_none(x) -> float | None:
    """``float(x)`` if finite, else None (JSON-safe scalar)."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _rms(x: np.ndarray) -> float | None:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x * x))) if x.size else None


def _maxabs(x: np.ndarray) -> float | None:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(np.max(np.abs(x))) if x.size else None


def _step_starts(trace: AgentTrace, dt: float) -> np.ndarray:
    """Start time of each step: ``time[k-1]`` (``time[0] - dt`` for the first)."""
    t = trace.time
    if t.size == 0:
        return t.copy()
    return np.concatenate([[t[0] - dt], t[:-1]])


def in_formation(trace: AgentTrace, thresholds: Thresholds = DEFAULT_THRESHOLDS) -> np.ndarray:
    """(T,) bool: ``|distance_error| < frac * l`` and ``|wrap(bearing_error)| < tol``."""
    d_ok = np.abs(trace.distance_error) < thresholds.distance_frac * trace.desired_distance
    b = np.abs(np.asarray(wrap_angle(trace.bearing_error), dtype=float).reshape(-1))
    return d_ok & (b < thresholds.bearing_tol_rad)


def regained_mask(trace: AgentTrace, dt: float,
                  thresholds: Thresholds = DEFAULT_THRESHOLDS) -> np.ndarray:
    """(T,) bool: True at sample ``e`` if the formation is regained there.

    Regained at ``e`` means: for every sample ``j`` with ``time[e] <= time[j] <= time[e] +
    hold_s`` the follower is in formation and not avoiding, and the episode lasts at least
    until ``time[e] + hold_s`` (otherwise the hold cannot be confirmed).
    """
    n = len(trace)
    ok = in_formation(trace, thresholds) & ~trace.avoiding
    out = np.zeros(n, dtype=bool)
    if n == 0:
        return out
    t = trace.time
    eps = 1e-9 * max(1.0, dt)
    # j_end[e]: last index with time <= time[e] + hold
    j_end = np.searchsorted(t, t + thresholds.hold_s + eps, side="right") - 1
    # prefix count of "bad" samples for O(1) window test
    bad = np.concatenate([[0], np.cumsum(~ok)])
    complete = t[-1] + eps >= t + thresholds.hold_s
    window_bad = bad[j_end + 1] - bad[np.arange(n)]
    out = ok & complete & (window_bad == 0)
    return out


def tracking_error_eq24(pose: np.ndarray, waypoint: np.ndarray) -> np.ndarray:
    """Eq. (24): ``E_q = R(theta_c)^T (q_w - q_c)`` with the heading error wrapped.

    Args:
        pose: (T, 3) current poses ``q_c`` (m, m, rad).
        waypoint: (T, 3) waypoints ``q_w`` tracked (m, m, rad).
    Returns:
        (T, 3) ``(x_E, y_E, theta_E)`` in m, m, rad.
    """
    pose = np.asarray(pose, dtype=float).reshape(-1, 3)
    waypoint = np.asarray(waypoint, dtype=float).reshape(-1, 3)
    dx = waypoint[:, 0] - pose[:, 0]
    dy = waypoint[:, 1] - pose[:, 1]
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    the = np.asarray(wrap_angle(waypoint[:, 2] - pose[:, 2]), dtype=float).reshape(-1)
    return np.stack([c * dx + s * dy, -s * dx + c * dy, the], axis=-1)


def _cum_before(trace: AgentTrace, k: int) -> float:
    """Cumulative path length just before step ``k`` (m)."""
    return float(trace.path_length_start if k == 0 else trace.path_length[k - 1])


# ----------------------------------------------------------------------------------------------
# Avoidance segments (Table 1)
# ----------------------------------------------------------------------------------------------

def avoidance_segments(trace: AgentTrace, dt: float,
                       thresholds: Thresholds = DEFAULT_THRESHOLDS) -> list[Segment]:
    """Avoidance segments of one follower (docs/metrics.md, "Avoidance segment").

    A segment starts at a step where ``avoiding`` rises (or at step 0 if it is already on). It
    ends at the first sample after its latest avoiding step at which the formation is regained
    (:func:`regained_mask`); if avoidance switches on again before that, the segment is
    extended. A segment that never regains formation ends at the last sample with
    ``regained=False``. The segment's obstacle is the ``nearest_obstacle`` at the sample of
    minimum clearance within ``[start, end]`` (ties: earliest sample; -1 ids are ignored).
    """
    n = len(trace)
    if n == 0:
        return []
    avoid = trace.avoiding
    regained = regained_mask(trace, dt, thresholds)
    step_start = _step_starts(trace, dt)
    segments: list[Segment] = []
    k = 0
    while k < n:
        if not avoid[k]:
            k += 1
            continue
        start = k
        last = k
        end = None
        j = k + 1
        while j < n:
            if avoid[j]:
                last = j
            elif regained[j]:
                end = j
                break
            j += 1
        done = end is not None
        if end is None:
            end = n - 1
        idx = np.arange(start, end + 1)
        ids = trace.nearest_obstacle[idx]
        clear = trace.min_clearance[idx]
        valid = ids >= 0
        obstacle = None
        if np.any(valid):
            cv = np.where(valid & np.isfinite(clear), clear, np.inf)
            if np.all(~np.isfinite(cv)):
                obstacle = int(ids[valid][0])
            else:
                obstacle = int(ids[int(np.argmin(cv))])
        finite_clear = clear[np.isfinite(clear)]
        prev = np.concatenate([[trace.path_length_start], trace.path_length[:-1]])
        ds = trace.path_length[idx] - prev[idx]
        segments.append(Segment(
            start=start, last_avoid=last, end=end, regained=done,
            path_length_m=float(trace.path_length[end] - _cum_before(trace, start)),
            flag_path_length_m=float(np.sum(ds[avoid[idx]])),
            obstacle=obstacle,
            obstacles_seen=tuple(sorted({int(i) for i in ids[valid]})),
            min_clearance_m=float(finite_clear.min()) if finite_clear.size else None,
            start_time_s=float(step_start[start]), end_time_s=float(trace.time[end]),
        ))
        k = end + 1
    return segments


def avoidance_switches(trace: AgentTrace) -> tuple[int, dict[str, int]]:
    """How often the avoiding flag switched (docs/metrics.md, "Avoidance switches").

    Returns ``(total, by_obstacle)``: ``total`` counts the flag's on and off transitions over
    the episode (the flag is off before the first step); ``by_obstacle`` attributes each
    on-period (a maximal run of avoiding steps) to the ``nearest_obstacle`` at its sample of
    minimum clearance (as :func:`avoidance_segments` does; ``"none"`` without one) and counts
    its switches: 2 (on, then off) or 1 when the episode ends while avoiding. A policy that
    switches avoidance on and off at most twice per obstacle encounter has no value above 2.
    """
    avoid = np.asarray(trace.avoiding, dtype=bool)
    n = avoid.size
    if n == 0:
        return 0, {}
    edges = np.flatnonzero(np.diff(np.concatenate([[False], avoid]).astype(np.int8)))
    by_obstacle: dict[str, int] = {}
    starts = edges[0::2]
    ends = np.append(edges[1::2], n)[:starts.size]
    for a, e in zip(starts, ends, strict=True):
        ids = trace.nearest_obstacle[a:e]
        clear = np.where(ids >= 0, trace.min_clearance[a:e], np.inf)
        key = "none"
        if np.any(ids >= 0):
            k = int(np.argmin(clear)) if np.any(np.isfinite(clear)) else int(
                np.flatnonzero(ids >= 0)[0])
            key = str(int(ids[k]))
        by_obstacle[key] = by_obstacle.get(key, 0) + (2 if e < n else 1)
    return int(edges.size), dict(sorted(by_obstacle.items(), key=lambda kv: _obstacle_sort_key(
        kv[0])))


# ----------------------------------------------------------------------------------------------
# Per-agent and per-episode metrics
# ----------------------------------------------------------------------------------------------

#: per-agent scalar metrics summarised across episodes (name -> unit)
SUMMARY_METRICS: dict[str, str] = {
    "path_length_m": "m",
    "avoidance_path_length_m": "m",
    "n_avoidance_segments": "count",
    "avoidance_switches": "count",
    "avoidance_switches_max_per_obstacle": "count",
    "avoidance_time_s": "s",
    "distance_error_rms_m": "m",
    "distance_error_max_m": "m",
    "bearing_error_rms_rad": "rad",
    "bearing_error_max_rad": "rad",
    "distance_error_rms_avoiding_m": "m",
    "distance_error_max_avoiding_m": "m",
    "bearing_error_rms_avoiding_rad": "rad",
    "bearing_error_max_avoiding_rad": "rad",
    "min_clearance_m": "m",
    "collisions": "count",
    "collision_steps": "count",
    "regain_time_s": "s",
    "time_in_formation_frac": "1",
    "control_effort_N2m2s": "N^2 m^2 s",
}


def agent_metrics(trace: AgentTrace, dt: float,
                  thresholds: Thresholds = DEFAULT_THRESHOLDS) -> dict[str, Any]:
    """All metrics of one follower as a JSON-ready dict (docs/metrics.md; no NaN/inf).

    Keys: those of :data:`SUMMARY_METRICS` plus ``regained`` (bool or None when never
    avoiding), ``n_steps``, ``desired_distance_m``, ``r_p_m``, ``avoidance_source``,
    ``tracking_error_rms`` / ``tracking_error_max`` (``[x_E m, y_E m, theta_E rad]``, eq. 24),
    ``tracking_error_source`` (``"policy"`` or ``"formation_waypoint"``),
    ``velocity_error_rms`` / ``velocity_error_max`` (eq. 34, rad/s, or None), ``segments``
    (list of :meth:`Segment.to_dict`), ``path_length_by_obstacle_m`` (obstacle id (str) ->
    summed segment path length), ``flag_path_length_by_obstacle_m`` (the same with
    :attr:`Segment.flag_path_length_m`), ``segments_by_obstacle`` (id -> count) and
    ``avoidance_switches_by_obstacle`` (id -> switches, :func:`avoidance_switches`).
    """
    n = len(trace)
    segs = avoidance_segments(trace, dt, thresholds)
    wrapped_b = np.asarray(wrap_angle(trace.bearing_error), dtype=float).reshape(-1)
    mask_avoid = np.zeros(n, dtype=bool)
    for s in segs:
        mask_avoid[s.start:s.end + 1] = True

    if n:
        total_path = float(trace.path_length[-1] - trace.path_length_start)
    else:
        total_path = 0.0

    # collisions: env's cumulative count when available, else rising edges of the flag
    if trace.collisions is not None and n:
        collisions = int(trace.collisions[-1])
    else:
        prev = np.concatenate([[False], trace.collision[:-1]]) if n else trace.collision
        collisions = int(np.count_nonzero(trace.collision & ~prev))

    finite_clear = trace.min_clearance[np.isfinite(trace.min_clearance)]

    # regain time after the last obstacle
    if segs:
        last = segs[-1]
        regained: bool | None = last.regained
        regain_time = (float(trace.time[last.end] - trace.time[last.last_avoid])
                       if last.regained else None)
    else:
        regained, regain_time = None, None

    effort = float(np.sum(trace.torque ** 2) * dt) if n else 0.0

    if trace.tracking_error is not None:
        eq, eq_src = trace.tracking_error, "policy"
    else:
        eq, eq_src = tracking_error_eq24(trace.pose, trace.waypoint), "formation_waypoint"

    def vec_stats(x: np.ndarray | None, fn) -> list[float | None] | None:
        if x is None or x.shape[0] == 0:
            return None
        return [fn(x[:, i]) for i in range(x.shape[1])]

    by_obstacle: dict[str, float] = {}
    flag_by_obstacle: dict[str, float] = {}
    count_obstacle: dict[str, int] = {}
    for s in segs:
        key = "none" if s.obstacle is None else str(s.obstacle)
        by_obstacle[key] = by_obstacle.get(key, 0.0) + s.path_length_m
        flag_by_obstacle[key] = flag_by_obstacle.get(key, 0.0) + s.flag_path_length_m
        count_obstacle[key] = count_obstacle.get(key, 0) + 1

    avoid_steps = int(np.count_nonzero(trace.avoiding))
    switches, switches_by_obstacle = avoidance_switches(trace)
    return {
        "n_steps": n,
        "desired_distance_m": float(trace.desired_distance),
        "r_p_m": finite_or_none(trace.r_p),
        "avoidance_source": trace.avoidance_source,
        "path_length_m": total_path,
        "avoidance_path_length_m": float(sum(s.path_length_m for s in segs)),
        "n_avoidance_segments": len(segs),
        "avoidance_switches": switches,
        "avoidance_switches_max_per_obstacle": max(switches_by_obstacle.values(), default=0),
        "avoidance_switches_by_obstacle": switches_by_obstacle,
        "avoidance_time_s": float(avoid_steps * dt),
        "distance_error_rms_m": _rms(trace.distance_error),
        "distance_error_max_m": _maxabs(trace.distance_error),
        "bearing_error_rms_rad": _rms(wrapped_b),
        "bearing_error_max_rad": _maxabs(wrapped_b),
        "distance_error_rms_avoiding_m": _rms(trace.distance_error[mask_avoid]),
        "distance_error_max_avoiding_m": _maxabs(trace.distance_error[mask_avoid]),
        "bearing_error_rms_avoiding_rad": _rms(wrapped_b[mask_avoid]),
        "bearing_error_max_avoiding_rad": _maxabs(wrapped_b[mask_avoid]),
        "min_clearance_m": float(finite_clear.min()) if finite_clear.size else None,
        "collisions": collisions,
        "collision_steps": int(np.count_nonzero(trace.collision)),
        "regained": regained,
        "regain_time_s": regain_time,
        "time_in_formation_frac": (float(np.mean(in_formation(trace, thresholds)))
                                   if n else None),
        "control_effort_N2m2s": effort,
        "tracking_error_rms": vec_stats(eq, _rms),
        "tracking_error_max": vec_stats(eq, _maxabs),
        "tracking_error_source": eq_src,
        "velocity_error_rms": vec_stats(trace.velocity_error, _rms),
        "velocity_error_max": vec_stats(trace.velocity_error, _maxabs),
        "segments": [s.to_dict() for s in segs],
        "path_length_by_obstacle_m": by_obstacle,
        "flag_path_length_by_obstacle_m": flag_by_obstacle,
        "segments_by_obstacle": count_obstacle,
    }


def episode_metrics(record: EpisodeRecord,
                    thresholds: Thresholds = DEFAULT_THRESHOLDS) -> dict[str, Any]:
    """Metrics of every follower plus team aggregates (JSON-ready, no NaN/inf).

    Returns ``{"agents": {name: agent_metrics}, "team": {...}, "n_steps", "duration_s"}``.
    Team aggregates: ``collisions`` (sum), ``avoidance_switches`` (sum),
    ``avoidance_switches_max_per_obstacle`` (max), ``min_clearance_m`` (min over followers),
    ``path_length_m`` (sum), ``control_effort_N2m2s`` (sum), ``all_regained`` (True iff every
    follower that avoided regained formation; None if nobody avoided), ``regain_time_s``
    (max over followers that avoided, None if any did not regain or nobody avoided).
    """
    agents = {name: agent_metrics(tr, record.dt, thresholds)
              for name, tr in record.agents.items()}
    vals = list(agents.values())
    clear = [v["min_clearance_m"] for v in vals if v["min_clearance_m"] is not None]
    avoided = [v for v in vals if v["regained"] is not None]
    all_regained = None if not avoided else all(v["regained"] for v in avoided)
    regain = (max(v["regain_time_s"] for v in avoided)
              if avoided and all_regained else None)
    n_steps = record.n_steps
    times = [float(tr.time[-1]) for tr in record.agents.values() if len(tr)]
    return {
        "n_steps": n_steps,
        "duration_s": max(times) if times else 0.0,
        "agents": agents,
        "team": {
            "collisions": int(sum(v["collisions"] for v in vals)),
            "avoidance_switches": int(sum(v["avoidance_switches"] for v in vals)),
            "avoidance_switches_max_per_obstacle": max(
                (v["avoidance_switches_max_per_obstacle"] for v in vals), default=0),
            "min_clearance_m": min(clear) if clear else None,
            "path_length_m": float(sum(v["path_length_m"] for v in vals)),
            "control_effort_N2m2s": float(sum(v["control_effort_N2m2s"] for v in vals)),
            "all_regained": all_regained,
            "regain_time_s": regain,
        },
    }


# ----------------------------------------------------------------------------------------------
# Bootstrap summary across episodes
# ----------------------------------------------------------------------------------------------

class CI(NamedTuple):
    """Mean and percentile-bootstrap confidence interval of the mean (None when n = 0)."""

    mean: float | None
    low: float | None
    high: float | None
    n: int

    def to_dict(self) -> dict[str, Any]:
        return {"mean": self.mean, "ci_low": self.low, "ci_high": self.high, "n": self.n}


def bootstrap_ci(values: Iterable[float | None], n_resamples: int = 2000, ci: float = 0.95,
                 rng: np.random.Generator | int | None = None) -> CI:
    """Percentile bootstrap CI of the mean of ``values``.

    ``None`` and non-finite values are dropped (``n`` counts the rest). With ``n = 0`` all
    fields are None; with ``n = 1`` (or identical values) the interval collapses to the mean.
    ``rng`` is a Generator or an int seed; None means seed 0 (summaries are reproducible).

    Raises:
        ValueError: if ``n_resamples < 1`` or ``ci`` is not in (0, 1).
    """
    if not isinstance(n_resamples, (int, np.integer)) or n_resamples < 1:
        raise ValueError(f"n_resamples: {n_resamples!r} must be an integer >= 1")
    if not (isinstance(ci, (int, float)) and 0.0 < ci < 1.0):
        raise ValueError(f"ci: {ci!r} is outside the allowed range (0, 1)")
    x = np.array([float(v) for v in values if v is not None], dtype=float)
    x = x[np.isfinite(x)]
    n = int(x.size)
    if n == 0:
        return CI(None, None, None, 0)
    mean = float(np.mean(x))
    if n == 1 or np.all(x == x[0]):
        return CI(mean, mean, mean, n)
    if not isinstance(rng, np.random.Generator):
        rng = np.random.default_rng(0 if rng is None else rng)
    idx = rng.integers(0, n, size=(int(n_resamples), n))
    means = x[idx].mean(axis=1)
    alpha = (1.0 - ci) / 2.0
    lo, hi = np.quantile(means, [alpha, 1.0 - alpha])
    return CI(mean, float(lo), float(hi), n)


def summarize(episodes: Sequence[Mapping[str, Any]], n_resamples: int = 2000, ci: float = 0.95,
              rng: np.random.Generator | int | None = 0) -> dict[str, Any]:
    """Summary across episodes of :func:`episode_metrics` outputs (or per-episode JSON docs).

    Returns::

        {"n_episodes": N, "ci": 0.95, "n_resamples": 2000,
         "agents": {agent: {metric: {"mean", "ci_low", "ci_high", "n"}, ...,
                            "regained_frac": float | None,
                            "path_length_by_obstacle_m": {obstacle: {...CI...}},
                            "flag_path_length_by_obstacle_m": {obstacle: {...CI...}}}},
         "team": {metric: {...CI...}}}

    ``path_length_by_obstacle_m`` averages, over the episodes in which the follower avoided that
    obstacle, its summed segment path length (Table 1). Each metric's CI is computed with its own
    generator spawned from ``rng`` in a fixed order, so the result is reproducible.
    """
    if not isinstance(rng, np.random.Generator):
        rng = np.random.default_rng(rng)
    eps = [e.get("metrics", e) for e in episodes]
    agent_names: list[str] = []
    for e in eps:
        for a in e.get("agents", {}):
            if a not in agent_names:
                agent_names.append(a)

    def ci_of(vals):
        return bootstrap_ci(vals, n_resamples=n_resamples, ci=ci, rng=rng).to_dict()

    agents_out: dict[str, Any] = {}
    for a in agent_names:
        rows = [e["agents"][a] for e in eps if a in e.get("agents", {})]
        out: dict[str, Any] = {m: ci_of([r.get(m) for r in rows]) for m in SUMMARY_METRICS}
        reg = [r.get("regained") for r in rows if r.get("regained") is not None]
        out["regained_frac"] = float(np.mean(reg)) if reg else None
        for table in ("path_length_by_obstacle_m", "flag_path_length_by_obstacle_m"):
            obstacles: list[str] = []
            for r in rows:
                for k in r.get(table, {}):
                    if k not in obstacles:
                        obstacles.append(k)
            out[table] = {
                k: ci_of([r[table][k] for r in rows if k in r.get(table, {})])
                for k in sorted(obstacles, key=_obstacle_sort_key)
            }
        agents_out[a] = out
    team_keys = ("collisions", "avoidance_switches", "avoidance_switches_max_per_obstacle",
                 "min_clearance_m", "path_length_m", "control_effort_N2m2s", "regain_time_s")
    team = {k: ci_of([e.get("team", {}).get(k) for e in eps]) for k in team_keys}
    regs = [e.get("team", {}).get("all_regained") for e in eps]
    regs = [r for r in regs if r is not None]
    team["all_regained_frac"] = float(np.mean(regs)) if regs else None
    return {"n_episodes": len(eps), "ci": ci, "n_resamples": n_resamples,
            "agents": agents_out, "team": team}


def _obstacle_sort_key(k: str):
    return (0, int(k), "") if k.lstrip("-").isdigit() else (1, 0, k)
