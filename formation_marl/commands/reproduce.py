"""``formation-marl reproduce``: the paper's section 5-6 results with GOACM and APFM.

With no arguments it runs every paper scenario (``paper_static``, ``paper_dynamic``,
``paper_dynamic_maneuver``, ``paper_shared_obstacle``, ``experiment_static``,
``experiment_dynamic``) with the ``expert`` (GOACM) and the ``apfm`` policy and writes

* ``docs/reproduction.md`` and ``docs/figures/*.png`` (relative to the current directory, so
  run it from the repository root to refresh the committed report; ``--report-dir`` moves them):
  the Table 1 analogue beside the paper's numbers, a summary of every scenario and policy, the
  analogues of Figs. 11-40, 42 and 44, the paper's qualitative claims checked, and the
  differences from the paper with their reasons;
* ``out/reproduce/`` (``--out``): per-episode JSON and ``.npz`` time series of every run, the
  resolved scenario configs, ``reproduction.json`` (every number of the report) and
  ``run.json`` (arguments, versions, wall times).

Examples::

    formation-marl reproduce
    formation-marl reproduce --scenarios paper_static --table-episodes 10 --seed 3
    formation-marl reproduce --out /tmp/r --report-dir /tmp/r/report --max-cycles 500
    formation-marl reproduce --check        # a fresh run against the committed snapshot

``--check`` compares the fresh report with ``docs/reproduction.md`` (or a given snapshot) within
stated tolerances (:func:`formation_marl.evaluation.reproduction.compare_reports`) and exits 1
when they differ, listing the cells and the package versions that changed.
"""

from __future__ import annotations

import argparse
import shlex
from pathlib import Path

# kept in sync with formation_marl.evaluation.reproduction.PAPER_SCENARIOS (not imported here so
# that building the CLI parser stays cheap)
_DEFAULT_SCENARIOS = ("paper_static", "paper_dynamic", "paper_dynamic_maneuver",
                      "paper_shared_obstacle", "experiment_static", "experiment_dynamic")
# kept in sync with formation_marl.evaluation.reproduction.TABLE1_EPISODES (tested)
TABLE1_EPISODES = 10
#: ``--check`` without a path: the snapshot is ``<report-dir>/reproduction.md``
CHECK_DEFAULT = "<report-dir>/reproduction.md"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenarios", nargs="+", default=None, metavar="NAME",
                        help="scenario names to run (default: all paper scenarios: "
                             + ", ".join(_DEFAULT_SCENARIOS) + ")")
    parser.add_argument("--episodes", type=int, default=1, metavar="N",
                        help="episodes per scenario and policy, >= 1 (default: 1; the "
                             "scenarios are deterministic given the seed)")
    parser.add_argument("--table-episodes", type=int, default=TABLE1_EPISODES, metavar="N",
                        help="episodes of paper_static for Table 1, >= 1; at least --episodes "
                             f"are run (default: {TABLE1_EPISODES}, for bootstrap CIs over the "
                             "seeds)")
    parser.add_argument("--seed", type=int, default=0, metavar="S",
                        help="base seed >= 0; episode k uses seed S+k (default: 0)")
    parser.add_argument("--out", type=Path, default=Path("out/reproduce"), metavar="DIR",
                        help="raw outputs: runs, configs, reproduction.json, run.json "
                             "(default: out/reproduce)")
    parser.add_argument("--report-dir", type=Path, default=Path("docs"), metavar="DIR",
                        help="where reproduction.md and figures/ are written (default: docs, "
                             "relative to the current directory)")
    parser.add_argument("--max-cycles", type=int, default=None, metavar="N",
                        help="override every scenario's episode length in steps, >= 1 (for "
                             "quick checks; the report then says the numbers are not "
                             "comparable)")
    parser.add_argument("--jobs", type=int, default=None, metavar="N",
                        help="worker processes, >= 1 (default: the number of CPUs)")
    parser.add_argument("--no-timeseries", action="store_true",
                        help="do not write the per-episode .npz time series")
    parser.add_argument("--quiet", action="store_true",
                        help="no progress and no messages (errors only)")
    parser.add_argument("--check", nargs="?", const=CHECK_DEFAULT, default=None,
                        metavar="SNAPSHOT",
                        help="compare the fresh report with a snapshot (default: "
                             "<report-dir>/reproduction.md, i.e. the committed "
                             "docs/reproduction.md) within the tolerances of "
                             "formation_marl.evaluation.reproduction (SNAPSHOT_REL_TOL, "
                             "SNAPSHOT_ABS_TOL); the fresh report and figures go to "
                             "<out>/report/ so the snapshot is not touched; exit status 1 "
                             "when they differ")


def command_line(args: argparse.Namespace) -> str:
    """The equivalent command line of ``args`` (only the options that differ from the
    defaults), shown in the report."""
    parts = ["formation-marl", "reproduce"]
    if args.scenarios:
        parts += ["--scenarios", *args.scenarios]
    for name, default in (("episodes", 1), ("table_episodes", TABLE1_EPISODES), ("seed", 0),
                          ("max_cycles", None), ("jobs", None)):
        v = getattr(args, name)
        if v != default and not (name == "jobs"):
            parts += [f"--{name.replace('_', '-')}", str(v)]
    for name, default in (("out", Path("out/reproduce")), ("report_dir", Path("docs"))):
        v = getattr(args, name)
        if Path(v) != default:
            parts += [f"--{name.replace('_', '-')}", str(v)]
    if args.no_timeseries:
        parts.append("--no-timeseries")
    return " ".join(shlex.quote(p) for p in parts)


def run(args: argparse.Namespace) -> int:
    from formation_marl.evaluation.reproduction import reproduce
    from formation_marl.sim.config import check_count, check_max_cycles, check_seed

    # the flags' names in the errors; reproduce() applies the same rules to its arguments
    check_count(args.episodes, "--episodes")
    check_count(args.table_episodes, "--table-episodes")
    check_max_cycles(args.max_cycles, "--max-cycles")
    check_count(args.jobs, "--jobs", allow_none=True)
    check_seed(args.seed, "--seed", allow_none=False)
    command = command_line(args)
    report_dir = args.report_dir
    snapshot = None
    if args.check is not None:
        path = (Path(args.report_dir) / "reproduction.md" if args.check == CHECK_DEFAULT
                else Path(args.check))
        if not path.is_file():
            raise FileNotFoundError(f"--check: snapshot {path} does not exist")
        snapshot = (path, path.read_text(encoding="utf-8"))
        report_dir = Path(args.out) / "report"
    try:
        result = reproduce(args.scenarios, episodes=args.episodes,
                           table_episodes=args.table_episodes, seed=args.seed,
                           out_dir=args.out, report_dir=report_dir,
                           max_cycles=args.max_cycles, jobs=args.jobs,
                           save_timeseries=not args.no_timeseries, quiet=args.quiet,
                           command=command)
    except ValueError as exc:
        msg = str(exc)
        if msg.startswith("scenarios:"):
            raise ValueError("--" + msg) from None
        raise
    if not args.quiet:
        n_fig = sum(len(v) for v in result.figures.values())
        print(f"wrote {result.report} ({n_fig} figures in {result.report.parent / 'figures'}) "
              f"and raw outputs in {result.out_dir} in {result.wall_time_s:.0f} s")
    if snapshot is None:
        return 0
    from formation_marl.evaluation.reproduction import compare_reports

    check = compare_reports(result.report.read_text(encoding="utf-8"), snapshot[1])
    print(f"{check.summary()}\n  snapshot: {snapshot[0]}; this run: {result.report}")
    return 0 if check.ok else 1
