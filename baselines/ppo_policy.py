"""A trained SB3 PPO model (``formation_marl.train.ppo``) as a project policy.

The model is the single MLP shared by all followers during training (parameter sharing), so
one :class:`PPOPolicy` can answer for any number of followers: their observations are stacked
into one batch and the network maps each flat observation to normalised wheel torques
``tau / tau_max in [-1, 1]^2`` (right, left), the same action interface as the GOACM
controller of the paper. torch / stable-baselines3 are imported lazily (layer rule).
"""

from __future__ import annotations

import zipfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from formation_marl.baselines.base import BasePolicy

__all__ = ["PPOPolicy"]


class PPOPolicy(BasePolicy):
    """Policy protocol over an SB3 PPO model; deterministic (mean action) by default.

    :param model: a ``stable_baselines3.PPO`` instance (or anything with SB3's ``predict`` and
        a Box ``observation_space`` / ``action_space``).
    :param agents: agents this policy answers for; ``None`` = every agent it is given.
    :param deterministic: use the Gaussian mean (``True``) or sample from it.
    """

    name = "ppo"

    def __init__(self, model: Any, agents: Sequence[str] | None = None,
                 deterministic: bool = True):
        if agents is not None:
            super().__init__(agents)
        else:
            self.agents = ()
        self.model = model
        self.deterministic = bool(deterministic)
        self.observation_shape = tuple(model.observation_space.shape)
        self.action_low = np.asarray(model.action_space.low, dtype=np.float32)
        self.action_high = np.asarray(model.action_space.high, dtype=np.float32)
        self.path: Path | None = None

    @classmethod
    def load(cls, path: str | Path, agents: Sequence[str] | None = None,
             deterministic: bool = True, device: str = "cpu") -> PPOPolicy:
        """Load an SB3 PPO zip saved by :func:`formation_marl.train.ppo.train`.

        Raises ``FileNotFoundError`` for a missing file and ``ValueError`` for a file that is
        not a readable SB3 PPO zip.
        """
        from stable_baselines3 import PPO

        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"ppo policy: model file {str(path)!r} does not exist")
        if not zipfile.is_zipfile(path):
            raise ValueError(f"ppo policy: {str(path)!r} is not a zip file (expected an SB3 "
                             "PPO model saved with model.save)")
        try:
            model = PPO.load(path, device=device)
        except Exception as exc:  # corrupt archive, missing members, pickle errors
            raise ValueError(f"ppo policy: cannot load SB3 PPO model {str(path)!r}: "
                             f"{type(exc).__name__}: {exc}") from None
        policy = cls(model, agents=agents, deterministic=deterministic)
        policy.path = path
        return policy

    def reset(self, seed: int | None = None) -> None:
        """Seed torch for stochastic mode (the MLP policy has no memory)."""
        if seed is not None and not self.deterministic:
            import torch

            torch.manual_seed(seed)

    def _agents_for(self, observations: Mapping[str, np.ndarray]) -> list[str]:
        if not self.agents:
            return list(observations)
        return [a for a in self.agents if a in observations]

    def act(self, observations: Mapping[str, np.ndarray],
            infos: Mapping[str, Any] | None = None) -> dict[str, np.ndarray]:
        """Actions in ``[-1, 1]^2`` (float32) for the given agents' flat observations."""
        del infos
        agents = self._agents_for(observations)
        if not agents:
            return {}
        batch = np.stack([np.asarray(observations[a], dtype=np.float32) for a in agents])
        if batch.shape[1:] != self.observation_shape:
            raise ValueError(f"ppo policy: observation shape {batch.shape[1:]} does not match "
                             f"the model's {self.observation_shape}")
        if not np.all(np.isfinite(batch)):
            bad = [a for a, row in zip(agents, batch, strict=True) if not np.all(np.isfinite(row))]
            raise ValueError(f"ppo policy: non-finite observation for {bad}")
        actions, _ = self.model.predict(batch, deterministic=self.deterministic)
        actions = np.clip(np.asarray(actions, dtype=np.float32), self.action_low,
                          self.action_high)
        return {a: actions[i] for i, a in enumerate(agents)}

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        """SB3-style predict: a dict of observations -> dict of actions, an array of
        observations (one per row, or a single one) -> array of actions. Returns ``(a, None)``.
        """
        if isinstance(observation, Mapping):
            saved, self.deterministic = self.deterministic, bool(deterministic)
            try:
                return self.act(observation), None
            finally:
                self.deterministic = saved
        obs = np.asarray(observation, dtype=np.float32)
        actions, _ = self.model.predict(obs, deterministic=deterministic)
        return np.clip(np.asarray(actions, dtype=np.float32), self.action_low,
                       self.action_high), None
