"""Issue #12 acceptance: learned followers against the expert on held-out evaluation worlds.

For every model (a run directory with ``model.zip`` / ``best_model.zip``, or a model zip, or a
shipped name) it evaluates, with deterministic actions and the project's evaluation runner
(:func:`formation_marl.evaluation.runner.evaluate`, the leaderboard's scoring), the learned
team, the expert team and optionally the mixed teams (expert + learned follower) on the SAME
evaluation worlds: generator worlds ``--seed .. --seed + --episodes - 1`` of the model's
training task (its config's scenario and ``env_overrides``, without the training-only
overrides). The classical baselines (``--baselines``, default the expert and APFM) are
measured on the same worlds in the same run. It prints per entry the collision-free episodes,
the formation distance RMS (mean over episodes and followers of ``distance_error_rms_m``) and
its ratio to the expert's, and whether the bar (>= 95 % collision-free, RMS <= 1.5x expert)
holds; ``--json`` writes it all.

``--baselines none --reference FILE`` takes the baselines from an earlier ``--json`` result on the
same worlds (checked; it is read again at the end, so it may still be running); each such row
says where it comes from.

``--scenario NAME`` (repeatable) adds a fixed scenario that is NOT the training task (e.g.
``paper_dynamic``, never trained on): every team again, episodes ``--seed ..`` (the seed draws
the scenario's disturbance / noise), ``--scenario-episodes`` of them. Its "passes" column is
informative only; the acceptance bar is defined on the procedural task's held-out worlds.

    python scripts/acceptance_ppo.py runs/ppo_s0 runs/ppo_s1 runs/ppo_s2 --episodes 50 --mixed \
        --scenario paper_dynamic
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

BAR_COLLISION_FREE = 0.95
BAR_RMS_RATIO = 1.5


def _model_path(item: str) -> Path | str:
    p = Path(item)
    if p.is_dir():
        for name in ("best_model.zip", "model.zip"):
            if (p / name).is_file():
                return p / name
        raise SystemExit(f"{item}: no best_model.zip or model.zip in this run directory")
    return item


def _episode_scores(result) -> list[tuple[int, float]]:
    """(team collisions, distance RMS mean over followers) of every episode."""
    return [(int(d["metrics"]["team"]["collisions"]),
             float(np.mean([m["distance_error_rms_m"]
                            for m in d["metrics"]["agents"].values()])))
            for d in result.documents]


def _score(episodes: list[tuple[int, float]]) -> dict:
    return {"episodes": len(episodes),
            "collision_free": float(np.mean([c == 0 for c, _ in episodes])),
            "distance_rms": float(np.mean([r for _, r in episodes])),
            "collisions_total": int(sum(c for c, _ in episodes)),
            "episode_rms": [round(r, 6) for _, r in episodes]}


def _run_chunk(scenario: str, overrides: tuple, generated: bool, spec, seed: int,
               episodes: int, max_cycles: int | None) -> tuple[list, float]:
    """Episodes ``seed .. seed + episodes - 1`` of one team (one process of ``--jobs``)."""
    import torch

    torch.set_num_threads(1)
    from formation_marl.evaluation.runner import evaluate
    from formation_marl.train.worlds import GeneratedWorlds

    def factory(cfg, max_cycles):
        return GeneratedWorlds(scenario, pool=None, max_cycles=max_cycles,
                               overrides=dict(overrides))

    t = time.process_time()
    res = evaluate(scenario, spec, episodes=episodes, seed=seed,
                   env_factory=factory if generated else None, max_cycles=max_cycles,
                   save_timeseries=False, make_plots=False, quiet=True, n_resamples=100)
    return _episode_scores(res), time.process_time() - t


def _parse_baselines(text: str) -> list[str]:
    names = [n.strip() for n in text.split(",") if n.strip()]
    if "expert" not in names:
        raise SystemExit(f"--baselines: {text!r} must include 'expert' (the RMS reference)")
    return ["expert"] + [n for n in names if n != "expert"]


def _read_reference(path: Path) -> dict:
    try:
        ref = json.loads(path.read_text(encoding="utf-8"))
        ref["entries"]  # noqa: B018 (shape check)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise SystemExit(f"--reference: {path}: not an acceptance_ppo --json result ({exc})"
                         ) from None
    return ref


def _commit() -> str | None:
    import subprocess

    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                              cwd=Path(__file__).parent, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("models", nargs="+", help="run directories, model zips or shipped names")
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--seed", type=int, default=0, help="first evaluation world (0-999)")
    p.add_argument("--mixed", action="store_true", help="also expert + learned follower")
    p.add_argument("--mixed-episodes", type=int, default=None,
                   help="mixed teams on the first N worlds only (default: all)")
    p.add_argument("--baselines", default="expert,apfm",
                   help="comma-separated classical teams on the same worlds (must include "
                        "expert; default: expert,apfm); 'none' with --reference")
    p.add_argument("--reference", type=Path, default=None,
                   help="with --baselines none: take the baselines from this earlier --json "
                        "result on the same worlds (checked: task, seeds, episodes, "
                        "max_cycles); the rows say where they come from")
    p.add_argument("--scenario", action="append", default=[], metavar="NAME",
                   help="also evaluate every team on this fixed scenario (repeatable)")
    p.add_argument("--scenario-episodes", type=int, default=20,
                   help="episodes on each --scenario (default 20)")
    p.add_argument("--max-cycles", type=int, default=None,
                   help="episode step limit (default: the scenario's; for quick checks)")
    p.add_argument("--jobs", type=int, default=1,
                   help="evaluation processes (chunks of episodes in parallel; default 1)")
    p.add_argument("--chunk", type=int, default=10, help="episodes per job (default 10)")
    p.add_argument("--json", type=Path, default=None, help="write the results here")
    args = p.parse_args(argv)
    for name in ("episodes", "scenario_episodes", "jobs", "chunk", "mixed_episodes"):
        if getattr(args, name) is not None and getattr(args, name) < 1:
            p.error(f"--{name.replace('_', '-')}: {getattr(args, name)} must be >= 1")
    if not 0 <= args.seed <= 999:
        p.error(f"--seed: {args.seed} must be in 0..999 (the evaluation worlds)")
    if (args.baselines == "none") != (args.reference is not None):
        p.error("--reference: give it together with --baselines none (and only then)")
    baselines = [] if args.baselines == "none" else _parse_baselines(args.baselines)
    reference = None
    if args.reference is not None:
        if args.reference.exists():
            reference = _read_reference(args.reference)
        else:  # an earlier run that has not written its first row yet: read at the end
            print(f"--reference: {args.reference} does not exist yet; it is read at the end",
                  file=sys.stderr)

    import torch

    torch.set_num_threads(1)
    from formation_marl.baselines.ppo_policy import PPOPolicy

    entries = []
    tasks: dict[str, tuple] = {}
    for item in args.models:
        path = _model_path(item)
        meta = PPOPolicy.load(path).metadata or {}
        cfg = meta.get("training", {}).get("config", {})
        task = (cfg.get("scenario", "random_clutter"),
                tuple(sorted((cfg.get("env_overrides") or {}).items())))
        tasks.setdefault(repr(task), task)
        entries.append((str(item), str(path), repr(task), meta.get("training", {})))

    # blocks: (scenario, overrides, generated worlds?, episodes, acceptance task?, rows)
    blocks = []
    for key, (scenario, overrides) in tasks.items():
        blocks.append((scenario, overrides, True, args.episodes, True, key))
    for name in args.scenario:
        blocks.append((name, (), False, args.scenario_episodes, False, None))

    # every (block, team) row, each split in chunks of episodes for the --jobs processes
    rows = []
    for b, block in enumerate(blocks):
        key = block[-1]
        for name in baselines:
            rows.append({"block": b, "label": name, "spec": name, "baseline": True,
                         "episodes": block[3]})
        for item, path, task_key, training in entries:
            if key is not None and task_key != key:
                continue
            teams = [("learned", f"ppo:{path}")]
            if args.mixed:
                teams += [("mixed follower_0=expert", {"default": f"ppo:{path}",
                                                        "follower_0": "expert"}),
                          ("mixed follower_1=expert", {"default": f"ppo:{path}",
                                                        "follower_1": "expert"})]
            for kind, spec in teams:
                episodes = block[3]
                if kind != "learned" and args.mixed_episodes is not None:
                    episodes = min(episodes, args.mixed_episodes)
                rows.append({"block": b, "label": f"{item} ({kind})", "spec": spec,
                             "baseline": False, "training": training, "episodes": episodes})
    chunk = max(1, args.chunk)
    # the expert first, then the learned teams, the mixed ones, the other baselines: a run
    # stopped early has printed (and written to --json) the complete rows it finished
    def priority(row):
        if row["baseline"]:
            return 0 if row["label"] == "expert" else 3
        return 2 if "mixed" in row["label"] else 1

    jobs = []
    for r in sorted(range(len(rows)), key=lambda r: (priority(rows[r]), r)):
        row = rows[r]
        scenario, overrides, generated, _, _, _ = blocks[row["block"]]
        episodes = row["episodes"]
        row["chunks"] = len(range(0, episodes, chunk))
        for first in range(0, episodes, chunk):
            jobs.append((r, (scenario, overrides, generated, row["spec"], args.seed + first,
                             min(chunk, episodes - first), args.max_cycles)))

    t0 = time.time()
    results: dict[int, list] = {}
    head = {"seeds": [args.seed, args.seed + args.episodes - 1], "max_cycles": args.max_cycles,
            "scenario_seeds": [args.seed, args.seed + args.scenario_episodes - 1],
            "mixed_episodes": args.mixed_episodes, "jobs": args.jobs, "commit": _commit(),
            "reference": None if args.reference is None else str(args.reference)}
    def check_reference(ref):
        for k in ("seeds", "max_cycles", "scenario_seeds"):
            if ref.get(k) != head[k]:
                raise SystemExit(f"--reference: {args.reference}: {k} {ref.get(k)!r} "
                                 f"differs from this run's {head[k]!r}")
        return ref

    if reference is not None:
        check_reference(reference)

    def task_of(block):
        scenario, overrides, generated, _, acceptance, _ = block
        return {"scenario": scenario, "env_overrides": dict(overrides),
                "generated_worlds": generated, "acceptance_task": acceptance}

    def assemble(final: bool) -> dict:
        nonlocal reference
        if final and args.reference is not None:
            # read again: the reference run may still have been writing rows when this began
            reference = check_reference(_read_reference(args.reference))
        out = {**head, "complete": final, "wall_s": round(time.time() - t0, 1),
               "entries": []}
        if reference is not None:
            out["reference_complete"] = reference.get("complete")
        for b, block in enumerate(blocks):
            rows_here = []
            if reference is not None:
                for e in reference["entries"]:
                    if "training" not in e and e["task"] == task_of(block):
                        if e["episodes"] != block[3]:
                            raise SystemExit(f"--reference: {args.reference}: {e['entry']} "
                                             f"has {e['episodes']} episodes, not {block[3]}")
                        rows_here.append({**e, "from": str(args.reference)})
            for r, row in enumerate(rows):
                if row["block"] != b or len(results.get(r, ())) != row["chunks"]:
                    continue
                parts = sorted(results[r], key=lambda x: x[0])
                s = {"entry": row["label"], "task": task_of(block),
                     **_score([e for _, (eps, _) in parts for e in eps]),
                     "eval_cpu_s": round(sum(cpu for _, (_, cpu) in parts), 1)}
                if not row["baseline"]:
                    s["training"] = {k: row["training"].get(k) for k in (
                        "seed", "ppo_agent_steps", "demonstration_agent_steps",
                        "env_agent_steps", "num_timesteps", "wall_time_s", "loadavg_start",
                        "loadavg_end")}
                rows_here.append(s)
            expert = next((s for s in rows_here if s["entry"] == "expert"), None)
            for s in rows_here:
                if expert is None or s is expert:
                    continue
                # against the expert on the SAME worlds (mixed teams may play only the first N)
                ref_rms = expert["distance_rms"]
                if s["episodes"] != expert["episodes"]:
                    if len(expert.get("episode_rms", ())) < s["episodes"]:
                        continue  # no per-world expert numbers: no ratio
                    ref_rms = float(np.mean(expert["episode_rms"][:s["episodes"]]))
                    s["expert_rms_same_worlds"] = ref_rms
                s["rms_vs_expert"] = s["distance_rms"] / ref_rms
                if "training" in s:
                    s["passes"] = bool(s["collision_free"] >= BAR_COLLISION_FREE
                                       and s["rms_vs_expert"] <= BAR_RMS_RATIO)
            out["entries"] += rows_here
        return out

    def collect(r, first, res):
        results.setdefault(r, []).append((first, res))
        if len(results[r]) == rows[r]["chunks"]:
            eps = [e for _, (ep, _) in sorted(results[r], key=lambda x: x[0]) for e in ep]
            print(json.dumps({"entry": rows[r]["label"],
                              "scenario": blocks[rows[r]["block"]][0], **_score(eps),
                              "wall_s": round(time.time() - t0, 1)}), flush=True)
            if args.json is not None:
                args.json.write_text(json.dumps(assemble(False), indent=2) + "\n",
                                     encoding="utf-8")

    if args.jobs == 1:
        for r, a in jobs:
            collect(r, a[4], _run_chunk(*a))
    else:
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=args.jobs, mp_context=ctx) as pool:
            futures = {pool.submit(_run_chunk, *a): (r, a[4]) for r, a in jobs}
            for fut in as_completed(futures):
                r, first = futures[fut]
                collect(r, first, fut.result())

    out = assemble(True)
    for block in blocks:
        scenario, _, _, episodes, acceptance, _ = block
        tag = "" if acceptance else " (not the training task: 'passes' is informative)"
        print()
        print(f"{scenario}, {episodes} episodes from seed {args.seed}{tag}")
        print("| entry | collision-free | distance RMS (m) | x expert | passes |")
        print("|---|---|---|---|---|")
        for s in out["entries"]:
            if s["task"] != task_of(block):
                continue
            ratio = s.get("rms_vs_expert")
            print(f"| {s['entry']}{' (reference)' if 'from' in s else ''} | "
                  f"{100 * s['collision_free']:.0f} % of {s['episodes']} | "
                  f"{s['distance_rms']:.3f} | {'' if ratio is None else f'{ratio:.2f}'} | "
                  f"{'' if 'passes' not in s else ('yes' if s['passes'] else 'no')} |")
    print(f"\n{len(jobs)} chunks on {args.jobs} process(es), {out['wall_s']} s wall")
    if args.json is not None:
        args.json.write_text(json.dumps(out, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
