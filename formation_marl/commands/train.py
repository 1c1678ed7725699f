"""``formation-marl train``: PPO with one policy shared by every follower.

Loads a :class:`~formation_marl.train.config.TrainConfig` (default: the packaged
``ppo_default.yaml``), applies the command-line overrides, trains with
:func:`formation_marl.train.ppo.train` and prints the saved model's path.
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the ``train`` options."""
    parser.add_argument("--config", metavar="FILE", default=None,
                        help="training config YAML (default: packaged ppo_default.yaml)")
    parser.add_argument("--scenario", default=None,
                        help="scenario name or YAML path (overrides the config)")
    parser.add_argument("--timesteps", type=int, default=None, metavar="N",
                        help="total agent steps (overrides total_timesteps)")
    parser.add_argument("--seed", type=int, default=None, help="random seed")
    parser.add_argument("--n-envs", type=int, default=None, metavar="N",
                        help="number of env copies (each gives one slot per follower)")
    parser.add_argument("--n-workers", type=int, default=None, metavar="N",
                        help="worker processes stepping the env copies (1 = in-process; "
                             "results are identical for any value, see docs/benchmarks.md "
                             "for when it pays)")
    parser.add_argument("--max-cycles", type=int, default=None, metavar="N",
                        help="env steps per episode (overrides the scenario's)")
    parser.add_argument("--out", metavar="DIR", default="runs/ppo",
                        help="run directory for model, checkpoints, config and logs "
                             "(default: runs/ppo)")
    parser.add_argument("--resume", metavar="ZIP", default=None,
                        help="continue training from this SB3 checkpoint zip")


def run(args: argparse.Namespace) -> int:
    """Train and print the final model path."""
    from formation_marl.train.config import load_train_config, with_overrides

    config = load_train_config(args.config)
    config = with_overrides(config, scenario=args.scenario, total_timesteps=args.timesteps,
                            seed=args.seed, n_envs=args.n_envs, n_workers=args.n_workers,
                            max_cycles=args.max_cycles)
    from formation_marl.train.ppo import train

    model_path = train(config, args.out, resume=args.resume)
    print(f"saved model to {model_path}")
    return 0
