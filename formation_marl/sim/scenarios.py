"""Scenario catalogue: packaged YAML scenarios, loading by name or file, and a random generator.

* :func:`list_scenarios` -- names of the YAML files in ``formation_marl.configs.scenarios``.
* :func:`load_scenario` -- ``"paper_static"`` (packaged name) or a path to a YAML file, with
  optional dotted overrides (``load_scenario("paper_static", **{"sensor.n_rays": 64})``).
  A YAML file whose top level is ``{generator: random_clutter, params: {...}}`` calls
  :func:`random_clutter` with those parameters (overrides naming a generator parameter, such as
  ``seed``, go to the generator; the rest to the built scenario).
* :func:`random_clutter` -- seeded cluttered world: static circles/boxes placed near the
  followers' nominal formation paths (eq. (8) applied to the leader's reference) and moving
  circles crossing them, never overlapping the initial robots or the leader's path.

Geometry helpers used by the generator and the tests: :func:`nominal_paths`,
:func:`surface_distance`.
"""

from __future__ import annotations

import importlib.resources
import math
import os
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Literal

import numpy as np

from formation_marl.configio import (
    ConfigError,
    bounds,
    from_mapping,
    read_yaml,
    to_dict,
    validate,
)
from formation_marl.sim.config import (
    ObstacleConfig,
    ScenarioConfig,
    TrajectoryConfig,
    check_max_cycles,
)

_PACKAGE = "formation_marl.configs.scenarios"


# --------------------------------------------------------------------------- geometry
def nominal_paths(scenario: ScenarioConfig, times) -> dict[str, np.ndarray]:
    """Nominal poses ``(len(times), 3)`` of every robot when the formation is exact: the leader on
    its reference, each follower on its eq. (8) waypoint
    ``p_leader - l (cos(beta + theta), sin(beta + theta))`` with ``theta`` the leader's heading
    (the paper sets ``theta_i = theta_{i-1}``)."""
    times = np.asarray(times, dtype=float)
    traj = scenario.leader.trajectory.build()
    lead = np.array([traj.pose(float(t)) for t in times])
    out = {"leader": lead}
    theta = lead[:, 2]
    for name, f in zip(scenario.follower_names, scenario.followers, strict=True):
        ref = out[f.leader]
        pos = ref[:, :2] - f.l * np.stack([np.cos(f.beta + theta), np.sin(f.beta + theta)], 1)
        out[name] = np.column_stack([pos, theta])
    return out


def surface_distance(obstacle, points, t: float = 0.0) -> np.ndarray:
    """Signed distance (m) from ``points`` ``(..., 2)`` to the obstacle's surface at time ``t``
    (negative inside). ``obstacle`` is an :class:`~formation_marl.sim.config.ObstacleConfig`."""
    pts = np.asarray(points, dtype=float)
    c = obstacle.centre(t)
    rel = pts - c
    if obstacle.shape == "circle":
        return np.hypot(rel[..., 0], rel[..., 1]) - obstacle.radius
    ca, sa = math.cos(obstacle.angle), math.sin(obstacle.angle)
    local = np.stack([ca * rel[..., 0] + sa * rel[..., 1], -sa * rel[..., 0] + ca * rel[..., 1]],
                     axis=-1)
    v = obstacle.local_vertices()
    a, b = v, np.roll(v, -1, axis=0)
    ab = b - a
    ap = local[..., None, :] - a
    u = np.clip(np.sum(ap * ab, -1) / np.sum(ab * ab, -1), 0.0, 1.0)
    closest = a + u[..., None] * ab
    dist = np.min(np.linalg.norm(local[..., None, :] - closest, axis=-1), axis=-1)
    # inside test for a convex polygon (either orientation): all cross products share a sign
    cross = ab[:, 0] * ap[..., 1] - ab[:, 1] * ap[..., 0]
    inside = np.all(cross >= 0, axis=-1) | np.all(cross <= 0, axis=-1)
    return np.where(inside, -dist, dist)


# --------------------------------------------------------------------------- catalogue
def _resource_dir():
    return importlib.resources.files(_PACKAGE)


def list_scenarios() -> list[str]:
    """Names of the packaged scenarios (YAML files in ``formation_marl.configs.scenarios``)."""
    names = [p.name[:-5] for p in _resource_dir().iterdir() if p.name.endswith(".yaml")]
    return sorted(names)


def _is_path(name_or_path: str | Path) -> bool:
    s = str(name_or_path)
    return isinstance(name_or_path, Path) or "/" in s or "\\" in s or s.endswith((".yaml", ".yml"))


def load_scenario(name_or_path: str | Path, **overrides: Any) -> ScenarioConfig:
    """Load a packaged scenario by name or a YAML file by path, then apply dotted overrides.

    Unknown names raise :class:`ConfigError` listing the available scenarios; invalid files raise
    :class:`ConfigError` naming the file and the field.
    """
    if _is_path(name_or_path):
        path = Path(name_or_path)
        data = read_yaml(path)
        label = str(path)
    else:
        available = list_scenarios()
        if name_or_path not in available:
            raise ConfigError(f"scenario {name_or_path!r} is unknown; available: {available}")
        res = _resource_dir() / f"{name_or_path}.yaml"
        with importlib.resources.as_file(res) as path:
            data = read_yaml(path)
        label = f"{name_or_path}.yaml"
    try:
        if isinstance(data, dict) and "generator" in data:
            return _from_generator(data, overrides)
        scenario = from_mapping(ScenarioConfig, data)
    except ConfigError as exc:
        raise ConfigError(f"{label}: {exc}") from None
    return scenario.with_overrides(**overrides) if overrides else scenario


def resolve_scenario(scenario: Any, max_cycles: int | None = None,
                     **overrides: Any) -> ScenarioConfig:
    """The one place a scenario argument becomes a validated :class:`ScenarioConfig`.

    ``scenario`` is a name (:func:`list_scenarios`), a YAML path or a ``ScenarioConfig``;
    ``overrides`` are dotted field overrides (``ScenarioConfig.with_overrides``); ``max_cycles``
    (``None`` or an integer >= 1, :func:`~formation_marl.sim.config.check_max_cycles`)
    replaces the episode length, re-validating the config (the leader's velocity limits are
    checked over the new horizon). Callers trust the result.
    """
    max_cycles = check_max_cycles(max_cycles)
    if isinstance(scenario, ScenarioConfig):
        cfg = scenario.with_overrides(**overrides) if overrides else scenario
    elif isinstance(scenario, (str, os.PathLike)):
        cfg = load_scenario(scenario, **overrides)
    else:
        raise ValueError(f"scenario: expected a scenario name, a YAML path or a ScenarioConfig, "
                         f"got {type(scenario).__name__} {scenario!r}")
    if max_cycles is not None and max_cycles != cfg.max_cycles:
        cfg = cfg.with_overrides(max_cycles=max_cycles)
    return cfg


def scenario_sampler(name_or_path: str | Path, **overrides: Any):
    """For a generator scenario (``random_clutter``): a function ``seed -> ScenarioConfig``.

    Every sample uses the file's generator parameters and ``overrides`` except the generator
    seed, which the caller supplies (e.g. the env draws one per episode from its own
    Generator, so training sees a new world every episode and evaluation seeds select worlds).
    Returns ``None`` for a fixed (non-generator) scenario.
    """
    if _is_path(name_or_path):
        data = read_yaml(Path(name_or_path))
    else:
        available = list_scenarios()
        if name_or_path not in available:
            raise ConfigError(f"scenario {name_or_path!r} is unknown; available: {available}")
        with importlib.resources.as_file(_resource_dir() / f"{name_or_path}.yaml") as path:
            data = read_yaml(path)
    if not (isinstance(data, dict) and "generator" in data):
        return None
    overrides = {k: v for k, v in overrides.items() if k != "seed"}
    _from_generator(data, overrides)  # validate once, with the file's own seed

    def sample(seed: int) -> ScenarioConfig:
        return _from_generator(data, {**overrides, "seed": int(seed)})

    return sample


def _from_generator(data: dict, overrides: dict[str, Any]) -> ScenarioConfig:
    extra = sorted(set(data) - {"generator", "params"})
    if extra:
        raise ConfigError(f"unknown key(s) {extra}; a generator file has 'generator' and "
                          f"'params'")
    if data["generator"] != "random_clutter":
        raise ConfigError(f"generator: {data['generator']!r} is not one of ['random_clutter']")
    params = dict(data.get("params") or {})
    gen_keys = {f.name for f in fields(RandomClutterParams)}
    rest = {}
    for key, value in overrides.items():
        if key in gen_keys:
            params[key] = value
        else:
            rest[key] = value
    p = from_mapping(RandomClutterParams, params, "params")
    scenario = random_clutter(**{f.name: getattr(p, f.name) for f in fields(p)})
    return scenario.with_overrides(**rest) if rest else scenario


# --------------------------------------------------------------------------- random clutter
@dataclass(frozen=True)
class RandomClutterParams:
    """Parameters of :func:`random_clutter` (the ``params`` block of ``random_clutter.yaml``)."""

    seed: int = 0
    n_followers: int = field(default=2, metadata=bounds(1, 16))
    formation: Literal["wedge", "line", "column"] = "wedge"
    n_static: int = field(default=6, metadata=bounds(0, 64))
    n_moving: int = field(default=2, metadata=bounds(0, 32))
    size_range: tuple[float, float] = field(default=(0.15, 0.4),
                                            metadata=bounds(0.0, None, lo_open=True))
    speed_range: tuple[float, float] = field(default=(0.05, 0.3), metadata=bounds(0.0, None))
    difficulty: float = field(default=0.5, metadata=bounds(0.0, 1.0))
    horizon_s: float = field(default=40.0, metadata=bounds(1.0, None))
    spacing: float = field(default=1.2, metadata=bounds(0.0, None, lo_open=True))
    r_p: float = field(default=0.35, metadata=bounds(0.0, None, lo_open=True))
    leader_clearance: float = field(default=0.5, metadata=bounds(0.0, None))
    walls: bool = True
    disturbance: float = field(default=0.0, metadata=bounds(0.0, None))

    def __post_init__(self) -> None:
        validate(self, "random_clutter")
        if self.formation not in ("wedge", "line", "column"):
            raise ConfigError(f"formation: {self.formation!r} is not one of "
                              f"['wedge', 'line', 'column']")
        for name in ("size_range", "speed_range"):
            lo, hi = getattr(self, name)
            if lo > hi:
                raise ConfigError(f"{name}: lower bound {lo} exceeds upper bound {hi}")


def _formation_links(n: int, formation: str, spacing: float) -> list[dict]:
    links = []
    for k in range(n):
        rank, left = k // 2 + 1, k % 2 == 0
        if formation == "wedge":
            links.append({"leader": "leader", "l": spacing * rank,
                          "beta": (-1.0 if left else 1.0) * math.pi / 3})
        elif formation == "line":
            links.append({"leader": "leader", "l": spacing * rank,
                          "beta": (-1.0 if left else 1.0) * math.pi / 2})
        else:
            links.append({"leader": "leader" if k == 0 else f"follower_{k - 1}",
                          "l": spacing, "beta": 0.0})
    return links


def random_clutter(seed: int = 0, n_followers: int = 2, formation: str = "wedge",
                   n_static: int = 6, n_moving: int = 2,
                   size_range: tuple[float, float] = (0.15, 0.4),
                   speed_range: tuple[float, float] = (0.05, 0.3), difficulty: float = 0.5,
                   horizon_s: float = 40.0, spacing: float = 1.2, r_p: float = 0.35,
                   leader_clearance: float = 0.5, walls: bool = True,
                   disturbance: float = 0.0) -> ScenarioConfig:
    """A seeded cluttered world (same arguments -> identical scenario).

    Leader: a sinusoid starting at the origin with heading 0 (``vx`` in [0.25, 0.4] m/s,
    amplitude in [0.5, 1.5] m, ``omega`` in [0.1, 0.25] rad/s). Followers start on their eq. (8)
    waypoints of a ``wedge`` (beta = -+pi/3), ``line`` (beta = -+pi/2) or ``column`` (beta = 0,
    each following the previous follower) formation, ``spacing`` m apart per rank.

    Static obstacles (circles, or boxes at a random angle; half-size in ``size_range``) are centred
    on a random follower's nominal path at a random time, shifted sideways by up to
    ``(1 - difficulty)`` m. Moving circles (radius in ``size_range``, speed in ``speed_range``)
    travel on straight lines that cross a follower's nominal path at a random time, at 45 to
    ``135 + 45 difficulty`` degrees to it (up to head-on when ``difficulty`` is 1).

    Rejection sampling guarantees: every obstacle surface stays ``leader_clearance`` + hull
    radius away from the leader's path (static) or from the leader's position at the same time
    (moving); ``r_p`` + hull radius away from every initial robot; obstacles do not overlap each
    other (moving ones checked over the horizon). In a ``column`` the followers' nominal paths
    are the leader's own path, so static obstacles go just outside the leader's clearance
    corridor (only moving ones cross the column). Walls, if requested, enclose everything with a
    1.5 m margin. Raises ``ValueError`` if an obstacle cannot be placed in 500 attempts.
    """
    p = RandomClutterParams(seed=seed, n_followers=n_followers, formation=formation,
                            n_static=n_static, n_moving=n_moving, size_range=tuple(size_range),
                            speed_range=tuple(speed_range), difficulty=difficulty,
                            horizon_s=horizon_s, spacing=spacing, r_p=r_p,
                            leader_clearance=leader_clearance, walls=walls,
                            disturbance=disturbance)
    rng = np.random.default_rng(p.seed)
    vx = float(rng.uniform(0.25, 0.4))
    amp = float(rng.uniform(0.5, 1.5))
    omega = float(rng.uniform(0.1, 0.25))
    leader_traj = {"kind": "sinusoid", "vx": vx, "amplitude": amp, "omega": omega,
                   "x0": 0.0, "y0": -amp, "phase": math.pi / 2}
    control_dt = 0.02
    max_cycles = int(round(p.horizon_s / control_dt))
    links = _formation_links(p.n_followers, p.formation, p.spacing)
    base = {
        "name": "random_clutter",
        "description": f"random_clutter(seed={p.seed}, formation={p.formation}, "
                       f"difficulty={p.difficulty})",
        "leader": {"trajectory": leader_traj, "v_max": 0.8, "w_max": math.pi / 2},
        "followers": [dict(link, initial_pose=[0.0, 0.0, 0.0], v_max=1.1 + 0.5 * (k // 2),
                           w_max=math.pi / 2, r_p=p.r_p, r_s=p.r_p)
                      for k, link in enumerate(links)],
        "control_dt": control_dt, "substeps": 4, "max_cycles": max_cycles,
        "disturbance": {"kind": "uniform", "max_torque": p.disturbance},
    }
    skeleton = from_mapping(ScenarioConfig, base)
    times = np.linspace(0.0, p.horizon_s, int(p.horizon_s * 10) + 1)
    paths = nominal_paths(skeleton, times)
    for k, name in enumerate(skeleton.follower_names):
        x, y, th = paths[name][0]
        base["followers"][k]["initial_pose"] = [float(x), float(y), float(th)]
    skeleton = from_mapping(ScenarioConfig, base)
    body_r = skeleton.robot.body_radius
    initial = np.array([paths[n][0, :2] for n in ("leader",) + skeleton.follower_names])
    lead_xy = paths["leader"][:, :2]
    names = skeleton.follower_names
    placed: list[ObstacleConfig] = []

    def ok(oc: ObstacleConfig) -> bool:
        if oc.is_moving:
            pos = np.array([oc.centre(float(t)) for t in times])
            if np.any(np.hypot(*(pos - lead_xy).T) - oc.radius
                      < p.leader_clearance + body_r):
                return False
        elif np.any(surface_distance(oc, lead_xy) < p.leader_clearance + body_r):
            return False
        if np.any(surface_distance(oc, initial, 0.0) < p.r_p + body_r):
            return False
        for other in placed:
            gap = oc.bounding_radius() + other.bounding_radius() + 0.1
            if oc.is_moving or other.is_moving:
                a = np.array([oc.centre(float(t)) for t in times[::5]])
                b = np.array([other.centre(float(t)) for t in times[::5]])
                if np.any(np.hypot(*(a - b).T) < gap):
                    return False
            elif np.hypot(*(oc.centre() - other.centre())) < gap:
                return False
        return True

    t_lo, t_hi = min(3.0, p.horizon_s / 4), max(p.horizon_s - 3.0, p.horizon_s * 3 / 4)
    lateral = 1.0 - p.difficulty
    for kind, count in (("static", p.n_static), ("moving", p.n_moving)):
        for _ in range(count):
            for _attempt in range(500):
                name = names[int(rng.integers(len(names)))]
                t = float(rng.uniform(t_lo, t_hi))
                i = int(np.searchsorted(times, t))
                x, y, th = paths[name][min(i, len(times) - 1)]
                nx, ny = -math.sin(th), math.cos(th)
                off = float(rng.uniform(-1.0, 1.0)) * lateral
                size = float(rng.uniform(*p.size_range))
                if p.formation == "column" and kind == "static":
                    # the column's paths are the leader's path: keep statics beside the corridor
                    off = math.copysign(p.leader_clearance + body_r + size * math.sqrt(2)
                                        + 0.05 + abs(off) * 0.5, off)
                cx, cy = x + off * nx, y + off * ny
                if kind == "static":
                    if rng.random() < 0.6:
                        oc = ObstacleConfig(shape="circle", position=(cx, cy), radius=size,
                                            label=f"static near {name}")
                    else:
                        w = 2 * size
                        h = 2 * size * float(rng.uniform(0.5, 1.0))
                        ang = float(rng.uniform(-math.pi / 2, math.pi / 2))
                        oc = ObstacleConfig(shape="box", position=(cx, cy), size=(w, h),
                                            angle=ang, label=f"static near {name}")
                else:
                    speed = float(rng.uniform(*p.speed_range))
                    cross = float(rng.uniform(math.pi / 4, (3 + p.difficulty) * math.pi / 4))
                    psi = th + cross * (1 if rng.random() < 0.5 else -1)
                    vxo, vyo = speed * math.cos(psi), speed * math.sin(psi)
                    motion = TrajectoryConfig(kind="linear", x0=cx - vxo * t, y0=cy - vyo * t,
                                              vx=vxo, vy=vyo)
                    oc = ObstacleConfig(shape="circle", radius=size, motion=motion,
                                        label=f"moving across {name} at t={t:.1f}s")
                if ok(oc):
                    placed.append(oc)
                    break
            else:
                raise ValueError(f"random_clutter(seed={p.seed}): could not place a {kind} "
                                 f"obstacle after 500 attempts; lower n_static/n_moving or "
                                 f"size_range")
    scenario = skeleton.with_overrides(obstacles=[to_dict(o) for o in placed])
    if p.walls:
        pts = [lead_xy] + [paths[n][:, :2] for n in names]
        for o in placed:
            c = np.array([o.centre(float(t)) for t in times])
            pts.append(c - o.bounding_radius())
            pts.append(c + o.bounding_radius())
        allp = np.vstack(pts)
        margin = 1.5
        lo, hi = allp.min(0) - margin, allp.max(0) + margin
        scenario = scenario.with_overrides(arena={
            "bounds": [float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])], "walls": True})
    return scenario

