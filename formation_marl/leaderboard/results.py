"""Leaderboard tables from the per-episode JSON files (the source of truth).

:func:`load_results` reads ``<out>/<env>/<task>/<entry>/run_<k>/seed_<s>.json`` for the given
tasks, keeps files whose task hash is the task's current hash (others are stale: reported and
left out) and groups them into :class:`Cell` objects (one entry on one task).
:func:`build_leaderboard` turns them into the ranked table: per-task cells, IQM and mean of the
normalised score with stratified-bootstrap CIs, probability of improvement and performance
profiles (:mod:`.stats`). Normalisation uses the task file's FIXED references, so adding an
entry never moves another entry's numbers.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from formation_marl.configio import ConfigError
from formation_marl.leaderboard import stats
from formation_marl.leaderboard.runner import EPISODE_KIND
from formation_marl.leaderboard.scoring import SCORING_VERSION
from formation_marl.leaderboard.tasks import Task, task_hash

__all__ = ["Cell", "EntryRow", "Leaderboard", "build_leaderboard", "load_results"]

#: tau grid of the performance profiles (normalised score)
PROFILE_TAUS = np.round(np.linspace(-0.25, 1.5, 71), 6)


@dataclass
class Cell:
    """One entry's episodes on one task (all runs)."""

    task: Task
    entry: str
    runs: dict[int, dict[int, dict[str, Any]]] = field(default_factory=dict)  # run -> seed -> doc
    meta: dict[str, Any] | None = None

    @property
    def docs(self) -> list[dict[str, Any]]:
        order = {s: i for i, s in enumerate(self.task.eval_seeds)}
        return [self.runs[r][s] for r in sorted(self.runs)
                for s in sorted(self.runs[r], key=lambda s: order.get(s, math.inf))]

    @property
    def n_runs(self) -> int:
        if self.meta and self.meta.get("entry", {}).get("runs"):
            return len(self.meta["entry"]["runs"])
        return max(self.runs, default=-1) + 1

    @property
    def expected(self) -> int:
        return self.n_runs * len(self.task.eval_seeds)

    @property
    def failures(self) -> list[dict[str, Any]]:
        return [d for d in self.docs if d["status"] != "ok"]

    @property
    def ok_docs(self) -> list[dict[str, Any]]:
        return [d for d in self.docs if d["status"] == "ok"]

    @property
    def complete(self) -> bool:
        seeds = set(self.task.eval_seeds)
        return (len(self.runs) == self.n_runs
                and all(set(self.runs.get(r, {})) >= seeds for r in range(self.n_runs)))

    @property
    def usable(self) -> bool:
        """Complete and without failed episodes: it can be scored."""
        return self.complete and not self.failures

    def values(self, key: str) -> np.ndarray:
        """A score of every good episode (runs pooled), None dropped."""
        vals = [d["scores"][key] for d in self.ok_docs if d["scores"].get(key) is not None]
        return np.asarray(vals, dtype=float)

    def normalised(self) -> np.ndarray:
        refs = self.task.require_references()
        raw = self.values(self.task.metrics.score)
        return (raw - refs.random.mean) / (refs.expert.mean - refs.random.mean)

    def summary(self, n_resamples: int, seed: int) -> dict[str, Any]:
        ok = self.ok_docs
        out: dict[str, Any] = {"episodes": len(ok), "expected": self.expected,
                               "failed": len(self.failures), "complete": self.complete,
                               "errors": sorted({d["error"] for d in self.failures})[:3]}
        if not ok:
            return out
        norm = self.normalised()
        ci = stats.interval([norm], "mean", n_resamples=n_resamples, seed=seed)
        out["normalised"] = ci.to_dict()
        for key, label in (("success", "success_rate"), ("collision_free", "collision_free_rate"),
                           ("formation_score", "score"), ("time_in_formation",
                                                          "time_in_formation"),
                           ("distance_rms_m", "distance_rms_m"),
                           ("bearing_rms_rad", "bearing_rms_rad"),
                           ("avoidance_path_m", "avoidance_path_m"), ("return", "return")):
            v = self.values(key)
            out[label] = float(v.mean()) if v.size else None
        if self.n_runs > 1:  # per training seed: what rliable calls runs
            order = sorted(self.runs)
            per_run = []
            refs = self.task.require_references()
            for r in order:
                raw = [d["scores"][self.task.metrics.score] for d in self.runs[r].values()
                       if d["status"] == "ok"]
                per_run.append((float(np.mean(raw)) - refs.random.mean)
                               / (refs.expert.mean - refs.random.mean) if raw else None)
            out["normalised_per_run"] = per_run
        return out


def _read(path: Path) -> dict[str, Any] | None:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) and doc.get("kind") == EPISODE_KIND else None


def _matches_meta(meta: dict[str, Any] | None, doc: dict[str, Any]) -> bool:
    if meta is None:
        return True
    runs = meta.get("entry", {}).get("runs") or []
    run = int(doc["entry"]["run"])
    return run < len(runs) and runs[run] == doc["entry"]["policy"]


def load_results(out: str | Path, tasks: list[Task], entries: list[str] | None = None
                 ) -> tuple[dict[str, dict[str, Cell]], list[str]]:
    """``({task name: {entry name: Cell}}, warnings)`` from the results folder ``out``."""
    out = Path(out)
    cells: dict[str, dict[str, Cell]] = {}
    warnings: list[str] = []
    for task in tasks:
        thash = task_hash(task)
        root = out / task.env / task.name
        by_entry: dict[str, Cell] = {}
        if root.is_dir():
            for entry_dir in sorted(p for p in root.iterdir() if p.is_dir()):
                if entries is not None and entry_dir.name not in entries:
                    continue
                cell = Cell(task, entry_dir.name)
                meta_path = entry_dir / "entry.json"
                if meta_path.is_file():
                    try:
                        cell.meta = json.loads(meta_path.read_text(encoding="utf-8"))
                    except ValueError:
                        cell.meta = None
                if cell.meta is not None and cell.meta.get("task_hash") != thash:
                    cell.meta = None
                stale = rescore = 0
                for run_dir in sorted(entry_dir.glob("run_*")):
                    for path in sorted(run_dir.glob("seed_*.json")):
                        doc = _read(path)
                        if doc is None:
                            warnings.append(f"{path}: not a leaderboard episode file; ignored")
                            continue
                        if doc["task"]["hash"] != thash:
                            stale += 1
                            continue
                        if doc.get("scoring_version") != SCORING_VERSION:
                            rescore += 1
                            continue
                        if doc["seed"] not in task.eval_seeds:
                            continue
                        if not _matches_meta(cell.meta, doc):
                            continue  # an older spec of this entry name, or a dropped run
                        cell.runs.setdefault(int(doc["entry"]["run"]), {})[int(doc["seed"])] = doc
                if stale:
                    warnings.append(f"{task.id} / {entry_dir.name}: {stale} episode(s) from an "
                                    "older version of the task (different content hash) left "
                                    "out; re-run the entry")
                if rescore:
                    warnings.append(f"{task.id} / {entry_dir.name}: {rescore} episode(s) scored "
                                    f"by another version of the score definitions (now "
                                    f"{SCORING_VERSION}) left out; re-run the entry")
                if cell.runs:
                    by_entry[cell.entry] = cell
        cells[task.name] = by_entry
    return cells, warnings


@dataclass
class EntryRow:
    """One row of the ranked table."""

    name: str
    cells: dict[str, dict[str, Any]]          # task name -> Cell.summary()
    iqm: stats.Interval | None = None
    mean: stats.Interval | None = None
    success_rate: float | None = None
    collision_free_rate: float | None = None
    episodes: int = 0
    status: str = "ok"                       # ok | partial | failed | incomplete
    reason: str = ""
    tasks: list[str] = field(default_factory=list)  # the tasks its aggregates cover
    meta: dict[str, Any] | None = None
    rank: int | None = None


@dataclass
class Leaderboard:
    tasks: list[Task]
    rows: list[EntryRow]
    poi: dict[tuple[str, str], stats.Interval]
    profiles: dict[str, tuple[np.ndarray, np.ndarray | None, np.ndarray | None]]
    taus: np.ndarray
    notes: list[str]
    normalised: dict[str, list[np.ndarray]]  # ranked entry -> per-task normalised scores
    n_resamples: int
    confidence: float


def build_leaderboard(tasks: list[Task], cells: dict[str, dict[str, Cell]], *,
                      n_resamples: int = 2000, confidence: float = 0.95,
                      seed: int = 0) -> Leaderboard:
    """Rank the entries found in ``cells`` on ``tasks`` (see the module docstring)."""
    for task in tasks:
        refs = task.require_references()
        if refs.task_hash != task_hash(task):
            raise ConfigError(f"task {task.id}: its references were measured on another version "
                              f"of the task (hash {refs.task_hash[:19]}..., now "
                              f"{task_hash(task)[:19]}...); re-measure them with "
                              f"'formation-marl leaderboard references --task {task.name}'")
    names: list[str] = []
    for task in tasks:
        for name in cells.get(task.name, {}):
            if name not in names:
                names.append(name)
    rows: list[EntryRow] = []
    normalised: dict[str, list[np.ndarray]] = {}
    notes: list[str] = []
    for name in names:
        row = EntryRow(name, {})
        strata = []
        missing, not_run, failed = [], [], []
        for task in tasks:
            cell = cells.get(task.name, {}).get(name)
            if cell is None:
                not_run.append(task.name)
                continue
            row.meta = row.meta or cell.meta
            row.cells[task.name] = cell.summary(n_resamples, seed)
            row.episodes += len(cell.ok_docs)
            if cell.failures:
                failed.append(f"{task.name}: {cell.failures[0]['error']}")
            elif not cell.complete:
                missing.append(f"{task.name} ({len(cell.docs)}/{cell.expected} episodes)")
            else:
                strata.append(cell.normalised())
        if failed:
            row.status, row.reason = "failed", "; ".join(failed)
        elif missing or not strata:
            row.status, row.reason = "incomplete", "no complete results on " + ", ".join(
                missing + not_run)
        else:
            # an entry run on a subset of the tasks (e.g. a model for one team size) is scored
            # on its tasks but not ranked against entries scored on all of them
            row.tasks = [t.name for t in tasks if t.name not in not_run]
            if not_run:
                row.status = "partial"
                row.reason = (f"on {len(row.tasks)} of {len(tasks)} tasks (not run on "
                              f"{', '.join(not_run)})")
            row.iqm = stats.interval(strata, "iqm", n_resamples=n_resamples,
                                     confidence=confidence, seed=seed)
            row.mean = stats.interval(strata, "mean", n_resamples=n_resamples,
                                      confidence=confidence, seed=seed)
            row.success_rate = float(np.mean([row.cells[t]["success_rate"] for t in row.tasks]))
            row.collision_free_rate = float(np.mean([row.cells[t]["collision_free_rate"]
                                                     for t in row.tasks]))
            if not not_run:
                normalised[name] = strata
        rows.append(row)
    ranked = sorted((r for r in rows if r.status == "ok"),
                    key=lambda r: (-r.iqm.value, -r.mean.value, r.name))
    for i, r in enumerate(ranked):
        r.rank = i + 1
    partial = sorted((r for r in rows if r.status == "partial"),
                     key=lambda r: (-r.iqm.value, -r.mean.value, r.name))
    rest = [r for r in rows if r.status not in ("ok", "partial")]
    rows = ranked + partial + sorted(rest, key=lambda r: r.name)
    poi: dict[tuple[str, str], stats.Interval] = {}
    for a in ranked:
        for b in ranked:
            if a.name != b.name:
                poi[(a.name, b.name)] = stats.probability_of_improvement(
                    normalised[a.name], normalised[b.name], n_resamples=n_resamples,
                    confidence=confidence, seed=seed)
    profiles = {r.name: stats.performance_profile(normalised[r.name], PROFILE_TAUS,
                                                  n_resamples=n_resamples,
                                                  confidence=confidence, seed=seed)
                for r in ranked}
    for task in tasks:
        refs = task.require_references()
        for row in rows:
            cell = cells.get(task.name, {}).get(row.name)
            if cell is None or not cell.usable:
                continue
            for label in ("random", "expert"):
                ref = getattr(refs, label)
                specs = {json.dumps(d["entry"]["policy"]) for d in cell.docs}
                if specs == {json.dumps(ref.policy)}:
                    got = float(cell.values(task.metrics.score).mean())
                    if abs(got - ref.mean) > 1e-9:
                        notes.append(
                            f"{task.name}: entry {row.name!r} ({ref.policy}) scores {got:.4f} "
                            f"but the {label} reference (commit {refs.commit}) is "
                            f"{ref.mean:.4f}: the policy changed since the references were "
                            "measured; re-run 'formation-marl leaderboard references "
                            f"--task {task.name}'")
        gap = refs.expert.mean - refs.random.mean
        if gap < 0.05:
            notes.append(f"{task.name}: the expert reference ({refs.expert.mean:.4f}) is within "
                         f"{gap:.4f} of random ({refs.random.mean:.4f}); normalised scores on "
                         "this task are unstable")
    return Leaderboard(tasks=list(tasks), rows=rows, poi=poi, profiles=profiles,
                       taus=PROFILE_TAUS, notes=notes, normalised=normalised,
                       n_resamples=n_resamples, confidence=confidence)
