"""Reproducible SB3 PPO with one MLP policy shared by every follower (parameter sharing).

Learned baseline of the project (the paper, Dai & Lee, designs the GOACM controller by hand;
the RL policy replaces the follower controller of eqs. (8)-(41) with a learned map from the
same onboard observation to the normalised wheel torques ``tau / tau_max in [-1, 1]^2``).

:func:`train` writes into ``out_dir``::

    model.zip            final SB3 PPO model (load with PPO.load or baselines.PPOPolicy)
    config.yaml          the resolved TrainConfig
    run.json             seed, timesteps, agents, versions, optional evaluation summary
    checkpoints/*.zip    every ``checkpoint_every`` agent steps (if > 0)
    tb/                  TensorBoard event files (if ``tensorboard`` and it is installed)

Reproducibility: Python / numpy / torch are seeded through SB3's ``set_random_seed`` (which
also seeds the action space and, via :meth:`ParallelEnvVecEnv.seed`, every env copy), torch
runs with ``config.torch_threads`` (default 1) CPU threads, so two runs with the same config
give bit-identical parameters -- for any ``n_workers`` (the multi-process
:class:`~formation_marl.train.subproc_vec_env.SubprocParallelVecEnv` reproduces the in-process
VecEnv exactly, so ``n_workers`` only changes wall time). A resumed run is reproducible given
its checkpoint (it reseeds with ``seed + num_timesteps``) but is not bit-identical to an
uninterrupted run: the rollout's env state and RNG states are not stored in the checkpoint.
"""

from __future__ import annotations

import functools
import importlib.util
import json
import platform
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from formation_marl import configio
from formation_marl.configio import ConfigError
from formation_marl.train.config import TrainConfig

__all__ = ["evaluate", "make_env_fn", "make_vec_env", "train"]

EnvFn = Callable[[], Any]


def _formation_env(scenario: str, max_cycles: int | None, resample_world: bool):
    from formation_marl.envs import formation_v0

    kwargs: dict[str, Any] = {"scenario": scenario}
    if max_cycles is not None:
        kwargs["max_cycles"] = max_cycles
    if resample_world:
        kwargs["resample_world"] = True
    return formation_v0.parallel_env(**kwargs)


def make_env_fn(config: TrainConfig) -> EnvFn:
    """Factory of ``formation_v0.parallel_env(scenario=..., max_cycles=...)`` for ``config``.

    A :func:`functools.partial` of a module-level function, hence picklable (the
    multi-process VecEnv pickles it into its workers).
    """
    return functools.partial(_formation_env, config.scenario, config.max_cycles,
                             config.resample_world)


def make_vec_env(config: TrainConfig, env_fn: EnvFn | None = None):
    """``VecMonitor`` (episode stats per slot) over the training VecEnv of ``config``.

    ``config.n_workers == 1``: ``ParallelEnvVecEnv(env_fn, config.n_envs)`` in this process;
    otherwise ``SubprocParallelVecEnv(env_fn, config.n_envs, config.n_workers)`` (same slots
    and bit-identical results; ``env_fn`` must then be picklable).
    """
    from stable_baselines3.common.vec_env import VecMonitor

    env_fn = env_fn or make_env_fn(config)
    if config.n_workers == 1:
        from formation_marl.train.vec_env import ParallelEnvVecEnv

        venv = ParallelEnvVecEnv(env_fn, config.n_envs)
    else:
        from formation_marl.train.subproc_vec_env import SubprocParallelVecEnv

        venv = SubprocParallelVecEnv(env_fn, config.n_envs, config.n_workers)
    return VecMonitor(venv)


def _policy_kwargs(config: TrainConfig) -> dict[str, Any]:
    import torch

    activation = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[config.activation]
    return {"net_arch": list(config.net_arch), "activation_fn": activation,
            "log_std_init": config.log_std_init}


def _versions() -> dict[str, str]:
    import gymnasium
    import pettingzoo
    import stable_baselines3
    import torch

    import formation_marl

    return {"formation_marl": formation_marl.__version__,
            "stable_baselines3": stable_baselines3.__version__, "torch": torch.__version__,
            "pettingzoo": pettingzoo.__version__, "gymnasium": gymnasium.__version__,
            "numpy": np.__version__, "python": platform.python_version()}


def _tensorboard_dir(config: TrainConfig, out: Path) -> str | None:
    if not config.tensorboard:
        return None
    if importlib.util.find_spec("tensorboard") is None:
        warnings.warn("tensorboard: enabled in the config but the 'tensorboard' package is not "
                      "installed (pip install tensorboard); training without TensorBoard logs",
                      stacklevel=3)
        return None
    return str(out / "tb")


def train(config: TrainConfig, out_dir: str | Path, resume: str | Path | None = None, *,
          env_fn: EnvFn | None = None) -> Path:
    """Train PPO with a shared policy over all followers; return the final model's path.

    :param config: the training config (saved as ``config.yaml``).
    :param out_dir: run directory (created).
    :param resume: SB3 checkpoint zip to continue from; training continues the timestep count
        (``reset_num_timesteps=False``) up to ``config.total_timesteps`` in total. The
        checkpoint's own hyperparameters and network are used.
    :param env_fn: env factory (default: ``formation_v0`` built from ``config``).
    """
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import CheckpointCallback
    from stable_baselines3.common.utils import set_random_seed

    configio.validate(config)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if resume is not None and not Path(resume).is_file():
        raise FileNotFoundError(f"resume: checkpoint {str(resume)!r} does not exist")
    configio.dump_yaml(config, out / "config.yaml")
    threads = torch.get_num_threads()
    torch.set_num_threads(config.torch_threads)
    started = time.time()
    venv = make_vec_env(config, env_fn)
    try:
        rollout = config.n_steps * venv.num_envs
        if resume is None and rollout % config.batch_size:
            raise ConfigError(
                f"batch_size: {config.batch_size} must divide n_steps * slots = "
                f"{config.n_steps} * {venv.num_envs} = {rollout} (one rollout)")
        if config.total_timesteps < rollout:
            warnings.warn(f"total_timesteps: {config.total_timesteps} is less than one rollout "
                          f"(n_steps * slots = {rollout}); PPO trains whole rollouts, so "
                          f"{rollout} agent steps will run", stacklevel=2)
        tb_dir = _tensorboard_dir(config, out)
        if resume is None:
            set_random_seed(config.seed)
            model = PPO(
                "MlpPolicy", venv, learning_rate=config.learning_rate, n_steps=config.n_steps,
                batch_size=config.batch_size, n_epochs=config.n_epochs, gamma=config.gamma,
                gae_lambda=config.gae_lambda, clip_range=config.clip_range,
                ent_coef=config.ent_coef, vf_coef=config.vf_coef,
                max_grad_norm=config.max_grad_norm, target_kl=config.target_kl,
                policy_kwargs=_policy_kwargs(config), tensorboard_log=tb_dir,
                verbose=config.verbose, seed=config.seed, device=config.device)
            start_steps = 0
        else:
            model = _load_checkpoint(PPO, resume, venv, config, tb_dir)
            start_steps = int(model.num_timesteps)
            resume_seed = (config.seed + start_steps) % (2**31 - 1)
            set_random_seed(resume_seed)
            model.set_random_seed(resume_seed)
        callbacks = []
        if config.checkpoint_every > 0:
            callbacks.append(CheckpointCallback(
                save_freq=max(config.checkpoint_every // venv.num_envs, 1),
                save_path=str(out / "checkpoints"), name_prefix="ppo"))
        remaining = config.total_timesteps - start_steps
        if remaining > 0:
            model.learn(total_timesteps=remaining, callback=callbacks or None,
                        reset_num_timesteps=resume is None, tb_log_name="ppo",
                        progress_bar=False)
        model_path = out / "model.zip"
        model.save(model_path)
        run: dict[str, Any] = {
            "algorithm": "PPO", "policy": "MlpPolicy (shared by all followers)",
            "seed": config.seed, "scenario": config.scenario,
            "num_timesteps": int(model.num_timesteps), "start_timesteps": start_steps,
            "resumed_from": None if resume is None else str(resume),
            "n_envs": config.n_envs, "n_workers": config.n_workers,
            "n_slots": venv.num_envs,
            "agents": list(venv.unwrapped.agents),
            "checkpoints": sorted(p.name for p in (out / "checkpoints").glob("*.zip"))
            if (out / "checkpoints").is_dir() else [],
            "tensorboard_dir": tb_dir, "wall_time_s": round(time.time() - started, 3),
            "versions": _versions(),
            # what the model actually trained with (a resumed run keeps the checkpoint's)
            "model_hyperparameters": _model_hyperparameters(model),
        }
        if config.eval_episodes > 0:
            run["eval"] = evaluate(model, env_fn or make_env_fn(config), config.eval_episodes,
                                   seed=config.seed + 1_000_003)
        (out / "run.json").write_text(json.dumps(run, indent=2, allow_nan=False) + "\n",
                                      encoding="utf-8")
    finally:
        venv.close()
        torch.set_num_threads(threads)
    return model_path


def _model_hyperparameters(model) -> dict[str, Any]:
    """The PPO settings held by ``model`` (JSON-ready)."""
    def num(x):
        return float(x) if isinstance(x, (int, float)) else repr(x)

    arch = model.policy_kwargs.get("net_arch") if model.policy_kwargs else None
    return {
        "n_steps": int(model.n_steps), "batch_size": int(model.batch_size),
        "n_epochs": int(model.n_epochs), "learning_rate": num(model.learning_rate),
        "gamma": float(model.gamma), "gae_lambda": float(model.gae_lambda),
        "ent_coef": float(model.ent_coef), "vf_coef": float(model.vf_coef),
        "max_grad_norm": float(model.max_grad_norm),
        "net_arch": arch if isinstance(arch, (list, dict)) else repr(arch),
    }


def _load_checkpoint(ppo_cls, path, venv, config: TrainConfig, tb_dir):
    try:
        model = ppo_cls.load(path, env=venv, device=config.device, tensorboard_log=tb_dir,
                             verbose=config.verbose)
    except (ValueError, KeyError, OSError, RuntimeError) as exc:
        raise ValueError(f"resume: cannot load PPO checkpoint {str(path)!r}: {exc}") from None
    except Exception as exc:  # zipfile.BadZipFile, pickle errors from a corrupt file
        raise ValueError(f"resume: {str(path)!r} is not a valid SB3 PPO zip ({exc})") from None
    return model


def evaluate(model, env_fn: EnvFn, episodes: int, seed: int = 0) -> dict[str, Any]:
    """Run ``episodes`` deterministic episodes of the shared policy; episode returns.

    Episode ``k`` resets with ``seed + k``. The return of an episode is the sum of the
    followers' rewards averaged over followers (the team return per follower).
    """
    if episodes < 1:
        raise ValueError(f"episodes: {episodes!r} must be >= 1")
    env = env_fn()
    returns, lengths = [], []
    try:
        for k in range(episodes):
            obs, _ = env.reset(seed=seed + k)
            agents = list(obs)
            total = dict.fromkeys(agents, 0.0)
            steps = 0
            while env.agents:
                batch = np.stack([obs[a] for a in agents])
                actions, _ = model.predict(batch, deterministic=True)
                obs, rewards, _, _, _ = env.step(dict(zip(agents, actions, strict=True)))
                for a in agents:
                    total[a] += float(rewards.get(a, 0.0))
                steps += 1
            returns.append(float(np.mean(list(total.values()))))
            lengths.append(steps)
    finally:
        env.close()
    return {"episodes": episodes, "seed": seed, "mean_return": float(np.mean(returns)),
            "std_return": float(np.std(returns)), "returns": returns,
            "mean_length": float(np.mean(lengths))}
