"""``formation-marl train``: PPO with one policy shared by every follower.

Loads a :class:`~formation_marl.train.config.TrainConfig` (default: the packaged
``ppo_default.yaml``), applies the command-line overrides, trains with
:func:`formation_marl.train.ppo.train` (``--backend sb3``, the default) or on Ray RLlib with
:func:`formation_marl.train.rllib_backend.train` (``--backend rllib``) and prints the saved
model's path.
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
    parser.add_argument("--resume", metavar="ZIP|DIR", default=None,
                        help="continue training from this SB3 checkpoint zip (--backend rllib: "
                             "an RLlib checkpoint directory, e.g. OUT/checkpoint)")
    rllib = parser.add_argument_group(
        "Ray RLlib (--backend rllib; pip install \".[distributed]\"; docs/training.md)")
    rllib.add_argument("--backend", choices=("sb3", "rllib"), default="sb3",
                       help="sb3: stable-baselines3 on this machine (default); rllib: Ray "
                            "RLlib, sampling in Ray actors on this machine or a cluster")
    rllib.add_argument("--num-env-runners", type=int, default=None, metavar="N",
                       help="Ray actors sampling in parallel (0 = in the driver); overrides "
                            "rllib.num_env_runners")
    rllib.add_argument("--envs-per-runner", type=int, default=None, metavar="N",
                       help="env copies per runner; overrides rllib.envs_per_runner")
    rllib.add_argument("--address", default=None, metavar="HOST:PORT",
                       help="an existing Ray cluster (ray start --head prints it); default: "
                            "start a local Ray with all its files under --out")


def _backend_options(args: argparse.Namespace) -> dict:
    """The options that only one backend reads, refused for the other (never ignored)."""
    backend = getattr(args, "backend", "sb3")
    sb3_only = {"--n-envs": args.n_envs, "--n-workers": args.n_workers}
    rllib_only = {"--num-env-runners": getattr(args, "num_env_runners", None),
                  "--envs-per-runner": getattr(args, "envs_per_runner", None),
                  "--address": getattr(args, "address", None)}
    wrong = sb3_only if backend == "rllib" else rllib_only
    given = [name for name, value in wrong.items() if value is not None]
    if given:
        other = "sb3" if backend == "rllib" else "rllib"
        raise ValueError(f"{given[0]}: applies to --backend {other}, not {backend}"
                         + (" (RLlib's env copies: --num-env-runners x --envs-per-runner)"
                            if backend == "rllib" else ""))
    return {"num_env_runners": rllib_only["--num-env-runners"],
            "envs_per_runner": rllib_only["--envs-per-runner"]}


def run(args: argparse.Namespace) -> int:
    """Train and print the final model path."""
    from formation_marl import configio
    from formation_marl.train.config import load_train_config, with_overrides

    rllib = {k: v for k, v in _backend_options(args).items() if v is not None}
    config = load_train_config(args.config)
    config = with_overrides(config, scenario=args.scenario, total_timesteps=args.timesteps,
                            seed=args.seed, n_envs=args.n_envs, n_workers=args.n_workers,
                            max_cycles=args.max_cycles,
                            rllib={**configio.to_dict(config.rllib), **rllib} if rllib else None)
    if getattr(args, "backend", "sb3") == "rllib":
        from formation_marl.train import rllib_backend

        policy_path = rllib_backend.train(config, args.out, resume=args.resume,
                                          address=args.address)
        print(f"saved policy to {policy_path} (evaluate it with --policy "
              f"rllib:{policy_path.parent}; RLlib checkpoint: {policy_path.parent / 'checkpoint'})")
        return 0
    from formation_marl.train.ppo import train

    model_path = train(config, args.out, resume=args.resume)
    print(f"saved model to {model_path}")
    return 0
