"""``formation-marl evaluate``: score a (mixed) team on a scenario over seeded episodes.

Example::

    formation-marl evaluate --scenario paper_static --policy expert \\
        --policy-for follower_1=apfm --episodes 20 --seed 0 --out runs/eval_static

Writes ``episode_XXXX.json`` (schema ``formation_marl/evaluation/episode_schema.json``),
``episode_XXXX.npz`` time series, ``summary.json`` / ``summary.md`` (means with bootstrap
CIs) and ``plots/`` (first episode). Metric definitions: ``docs/metrics.md``.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", required=True, metavar="NAME|FILE",
                        help="scenario name (see list_scenarios()) or a scenario YAML file")
    parser.add_argument("--policy", default="expert", metavar="NAME",
                        help="policy for every follower not named in --policy-for "
                             "(default: expert); 'ppo:PATH' loads a trained SB3 model, "
                             "'rllib:PATH' an RLlib run, policy.pt or checkpoint")
    parser.add_argument("--policy-for", action="append", default=[], metavar="AGENT=NAME",
                        help="policy of one follower, e.g. follower_1=apfm (repeatable)")
    parser.add_argument("--episodes", type=int, default=1, metavar="N",
                        help="number of episodes, >= 1 (default: 1)")
    parser.add_argument("--seed", type=int, default=0, metavar="S",
                        help="base seed >= 0; episode k uses seed S+k (default: 0)")
    parser.add_argument("--out", type=Path, default=None, metavar="DIR",
                        help="output directory (default: runs/evaluate/<scenario>_<policy>)")
    parser.add_argument("--max-cycles", type=int, default=None, metavar="N",
                        help="steps per episode, >= 1 (default: the scenario's max_cycles)")
    parser.add_argument("--no-plots", action="store_true", help="do not write plots")
    parser.add_argument("--no-timeseries", action="store_true",
                        help="do not write the per-episode .npz time series")
    parser.add_argument("--quiet", action="store_true",
                        help="no progress bar and no summary on stdout")


def parse_policy_for(items: list[str]) -> dict[str, str]:
    """``["follower_1=apfm", ...]`` -> ``{"follower_1": "apfm"}``; bad syntax -> ValueError."""
    out: dict[str, str] = {}
    for item in items:
        agent, sep, name = item.partition("=")
        agent, name = agent.strip(), name.strip()
        if not sep or not agent or not name:
            raise ValueError(f"--policy-for: expected AGENT=POLICY (e.g. follower_1=apfm), "
                             f"got {item!r}")
        if agent in out:
            raise ValueError(f"--policy-for: agent {agent!r} given twice")
        out[agent] = name
    return out


def check_policy_names(names, allowed: list[str], option: str = "--policy") -> None:
    """Raise ValueError naming the allowed policies for any unknown name (``ppo:PATH``,
    ``rllib:PATH`` and plug-in ``package.module:factory`` ok)."""
    for name in names:
        if ":" in name:  # ppo:PATH and other loaders, or a plug-in package.module:factory
            from formation_marl.baselines.base import check_policy_spec

            try:
                check_policy_spec(name)
            except ValueError as exc:
                raise ValueError(f"{option}: {exc}") from None
            continue
        if name not in allowed:
            raise ValueError(f"{option}: unknown policy {name!r}; allowed: "
                             f"{sorted(allowed) + ['ppo:PATH', 'rllib:PATH']}, or a plug-in "
                             "'package.module:factory'")


def run(args: argparse.Namespace) -> int:
    from formation_marl.baselines import available_policies
    from formation_marl.evaluation.runner import evaluate
    from formation_marl.sim.config import check_count, check_max_cycles, check_seed

    # the flags' names in the errors; evaluate() applies the same rules to its arguments
    check_count(args.episodes, "--episodes")
    check_seed(args.seed, "--seed", allow_none=False)
    check_max_cycles(args.max_cycles, "--max-cycles")
    per_agent = parse_policy_for(args.policy_for)
    allowed = available_policies()
    check_policy_names([args.policy], allowed, "--policy")
    check_policy_names(per_agent.values(), allowed, "--policy-for")
    if "default" in per_agent:
        raise ValueError("--policy-for: 'default' is not an agent; use --policy")
    spec = {"default": args.policy, **per_agent}

    out = args.out
    if out is None:
        stem = Path(str(args.scenario)).stem
        label = "_".join([args.policy.replace(":", "-").replace("/", "-")]
                         + [f"{a}-{p}" for a, p in per_agent.items()])
        out = Path("runs") / "evaluate" / f"{stem}_{label}"
    try:
        result = evaluate(args.scenario, spec, episodes=args.episodes, seed=args.seed,
                          out_dir=out, max_cycles=args.max_cycles,
                          save_timeseries=not args.no_timeseries,
                          make_plots=not args.no_plots, quiet=args.quiet)
    except ValueError as exc:
        msg = str(exc)
        if msg.startswith("policy for unknown agent"):
            raise ValueError(f"--policy-for: {msg}") from None
        raise
    if not args.quiet:
        print((result.out_dir / "summary.md").read_text(encoding="utf-8"))
        print(f"wrote {len(result.documents)} episode(s) and the summary to {result.out_dir}")
    return 0
