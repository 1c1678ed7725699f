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
:func:`~formation_marl.sim.geometry.surface_distance` (re-exported here) and
:func:`~formation_marl.sim.geometry.obstacle_gap`.
"""

from __future__ import annotations

import importlib.resources
import itertools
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
from formation_marl.sim.geometry import (
    gap_segment,
    obstacle_gap,
    polyline_crosses,
    surface_distance,
)

_PACKAGE = "formation_marl.configs.scenarios"


# --------------------------------------------------------------------------- geometry
def nominal_paths(scenario: ScenarioConfig, times) -> dict[str, np.ndarray]:
    """Nominal poses ``(len(times), 3)`` of every robot when the formation is exact: the leader on
    its reference, each follower on its eq. (8) waypoint
    ``p_leader - l (cos(beta + theta), sin(beta + theta))`` with ``theta`` the leader's heading
    (the paper sets ``theta_i = theta_{i-1}``)."""
    links = [(f.leader, f.l, f.beta) for f in scenario.followers]
    return _link_paths(scenario.leader.trajectory.build(), links, scenario.follower_names, times)


def _link_paths(traj, links, names, times) -> dict[str, np.ndarray]:
    """:func:`nominal_paths` from a leader trajectory and ``(leader, l, beta)`` links."""
    times = np.asarray(times, dtype=float)
    lead = np.array([traj.pose(float(t)) for t in times])
    out = {"leader": lead}
    theta = lead[:, 2]
    for name, (leader, l, beta) in zip(names, links, strict=True):
        pos = out[leader][:, :2] - l * np.stack([np.cos(beta + theta), np.sin(beta + theta)], 1)
        out[name] = np.column_stack([pos, theta])
    return out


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
    # validate the parameters and the scenario overrides once; the overrides on a world with no
    # obstacles, which always builds and costs little (a crowded seed's failure takes seconds)
    _generator_params(data, overrides)
    _from_generator(data, {**overrides, "n_static": 0, "n_moving": 0})

    def sample(seed: int) -> ScenarioConfig:
        return _from_generator(data, {**overrides, "seed": int(seed)})

    return sample


def _from_generator(data: dict, overrides: dict[str, Any]) -> ScenarioConfig:
    p, rest = _generator_params(data, overrides)
    scenario = random_clutter(**{f.name: getattr(p, f.name) for f in fields(p)})
    return scenario.with_overrides(**rest) if rest else scenario


def _generator_params(data: dict, overrides: dict[str, Any]
                      ) -> tuple[RandomClutterParams, dict[str, Any]]:
    """The validated generator parameters of a generator file plus ``overrides``, and the
    overrides that are not generator parameters (scenario overrides)."""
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
    return from_mapping(RandomClutterParams, params, "params"), rest


# --------------------------------------------------------------------------- random clutter
class UnbuildableWorld(ValueError):
    """``random_clutter`` found no placement for an obstacle with this seed (the parameters are
    valid; another seed may build)."""


#: World seeds a drawing caller (``resample_world``, a training pool) tries before it reports
#: that the generator's parameters (almost) never build a world.
BUILD_TRIES = 64


def first_buildable(sample, seeds, what: str, tries: int = BUILD_TRIES) -> tuple[int, Any]:
    """``(seed, sample(seed))`` for the first of ``seeds`` (an iterable, consumed lazily) whose
    world builds; seeds naming no world (``sample`` raises :class:`UnbuildableWorld`) are
    skipped.

    For callers that *draw* world seeds (training on resampled worlds): a world seed is a name,
    and with crowded parameters (many obstacles on a short horizon) some names have no world.
    Raises :class:`ConfigError` naming ``what`` after ``tries`` seeds without a world.
    """
    tried, last = [], None
    for seed in itertools.islice(seeds, tries):
        tried.append(int(seed))
        try:
            return tried[-1], sample(tried[-1])
        except UnbuildableWorld as exc:
            last = exc
    shown = ", ".join(map(str, tried[:5])) + (", ..." if len(tried) > 5 else "")
    raise ConfigError(f"{what}: none of {len(tried)} world seeds ({shown}) built a world with "
                      f"these generator parameters (last: {last}); lower n_static / n_moving / "
                      f"size_range or raise horizon_s")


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
    pass_margin: float = field(default=0.2, metadata=bounds(0.0, None))
    mover_speed_frac: float = field(default=0.5, metadata=bounds(0.0, 1.0, lo_open=True))

    def __post_init__(self) -> None:
        validate(self, "random_clutter")
        if self.formation not in ("wedge", "line", "column"):
            raise ConfigError(f"formation: {self.formation!r} is not one of "
                              f"['wedge', 'line', 'column']")
        for name in ("size_range", "speed_range"):
            lo, hi = getattr(self, name)
            if lo > hi:
                raise ConfigError(f"{name}: lower bound {lo} exceeds upper bound {hi}")
        v_slowest = _follower_v_max(0)
        if self.speed_range[1] > self.mover_speed_frac * v_slowest:
            raise ConfigError(f"speed_range: the fastest mover ({self.speed_range[1]} m/s) "
                              f"must not exceed mover_speed_frac * the slowest follower's "
                              f"v_max = {self.mover_speed_frac} * {v_slowest} m/s (a follower "
                              f"must be able to get out of any mover's way)")


def _follower_v_max(k: int) -> float:
    """``v_max`` (m/s) of the ``k``-th follower of a random_clutter world: outer ranks faster."""
    return 1.1 + 0.5 * (k // 2)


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


class _Placement:
    """The rejection tests of :func:`random_clutter` (docs/scenarios.md, "Guarantees").

    ``times`` is the check grid (s); ``paths`` the nominal paths on it (``nominal_paths``);
    ``pass_gap`` the narrowest gap (m) a follower's path may lead through.
    """

    def __init__(self, p: RandomClutterParams, times, paths, names, body_r: float) -> None:
        self.p, self.times, self.paths, self.names, self.body_r = p, times, paths, names, body_r
        self.pass_gap = 2.0 * (body_r + p.pass_margin)
        self.lead = paths["leader"][:, :2]
        self.initial = np.array([paths[n][0, :2] for n in ("leader", *names)])
        self.followers = np.stack([paths[n][:, :2] for n in names])      # (F, T, 2)
        self.placed: list[tuple[ObstacleConfig, np.ndarray]] = []        # (config, centres)

    def centres(self, oc: ObstacleConfig) -> np.ndarray:
        """``oc``'s centre (m) at every grid time, shape (T, 2) (``ObstacleConfig.centre``)."""
        if not oc.is_moving:
            return np.tile(oc.centre(), (len(self.times), 1))
        path = oc.motion.build()  # once, not once per grid time
        return np.array([path.position_xy(t) for t in self.times.tolist()], dtype=float)

    def _gap_over_time(self, oc, c_oc, other, c_other) -> np.ndarray:
        """Surface gap (m) between two obstacles at every grid time (one of them moving)."""
        if other.shape == "circle" and oc.shape == "circle":
            return np.hypot(*(c_oc - c_other).T) - oc.radius - other.radius
        mover, c_mover, fixed = (oc, c_oc, other) if oc.is_moving else (other, c_other, oc)
        if fixed.is_moving:  # two moving non-circles: not produced by the generator
            return np.array([obstacle_gap(oc, other, float(t)) for t in self.times])
        return surface_distance(fixed, c_mover) - mover.radius

    def ok(self, oc: ObstacleConfig) -> bool:
        p, body_r = self.p, self.body_r
        c_oc = self.centres(oc)
        # leader: its path (static) / its position at the same time (moving), plus the hull
        if oc.is_moving:
            if np.any(np.hypot(*(c_oc - self.lead).T) - oc.radius < p.leader_clearance + body_r):
                return False
        elif np.any(surface_distance(oc, self.lead) < p.leader_clearance + body_r):
            return False
        # initial robots: r_p + hull at t = 0
        if np.any(surface_distance(oc, self.initial, 0.0) < p.r_p + body_r):
            return False
        for other, c_other in self.placed:
            if not (oc.is_moving or other.is_moving):
                gap = obstacle_gap(oc, other)
                if gap < 0.1:
                    return False
                if gap < self.pass_gap:
                    a, b = gap_segment(oc, other)
                    if any(polyline_crosses(self.followers[f], a, b)
                           for f in range(len(self.names))):
                        return False  # a follower's path leads through a narrow gap
                continue
            gap = self._gap_over_time(oc, c_oc, other, c_other)
            if np.any(gap < 0.1):
                return False
            narrow = gap < self.pass_gap
            if np.any(narrow):
                # a follower's nominal position inside a narrow gap between a mover and
                # something else (its surface distances to both sum to less than pass_gap)
                d_oc = np.hypot(*(self.followers - c_oc).transpose(2, 0, 1)) \
                    - oc.bounding_radius()
                d_other = np.hypot(*(self.followers - c_other).transpose(2, 0, 1)) \
                    - other.bounding_radius()
                if np.any(narrow & (d_oc + d_other < self.pass_gap)):
                    return False
        return True


def random_clutter(seed: int = 0, n_followers: int = 2, formation: str = "wedge",
                   n_static: int = 6, n_moving: int = 2,
                   size_range: tuple[float, float] = (0.15, 0.4),
                   speed_range: tuple[float, float] = (0.05, 0.3), difficulty: float = 0.5,
                   horizon_s: float = 40.0, spacing: float = 1.2, r_p: float = 0.35,
                   leader_clearance: float = 0.5, walls: bool = True,
                   disturbance: float = 0.0, pass_margin: float = 0.2,
                   mover_speed_frac: float = 0.5) -> ScenarioConfig:
    """A seeded cluttered world (same arguments -> identical scenario).

    Leader: a sinusoid starting at the origin with heading 0 (``vx`` in [0.25, 0.4] m/s,
    amplitude in [0.5, 1.5] m, ``omega`` in [0.1, 0.25] rad/s). Followers start on their eq. (8)
    waypoints of a ``wedge`` (beta = -+pi/3), ``line`` (beta = -+pi/2) or ``column`` (beta = 0,
    each following the previous follower) formation, ``spacing`` m apart per rank.

    Static obstacles (circles, or boxes at a random angle; half-size in ``size_range``) are centred
    on a random follower's nominal path at a random time, shifted sideways by up to
    ``(1 - difficulty)`` m. Moving circles (one radius per world drawn from ``size_range``: the
    "circle shape with known radius" of Section 3.1.2, which ``AgentSpec.obstacle_radius``
    reports; speed in ``speed_range``) travel on straight lines that cross a follower's nominal
    path at a random time, at 45 to ``135 + 45 difficulty`` degrees to it (up to head-on when
    ``difficulty`` is 1).

    Guarantees (rejection sampling; docs/scenarios.md states and tests them): every obstacle
    surface stays ``leader_clearance`` + hull radius away from the leader's path (static) or
    from the leader's position at the same time (moving); ``r_p`` + hull radius away from every
    initial robot; obstacles keep >= 0.1 m from each other (moving ones over the whole horizon);
    no follower's nominal path leads through a gap narrower than ``pass_gap = 2 (hull radius +
    pass_margin)`` between two static obstacles; no follower's nominal position is within
    ``pass_gap`` of both a mover and another obstacle while the gap between those two is
    narrower than ``pass_gap`` (no pinning); every mover is slower than ``mover_speed_frac``
    times the slowest follower's ``v_max`` (``speed_range`` above that is rejected). In a
    ``column`` the followers' nominal paths are the leader's own path, so static obstacles go
    just outside the leader's clearance corridor (only moving ones cross the column). Walls, if
    requested, enclose everything with a 1.5 m margin. Raises ``ValueError`` if an obstacle
    cannot be placed in 2000 attempts (:class:`UnbuildableWorld`: this seed has no world with
    these parameters; other seeds may).
    """
    p = RandomClutterParams(seed=seed, n_followers=n_followers, formation=formation,
                            n_static=n_static, n_moving=n_moving, size_range=tuple(size_range),
                            speed_range=tuple(speed_range), difficulty=difficulty,
                            horizon_s=horizon_s, spacing=spacing, r_p=r_p,
                            leader_clearance=leader_clearance, walls=walls,
                            disturbance=disturbance, pass_margin=pass_margin,
                            mover_speed_frac=mover_speed_frac)
    rng = np.random.default_rng(p.seed)
    vx = float(rng.uniform(0.25, 0.4))
    amp = float(rng.uniform(0.5, 1.5))
    omega = float(rng.uniform(0.1, 0.25))
    mover_radius = float(rng.uniform(*p.size_range))  # one known radius (Section 3.1.2)
    leader_traj = {"kind": "sinusoid", "vx": vx, "amplitude": amp, "omega": omega,
                   "x0": 0.0, "y0": -amp, "phase": math.pi / 2}
    control_dt = 0.02
    max_cycles = int(round(p.horizon_s / control_dt))
    links = _formation_links(p.n_followers, p.formation, p.spacing)
    names = tuple(f"follower_{k}" for k in range(p.n_followers))
    times = np.linspace(0.0, p.horizon_s, int(p.horizon_s * 10) + 1)
    paths = _link_paths(TrajectoryConfig(**leader_traj).build(),
                        [(d["leader"], d["l"], d["beta"]) for d in links], names, times)
    base = {
        "name": "random_clutter",
        "description": f"random_clutter(seed={p.seed}, formation={p.formation}, "
                       f"difficulty={p.difficulty})",
        "leader": {"trajectory": leader_traj, "v_max": 0.8, "w_max": math.pi / 2},
        "followers": [dict(link, initial_pose=[float(c) for c in paths[names[k]][0]],
                           v_max=_follower_v_max(k), w_max=math.pi / 2, r_p=p.r_p, r_s=p.r_p)
                      for k, link in enumerate(links)],
        "control_dt": control_dt, "substeps": 4, "max_cycles": max_cycles,
        "disturbance": {"kind": "uniform", "max_torque": p.disturbance},
    }
    skeleton = from_mapping(ScenarioConfig, base)
    body_r = skeleton.robot.body_radius
    place = _Placement(p, times, paths, names, body_r)

    t_lo, t_hi = min(3.0, p.horizon_s / 4), max(p.horizon_s - 3.0, p.horizon_s * 3 / 4)
    lateral = 1.0 - p.difficulty
    for kind, count in (("static", p.n_static), ("moving", p.n_moving)):
        for _ in range(count):
            for _attempt in range(2000):
                name = names[int(rng.integers(len(names)))]
                t = float(rng.uniform(t_lo, t_hi))
                i = int(np.searchsorted(times, t))
                x, y, th = paths[name][min(i, len(times) - 1)]
                nx, ny = -math.sin(th), math.cos(th)
                off = float(rng.uniform(-1.0, 1.0)) * lateral
                size = float(rng.uniform(*p.size_range)) if kind == "static" else mover_radius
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
                if place.ok(oc):
                    place.placed.append((oc, place.centres(oc)))
                    break
            else:
                raise UnbuildableWorld(f"random_clutter(seed={p.seed}): could not place a {kind} "
                                 f"obstacle after 2000 attempts; lower n_static/n_moving or "
                                 f"size_range")
    placed = [oc for oc, _ in place.placed]
    scenario = skeleton.with_overrides(obstacles=[to_dict(o) for o in placed])
    if p.walls:
        pts = [place.lead] + [paths[n][:, :2] for n in names]
        for o, c in place.placed:
            pts.append(c - o.bounding_radius())
            pts.append(c + o.bounding_radius())
        allp = np.vstack(pts)
        margin = 1.5
        lo, hi = allp.min(0) - margin, allp.max(0) + margin
        scenario = scenario.with_overrides(arena={
            "bounds": [float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])], "walls": True})
    return scenario
