"""Project the cost of a whole leaderboard table from a few seeds per task (a benchmark).

``python -m formation_marl.leaderboard.bench [--seeds K] [--task NAME ...] [--entry SPEC ...]``
plays the first ``K`` frozen seeds of every task for every entry in this process (the same
episodes as ``leaderboard run``), measures the CPU time of each, and prints per entry and per
task the projected CPU time of all frozen seeds, the projected wall time of the table with
``--jobs N`` on ``N`` free cores, and the load average before and after. The ``zero`` entry
(env and recording only) is timed in the same run, so the ratio of an entry's cost to it is
comparable across runs on a loaded machine even when the absolute times are not.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections import defaultdict

__all__ = ["main", "measure"]


def measure(tasks, entries, seeds: int = 1) -> dict[tuple[str, str], float]:
    """``{(task name, entry name): projected CPU s over all the task's frozen seeds}``."""
    from formation_marl.leaderboard.runner import Job, play_job
    from formation_marl.leaderboard.tasks import task_hash, world_config

    out: dict[tuple[str, str], float] = {}
    for task in tasks:
        thash = task_hash(task)
        chosen = task.eval_seeds[:seeds]
        cpu: dict[str, float] = defaultdict(float)
        for index, seed in enumerate(chosen):
            world_config(task, seed)  # the world is built once per seed, not charged below
            for entry in entries:
                for run, spec in enumerate(entry.runs):
                    c0 = time.process_time()
                    (doc, _, _), = play_job(Job(task, thash, seed, index,
                                                ((entry.name, run, spec),)))
                    cpu[entry.name] += time.process_time() - c0
                    if doc["status"] != "ok":
                        print(f"note: {task.name} / {entry.name} seed {seed}: {doc['error']}",
                              file=sys.stderr)
        for name, c in cpu.items():
            out[(task.name, name)] = c / len(chosen) * len(task.eval_seeds)
    return out


def main(argv: list[str] | None = None) -> int:
    from formation_marl.leaderboard.entries import BUILTIN_ENTRIES, parse_entry, preflight
    from formation_marl.leaderboard.tasks import list_tasks, load_task

    p = argparse.ArgumentParser(prog="python -m formation_marl.leaderboard.bench",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", type=int, default=1, metavar="K",
                   help="frozen seeds played per task (default 1)")
    p.add_argument("--task", action="append", default=[], metavar="NAME")
    p.add_argument("--entry", action="append", default=[], metavar="SPEC",
                   help="default: the built-in table")
    p.add_argument("--jobs", type=int, default=2, metavar="N",
                   help="workers of the projected run (default 2)")
    args = p.parse_args(argv)
    if args.seeds < 1:
        p.error(f"--seeds: {args.seeds} must be >= 1")
    if args.jobs < 1:
        p.error(f"--jobs: {args.jobs} must be >= 1")
    tasks = [load_task(n) for n in (args.task or list_tasks())]
    entries = [parse_entry(e) for e in (args.entry or BUILTIN_ENTRIES)]
    if "zero" not in {e.name for e in entries}:
        entries.append(parse_entry("zero"))
    preflight(entries)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    cost = measure(tasks, entries, args.seeds)
    wall = time.perf_counter() - t0
    load1 = os.getloadavg()[0]
    per_entry: dict[str, float] = defaultdict(float)
    per_task: dict[str, float] = defaultdict(float)
    for (t, e), c in cost.items():
        per_entry[e] += c
        per_task[t] += c
    total = sum(cost.values())
    zero = per_entry.get("zero") or float("nan")
    print(f"projected from {args.seeds} seed(s) per task, {len(tasks)} tasks, "
          f"{sum(len(t.eval_seeds) for t in tasks)} frozen seeds per entry "
          f"(measured in {wall:.0f} s, 1-min load {load0:.1f} -> {load1:.1f}, "
          f"{os.cpu_count()} CPUs)")
    print(f"{'entry':<24}{'CPU s':>10}{'x zero':>9}")
    for e, c in sorted(per_entry.items(), key=lambda kv: -kv[1]):
        print(f"{e:<24}{c:>10.0f}{c / zero:>9.1f}")
    print(f"{'task':<24}{'CPU s':>10}")
    for t, c in sorted(per_task.items(), key=lambda kv: -kv[1]):
        print(f"{t:<24}{c:>10.0f}")
    print(f"table: {total:.0f} CPU s = {total / zero:.1f} x the zero entry; with --jobs "
          f"{args.jobs} on {args.jobs} free cores ~{total / args.jobs / 60:.1f} min wall "
          "(at this load's CPU speed)")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
