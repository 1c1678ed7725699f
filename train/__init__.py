"""Training of learned baselines (SB3 PPO with a policy shared by all followers).

Public API (``stable_baselines3`` / ``torch`` load only when the attribute is used):

- :class:`TrainConfig`, :func:`load_train_config`, :func:`default_config_path`,
  :func:`with_overrides` (``formation_marl.train.config``)
- :class:`ParallelEnvVecEnv`, :class:`FunctionPolicy`, :class:`AgentEndError`
  (``formation_marl.train.vec_env``)
- :class:`SubprocParallelVecEnv`, :class:`SubprocWorkerError`
  (``formation_marl.train.subproc_vec_env``)
- :func:`train`, :func:`evaluate`, :func:`make_vec_env`, :func:`make_env_fn`
  (``formation_marl.train.ppo``)
"""

from __future__ import annotations

import importlib
from typing import Any

from formation_marl.train.config import (
    TrainConfig,
    default_config_path,
    load_train_config,
    with_overrides,
)

_LAZY = {
    "ParallelEnvVecEnv": "formation_marl.train.vec_env",
    "FunctionPolicy": "formation_marl.train.vec_env",
    "AgentEndError": "formation_marl.train.vec_env",
    "SubprocParallelVecEnv": "formation_marl.train.subproc_vec_env",
    "SubprocWorkerError": "formation_marl.train.subproc_vec_env",
    "train": "formation_marl.train.ppo",
    "evaluate": "formation_marl.train.ppo",
    "make_vec_env": "formation_marl.train.ppo",
    "make_env_fn": "formation_marl.train.ppo",
}

__all__ = ["TrainConfig", "default_config_path", "load_train_config", "with_overrides",
           *_LAZY]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
