"""Issue #12 acceptance: learned followers against the expert on held-out evaluation worlds.

For every model (a run directory with ``model.zip`` / ``best_model.zip``, or a model zip, or a
shipped name) it evaluates, with deterministic actions and the project's evaluation runner
(:func:`formation_marl.evaluation.runner.evaluate`, the leaderboard's scoring), the learned
team, the expert team and optionally the mixed teams (expert + learned follower) on the SAME
evaluation worlds: generator worlds ``--seed .. --seed + --episodes - 1`` of the model's
training task (its config's scenario and ``env_overrides``, without the training-only
overrides). It prints per entry the collision-free episodes, the formation distance RMS (mean
over episodes and followers of ``distance_error_rms_m``) and its ratio to the expert's, and
whether the bar (>= 95 % collision-free, RMS <= 1.5x expert) holds; ``--json`` writes it all.

    python scripts/acceptance_ppo.py runs/ppo_s0 runs/ppo_s1 runs/ppo_s2 --episodes 50 --mixed
"""

from __future__ import annotations

import argparse
import json
import time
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


def _score(result) -> dict:
    docs = result.documents
    free = [d["metrics"]["team"]["collisions"] == 0 for d in docs]
    rms = [np.mean([m["distance_error_rms_m"] for m in d["metrics"]["agents"].values()])
           for d in docs]
    return {"episodes": len(docs), "collision_free": float(np.mean(free)),
            "distance_rms": float(np.mean(rms)),
            "collisions_total": int(sum(d["metrics"]["team"]["collisions"] for d in docs))}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("models", nargs="+", help="run directories, model zips or shipped names")
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--seed", type=int, default=0, help="first evaluation world (0-999)")
    p.add_argument("--mixed", action="store_true", help="also expert + learned follower")
    p.add_argument("--json", type=Path, default=None, help="write the results here")
    args = p.parse_args(argv)

    import torch

    torch.set_num_threads(1)
    from formation_marl.baselines.ppo_policy import PPOPolicy
    from formation_marl.evaluation.runner import evaluate
    from formation_marl.train.worlds import GeneratedWorlds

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

    out = {"seeds": [args.seed, args.seed + args.episodes - 1], "entries": []}
    for key, (scenario, overrides) in tasks.items():
        def factory(cfg, max_cycles, scenario=scenario, overrides=overrides):
            return GeneratedWorlds(scenario, pool=None, max_cycles=max_cycles,
                                   overrides=dict(overrides))

        def run(spec, label, scenario=scenario, overrides=overrides, factory=factory):
            t = time.time()
            res = evaluate(scenario, spec, episodes=args.episodes, seed=args.seed,
                           env_factory=factory, save_timeseries=False, make_plots=False,
                           quiet=True, n_resamples=100)
            s = {"entry": label, "task": {"scenario": scenario, "env_overrides": dict(overrides)},
                 **_score(res), "eval_s": round(time.time() - t, 1)}
            print(json.dumps(s), flush=True)
            return s

        expert = run("expert", "expert")
        out["entries"].append(expert)
        for item, path, task_key, training in entries:
            if task_key != key:
                continue
            rows = [("learned", f"ppo:{path}")]
            if args.mixed:
                rows += [("mixed follower_0=expert", {"default": f"ppo:{path}",
                                                       "follower_0": "expert"}),
                         ("mixed follower_1=expert", {"default": f"ppo:{path}",
                                                       "follower_1": "expert"})]
            for kind, spec in rows:
                s = run(spec, f"{item} ({kind})")
                s["rms_vs_expert"] = s["distance_rms"] / expert["distance_rms"]
                s["passes"] = bool(s["collision_free"] >= BAR_COLLISION_FREE
                                   and s["rms_vs_expert"] <= BAR_RMS_RATIO)
                s["training"] = {k: training.get(k) for k in (
                    "seed", "ppo_agent_steps", "demonstration_agent_steps", "env_agent_steps",
                    "wall_time_s")}
                out["entries"].append(s)
    print()
    print("| entry | collision-free | distance RMS (m) | x expert | passes |")
    print("|---|---|---|---|---|")
    for s in out["entries"]:
        ratio = s.get("rms_vs_expert")
        print(f"| {s['entry']} | {100 * s['collision_free']:.0f} % of {s['episodes']} | "
              f"{s['distance_rms']:.3f} | {'' if ratio is None else f'{ratio:.2f}'} | "
              f"{'' if 'passes' not in s else ('yes' if s['passes'] else 'no')} |")
    if args.json is not None:
        args.json.write_text(json.dumps(out, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
