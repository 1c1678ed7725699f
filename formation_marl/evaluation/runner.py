"""Run policies in ``formation_v0`` and record / score / save the episodes.

* :func:`run_episode` plays one episode and returns an
  :class:`~formation_marl.evaluation.metrics.EpisodeRecord` with every ``infos[agent]`` entry of
  every step (``docs/architecture.md``, "Env contract") plus the policies' optional
  ``diagnostics()`` (``avoiding``, ``goacm_waypoint``, ``tracking_error`` (eq. 24),
  ``velocity_error`` (eq. 34)).
* :func:`evaluate` runs ``episodes`` episodes (episode ``k`` uses seed ``seed + k``), writes one
  JSON document per episode (schema: ``episode_schema.json``), optional ``.npz`` time series, a
  summary (JSON + markdown) with bootstrap CIs, and plots.

Heavy imports (the env, matplotlib, tqdm) are lazy.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from formation_marl import __version__
from formation_marl.baselines.base import Team
from formation_marl.core.angles import body_to_world, wrap_angle
from formation_marl.evaluation.metrics import (
    DEFAULT_THRESHOLDS,
    AgentTrace,
    EpisodeRecord,
    Thresholds,
    episode_metrics,
    summarize,
)
from formation_marl.sim.config import check_count, check_max_cycles, check_seed

__all__ = [
    "SCHEMA_VERSION",
    "AgentTeam",
    "EvaluationResult",
    "as_team",
    "run_episode",
    "resolve_policy_spec",
    "build_team",
    "resolve_scenario",
    "episode_document",
    "evaluate",
    "save_record_npz",
    "load_record_npz",
    "episode_filename",
    "obstacle_table",
]

SCHEMA_VERSION = 1
DEFAULT_KEY = "default"

PolicyFactory = Callable[[str, Any, list[str]], Any]


# ----------------------------------------------------------------------------------------------
# Teams
# ----------------------------------------------------------------------------------------------

#: The team abstraction is :class:`formation_marl.baselines.base.Team` (one class); this name
#: is kept for callers of the evaluation API.
AgentTeam = Team


def as_team(team: Any) -> Any:
    """A mapping ``agent -> policy`` becomes a :class:`~formation_marl.baselines.base.Team`; a
    team object (anything with ``reset`` and ``act``) is returned as is."""
    if isinstance(team, Mapping):
        return Team(team)
    if callable(getattr(team, "act", None)) and callable(getattr(team, "reset", None)):
        return team
    raise TypeError(f"team: expected a mapping agent -> policy or an object with reset()/act(), "
                    f"got {type(team).__name__}")


# ----------------------------------------------------------------------------------------------
# One episode
# ----------------------------------------------------------------------------------------------

def _not_reported(n: int) -> np.ndarray:
    a = np.full(n, np.nan)
    a.setflags(write=False)
    return a


#: "not reported" samples of the optional diagnostics (read-only, shared by every step)
_NAN = {n: _not_reported(n) for n in (2, 3)}

_REQUIRED_INFO = ("pose", "leader_pose", "waypoint", "distance_error", "bearing_error",
                  "min_clearance", "collision", "torque", "time", "nearest_obstacle")


def _spec(env, agent):
    getter = getattr(env, "agent_spec", None)
    if getter is None:
        getter = getattr(getattr(env, "unwrapped", None), "agent_spec", None)
    if getter is None:
        raise TypeError("env: expected a formation_v0 env with agent_spec(agent)")
    return getter(agent)


def _spec_value(spec, name, default=None):
    value = getattr(spec, name, None)
    if value is None:
        link = getattr(spec, "formation", None) or getattr(spec, "link", None)
        value = getattr(link, name, None) if link is not None else None
    return default if value is None else value


class _Series:
    """Accumulates one agent's per-step samples."""

    def __init__(self) -> None:
        self.rows: dict[str, list] = {}
        self.avoid_missing = False

    def add(self, key: str, value) -> None:
        self.rows.setdefault(key, []).append(value)


def _vec(x, n: int, name: str, agent: str) -> np.ndarray:
    a = np.asarray(x, dtype=float).reshape(-1)
    if a.shape != (n,):
        raise ValueError(f"infos[{agent!r}][{name!r}]: expected {n} values, got shape "
                         f"{np.shape(x)}")
    return a


def _no_obstacle_clearance() -> float:
    """formation_v0's "nothing in the world" clearance sentinel (m); recorded as ``inf``."""
    try:
        from formation_marl.sim.world import NO_OBSTACLE_CLEARANCE
    except ImportError:  # pragma: no cover - the sim is part of the package
        return math.inf
    return float(NO_OBSTACLE_CLEARANCE)


def _obstacle_snapshot(env, poses_only: bool = False) -> list[dict[str, Any]] | None:
    """Obstacle geometry and current poses, for plots only (never given to policies);
    ``poses_only``: formation_v0's obstacles as ``{"pose"}`` alone (every step after the first).

    Uses ``env.obstacle_states()`` if the env has it (a list of dicts with ``id``, ``shape``
    ("circle" | "polygon"), ``radius`` (m) or body-frame ``vertices`` (n, 2) (m), ``pose``
    (x, y, theta) and ``static``), else formation_v0's ``env.world.obstacles``
    (``ObstacleState``: ``index``, ``shape``, ``moving``, ``position``, ``angle``, ``radius``,
    ``local_vertices``, ``label``). None when neither exists.
    """
    for obj in (env, getattr(env, "unwrapped", None)):
        fn = getattr(obj, "obstacle_states", None)
        if callable(fn):
            return list(fn())
    for obj in (env, getattr(env, "unwrapped", None)):
        world = getattr(obj, "world", None)
        obstacles = getattr(world, "obstacles", None)
        if obstacles is None:
            continue
        out = []
        for i, ob in enumerate(obstacles):
            pos = np.asarray(ob.position, dtype=float).reshape(2)
            if poses_only:
                out.append({"pose": np.array([pos[0], pos[1], float(getattr(ob, "angle", 0.0))])})
                continue
            d: dict[str, Any] = {
                "id": int(getattr(ob, "index", i)),
                "label": str(getattr(ob, "label", "") or ""),
                "static": not bool(getattr(ob, "moving", False)),
                "pose": np.array([pos[0], pos[1], float(getattr(ob, "angle", 0.0))]),
            }
            verts = getattr(ob, "local_vertices", None)
            if getattr(ob, "shape", "circle") == "circle" or verts is None:
                d["shape"] = "circle"
                d["radius"] = float(ob.radius)
            else:
                d["shape"] = "polygon"
                d["vertices"] = np.asarray(verts, dtype=float).reshape(-1, 2)
            out.append(d)
        return out
    return None


def run_episode(env, team, seed: int | None, max_cycles: int | None = None,
                progress: Any = None, policy_names: Mapping[str, str] | None = None,
                scenario_name: str | None = None) -> EpisodeRecord:
    """Play one episode of a PettingZoo parallel ``formation_v0`` env and record it.

    Args:
        env: the env (``reset(seed=...)`` / ``step(actions)`` / ``agents`` / ``agent_spec``).
        team: ``dict[agent, Policy]`` (an :class:`AgentTeam` is built) or a team object.
            ``team.reset(seed)`` is called once before the first step; each policy only sees the
            observations / infos of its own agents.
        seed: env and policy seed of this episode.
        max_cycles: stop after this many steps even if the env has not ended (a cap on this
            run, 0 plays none; None: the env decides).
        progress: optional tqdm-like object (``update(1)`` per step) or callable(step_index).
        policy_names: agent -> policy name stored in the record (metadata only).
        scenario_name: scenario name stored in the record (metadata only).

    Returns:
        An :class:`EpisodeRecord`; agents are the env's agents at reset. When the policies expose
        ``diagnostics()[agent]["avoiding"]`` at every step it is used as the avoidance flag,
        otherwise the flag is ``min_clearance < r_p`` (``agent_spec(agent).r_p``).
    """
    max_cycles = check_count(max_cycles, "max_cycles", minimum=0, allow_none=True)
    team = as_team(team)
    observations, infos = env.reset(seed=seed)
    agents = list(env.agents)
    specs = {a: _spec(env, a) for a in agents}
    team.reset(seed)
    series = {a: _Series() for a in agents}
    init_pose: dict[str, np.ndarray | None] = {}
    init_path: dict[str, float] = {}
    for a in agents:
        info = (infos or {}).get(a, {}) or {}
        init_pose[a] = _vec(info["pose"], 3, "pose", a) if "pose" in info else None
        init_path[a] = float(info.get("path_length", 0.0))
    obstacles0 = _obstacle_snapshot(env)
    obstacle_poses: list[list] = [] if obstacles0 is not None else None  # type: ignore[assignment]
    no_obstacle = _no_obstacle_clearance()
    prev_pose = dict(init_pose)
    step = 0
    terminated_early = False
    while env.agents and (max_cycles is None or step < max_cycles):
        actions = team.act(observations, infos)
        diag_fn = getattr(team, "diagnostics", None)
        diags = (diag_fn() or {}) if callable(diag_fn) else {}
        live = list(env.agents)
        observations, rewards, terminations, truncations, infos = env.step(
            {a: actions[a] for a in live if a in actions})
        for a in agents:
            if a not in infos:
                continue
            info = infos[a]
            missing = [k for k in _REQUIRED_INFO if k not in info]
            if missing:
                raise KeyError(f"infos[{a!r}] lacks {missing}; the env contract "
                               "(docs/architecture.md) requires them")
            s = series[a]
            for k in ("pose", "leader_pose", "waypoint"):
                s.add(k, _vec(info[k], 3, k, a))
            s.add("torque", _vec(info["torque"], 2, "torque", a))
            for k in ("distance_error", "bearing_error", "time"):
                s.add(k, float(info[k]))
            clear = float(info["min_clearance"])
            s.add("min_clearance", math.inf if clear >= no_obstacle else clear)
            s.add("collision", bool(info["collision"]))
            s.add("nearest_obstacle", int(info["nearest_obstacle"]))
            for k, cast in (("collisions", int), ("comms", bool), ("path_length", float)):
                if k in info:
                    s.add(k, cast(info[k]))
            if "wheel_velocity" in info:
                s.add("wheel_velocity", _vec(info["wheel_velocity"], 2, "wheel_velocity", a))
            s.add("reward", float(rewards.get(a, 0.0)))
            d = diags.get(a) or {}
            if "avoiding" in d:
                s.add("avoiding", bool(d["avoiding"]))
            else:
                s.avoid_missing = True
            for k, n in (("tracking_error", 3), ("velocity_error", 2)):
                v = d.get(k)
                s.add(k, _NAN[n] if v is None else _vec(v, n, k, a))
            # the expert reports the GOACM waypoint in its body frame at decision time (the
            # pose before this step); store it in the world frame
            v = d.get("goacm_waypoint")
            if v is None or prev_pose[a] is None:
                s.add("goacm_waypoint", _NAN[3])
            else:
                wb = _vec(v, 3, "goacm_waypoint", a)
                q = prev_pose[a]
                xy = body_to_world(wb[:2], q)
                s.add("goacm_waypoint", np.array([xy[0], xy[1], wrap_angle(q[2] + wb[2])]))
            prev_pose[a] = s.rows["pose"][-1]
        if obstacle_poses is not None:
            snap = _obstacle_snapshot(env, poses_only=True) or []
            obstacle_poses.append([np.asarray(o["pose"], dtype=float) for o in snap])
        if any(terminations.get(a, False) for a in live) and not any(
                truncations.get(a, False) for a in live):
            terminated_early = True
        step += 1
        if progress is not None:
            if callable(getattr(progress, "update", None)):
                progress.update(1)
            elif callable(progress):
                progress(step)

    traces = {a: _build_trace(a, series[a], specs[a], init_pose[a], init_path[a])
              for a in agents}
    dt = float(_spec_value(specs[agents[0]], "dt", 0.0)) if agents else 0.0
    if not dt > 0:
        raise ValueError(f"agent_spec({agents[0] if agents else None!r}).dt: {dt!r} must be > 0")
    return EpisodeRecord(
        agents=traces, dt=dt, seed=seed, scenario=scenario_name,
        policies=dict(policy_names or {}),
        obstacles=_obstacle_tracks(obstacles0, obstacle_poses),
        leader_trajectory=_root_leader(traces),
        terminated_early=terminated_early,
    )


def _obstacle_tracks(first, poses) -> list[dict[str, Any]] | None:
    if first is None:
        return None
    out = []
    for i, ob in enumerate(first):
        d = {k: v for k, v in ob.items() if k != "pose"}
        d["id"] = int(d.get("id", i))
        d["static"] = bool(d.get("static", False))
        if "vertices" in d:
            d["vertices"] = np.asarray(d["vertices"], dtype=float).reshape(-1, 2)
        track = [np.asarray(ob["pose"], dtype=float)] + [
            p[i] for p in poses if i < len(p)]
        arr = np.asarray(track, dtype=float).reshape(-1, 3)
        d["poses"] = arr[:1] if d["static"] else arr
        out.append(d)
    return out


def _root_leader(traces: Mapping[str, AgentTrace]) -> np.ndarray | None:
    """The root leader's trajectory: formation_v0 reports it as ``infos[agent]["leader_pose"]``
    for every follower."""
    for tr in traces.values():
        return tr.leader_pose.copy()
    return None


def _build_trace(agent: str, s: _Series, spec, init_pose, init_path: float) -> AgentTrace:
    rows = s.rows
    n = len(rows.get("time", []))

    def arr(key, tail=(), dtype=float):
        if key not in rows:
            return np.zeros((n, *tail), dtype=dtype)
        return np.asarray(rows[key], dtype=dtype).reshape(n, *tail)

    def opt(key, tail=(), dtype=float):
        if key not in rows or len(rows[key]) != n:
            return None
        a = np.asarray(rows[key], dtype=dtype).reshape(n, *tail)
        if dtype is float and not np.any(np.isfinite(a)):
            return None
        return a

    pose = arr("pose", (3,))
    min_clear = arr("min_clearance")
    r_p = _spec_value(spec, "r_p")
    if not s.avoid_missing and "avoiding" in rows and len(rows["avoiding"]) == n:
        avoiding = arr("avoiding", dtype=bool)
        source = "policy"
    else:
        if r_p is None:
            raise ValueError(f"agent_spec({agent!r}).r_p is missing: cannot derive the avoidance "
                             "flag (min_clearance < r_p) for a policy without diagnostics")
        avoiding = min_clear < float(r_p)
        source = "clearance"
    path = opt("path_length")
    if path is None:  # integrate the poses
        prev = init_pose if init_pose is not None else (pose[0] if n else np.zeros(3))
        xy = np.concatenate([np.asarray(prev, dtype=float)[None, :2], pose[:, :2]])
        path = init_path + np.cumsum(np.hypot(*np.diff(xy, axis=0).T)) if n else np.zeros(0)
    l = _spec_value(spec, "l")
    if l is None:
        raise ValueError(f"agent_spec({agent!r}).l (desired formation distance, m) is missing")
    beta = _spec_value(spec, "beta")
    leader = _spec_value(spec, "leader")
    return AgentTrace(
        time=arr("time"), pose=pose, leader_pose=arr("leader_pose", (3,)),
        waypoint=arr("waypoint", (3,)), distance_error=arr("distance_error"),
        bearing_error=arr("bearing_error"), min_clearance=min_clear,
        collision=arr("collision", dtype=bool), torque=arr("torque", (2,)),
        avoiding=avoiding, path_length=path,
        nearest_obstacle=arr("nearest_obstacle", dtype=np.int64),
        desired_distance=float(l), desired_bearing=None if beta is None else float(beta),
        leader=None if leader is None else str(leader),
        r_p=None if r_p is None else float(r_p), avoidance_source=source,
        collisions=opt("collisions", dtype=np.int64), comms=opt("comms", dtype=bool),
        wheel_velocity=opt("wheel_velocity", (2,)), tracking_error=opt("tracking_error", (3,)),
        velocity_error=opt("velocity_error", (2,)), goacm_waypoint=opt("goacm_waypoint", (3,)),
        reward=opt("reward"), path_length_start=init_path, initial_pose=init_pose,
    )


# ----------------------------------------------------------------------------------------------
# Time series files
# ----------------------------------------------------------------------------------------------

def _jsonable(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        return float(obj) if math.isfinite(float(obj)) else None
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def save_record_npz(record: EpisodeRecord, path: str | Path) -> Path:
    """Save a record's time series as compressed ``.npz`` (no pickles).

    Array ``"<agent>/<field>"`` per trace field (see :class:`AgentTrace`), ``"leader_trajectory"``,
    ``"obstacle/<i>/poses"`` and ``"obstacle/<i>/vertices"``; everything else in the JSON string
    array ``"__meta__"``. Read back with :func:`load_record_npz`.
    """
    path = Path(path)
    arrays: dict[str, np.ndarray] = {}
    agents_meta = {}
    for name, tr in record.agents.items():
        for f in AgentTrace.ARRAY_FIELDS:
            v = getattr(tr, f)
            if v is not None:
                arrays[f"{name}/{f}"] = np.asarray(v)
        if tr.initial_pose is not None:
            arrays[f"{name}/initial_pose"] = tr.initial_pose
        agents_meta[name] = {
            "desired_distance": tr.desired_distance, "desired_bearing": tr.desired_bearing,
            "leader": tr.leader, "r_p": tr.r_p, "avoidance_source": tr.avoidance_source,
            "path_length_start": tr.path_length_start,
        }
    obstacles_meta = None
    if record.obstacles is not None:
        obstacles_meta = []
        for i, ob in enumerate(record.obstacles):
            meta = {}
            for k, v in ob.items():
                if k in ("poses", "vertices"):
                    arrays[f"obstacle/{i}/{k}"] = np.asarray(v, dtype=float)
                else:
                    meta[k] = _jsonable(v)
            obstacles_meta.append(meta)
    if record.leader_trajectory is not None:
        arrays["leader_trajectory"] = record.leader_trajectory
    meta = {"dt": record.dt, "seed": record.seed, "scenario": record.scenario,
            "policies": record.policies, "terminated_early": record.terminated_early,
            "agents": agents_meta, "agent_order": list(record.agents),
            "obstacles": obstacles_meta, "version": __version__}
    arrays["__meta__"] = np.array(json.dumps(meta))
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **arrays)
    return path


def load_record_npz(path: str | Path) -> EpisodeRecord:
    """Inverse of :func:`save_record_npz`."""
    with np.load(Path(path), allow_pickle=False) as z:
        data = {k: z[k] for k in z.files}
    meta = json.loads(str(data.pop("__meta__")))
    agents = {}
    for name in meta["agent_order"]:
        kw = {f: data[f"{name}/{f}"] for f in AgentTrace.ARRAY_FIELDS if f"{name}/{f}" in data}
        kw["initial_pose"] = data.get(f"{name}/initial_pose")
        kw.update(meta["agents"][name])
        agents[name] = AgentTrace(**kw)
    obstacles = None
    if meta["obstacles"] is not None:
        obstacles = []
        for i, ob in enumerate(meta["obstacles"]):
            ob = dict(ob)
            for k in ("poses", "vertices"):
                if f"obstacle/{i}/{k}" in data:
                    ob[k] = data[f"obstacle/{i}/{k}"]
            obstacles.append(ob)
    return EpisodeRecord(agents=agents, dt=meta["dt"], seed=meta["seed"],
                         scenario=meta["scenario"], policies=meta["policies"],
                         obstacles=obstacles, leader_trajectory=data.get("leader_trajectory"),
                         terminated_early=meta["terminated_early"])


# ----------------------------------------------------------------------------------------------
# Policy specs, scenarios, documents
# ----------------------------------------------------------------------------------------------

def resolve_policy_spec(policy_spec: str | Mapping[str, str], agents: Sequence[str]
                        ) -> dict[str, str]:
    """Policy name per agent from ``"name"`` or ``{"default": name, agent: name, ...}``.

    Raises:
        ValueError: an unknown agent key (lists the allowed agents), or an agent without a policy
            and no ``"default"``.
    """
    if isinstance(policy_spec, str):
        policy_spec = {DEFAULT_KEY: policy_spec}
    if not isinstance(policy_spec, Mapping):
        raise ValueError(f"policy_spec: expected a name or a mapping agent -> name, got "
                         f"{type(policy_spec).__name__}")
    unknown = sorted(set(policy_spec) - set(agents) - {DEFAULT_KEY})
    if unknown:
        raise ValueError(f"policy for unknown agent(s) {unknown}; allowed agents: {list(agents)}")
    out = {}
    for a in agents:
        name = policy_spec.get(a, policy_spec.get(DEFAULT_KEY))
        if not isinstance(name, str) or not name:
            raise ValueError(f"policy for {a!r}: none given and no {DEFAULT_KEY!r} policy")
        out[a] = name
    return out


def build_team(env, assignment: Mapping[str, str],
               policy_factory: PolicyFactory | None = None) -> Team:
    """One policy per distinct name, built for all agents that use it (so a multi-agent expert
    can coordinate, paper Section 3.1.4), combined into an :class:`AgentTeam`."""
    if policy_factory is None:
        from formation_marl.baselines import make_policy as policy_factory
    by_name: dict[str, list[str]] = {}
    for agent, name in assignment.items():
        by_name.setdefault(name, []).append(agent)
    team: dict[str, Any] = {}
    for name, agents in by_name.items():
        policy = policy_factory(name, env, list(agents))
        team.update({a: policy for a in agents})
    return Team({a: team[a] for a in assignment})


def resolve_scenario(scenario, max_cycles: int | None = None
                     ) -> tuple[Any, str | None, str | None]:
    """``(config, name, source)``: a name, YAML path or ``ScenarioConfig`` is resolved (with
    ``max_cycles`` applied and checked) by ``formation_marl.sim.scenarios.resolve_scenario``;
    another config object (a custom ``env_factory``'s) is used as is, ``max_cycles`` checked
    by ``check_max_cycles``."""
    from formation_marl.sim.config import ScenarioConfig
    from formation_marl.sim.scenarios import resolve_scenario as resolve

    source = str(scenario) if isinstance(scenario, (str, Path)) else None
    if source is not None or isinstance(scenario, ScenarioConfig):
        cfg = resolve(source if source is not None else scenario, max_cycles=max_cycles)
    else:
        check_max_cycles(max_cycles)
        cfg = scenario
    name = cfg.get("name") if isinstance(cfg, Mapping) else getattr(cfg, "name", None)
    if name is None and source is not None:
        name = Path(source).stem
    return cfg, (None if name is None else str(name)), source


def _config_dict(cfg) -> Any:
    if cfg is None:
        return None
    if dataclasses.is_dataclass(cfg) and not isinstance(cfg, type):
        from formation_marl.configio import to_dict

        return _jsonable(to_dict(cfg))
    if isinstance(cfg, Mapping):
        return _jsonable(dict(cfg))
    return None


def episode_filename(k: int, ext: str) -> str:
    """``episode_0007.json`` etc."""
    return f"episode_{k:04d}.{ext}"


def episode_document(record: EpisodeRecord, *, episode: int, scenario_config: Any = None,
                     scenario_source: str | None = None, max_cycles: int | None = None,
                     thresholds: Thresholds = DEFAULT_THRESHOLDS, timeseries: str | None = None,
                     metrics: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The per-episode JSON document (validated by ``schema.validate_episode``)."""
    return {
        "schema_version": SCHEMA_VERSION,
        "kind": "formation_marl.episode",
        "package": {"name": "formation-marl", "version": __version__},
        "scenario": {"name": record.scenario, "source": scenario_source,
                     "config": _config_dict(scenario_config)},
        "episode": int(episode),
        "seed": record.seed,
        "policies": dict(record.policies),
        "max_cycles": max_cycles,
        "dt_s": record.dt,
        "terminated_early": record.terminated_early,
        "thresholds": dataclasses.asdict(thresholds),
        "obstacles": obstacle_table(record),
        "metrics": dict(metrics) if metrics is not None else episode_metrics(record, thresholds),
        "timeseries": timeseries,
    }


def obstacle_table(record: EpisodeRecord) -> list[dict[str, Any]] | None:
    """``[{"id", "label", "shape", "static"}]`` of the record's obstacles (None if unknown);
    ids are the ``nearest_obstacle`` ids used by the per-obstacle metrics."""
    if record.obstacles is None:
        return None
    return [{"id": int(ob.get("id", i)), "label": str(ob.get("label", "") or ""),
             "shape": str(ob.get("shape", "circle")), "static": bool(ob.get("static", False))}
            for i, ob in enumerate(record.obstacles)]


def _dump_json(doc, path: Path) -> None:
    path.write_text(json.dumps(doc, indent=2, allow_nan=False) + "\n", encoding="utf-8")


# ----------------------------------------------------------------------------------------------
# evaluate
# ----------------------------------------------------------------------------------------------

@dataclasses.dataclass
class EvaluationResult:
    """What :func:`evaluate` produced.

    Attributes:
        out_dir: output directory (None if nothing was written).
        documents: per-episode JSON documents (:func:`episode_document`).
        records: the :class:`EpisodeRecord` of every episode.
        summary: the summary document (``summary.json``).
        files: label -> written path (``"summary_json"``, ``"summary_md"``, ``"episode_<k>"``,
            ``"timeseries_<k>"``, plot names).
    """

    out_dir: Path | None
    documents: list[dict[str, Any]]
    records: list[EpisodeRecord]
    summary: dict[str, Any]
    files: dict[str, Path]


def _default_env_factory(cfg, max_cycles):
    """formation_v0 on the resolved ``cfg`` (which already carries ``max_cycles``)."""
    from formation_marl.envs import formation_v0

    return formation_v0.parallel_env(scenario=cfg)


def _make_progress(total: int | None, quiet: bool, desc: str):
    if quiet or not sys.stderr.isatty():
        return None
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency
        return None
    return tqdm(total=total, desc=desc, unit="step", leave=False)


def evaluate(scenario, policy_spec: str | Mapping[str, str], episodes: int = 1, seed: int = 0,
             out_dir: str | Path | None = None, policy_factory: PolicyFactory | None = None, *,
             max_cycles: int | None = None, env_factory: Callable | None = None,
             save_timeseries: bool = True, make_plots: bool = True, plot_episodes: int = 1,
             thresholds: Thresholds = DEFAULT_THRESHOLDS, n_resamples: int = 2000,
             quiet: bool = False, progress: Any = None) -> EvaluationResult:
    """Evaluate a (possibly mixed) team on a scenario over several seeded episodes.

    Args:
        scenario: scenario name, YAML path or config object (``resolve_scenario``).
        policy_spec: ``"expert"`` or ``{"default": "expert", "follower_1": "apfm"}``.
        episodes: number of episodes (>= 1); episode ``k`` uses seed ``seed + k``.
        seed: base seed (int >= 0).
        out_dir: where to write ``episode_XXXX.json`` (+ ``.npz``), ``summary.json``,
            ``summary.md`` and ``plots/``; None writes nothing.
        policy_factory: ``(name, env, agents) -> Policy``; default
            ``formation_marl.baselines.make_policy``.
        max_cycles: episode step limit passed to the env (None: scenario default).
        env_factory: ``(scenario_config, max_cycles) -> env``; default ``formation_v0``.
        save_timeseries: write the ``.npz`` time series next to each episode JSON.
        make_plots: write plots of the first ``plot_episodes`` episodes (matplotlib Agg).
        thresholds: formation-regained test (metrics.Thresholds).
        n_resamples: bootstrap resamples of the summary CIs (seeded with ``seed``).
        quiet: no progress bar (it is also off when stderr is not a terminal).
        progress: report steps here instead of the own bar: a tqdm-like object (``update(1)``
            per step, not closed here) or a callable ``(step_in_episode)``.
    """
    episodes = check_count(episodes, "episodes")
    seed = check_seed(seed, "seed", allow_none=False)
    cfg, scen_name, source = resolve_scenario(scenario, max_cycles)
    env = (env_factory or _default_env_factory)(cfg, max_cycles)
    try:
        agents = list(getattr(env, "possible_agents", None) or env.agents)
        assignment = resolve_policy_spec(policy_spec, agents)
        team = build_team(env, assignment, policy_factory)
        out = Path(out_dir) if out_dir is not None else None
        if out is not None:
            out.mkdir(parents=True, exist_ok=True)
        files: dict[str, Path] = {}
        docs, records = [], []
        limit = max_cycles or getattr(env, "max_cycles", None)
        total = episodes * limit if isinstance(limit, int) else None
        bar = None if progress is not None else _make_progress(
            total, quiet, f"evaluate {scen_name or ''}".strip())
        try:
            for k in range(episodes):
                rec = run_episode(env, team, seed + k, max_cycles=max_cycles,
                                  progress=bar if progress is None else progress,
                                  policy_names=assignment, scenario_name=scen_name)
                ts_name = None
                if out is not None and save_timeseries:
                    ts_name = episode_filename(k, "npz")
                    files[f"timeseries_{k}"] = save_record_npz(rec, out / ts_name)
                # the env's resolved config (max_cycles applied; per-episode world when the
                # env resamples a generator scenario)
                doc = episode_document(rec, episode=k,
                                       scenario_config=getattr(env, "scenario", cfg),
                                       scenario_source=source,
                                       max_cycles=getattr(env, "max_cycles", max_cycles),
                                       thresholds=thresholds, timeseries=ts_name)
                if out is not None:
                    p = out / episode_filename(k, "json")
                    _dump_json(doc, p)
                    files[f"episode_{k}"] = p
                docs.append(doc)
                records.append(rec)
        finally:
            if bar is not None:
                bar.close()
    finally:
        close = getattr(env, "close", None)
        if callable(close):
            close()

    summary = {
        "schema_version": SCHEMA_VERSION,
        "kind": "formation_marl.summary",
        "package": {"name": "formation-marl", "version": __version__},
        "scenario": {"name": scen_name, "source": source},
        "policies": assignment,
        "episodes": episodes,
        "seeds": [seed + k for k in range(episodes)],
        "max_cycles": limit,
        "thresholds": dataclasses.asdict(thresholds),
        "obstacles": docs[0]["obstacles"] if docs else None,
        "summary": summarize(docs, n_resamples=n_resamples, rng=seed),
    }
    if out is not None:
        from formation_marl.evaluation.report import summary_markdown

        _dump_json(summary, out / "summary.json")
        files["summary_json"] = out / "summary.json"
        (out / "summary.md").write_text(summary_markdown(summary), encoding="utf-8")
        files["summary_md"] = out / "summary.md"
        if make_plots:
            from formation_marl.evaluation.plots import plot_episode

            for k, rec in enumerate(records[:max(0, plot_episodes)]):
                for label, p in plot_episode(rec, out / "plots",
                                             prefix=f"episode_{k:04d}").items():
                    files[f"plot_{k}_{label}"] = p
    return EvaluationResult(out_dir=out, documents=docs, records=records, summary=summary,
                            files=files)
