"""Measure a task's reference scores (random = 0, expert = 1) and store them in its file.

``formation-marl leaderboard references --task NAME`` plays the ``random`` and ``expert``
policies on every frozen evaluation seed (the same episodes as their leaderboard entries:
:func:`formation_marl.leaderboard.runner.play_job`), and writes the per-seed scores, their
means, the task's content hash, the commit, the date and the package version into the task
YAML's ``references:`` block. Re-run it whenever a reference policy changes (the leaderboard
notes it: the expert entry's score then differs from the stored reference).
"""

from __future__ import annotations

import math
from pathlib import Path

from formation_marl.configio import ConfigError
from formation_marl.leaderboard.entries import Entry
from formation_marl.leaderboard.runner import run_leaderboard
from formation_marl.leaderboard.tasks import (
    References,
    ReferenceScores,
    Task,
    task_hash,
    write_references,
)

__all__ = ["REFERENCE_POLICIES", "measure_references"]

#: label -> policy spec of the reference scores
REFERENCE_POLICIES = {"random": "random", "expert": "expert"}


def measure_references(task: Task, *, jobs: int = 1, write: bool = True, quiet: bool = False,
                       results: str | Path | None = None) -> tuple[References, Path | None]:
    """Play the reference policies on ``task``'s frozen seeds; ``(references, written path)``.

    ``results``: a leaderboard results folder; episodes of the reference policies found there
    (same task hash, same policy spec, every seed, no failure -- e.g. the built-in table's
    ``expert`` and ``random`` entries) are used instead of playing them again (they are
    deterministic, so the numbers are the same).

    Raises ConfigError if a reference policy fails on any seed, or if the expert does not beat
    random (normalisation divides by their difference).
    """
    from formation_marl.leaderboard.io import provenance

    by_label: dict[str, dict[int, float]] = {label: {} for label in REFERENCE_POLICIES}
    todo = []
    reused: list[dict] = []
    for label, spec in REFERENCE_POLICIES.items():
        found = _from_results(task, spec, results) if results is not None else None
        if found is None:
            todo.append(Entry(label, (spec,)))
        else:
            by_label[label], meta = found
            reused.append(meta or {})
    if todo:
        summary = run_leaderboard([task], todo, Path("."), jobs=jobs, quiet=quiet, write=False)
        for doc in summary.documents:
            label = doc["entry"]["name"]
            if doc["status"] != "ok":
                raise ConfigError(f"task {task.id}: reference policy {label!r} failed on seed "
                                  f"{doc['seed']}: {doc['error']}")
            by_label[label][doc["seed"]] = float(doc["scores"][task.metrics.score])
    prov = provenance()
    scores = {}
    for label, spec in REFERENCE_POLICIES.items():
        vals = tuple(by_label[label][s] for s in task.eval_seeds)
        scores[label] = ReferenceScores(policy=spec, mean=math.fsum(vals) / len(vals),
                                        scores=vals)
    # the provenance of the episodes: this checkout, or the runs whose results were reused
    sources = [prov] * bool(todo) + reused
    commits = sorted({m.get("commit", "unknown") + ("+dirty" if m.get("dirty") else "")
                      for m in sources})
    commit = ",".join(commits)
    date = max(str(m.get("date", prov["date"])) for m in sources)
    refs = References(random=scores["random"], expert=scores["expert"],
                      task_hash=task_hash(task), commit=commit, date=date,
                      package_version=prov["versions"]["formation_marl"])
    if not refs.expert.mean > refs.random.mean:
        raise ConfigError(f"task {task.id}: expert mean {refs.expert.mean:.6f} does not exceed "
                          f"random {refs.random.mean:.6f}; the task cannot be normalised")
    path = None
    if write:
        if task.source is None:
            raise ConfigError(f"task {task.id}: no source file to write the references to")
        path = Path(task.source)
        write_references(path, refs)
    return refs, path


def _from_results(task: Task, spec: str, results: str | Path
                  ) -> tuple[dict[int, float], dict | None] | None:
    """Scores of ``spec`` on every seed of ``task`` from a results folder and the provenance
    of that entry (``entry.json``), or None."""
    from formation_marl.leaderboard.results import load_results

    cells, _ = load_results(results, [task])
    for cell in cells.get(task.name, {}).values():
        docs = cell.runs.get(0, {})
        if (cell.n_runs == 1 and set(docs) >= set(task.eval_seeds)
                and all(docs[s]["status"] == "ok" and docs[s]["entry"]["policy"] == spec
                        for s in task.eval_seeds)):
            scores = {s: float(docs[s]["scores"][task.metrics.score]) for s in task.eval_seeds}
            return scores, cell.meta
    return None
