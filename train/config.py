"""Training config: a frozen dataclass loaded strictly with :mod:`formation_marl.configio`.

The default lives in the packaged ``formation_marl/configs/train/ppo_default.yaml``
(:func:`default_config_path`). Unknown keys or out-of-range values raise
:class:`~formation_marl.configio.ConfigError` naming the field.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Literal

from formation_marl import configio
from formation_marl.configio import ConfigError, bounds

__all__ = ["RLlibConfig", "TrainConfig", "default_config_path", "load_train_config",
           "with_overrides"]


@dataclass(frozen=True)
class RLlibConfig:
    """Settings read only by the Ray RLlib backend (``formation-marl train --backend rllib``,
    :mod:`formation_marl.train.rllib_backend`); the SB3 path ignores them.

    The env copies are ``max(num_env_runners, 1) * envs_per_runner``; they replace the SB3
    path's ``n_envs`` / ``n_workers``. The PPO hyperparameters above apply to both backends.
    """

    # Ray actors sampling in parallel (one process each, anywhere on the cluster);
    # 0 = sample in the driver process
    num_env_runners: int = field(default=2, metadata=bounds(0, 1024))
    envs_per_runner: int = field(default=2, metadata=bounds(1, 256))  # env copies per runner


@dataclass(frozen=True)
class TrainConfig:
    """PPO with one policy shared by every follower (parameter sharing).

    Step counts are in *agent* steps: one vector step of the training VecEnv advances
    ``n_envs * n_followers`` slots, so ``total_timesteps``, ``n_steps * n_slots`` and
    ``checkpoint_every`` count agent transitions, as SB3 does for a VecEnv.
    """

    scenario: str = "paper_static"                     # scenario name or YAML path for the env
    max_cycles: int | None = field(default=None, metadata=bounds(1, None))  # env steps/episode
    resample_world: bool = False  # generator scenarios (random_clutter): a new world per episode
    n_envs: int = field(default=4, metadata=bounds(1, 256))          # env copies
    # worker processes stepping the copies (SubprocParallelVecEnv); 1 = in-process
    # (ParallelEnvVecEnv). Same results for any value; must be <= n_envs.
    n_workers: int = field(default=1, metadata=bounds(1, 64))
    total_timesteps: int = field(default=200_000, metadata=bounds(1, None))
    seed: int = field(default=0, metadata=bounds(0, 2**31 - 1))
    # PPO hyperparameters (SB3 names)
    n_steps: int = field(default=256, metadata=bounds(2, None))       # per slot per rollout
    batch_size: int = field(default=256, metadata=bounds(2, None))
    n_epochs: int = field(default=10, metadata=bounds(1, 1000))
    learning_rate: float = field(default=3e-4, metadata=bounds(0.0, 1.0, lo_open=True))
    gamma: float = field(default=0.99, metadata=bounds(0.0, 1.0))
    gae_lambda: float = field(default=0.95, metadata=bounds(0.0, 1.0))
    clip_range: float = field(default=0.2, metadata=bounds(0.0, 1.0, lo_open=True))
    ent_coef: float = field(default=0.0, metadata=bounds(0.0, None))
    vf_coef: float = field(default=0.5, metadata=bounds(0.0, None))
    max_grad_norm: float = field(default=0.5, metadata=bounds(0.0, None, lo_open=True))
    target_kl: float | None = field(default=None, metadata=bounds(0.0, None, lo_open=True))
    net_arch: tuple[int, ...] = field(default=(64, 64), metadata=bounds(1, 4096))
    activation: Literal["tanh", "relu"] = "tanh"
    log_std_init: float = field(default=0.0, metadata=bounds(-20.0, 2.0))
    device: Literal["cpu", "cuda", "auto"] = "cpu"
    torch_threads: int = field(default=1, metadata=bounds(1, 256))     # 1 for bit-reproducibility
    # bookkeeping
    checkpoint_every: int = field(default=50_000, metadata=bounds(0, None))  # agent steps; 0 = off
    tensorboard: bool = True
    eval_episodes: int = field(default=5, metadata=bounds(0, 10_000))  # deterministic, after train
    verbose: int = field(default=0, metadata=bounds(0, 2))
    rllib: RLlibConfig = field(default_factory=RLlibConfig)  # --backend rllib only

    def __post_init__(self) -> None:
        if not self.scenario:
            raise ConfigError("scenario: must be a non-empty scenario name or path")
        if not self.net_arch:
            raise ConfigError("net_arch: needs at least one hidden layer size")
        if self.n_workers > self.n_envs:
            raise ConfigError(f"n_workers: {self.n_workers} must be <= n_envs = {self.n_envs} "
                              "(each worker process holds at least one env copy)")


def default_config_path() -> Path:
    """Path of the packaged default ``ppo_default.yaml``."""
    return Path(str(resources.files("formation_marl.configs") / "train" / "ppo_default.yaml"))


def load_train_config(path: str | Path | None = None) -> TrainConfig:
    """Load a :class:`TrainConfig` from YAML (default: the packaged ``ppo_default.yaml``)."""
    return configio.load_yaml(TrainConfig, default_config_path() if path is None else path)


def with_overrides(config: TrainConfig, **overrides: Any) -> TrainConfig:
    """Copy of ``config`` with the non-``None`` ``overrides`` applied, re-checked strictly."""
    changes = {k: v for k, v in overrides.items() if v is not None}
    if not changes:
        return config
    data = configio.to_dict(config)
    data.update(changes)
    return configio.from_mapping(TrainConfig, data)
