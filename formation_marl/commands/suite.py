"""``formation-marl suite``: the expert's acceptance, fault, soak and cost suites (issue #10).

Examples::

    formation-marl suite acceptance --worlds 200 --seed 20000 --jobs 2
    formation-marl suite faults --worlds 50 --seed 30000 --jobs 2
    formation-marl suite soak --steps 100000 --seed 0
    formation-marl suite cost --steps 600
    formation-marl suite acceptance --worlds 200 --log out/acc.jsonl   # stop it any time, then
    formation-marl suite table --log out/acc.jsonl

* ``acceptance``: every setting of issue #10's table (``random_clutter`` parameters,
  :data:`formation_marl.evaluation.suites.SETTINGS`) under ``--conditions`` (default: clean and
  noise + dropout + disturbance) for ``--policies`` (default: ``expert``, ``goacm`` = the
  paper's GOACM without the safety layer, ``apfm``) on worlds ``seed .. seed + worlds - 1``.
  Prints one row per cell: collision-free episodes (and the Wilson 95 % interval), mean RMS
  distance / bearing errors, the mean avoidance switches per episode, how many episodes keep to
  <= 2 avoidance switches per obstacle,
  the smallest clearance, the policy's and the env's cost per step.
* ``faults``: the same table over the fault conditions (sensor noise 3 cm std, 3.5 % ray
  dropout, comms loss, |tau_d| <= 3 N m, all combined) for one setting (default ``defaults``).
* ``soak``: ``--steps`` env steps of uniform random actions on resampled ``random_clutter``
  worlds, counting NaN, tunnelling (a follower's centre inside an obstacle) and blow-ups; exit
  status 1 if any.
* ``cost``: the expert's ``act`` per follower step beside the env's own step, timed in the same
  loop (interleaved rounds, fastest round kept), on ``paper_static`` and each setting.

World seeds: tune on one range, report on another (docs/expert.md uses 10000+ for tuning and
20000+ for the report).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import asdict
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("suite", choices=["acceptance", "faults", "soak", "cost", "table"],
                        help="which suite to run ('table': print the table of a --log file)")
    parser.add_argument("--worlds", type=int, default=20, metavar="N",
                        help="world seeds per cell, >= 1 (default: 20)")
    parser.add_argument("--seed", type=int, default=20000, metavar="S",
                        help="first world seed, >= 0 (default: 20000)")
    parser.add_argument("--jobs", type=int, default=1, metavar="J",
                        help="worker processes, >= 1 (default: 1)")
    parser.add_argument("--settings", default=None, metavar="A,B",
                        help="comma-separated settings (default: all for acceptance, "
                             "'defaults' for faults)")
    parser.add_argument("--conditions", default=None, metavar="A,B",
                        help="comma-separated conditions (default: clean,noise+disturbance for "
                             "acceptance; every fault for faults)")
    parser.add_argument("--policies", default=None, metavar="A,B",
                        help="comma-separated policies: registry names, ppo:PATH or rllib:PATH "
                             "(default: expert,goacm,apfm; faults: expert,apfm)")
    parser.add_argument("--steps", type=int, default=None, metavar="N",
                        help="soak: env steps (default 100000); cost: timed steps per round "
                             "(default 400)")
    parser.add_argument("--max-cycles", type=int, default=None, metavar="N",
                        help="steps per episode (default: the worlds' 40 s)")
    parser.add_argument("--json", type=Path, default=None, metavar="FILE",
                        help="also write the rows (and every episode) as JSON")
    parser.add_argument("--log", type=Path, default=None, metavar="FILE",
                        help="acceptance / faults: append every episode to FILE as it finishes "
                             "(JSON lines; episodes run world by world, so a run stopped early "
                             "still compares every cell on the same worlds); table: the file "
                             "to summarise")
    parser.add_argument("--quiet", action="store_true", help="no per-episode progress")


def _names(value: str | None, default: list[str], allowed, option: str) -> list[str]:
    names = default if value is None else [v.strip() for v in value.split(",") if v.strip()]
    for n in names:
        if n not in allowed and not (option == "--policies" and n.startswith(("ppo:", "rllib:"))):
            raise ValueError(f"{option}: {n!r} is not one of {sorted(allowed)}"
                             + (" (or ppo:PATH, rllib:PATH)" if option == "--policies" else ""))
    if not names:
        raise ValueError(f"{option}: give at least one name")
    return names


def _print_rows(rows: list[dict]) -> None:
    head = (f"{'setting':9s} {'condition':18s} {'policy':7s} {'collision-free':>15s} "
            f"{'95% CI':>13s} {'RMS dist':>8s} {'RMS bear':>8s} {'sw<=2':>8s} "
            f"{'min clear':>9s} {'policy us/fs':>12s} {'env us/s':>8s}")
    print(head)
    print("-" * len(head))
    for r in rows:
        lo, hi = r["collision_free_ci95"]
        clear = "-" if r["min_clearance_m"] is None else f"{r['min_clearance_m']:.3f}"
        print(f"{r['setting']:9s} {r['condition']:18s} {r['policy']:7s} "
              f"{r['collision_free']:>6d}/{r['episodes']:<4d} "
              f"{100 * r['collision_free_rate']:5.1f}%"
              f" [{100 * lo:4.1f},{100 * hi:5.1f}] {r['distance_error_rms_m']:8.3f} "
              f"{r['bearing_error_rms_rad']:8.3f} {r['switches_per_episode']:6.1f} "
              f"{r['episodes_switches_le_2']:>4d}/"
              f"{r['episodes']:<3d} {clear:>9s} {r['policy_us_per_follower_step']:12.0f} "
              f"{r['env_us_per_step']:8.0f}")


def _run_table(args, settings, conditions, policies) -> int:
    from formation_marl.evaluation.suites import run_suite, summarise

    for option, value, low in (("--worlds", args.worlds, 1), ("--seed", args.seed, 0),
                               ("--jobs", args.jobs, 1), ("--max-cycles", args.max_cycles, 1)):
        if value is not None and value < low:
            raise ValueError(f"{option}: {value} must be >= {low}")
    seeds = range(args.seed, args.seed + args.worlds)
    total = len(settings) * len(conditions) * len(policies) * args.worlds
    done = [0]
    t0 = time.time()

    log = None
    if args.log is not None:
        args.log.parent.mkdir(parents=True, exist_ok=True)
        log = args.log.open("a", encoding="utf-8")

    def progress(score) -> None:
        done[0] += 1
        if log is not None:
            log.write(json.dumps(asdict(score)) + "\n")
            log.flush()
        if args.quiet:
            return
        flag = "" if score.collisions == 0 else f"  {score.collisions} collision(s)"
        print(f"[{done[0]}/{total} {time.time() - t0:6.0f}s] {score.setting} {score.condition} "
              f"{score.policy} world {score.seed}{flag}", file=sys.stderr, flush=True)

    try:
        scores = run_suite(settings, conditions, policies, seeds, jobs=args.jobs,
                           max_cycles=args.max_cycles, progress=progress)
    finally:
        if log is not None:
            log.close()
    rows = summarise(scores)
    print(f"{args.suite}: worlds {seeds.start}-{seeds.stop - 1}, {total} episodes, "
          f"{time.time() - t0:.0f} s on {args.jobs} process(es)")
    _print_rows(rows)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"rows": rows, "episodes": [asdict(s) for s in scores]},
                                        indent=1), encoding="utf-8")
    return 0


def _run_soak(args) -> int:
    from formation_marl.evaluation.suites import soak

    steps = 100_000 if args.steps is None else args.steps
    if steps < 1:
        raise ValueError(f"--steps: {steps} must be >= 1")
    t0 = time.time()
    counts = soak(steps=steps, seed=args.seed)
    print(f"soak: {counts['steps']} steps, {counts['episodes']} episodes on resampled "
          f"random_clutter worlds, {time.time() - t0:.0f} s")
    for key in ("nan", "tunnelling", "blow_up"):
        print(f"  {key:12s} {counts[key]}")
    print(f"  min clearance {counts['min_clearance_m']:.4f} m, max speed / v_max "
          f"{counts['max_speed_ratio']:.3f}")
    if args.json is not None:
        args.json.write_text(json.dumps(counts, indent=1), encoding="utf-8")
    return 1 if counts["nan"] or counts["tunnelling"] or counts["blow_up"] else 0


def _run_cost(args) -> int:
    from formation_marl.evaluation.suites import SETTINGS, cost

    steps = 400 if args.steps is None else args.steps
    if steps < 10:
        raise ValueError(f"--steps: {steps} must be >= 10")
    cells = [("paper_static", None)] + [("random_clutter", s) for s in
                                        _names(args.settings, list(SETTINGS), SETTINGS,
                                               "--settings")]
    print(f"{'world':26s} {'followers':>9s} {'expert us/follower-step':>24s} "
          f"{'env us/step':>12s} {'ratio':>6s} {'diagnostics us':>15s}")
    for world, setting in cells:
        r = cost(world, setting, steps=steps, seed=args.seed)
        label = world if setting is None else f"{world}:{setting}"
        print(f"{label:26s} {r['followers']:9d} {r['policy_us_per_follower_step']:24.0f} "
              f"{r['env_us_per_step']:12.0f} {r['ratio']:6.2f} {r['diagnostics_us']:15.0f}")
    return 0


def _run_log_table(args) -> int:
    from formation_marl.evaluation.suites import read_log, summarise

    if args.log is None:
        raise ValueError("--log: 'table' summarises a log written by acceptance/faults --log")
    if not args.log.is_file():
        raise FileNotFoundError(f"--log: {args.log} does not exist")
    scores = read_log(args.log)
    if not scores:
        raise ValueError(f"--log: {args.log} holds no episode")
    rows = summarise(scores)
    seeds = sorted({s.seed for s in scores})
    print(f"{args.log}: {len(scores)} episodes, worlds {seeds[0]}-{seeds[-1]} "
          f"({len(seeds)} worlds)")
    _print_rows(rows)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"rows": rows}, indent=1), encoding="utf-8")
    return 0


def run(args: argparse.Namespace) -> int:
    from formation_marl.baselines.base import available_policies
    from formation_marl.evaluation.suites import CONDITIONS, POLICIES, SETTINGS

    if args.suite == "soak":
        return _run_soak(args)
    if args.suite == "cost":
        return _run_cost(args)
    if args.suite == "table":
        return _run_log_table(args)
    if args.suite == "acceptance":
        settings = _names(args.settings, list(SETTINGS), SETTINGS, "--settings")
        conditions = _names(args.conditions, ["clean", "noise+disturbance"], CONDITIONS,
                            "--conditions")
        policies = _names(args.policies, list(POLICIES), available_policies(), "--policies")
    else:
        settings = _names(args.settings, ["defaults"], SETTINGS, "--settings")
        conditions = _names(args.conditions, ["clean", "noise", "disturbance", "comms",
                                              "combined"], CONDITIONS, "--conditions")
        policies = _names(args.policies, ["expert", "apfm"], available_policies(), "--policies")
    return _run_table(args, settings, conditions, policies)
