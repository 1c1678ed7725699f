"""``formation-marl leaderboard``: run, render and maintain the benchmark leaderboard.

Examples::

    formation-marl leaderboard run --jobs 2                 # the built-in table, all tasks
    formation-marl leaderboard run --entry ppo_clutter=ppo:runs/s0/model.zip,ppo:runs/s1/model.zip
    formation-marl leaderboard run --entry mypkg.policies:make --task clutter_wedge2
    formation-marl leaderboard render                       # re-render from out/leaderboard
    formation-marl leaderboard references --task clutter_wedge2 --jobs 2
    formation-marl leaderboard tasks                        # list and validate the tasks

``run`` writes one JSON file per episode under ``--out`` (default ``out/leaderboard``), then
renders ``docs/leaderboard.md`` and ``docs/leaderboard/`` (HTML page, marl-eval JSON, figures)
relative to the current directory from every result in ``--out``. Protocol:
``docs/leaderboard.md``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

DEFAULT_OUT = Path("out") / "leaderboard"
DEFAULT_MD = Path("docs") / "leaderboard.md"
DEFAULT_SITE = Path("docs") / "leaderboard"


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--task", action="append", default=[], metavar="NAME|FILE",
                   help="a task name (see 'leaderboard tasks'), id (formation_v0/NAME) or task "
                        "YAML file; repeatable (default: every packaged task)")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, metavar="DIR",
                   help=f"results folder (default: {DEFAULT_OUT})")


def _render_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--md", type=Path, default=DEFAULT_MD, metavar="FILE",
                   help=f"markdown leaderboard to write (default: {DEFAULT_MD})")
    p.add_argument("--site", type=Path, default=DEFAULT_SITE, metavar="DIR",
                   help="folder for index.html, marl_eval.json, summary.json and the figures "
                        f"(default: {DEFAULT_SITE})")
    p.add_argument("--n-resamples", type=int, default=2000, metavar="N",
                   help="bootstrap resamples of every CI (default: 2000)")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="lb_command", metavar="SUBCOMMAND")
    run = sub.add_parser("run", help="play entries on the tasks' frozen seeds, then render",
                         description="Play every entry on every task's frozen evaluation "
                                     "seeds (one JSON file per episode), then render.")
    _common(run)
    run.add_argument("--entry", action="append", default=[], metavar="SPEC|NAME=SPEC[,SPEC]",
                     help="an entry: a policy spec (expert, apfm, formation_only, random, zero, "
                          "ppo:PATH, package.module:factory), or NAME=SPEC,SPEC,... with one "
                          "model per training seed; repeatable (default: the built-in table)")
    run.add_argument("--entries", type=Path, default=None, metavar="FILE",
                     help="a YAML list of entries ({name, runs: [spec, ...]} or {name, policy})")
    run.add_argument("--jobs", type=int, default=1, metavar="N",
                     help="worker processes; results are identical for any N (default: 1)")
    run.add_argument("--force", action="store_true",
                     help="re-run episodes that already have a result for the same task hash")
    run.add_argument("--no-render", action="store_true", help="only write the episode files")
    run.add_argument("--quiet", action="store_true", help="no progress output")
    _render_args(run)
    ren = sub.add_parser("render", help="render the leaderboard from the episode files",
                         description="Render markdown, HTML and marl-eval JSON from --out.")
    _common(ren)
    ren.add_argument("--entry", action="append", default=[], metavar="NAME",
                     help="only these entry names (default: every entry found)")
    _render_args(ren)
    ref = sub.add_parser("references",
                         help="measure the random and expert references of tasks and write "
                              "them into the task files",
                         description="Play the reference policies (random = 0, expert = 1) on "
                                     "every frozen seed and store their scores, the commit and "
                                     "the task hash in the task YAML.")
    ref.add_argument("--task", action="append", default=[], metavar="NAME|FILE",
                     help="task(s) to measure (default: every packaged task)")
    ref.add_argument("--jobs", type=int, default=1, metavar="N", help="worker processes")
    ref.add_argument("--results", type=Path, default=None, metavar="DIR",
                     help="reuse the reference policies' episodes found in this results folder "
                          "(e.g. out/leaderboard after the built-in table) instead of replaying "
                          "them")
    ref.add_argument("--dry-run", action="store_true", help="print, do not write the files")
    ref.add_argument("--quiet", action="store_true", help="no progress output")
    tasks = sub.add_parser("tasks", help="list and validate the tasks",
                           description="List the tasks with their hash and references.")
    tasks.add_argument("--task", action="append", default=[], metavar="NAME|FILE")


def _tasks(names: list[str]):
    from formation_marl.leaderboard.tasks import list_tasks, load_task

    tasks = [load_task(n) for n in (names or list_tasks())]
    ids = [t.id for t in tasks]
    dup = sorted({i for i in ids if ids.count(i) > 1})
    if dup:
        raise ValueError(f"--task: {dup} given more than once")
    return tasks


def _entries(args):
    from formation_marl.leaderboard.entries import BUILTIN_ENTRIES, load_entries, parse_entry

    entries = [parse_entry(e) for e in args.entry]
    if args.entries is not None:
        entries += load_entries(args.entries)
    return entries or [parse_entry(e) for e in BUILTIN_ENTRIES]


def _render(args, tasks) -> int:
    from formation_marl.leaderboard.render import load_run_meta, render_all
    from formation_marl.leaderboard.results import build_leaderboard, load_results

    if args.n_resamples < 1:
        raise ValueError(f"--n-resamples: {args.n_resamples} must be >= 1")
    names = getattr(args, "entry_names", None)
    cells, warnings = load_results(args.out, tasks, names)
    if not any(cells.values()):
        raise ValueError(f"--out: no leaderboard results for these tasks in {args.out}; "
                         "run 'formation-marl leaderboard run' first")
    board = build_leaderboard(tasks, cells, n_resamples=args.n_resamples)
    files = render_all(board, cells, markdown=args.md, site=args.site,
                       run_meta=load_run_meta(args.out), warnings=warnings)
    for w in warnings + board.notes:
        print(f"note: {w}", file=sys.stderr)
    ranked = [r for r in board.rows if r.rank]
    for r in board.rows:
        score = (f"IQM {r.iqm.value:.3f} mean {r.mean.value:.3f}" if r.iqm else
                 f"{r.status}: {r.reason}")
        print(f"{r.rank or '-':>3} {r.name:<24} {score}")
    print(f"wrote {files['markdown']}, {files['html']}, {files['marl_eval']} "
          f"({len(ranked)} ranked entries)")
    return 0


def run(args: argparse.Namespace) -> int:
    cmd = args.lb_command
    if cmd is None:
        raise ValueError("leaderboard: choose a subcommand: run, render, references, tasks "
                         "(see 'formation-marl leaderboard --help')")
    if cmd == "tasks":
        from formation_marl.leaderboard.tasks import task_hash

        for t in _tasks(args.task):
            refs = t.references
            ref = (f"random {refs.random.mean:.4f} / expert {refs.expert.mean:.4f} "
                   f"({refs.commit})" if refs else "no references")
            stale = " STALE" if refs and refs.task_hash != task_hash(t) else ""
            print(f"{t.id:<32} v{t.version} {'procedural' if t.procedural else 'fixed':<10} "
                  f"{len(t.eval_seeds):>3} seeds {t.max_cycles:>5} steps  "
                  f"{task_hash(t)[:19]}  {ref}{stale}")
        return 0
    if cmd == "references":
        from formation_marl.leaderboard.references import measure_references

        for t in _tasks(args.task):
            refs, path = measure_references(t, jobs=args.jobs, write=not args.dry_run,
                                            quiet=args.quiet, results=args.results)
            print(f"{t.id}: random {refs.random.mean:.6f}, expert {refs.expert.mean:.6f} "
                  f"(commit {refs.commit})" + (f" -> {path}" if path else " (not written)"))
        return 0
    tasks = _tasks(args.task)
    if cmd == "render":
        args.entry_names = args.entry or None
        return _render(args, tasks)
    # run
    from formation_marl.leaderboard.runner import run_leaderboard

    if args.jobs < 1:
        raise ValueError(f"--jobs: {args.jobs} must be >= 1")
    entries = _entries(args)
    summary = run_leaderboard(tasks, entries, args.out, jobs=args.jobs, force=args.force,
                              quiet=args.quiet)
    print(f"played {summary.episodes} episodes ({summary.failed} failed, {summary.skipped} "
          f"kept from earlier runs) in {summary.wall_time_s:.1f} s with --jobs {args.jobs}")
    if args.no_render:
        return 0
    args.entry_names = None
    return _render(args, tasks)
