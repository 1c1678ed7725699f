"""Leaderboard tasks: versioned YAML files in ``formation_marl.configs.tasks``.

A task is an env version plus frozen settings (``docs/leaderboard.md``, "Tasks"): the scenario
or generator with its overrides, the episode length, the frozen evaluation seeds, the training
seed range (disjoint from them), the metric thresholds and the reference scores (random = 0,
expert = 1) measured on the frozen seeds, with the commit that measured them.

* :func:`list_tasks` / :func:`load_task` -- packaged names or YAML paths, validated once
  (unknown keys, wrong types, out-of-range values and broken rules raise
  :class:`~formation_marl.configio.ConfigError` naming the file and the field).
* :func:`task_hash` -- the content hash recorded with every result.
* :func:`make_env` -- the task's env, built through PettingZoo's registry.
* :func:`write_references` -- replace the ``references:`` block of a task file.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.resources
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from formation_marl.configio import ConfigError, bounds, from_mapping, read_yaml, to_dict
from formation_marl.evaluation.metrics import Thresholds

__all__ = [
    "MIN_PROCEDURAL_SEEDS",
    "ReferenceScores",
    "References",
    "SeedRange",
    "Task",
    "TaskMetrics",
    "env_registry_id",
    "list_tasks",
    "load_task",
    "make_env",
    "task_hash",
    "write_references",
]

_PACKAGE = "formation_marl.configs.tasks"

#: a task whose worlds come from a generator (``procedural: true``) needs this many
#: frozen evaluation seeds (worlds)
MIN_PROCEDURAL_SEEDS = 50

#: the per-episode score every task ranks by (``docs/leaderboard.md``, "Scores")
SCORES = ("formation_score",)

_NAME = re.compile(r"^[a-z][a-z0-9_]*$")
_ENV = re.compile(r"^([a-z][a-z0-9_]*)_v(\d+)$")
_TASK_ID = re.compile(r"^([a-z][a-z0-9_]*_v\d+)/([a-z][a-z0-9_]*)$")


@dataclass(frozen=True)
class SeedRange:
    """Integer seeds ``start <= s < stop``."""

    start: int = field(metadata=bounds(0, None))
    stop: int = field(metadata=bounds(1, None))

    def __post_init__(self) -> None:
        if self.stop <= self.start:
            raise ConfigError(f"stop: {self.stop} must be > start {self.start}")

    def __contains__(self, seed: int) -> bool:
        return self.start <= seed < self.stop


@dataclass(frozen=True)
class TaskMetrics:
    """Which per-episode score ranks entries, and the formation-regained thresholds.

    Attributes:
        score: ``formation_score`` (``docs/leaderboard.md``): the team's fraction of samples in
            formation before its first contact.
        distance_frac / bearing_tol_rad / hold_s: the "in formation" test and the hold that
            "regained" and "held at the end" need (``docs/metrics.md``).
    """

    score: str = "formation_score"
    distance_frac: float = field(default=0.05, metadata=bounds(0.0, 1.0, lo_open=True))
    bearing_tol_rad: float = field(default=0.1, metadata=bounds(0.0, math.pi, lo_open=True))
    hold_s: float = field(default=1.0, metadata=bounds(0.0, None))

    def __post_init__(self) -> None:
        if self.score not in SCORES:
            raise ConfigError(f"score: {self.score!r} is not one of {list(SCORES)}")

    @property
    def thresholds(self) -> Thresholds:
        return Thresholds(distance_frac=self.distance_frac, bearing_tol_rad=self.bearing_tol_rad,
                          hold_s=self.hold_s)


@dataclass(frozen=True)
class ReferenceScores:
    """One reference policy's ``score`` on every frozen seed (in ``eval_seeds`` order)."""

    policy: str
    mean: float
    scores: tuple[float, ...]

    def __post_init__(self) -> None:
        if not self.scores:
            raise ConfigError("scores: empty; expected one score per evaluation seed")
        mean = math.fsum(self.scores) / len(self.scores)
        if abs(mean - self.mean) > 1e-9 * max(1.0, abs(mean)):
            raise ConfigError(f"mean: {self.mean!r} is not the mean of scores ({mean!r})")


@dataclass(frozen=True)
class References:
    """Reference scores (random = 0, expert = 1) and where they were measured."""

    random: ReferenceScores
    expert: ReferenceScores
    task_hash: str
    commit: str
    date: str
    package_version: str


@dataclass(frozen=True)
class Task:
    """One leaderboard task (a YAML file in ``configs/tasks/``; see ``docs/leaderboard.md``).

    Attributes:
        name: file stem, ``[a-z][a-z0-9_]*``; the task id is ``f"{env}/{name}"``.
        env: env name with its version, ``formation_v0``: must be registered with PettingZoo.
        version: task version, bumped whenever a setting below changes.
        description: one line for the leaderboard.
        scenario: packaged scenario name (``list_scenarios()``) or generator (``random_clutter``).
        overrides: scenario overrides (dotted, e.g. ``sensor.noise_std``) and, for a generator,
            generator parameters (e.g. ``n_followers``).
        procedural: the generator (``random_clutter``) builds one world per evaluation seed, with
            the seed as its world seed (at least ``MIN_PROCEDURAL_SEEDS`` evaluation seeds).
        max_cycles: episode length in steps (``control_dt`` each).
        eval_seeds: the frozen evaluation seeds (env ``reset(seed)`` and policy seeds).
        train_seeds: seeds a trainer may use; disjoint from ``eval_seeds``.
        metrics: score and thresholds.
        references: measured reference scores (None until measured).
    """

    name: str
    scenario: str
    max_cycles: int = field(metadata=bounds(1, None))
    eval_seeds: tuple[int, ...]
    train_seeds: SeedRange
    env: str = "formation_v0"
    version: int = field(default=1, metadata=bounds(1, None))
    description: str = ""
    overrides: dict[str, Any] = field(default_factory=dict)
    procedural: bool = False
    metrics: TaskMetrics = field(default_factory=TaskMetrics)
    references: References | None = None
    source: str | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        if not _NAME.match(self.name):
            raise ConfigError(f"name: {self.name!r} must match [a-z][a-z0-9_]*")
        if not _ENV.match(self.env):
            raise ConfigError(f"env: {self.env!r} must be NAME_vN, e.g. formation_v0")
        seeds = self.eval_seeds
        if not seeds:
            raise ConfigError("eval_seeds: empty; list the frozen evaluation seeds")
        for i, s in enumerate(seeds):
            if s < 0 or s >= 2 ** 32:
                raise ConfigError(f"eval_seeds[{i}]: {s} is outside the allowed range "
                                  f"[0, {2 ** 32 - 1}]")
        dup = sorted({s for s in seeds if seeds.count(s) > 1})
        if dup:
            raise ConfigError(f"eval_seeds: {dup} appear more than once")
        if self.procedural and len(seeds) < MIN_PROCEDURAL_SEEDS:
            raise ConfigError(f"eval_seeds: a procedural task (procedural: true) needs at "
                              f">= {MIN_PROCEDURAL_SEEDS} seeds, got {len(seeds)}")
        shared = [s for s in seeds if s in self.train_seeds]
        if shared:
            raise ConfigError(f"train_seeds: [{self.train_seeds.start}, "
                              f"{self.train_seeds.stop}) contains evaluation seeds "
                              f"{shared[:5]}{' ...' if len(shared) > 5 else ''}; the ranges "
                              "must be disjoint")
        refs = self.references
        if refs is not None:
            for label in ("random", "expert"):
                r = getattr(refs, label)
                if len(r.scores) != len(seeds):
                    raise ConfigError(f"references.{label}.scores: {len(r.scores)} scores for "
                                      f"{len(seeds)} evaluation seeds")
            if not refs.expert.mean > refs.random.mean:
                raise ConfigError(f"references: expert mean {refs.expert.mean!r} must exceed "
                                  f"random mean {refs.random.mean!r} (normalisation divides by "
                                  "their difference)")

    @property
    def id(self) -> str:
        """``formation_v0/<name>``."""
        return f"{self.env}/{self.name}"

    def definition(self) -> dict[str, Any]:
        """The task's settings as plain data (no references, no source path)."""
        d = to_dict(self)
        d.pop("references")
        d.pop("source")
        return d

    def normalise(self, score: float) -> float:
        """``(score - random) / (expert - random)`` with the stored references."""
        refs = self.require_references()
        return (score - refs.random.mean) / (refs.expert.mean - refs.random.mean)

    def require_references(self) -> References:
        if self.references is None:
            raise ConfigError(f"task {self.id}: no reference scores yet; measure them with "
                              f"'formation-marl leaderboard references --task {self.name}' "
                              "(--results DIR reuses the expert and random episodes of a run)")
        return self.references


# --------------------------------------------------------------------------- catalogue
def _resource_dir():
    return importlib.resources.files(_PACKAGE)


def list_tasks() -> list[str]:
    """Names of the packaged tasks (YAML files in ``formation_marl.configs.tasks``)."""
    return sorted(p.name[:-5] for p in _resource_dir().iterdir() if p.name.endswith(".yaml"))


def _is_path(name_or_path: str | Path) -> bool:
    s = str(name_or_path)
    return isinstance(name_or_path, Path) or "/" in s or "\\" in s or s.endswith((".yaml", ".yml"))


def task_path(name_or_path: str | Path) -> Path:
    """The file of a packaged task name or the given path (ConfigError if unknown)."""
    if _is_path(name_or_path):
        return Path(name_or_path)
    name = str(name_or_path)
    available = list_tasks()
    if name not in available:
        raise ConfigError(f"task {name!r} is unknown; available: {available} (or a task YAML "
                          "path)")
    with importlib.resources.as_file(_resource_dir() / f"{name}.yaml") as path:
        return Path(path)


def load_task(name_or_path: str | Path) -> Task:
    """Load and validate a packaged task by name (``clutter_wedge2``, or its id
    ``formation_v0/clutter_wedge2``) or a task YAML file by path."""
    s = str(name_or_path)
    m = _TASK_ID.match(s) if not isinstance(name_or_path, Path) else None
    if m is not None:
        task = load_task(m.group(2))
        if task.env != m.group(1):
            raise ConfigError(f"task {s!r}: the packaged task {m.group(2)!r} is for {task.env}")
        return task
    path = task_path(name_or_path)
    data = read_yaml(path)
    label = str(path) if _is_path(name_or_path) else f"{path.name}"
    if not isinstance(data, dict):
        raise ConfigError(f"{label}: expected a mapping of task settings")
    try:
        task = from_mapping(Task, {**data, "source": str(path)})
    except ConfigError as exc:
        raise ConfigError(f"{label}: {exc}") from None
    except ValueError as exc:  # e.g. Thresholds' own checks
        raise ConfigError(f"{label}: {exc}") from None
    if task.name != path.stem:
        raise ConfigError(f"{label}: name: {task.name!r} must equal the file name "
                          f"{path.stem!r}")
    return task


# --------------------------------------------------------------------------- env
def env_registry_id(env: str) -> str:
    """PettingZoo registry id of ``formation_v0`` (``formation_marl/formation-v0``); raises
    ConfigError if that env version is not registered (e.g. after a version bump)."""
    from pettingzoo import parallel_registry

    import formation_marl.envs  # noqa: F401 - registers the env

    m = _ENV.match(env)
    if m is None:
        raise ConfigError(f"env: {env!r} must be NAME_vN, e.g. formation_v0")
    env_id = f"formation_marl/{m.group(1)}-v{int(m.group(2))}"
    if env_id not in parallel_registry:
        ours = sorted(k for k in parallel_registry if k.startswith("formation_marl/"))
        raise ConfigError(f"env: {env!r} ({env_id}) is not registered with PettingZoo; "
                          f"registered: {ours}")
    return env_id


_WORLDS: dict[tuple, Any] = {}
_SAMPLERS: dict[tuple, Any] = {}


def world_config(task: Task, seed: int):
    """The ScenarioConfig an episode with ``seed`` runs in (cached per process): in a procedural
    task the generator's world with world seed ``seed``, else the task's fixed scenario (the
    seed then only drives the env's randomness: disturbance, sensor noise, start jitter)."""
    from formation_marl.sim.scenarios import load_scenario, scenario_sampler

    base = (task.scenario, json.dumps(task.overrides, sort_keys=True, default=str))
    key = (*base, seed if task.procedural else None)
    cfg = _WORLDS.get(key)
    if cfg is not None:
        return cfg
    try:
        if task.procedural:
            sampler = _SAMPLERS.get(base)
            if sampler is None:
                sampler = scenario_sampler(task.scenario, **task.overrides)
                if sampler is None:
                    raise ConfigError(f"scenario {task.scenario!r} is a fixed world; a "
                                      "procedural task needs a generator (random_clutter)")
                _SAMPLERS[base] = sampler
            cfg = sampler(int(seed))
        else:
            cfg = load_scenario(task.scenario, **task.overrides)
        cfg = cfg.with_overrides(max_cycles=task.max_cycles)
    except ValueError as exc:  # ConfigError included: a bad scenario or override
        raise ConfigError(f"task {task.id}: {exc}") from None
    if len(_WORLDS) > 256:
        _WORLDS.clear()
    _WORLDS[key] = cfg
    return cfg


def make_env(task: Task, seed: int):
    """The env of one episode of ``task``: ``pettingzoo.make("parallel", "formation_marl/
    formation-v0", scenario=world_config(task, seed))`` (then ``reset(seed=seed)`` it)."""
    from pettingzoo import make

    return make("parallel", env_registry_id(task.env), scenario=world_config(task, seed),
                max_cycles=task.max_cycles)


# --------------------------------------------------------------------------- hash
def _canonical(obj: Any) -> Any:
    """Floats to 12 significant digits (hash stable across libm last-bit differences)."""
    if isinstance(obj, float):
        return float(f"{obj:.12g}")
    if isinstance(obj, dict):
        return {str(k): _canonical(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_canonical(v) for v in obj]
    return obj


def task_hash(task: Task) -> str:
    """``sha256:<hex>`` of the task's settings and the world of its first evaluation seed.

    Covers everything that decides an episode apart from the code: the task definition (all
    fields except ``description``, ``references`` and the file path) and the resolved scenario
    config of the first evaluation episode (so an edited scenario file or generator shows up).
    A change to the env's observations, actions, rewards or dynamics is not visible here: it
    bumps the env version (``formation_v0`` -> ``formation_v1``), which is part of the hash.
    """
    definition = task.definition()
    definition.pop("description", None)
    key = json.dumps(definition, sort_keys=True, default=str)
    cached = _HASHES.get(key)
    if cached is None:
        world = to_dict(world_config(task, task.eval_seeds[0]))
        blob = json.dumps(_canonical({"task": definition, "world": world}), sort_keys=True,
                          separators=(",", ":"), allow_nan=False)
        cached = _HASHES[key] = "sha256:" + hashlib.sha256(blob.encode("utf-8")).hexdigest()
    return cached


_HASHES: dict[str, str] = {}


# --------------------------------------------------------------------------- references
_REF_HEADER = ("# references: written by 'formation-marl leaderboard references' (keep this "
               "block last;\n# the command replaces everything from 'references:' to the end "
               "of the file).\n")


def _flow_floats(values) -> str:
    return "[" + ", ".join(repr(float(v)) for v in values) + "]"


def references_yaml(refs: References) -> str:
    """The ``references:`` block as YAML text (scores in full precision)."""
    lines = [_REF_HEADER.rstrip("\n"), "references:"]
    for key in ("task_hash", "commit", "date", "package_version"):
        lines.append(f"  {key}: {json.dumps(getattr(refs, key))}")
    for label in ("random", "expert"):
        r: ReferenceScores = getattr(refs, label)
        lines.append(f"  {label}:")
        lines.append(f"    policy: {json.dumps(r.policy)}")
        lines.append(f"    mean: {float(r.mean)!r}")
        lines.append(f"    scores: {_flow_floats(r.scores)}")
    return "\n".join(lines) + "\n"


def write_references(path: str | Path, refs: References) -> Task:
    """Replace (or append) the ``references:`` block of the task file at ``path``, atomically,
    keeping everything before it (comments included). Returns the re-loaded task."""
    from formation_marl.leaderboard.io import atomic_write_text

    path = Path(path)
    text = path.read_text(encoding="utf-8")
    lines = text.splitlines(keepends=True)
    cut = len(lines)
    for i, line in enumerate(lines):
        if line.startswith("references:"):
            cut = i
            break
    # drop our own header comment right above the block
    while cut > 0 and lines[cut - 1].startswith(("# references:", "# the command replaces")):
        cut -= 1
    head = "".join(lines[:cut]).rstrip("\n") + "\n"
    atomic_write_text(path, head + references_yaml(refs))
    return load_task(path)


def replace(task: Task, **changes: Any) -> Task:
    """A copy of ``task`` with fields changed (re-validated)."""
    return dataclasses.replace(task, **changes)
