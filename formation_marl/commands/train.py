"""``formation-marl train``: PPO with one policy shared by every follower.

Loads a :class:`~formation_marl.train.config.TrainConfig` (a packaged config by name, e.g.
``--config ppo_clutter``, a YAML file, or the packaged ``ppo_default.yaml``), applies the
command-line overrides, trains with :func:`formation_marl.train.ppo.train` (``--backend sb3``,
the default) or on Ray RLlib with :func:`formation_marl.train.rllib_backend.train`
(``--backend rllib``) and prints the saved model's path. Step counts are AGENT steps (one per
follower per env step).
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the ``train`` options."""
    parser.add_argument("--config", metavar="NAME|FILE", default=None,
                        help="training config: a packaged name (ppo_default, ppo_clutter, "
                             "ppo_clutter_bc, ...) or a YAML file (default: ppo_default)")
    parser.add_argument("--scenario", default=None,
                        help="scenario name or YAML path (overrides the config)")
    parser.add_argument("--timesteps", type=int, default=None, metavar="N",
                        help="TOTAL agent steps of the run (overrides total_timesteps); with "
                             "--resume the checkpoint's steps count towards it")
    parser.add_argument("--additional-timesteps", type=int, default=None, metavar="N",
                        help="with --resume: train N agent steps beyond the checkpoint's "
                             "count (instead of up to --timesteps)")
    parser.add_argument("--seed", type=int, default=None, help="random seed")
    parser.add_argument("--n-envs", type=int, default=None, metavar="N",
                        help="number of env copies (each gives one slot per follower)")
    parser.add_argument("--n-workers", type=int, default=None, metavar="N",
                        help="worker processes stepping the env copies (1 = in-process; "
                             "results are identical for any value; on 2 shared cores it does "
                             "not pay, see docs/training.md)")
    parser.add_argument("--max-cycles", type=int, default=None, metavar="N",
                        help="env steps per episode (overrides the scenario's)")
    parser.add_argument("--out", metavar="DIR", default="runs/ppo",
                        help="run directory for model, checkpoints, config and logs "
                             "(default: runs/ppo)")
    parser.add_argument("--resume", metavar="ZIP|DIR", default=None,
                        help="continue training from this model / checkpoint zip (--backend "
                             "rllib: an RLlib checkpoint directory, e.g. OUT/checkpoint)")
    parser.add_argument("--no-progress", action="store_true",
                        help="no progress bar / progress lines")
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


def _check_resume(path: str) -> None:
    """A clear error for a missing or unreadable ``--resume`` zip, before anything runs."""
    if not Path(path).is_file():
        raise FileNotFoundError(f"--resume: checkpoint {path!r} does not exist")
    from stable_baselines3.common.save_util import load_from_zip_file

    try:
        data, _, _ = load_from_zip_file(path, device="cpu", print_system_info=False)
    except Exception as exc:  # not a zip, a corrupt zip, pickled data that does not load
        raise ValueError(f"--resume: {path!r} is not a valid SB3 checkpoint zip ({exc})") from None
    if not data or "policy_class" not in data:
        raise ValueError(f"--resume: {path!r} holds no SB3 model data (no 'data' entry with "
                         "the policy class)")


def run(args: argparse.Namespace) -> int:
    """Train and print the final model path."""
    from formation_marl import configio
    from formation_marl.train.config import load_train_config, with_overrides

    rllib = {k: v for k, v in _backend_options(args).items() if v is not None}
    backend = getattr(args, "backend", "sb3")

    if args.additional_timesteps is not None:
        if args.resume is None:
            raise ValueError("--additional-timesteps: needs --resume (a model to continue); "
                             "for a new run use --timesteps")
        if args.timesteps is not None:
            raise ValueError("--additional-timesteps: give either --timesteps (total) or "
                             "--additional-timesteps (beyond the checkpoint), not both")
    config = load_train_config(args.config)
    config = with_overrides(config, scenario=args.scenario, total_timesteps=args.timesteps,
                            seed=args.seed, n_envs=args.n_envs, n_workers=args.n_workers,
                            max_cycles=args.max_cycles,
                            progress_bar=False if args.no_progress else None,
                            rllib={**configio.to_dict(config.rllib), **rllib} if rllib else None)
    if args.resume is not None and backend == "sb3":
        _check_resume(args.resume)
    out = Path(args.out)
    created = not out.exists()
    try:
        if backend == "rllib":
            from formation_marl.train import rllib_backend

            policy_path = rllib_backend.train(config, out, resume=args.resume,
                                              additional_timesteps=args.additional_timesteps,
                                              address=args.address)
            print(f"saved policy to {policy_path} (evaluate it with --policy "
                  f"rllib:{out}; RLlib checkpoint: {out / 'checkpoint'})")
            return 0
        from formation_marl.train.ppo import train

        model_path = train(config, out, resume=args.resume,
                           additional_timesteps=args.additional_timesteps)
    except Exception:
        # failed before training wrote anything but its config: leave no half-made run
        # directory behind (one holding logs or checkpoints is kept)
        if created and out.is_dir() and {p.name for p in out.iterdir()} <= {"config.yaml"}:
            shutil.rmtree(out, ignore_errors=True)
        raise
    print(f"saved model to {model_path}")
    return 0
