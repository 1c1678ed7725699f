"""Run leaderboard entries on tasks: one JSON file per episode, in parallel processes.

The unit of work is a :class:`Job`: one task and one frozen seed for every (entry, run) being
scored. The job builds the seed's world once (a procedural task's generator gets the seed as its
world seed; a fixed task's scenario is the same for every seed), then plays one episode per
(entry, run): a fresh env of that world made through PettingZoo's registry, the team built from
that env's agent specs, ``run_episode(env, team, seed)``, the episode document
(``formation_marl.evaluation``, validated against its schema) and the scores
(:mod:`.scoring`). Nothing carries over between episodes, so a result depends only on
(task, entry, seed): ``--jobs N`` gives byte-identical files for any N, and a re-run rewrites the
same bytes.

A policy that raises, returns NaN / inf (the env rejects such actions) or breaks the env is
recorded as a failed episode with its error; the run goes on. Files are written atomically.

Layout under ``out``::

    <env>/<task>/<entry>/run_<k>/seed_<seed>.json   per-episode JSON (the source of truth)
    <env>/<task>/<entry>/entry.json                 entry, training budget, commit, date, time
    last_run.json                                    the last run: tasks, entries, wall times
    runs.json                                        every run into this folder (history)
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from formation_marl.leaderboard.entries import Entry, PolicySpec, spec_mapping, spec_text
from formation_marl.leaderboard.io import dump_json, json_text, provenance
from formation_marl.leaderboard.scoring import SCORING_VERSION
from formation_marl.leaderboard.tasks import Task, make_env, task_hash, world_config

__all__ = ["EPISODE_KIND", "Job", "RunSummary", "episode_path", "play_job", "run_leaderboard"]

EPISODE_KIND = "formation_marl.leaderboard_episode"
SCHEMA_VERSION = 1


@dataclass(frozen=True)
class Job:
    """One task seed for several (entry name, run index, policy spec) items."""

    task: Task
    task_hash: str
    seed: int
    index: int
    items: tuple[tuple[str, int, PolicySpec], ...]


def episode_path(out: Path, task: Task, entry: str, run: int, seed: int) -> Path:
    return Path(out) / task.env / task.name / entry / f"run_{run}" / f"seed_{seed}.json"


# --------------------------------------------------------------------------- one job
def _pin_torch_threads() -> None:
    torch = sys.modules.get("torch")
    if torch is not None and torch.get_num_threads() != 1:
        torch.set_num_threads(1)


def _base_doc(task: Task, thash: str, seed: int, index: int, entry: str, run: int,
              spec: PolicySpec, error: str | None = None) -> dict[str, Any]:
    return {
        "schema_version": SCHEMA_VERSION,
        "kind": EPISODE_KIND,
        "task": {"id": task.id, "name": task.name, "version": task.version, "env": task.env,
                 "hash": thash},
        "entry": {"name": entry, "run": run, "policy": spec_mapping(spec)},
        "seed": seed,
        "index": index,
        "scoring_version": SCORING_VERSION,
        "status": "ok" if error is None else "failed",
        "error": error,
        "scores": None,
        "episode": None,
    }


def _episode(task: Task, thash: str, seed: int, index: int, entry: str, run: int,
             spec: PolicySpec) -> dict[str, Any]:
    from formation_marl.evaluation.runner import (
        build_team,
        episode_document,
        resolve_policy_spec,
        run_episode,
    )
    from formation_marl.evaluation.schema import validate_episode
    from formation_marl.leaderboard.scoring import episode_scores

    doc = _base_doc(task, thash, seed, index, entry, run, spec)
    thresholds = task.metrics.thresholds
    env = None
    try:
        env = make_env(task, seed)
        assignment = resolve_policy_spec(spec_mapping(spec), list(env.possible_agents))
        team = build_team(env, assignment)
        _pin_torch_threads()
        record = run_episode(env, team, seed, policy_names=assignment,
                             scenario_name=task.scenario)
        episode = episode_document(record, episode=index, scenario_config=env.scenario,
                                   scenario_source=task.id, max_cycles=env.max_cycles,
                                   thresholds=thresholds)
        validate_episode(episode)
        doc["scores"] = episode_scores(record, episode["metrics"], thresholds)
        doc["episode"] = episode
        json_text(doc)  # NaN / inf anywhere would fail here, not later
    except Exception as exc:  # the entry failed on this episode; the run goes on
        doc.update(status="failed", error=_error_text(exc), scores=None, episode=None)
    finally:
        if env is not None:
            try:
                env.close()
            except Exception:  # noqa: BLE001 - closing must not hide the episode's result
                pass
    return doc


def _error_text(exc: BaseException) -> str:
    text = f"{type(exc).__name__}: {exc}"
    return text if len(text) <= 2000 else text[:1997] + "..."


def play_job(job: Job) -> list[tuple[dict[str, Any], float, float]]:
    """Play every item of ``job``; ``[(episode JSON document, wall s, CPU s), ...]`` (the world
    is built once and its cost is charged to the first item)."""
    c0, t0 = time.process_time(), time.perf_counter()
    try:
        world_config(job.task, job.seed)  # built once, cached for the items below
        error = None
    except Exception as exc:  # a world that cannot be built fails every item of this seed
        error = _error_text(exc)
    out = []
    for entry, run, spec in job.items:
        if error is None:
            doc = _episode(job.task, job.task_hash, job.seed, job.index, entry, run, spec)
        else:
            doc = _base_doc(job.task, job.task_hash, job.seed, job.index, entry, run, spec,
                            error)
        c1, t1 = time.process_time(), time.perf_counter()
        out.append((doc, t1 - t0, c1 - c0))
        c0, t0 = c1, t1
    return out


def _init_worker() -> None:
    os.environ["OMP_NUM_THREADS"] = "1"
    os.environ["MKL_NUM_THREADS"] = "1"
    _pin_torch_threads()


# --------------------------------------------------------------------------- a whole run
@dataclass
class RunSummary:
    """What :func:`run_leaderboard` did (also written as ``last_run.json``)."""

    out: Path
    wall_time_s: float
    task_times_s: dict[str, float] = field(default_factory=dict)
    episodes: int = 0
    skipped: int = 0
    failed: int = 0
    cpu_time_s: float = 0.0
    jobs: int = 1
    documents: list[dict[str, Any]] = field(default_factory=list)


def _existing_ok(path: Path, thash: str, spec: PolicySpec) -> bool:
    import json

    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return (doc.get("kind") == EPISODE_KIND and doc.get("status") == "ok"
            and doc.get("scoring_version") == SCORING_VERSION
            and doc.get("task", {}).get("hash") == thash
            and doc.get("entry", {}).get("policy") == spec_mapping(spec))


class _Progress:
    """One progress bar per task (tqdm on a terminal), else one line per finished task."""

    def __init__(self, totals: dict[str, int], quiet: bool):
        self.quiet = quiet
        self.totals = totals
        self.done = dict.fromkeys(totals, 0)
        self.failed = dict.fromkeys(totals, 0)
        self.started = time.perf_counter()
        self.bars: dict[str, Any] = {}
        if not quiet and sys.stderr.isatty():
            import shutil

            from tqdm import tqdm

            cols = shutil.get_terminal_size((100, 24)).columns
            width = max(len(t) for t in totals) if totals else 10
            for i, (name, total) in enumerate(totals.items()):
                self.bars[name] = tqdm(total=total, desc=name.ljust(width), unit="ep",
                                       position=i, leave=True,
                                       ncols=cols if cols >= 40 else 100)

    def update(self, task: str, n: int, failed: int) -> None:
        self.done[task] += n
        self.failed[task] += failed
        bar = self.bars.get(task)
        if bar is not None:
            bar.update(n)
            if self.failed[task]:
                bar.set_postfix(failed=self.failed[task])
        elif not self.quiet and self.done[task] == self.totals[task]:
            print(f"[leaderboard] {task}: {self.totals[task]} episodes "
                  f"({self.failed[task]} failed), {time.perf_counter() - self.started:.1f} s "
                  "since start", file=sys.stderr, flush=True)

    def close(self) -> None:
        for bar in self.bars.values():
            bar.close()


def run_leaderboard(tasks: Sequence[Task], entries: Sequence[Entry], out: str | Path, *,
                    jobs: int = 1, force: bool = False, quiet: bool = False,
                    write: bool = True,
                    on_document: Callable[[dict[str, Any]], None] | None = None) -> RunSummary:
    """Play every entry's runs on every task's frozen seeds; write the per-episode JSON.

    Args:
        tasks / entries: what to run (entries checked by :func:`entries.preflight` first).
        out: results folder (layout in the module docstring).
        jobs: worker processes (1: in this process); results are identical for any value.
        force: re-run episodes whose file already holds a good result for the same task hash
            and policy spec (otherwise those are kept and skipped).
        quiet: no progress output.
        write: False keeps the documents in memory only (``RunSummary.documents``) instead of
            writing files.
        on_document: called with every finished episode document.
    """
    from formation_marl.leaderboard.entries import preflight

    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"--jobs: {jobs!r} must be an integer >= 1")
    if not tasks:
        raise ValueError("no tasks to run")
    preflight(entries)
    out = Path(out)
    started = time.perf_counter()
    prov = provenance()
    hashes = {t.id: task_hash(t) for t in tasks}
    work: list[Job] = []
    totals: dict[str, int] = {}
    skipped = 0
    for task in tasks:
        totals[task.name] = 0
        for index, seed in enumerate(task.eval_seeds):
            items = []
            for entry in entries:
                for run, spec in enumerate(entry.runs):
                    path = episode_path(out, task, entry.name, run, seed)
                    if write and not force and _existing_ok(path, hashes[task.id], spec):
                        skipped += 1
                        continue
                    items.append((entry.name, run, spec))
            if items:
                work.append(Job(task, hashes[task.id], seed, index, tuple(items)))
                totals[task.name] += len(items)
    summary = RunSummary(out=out, wall_time_s=0.0, jobs=jobs, skipped=skipped)
    entry_time: dict[tuple[str, str], float] = {}
    entry_cpu: dict[tuple[str, str], float] = {}
    loads: list[float] = []
    first_done: dict[str, float] = {}
    last_done: dict[str, float] = {}
    progress = _Progress({k: v for k, v in totals.items() if v}, quiet)

    def collect(job: Job, results) -> None:
        failed = 0
        for doc, seconds, cpu in results:
            name, run = doc["entry"]["name"], doc["entry"]["run"]
            if write:
                dump_json(doc, episode_path(out, job.task, name, run, job.seed))
            key = (job.task.id, name)
            entry_time[key] = entry_time.get(key, 0.0) + seconds
            entry_cpu[key] = entry_cpu.get(key, 0.0) + cpu
            summary.cpu_time_s += cpu
            failed += doc["status"] != "ok"
            if not write:
                summary.documents.append(doc)
            if on_document is not None:
                on_document(doc)
        summary.episodes += len(results)
        summary.failed += failed
        now = time.perf_counter() - started
        first_done.setdefault(job.task.name, now)
        last_done[job.task.name] = now
        progress.update(job.task.name, len(results), failed)
        load = _load_average()
        if load:
            loads.append(load[0])

    def write_entry_meta(played_only: bool) -> None:
        """``entry.json`` of every (task, entry) played: written before the episodes (so an
        interrupted run keeps its provenance) and again at the end with the times."""
        for task in tasks:
            for entry in entries:
                key = (task.id, entry.name)
                path = out / task.env / task.name / entry.name / "entry.json"
                if played_only and key not in entry_time:
                    continue
                if not played_only and totals.get(task.name, 0) == 0 and path.exists():
                    continue
                dump_json({"kind": "formation_marl.leaderboard_entry", "task": task.id,
                           "task_hash": hashes[task.id], "entry": entry.to_dict(),
                           "policies": [spec_text(s) for s in entry.runs],
                           "training": entry.training(),
                           "episodes_per_run": len(task.eval_seeds),
                           "episode_time_s": round(entry_time.get(key, 0.0), 3),
                           "episode_cpu_s": round(entry_cpu.get(key, 0.0), 3), **prov}, path)

    if write:
        write_entry_meta(played_only=False)
    try:
        if jobs == 1 or len(work) <= 1:
            _init_worker_env_only()
            for job in work:
                collect(job, play_job(job))
        else:
            import concurrent.futures as cf
            import multiprocessing

            ctx = multiprocessing.get_context("spawn")
            with cf.ProcessPoolExecutor(max_workers=min(jobs, len(work)), mp_context=ctx,
                                        initializer=_init_worker) as pool:
                futures = {pool.submit(play_job, job): job for job in work}
                try:
                    for fut in cf.as_completed(futures):
                        collect(futures[fut], fut.result())
                except BaseException:
                    for fut in futures:
                        fut.cancel()
                    raise
    finally:
        progress.close()
    summary.wall_time_s = time.perf_counter() - started
    # per-task wall time: from the run's start for the first task, else from the previous
    # task's last episode (tasks are queued in order)
    prev = 0.0
    for task in tasks:
        if task.name in last_done:
            summary.task_times_s[task.name] = round(last_done[task.name] - min(
                prev, first_done[task.name]), 3)
            prev = last_done[task.name]
    if write:
        write_entry_meta(played_only=True)
        run_doc = {"kind": "formation_marl.leaderboard_run", **prov, "jobs": jobs,
                   "tasks": [t.id for t in tasks], "entries": [e.name for e in entries],
                   "episodes_played": summary.episodes, "episodes_kept": skipped,
                   "episodes_failed": summary.failed,
                   "wall_time_s": round(summary.wall_time_s, 3),
                   "cpu_time_s": round(summary.cpu_time_s, 3),
                   "load_average": ([round(sum(loads) / len(loads), 2), max(loads)]
                                    if loads else None),
                   "task_times_s": summary.task_times_s,
                   "cpu_count": os.cpu_count()}
        _append_run(out, run_doc)
        dump_json(run_doc, out / "last_run.json")
    return summary


def _append_run(out: Path, run_doc: dict[str, Any]) -> None:
    """Add ``run_doc`` to ``runs.json``, the history of every run into ``out`` (a folder filled
    by several runs, e.g. one per entry, reports their total time). A folder from before the
    history starts it with its ``last_run.json``."""
    import json

    history: list[dict[str, Any]] = []
    for name in ("runs.json", "last_run.json"):
        try:
            doc = json.loads((out / name).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
        history = doc.get("runs", []) if name == "runs.json" else [doc]
        break
    dump_json({"kind": "formation_marl.leaderboard_runs", "runs": [*history, run_doc]},
              out / "runs.json")


def _load_average() -> list[float] | None:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:  # pragma: no cover - not on every platform
        return None


def _init_worker_env_only() -> None:
    _pin_torch_threads()

