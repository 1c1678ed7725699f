"""A trained SB3 PPO model (``formation_marl.train.ppo``) as a project policy.

The model is the single MLP shared by all followers during training (parameter sharing), so
one :class:`PPOPolicy` can answer for any number of followers: their observations are stacked
into one batch and the network maps each flat observation to normalised wheel torques
``tau / tau_max in [-1, 1]^2`` (right, left), the same action interface as the GOACM
controller of the paper. torch / stable-baselines3 are imported lazily (layer rule).

**Model files.** An SB3 PPO zip (``model.save``) with one extra member,
``formation_marl.json`` (:data:`META_MEMBER`, ignored by SB3's own loader), written by
:func:`save_model`: the observation normalisation the network was trained with (VecNormalize
running mean / variance, epsilon and clip), the return normalisation (for resuming), and the
training record (config, seed, agent steps, wall time, package versions, commit). The policy
applies the observation normalisation before the network, so ``ppo:PATH`` evaluates a model
exactly as it was trained. A plain SB3 zip without the member loads too (no normalisation).

**Names.** ``ppo:NAME`` with a name of :func:`shipped_models` (``ppo:clutter``) loads the model
shipped in ``formation_marl/baselines/models/NAME.zip``; anything else is a file path.

**Threads.** Loading pins torch to one intra-op thread (``torch.set_num_threads(1)``): with
the default thread count a batch-of-two forward pass on this project's 2-core machines is
~10x slower under load.
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from formation_marl.baselines.base import BasePolicy

__all__ = ["META_MEMBER", "PPOPolicy", "read_model_metadata", "resolve_model_path",
           "save_model", "shipped_models", "slim_model"]

#: Zip member holding normalisation and training record (see the module docstring).
META_MEMBER = "formation_marl.json"
#: Format version of :data:`META_MEMBER`.
META_FORMAT = 1


def _models_dir() -> Path:
    return Path(str(resources.files("formation_marl.baselines") / "models"))


def shipped_models() -> list[str]:
    """Names of the models shipped with the package (``ppo:NAME``)."""
    folder = _models_dir()
    if not folder.is_dir():
        return []
    return sorted(p.stem for p in folder.glob("*.zip"))


def resolve_model_path(name_or_path: str | Path) -> Path:
    """A shipped model name (``"clutter"``) or a path -> the model file's path."""
    s = str(name_or_path)
    if not s:
        raise ValueError(f"ppo policy: empty model name; shipped models: {shipped_models()} "
                         "or a path to a model zip")
    if isinstance(name_or_path, str) and "/" not in s and "\\" not in s \
            and not s.endswith(".zip") and s in shipped_models():
        return _models_dir() / f"{s}.zip"
    path = Path(name_or_path)
    if not path.is_file() and "/" not in s and not s.endswith(".zip"):
        raise FileNotFoundError(f"ppo policy: {s!r} is neither a shipped model "
                                f"({shipped_models()}) nor a model file")
    return path


def read_model_metadata(path: str | Path) -> dict[str, Any] | None:
    """The :data:`META_MEMBER` document of a model zip, ``None`` if it has none."""
    with zipfile.ZipFile(path) as zf:
        if META_MEMBER not in zf.namelist():
            return None
        doc = json.loads(zf.read(META_MEMBER).decode("utf-8"))
    if not isinstance(doc, dict) or doc.get("format") != META_FORMAT:
        raise ValueError(f"ppo policy: {str(path)!r}: {META_MEMBER} has an unknown format "
                         f"(expected format {META_FORMAT})")
    return doc


def save_model(model: Any, path: str | Path, vecnormalize: Any = None,
               record: Mapping[str, Any] | None = None) -> Path:
    """``model.save(path)`` plus :data:`META_MEMBER` (normalisation of ``vecnormalize``, an
    SB3 ``VecNormalize`` or ``None``, and the JSON-ready training ``record``)."""
    path = Path(path)
    model.save(path)
    doc: dict[str, Any] = {"format": META_FORMAT, "observation_normalization": None,
                           "reward_normalization": None, "training": dict(record or {})}
    vn = vecnormalize
    if vn is not None and vn.norm_obs:
        doc["observation_normalization"] = {
            "mean": vn.obs_rms.mean.tolist(), "var": vn.obs_rms.var.tolist(),
            "count": float(vn.obs_rms.count), "epsilon": float(vn.epsilon),
            "clip": float(vn.clip_obs)}
    if vn is not None and vn.norm_reward:
        doc["reward_normalization"] = {
            "mean": float(vn.ret_rms.mean), "var": float(vn.ret_rms.var),
            "count": float(vn.ret_rms.count), "epsilon": float(vn.epsilon),
            "clip": float(vn.clip_reward), "gamma": float(vn.gamma)}
    text = json.dumps(doc, indent=1, allow_nan=False)
    with zipfile.ZipFile(path, "a", compression=zipfile.ZIP_DEFLATED) as zf:
        zf.writestr(META_MEMBER, text)
    return path


def slim_model(src: str | Path, dst: str | Path, **record: Any) -> Path:
    """Copy model zip ``src`` to ``dst`` without the optimizer's moment estimates (an Adam
    state with no per-parameter entries; about half the file), adding ``record`` to the
    training record. The copy loads with ``PPO.load`` and evaluates identically; fine-tuning
    it restarts Adam's moments. Used for the models shipped in the package."""
    import io

    import torch
    from stable_baselines3 import PPO

    model = PPO.load(src, device="cpu")
    fresh = type(model.policy.optimizer)(model.policy.parameters(),
                                         **model.policy.optimizer.defaults)
    buf = io.BytesIO()
    torch.save(fresh.state_dict(), buf)
    meta = read_model_metadata(src) or {"format": META_FORMAT, "observation_normalization":
                                        None, "reward_normalization": None, "training": {}}
    meta["training"] = {**meta.get("training", {}), **record}
    dst = Path(dst)
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            if item.filename == META_MEMBER:
                continue
            data = buf.getvalue() if item.filename == "policy.optimizer.pth" \
                else zin.read(item.filename)
            zout.writestr(item, data, compress_type=zipfile.ZIP_DEFLATED)
        zout.writestr(META_MEMBER, json.dumps(meta, indent=1, allow_nan=False))
    return dst


class ObservationNormalizer:
    """VecNormalize's observation transform, ``clip((o - mean) / sqrt(var + eps), +-clip)``."""

    def __init__(self, mean, var, epsilon: float, clip: float):
        self.mean = np.asarray(mean, dtype=np.float64)
        self.scale = 1.0 / np.sqrt(np.asarray(var, dtype=np.float64) + float(epsilon))
        self.clip = float(clip)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        z = (np.asarray(obs, dtype=np.float64) - self.mean) * self.scale
        return np.clip(z, -self.clip, self.clip).astype(np.float32)


class PPOPolicy(BasePolicy):
    """Policy protocol over an SB3 PPO model; deterministic (mean action) by default.

    :param model: a ``stable_baselines3.PPO`` instance (or anything with SB3's ``predict`` and
        a Box ``observation_space`` / ``action_space``).
    :param agents: agents this policy answers for; ``None`` = every agent it is given.
    :param deterministic: use the Gaussian mean (``True``) or sample from it.
    :param normalizer: observation transform applied before the network (``None``: raw).
    """

    name = "ppo"

    def __init__(self, model: Any, agents: Sequence[str] | None = None,
                 deterministic: bool = True, normalizer: ObservationNormalizer | None = None):
        if agents is not None:
            super().__init__(agents)
        else:
            self.agents = ()
        self.model = model
        self.deterministic = bool(deterministic)
        self.normalizer = normalizer
        self.observation_shape = tuple(model.observation_space.shape)
        self.action_low = np.asarray(model.action_space.low, dtype=np.float32)
        self.action_high = np.asarray(model.action_space.high, dtype=np.float32)
        self.path: Path | None = None
        self.metadata: dict[str, Any] | None = None

    @classmethod
    def load(cls, path: str | Path, agents: Sequence[str] | None = None,
             deterministic: bool = True, device: str = "cpu") -> PPOPolicy:
        """Load a model zip saved by :func:`formation_marl.train.ppo.train` (or any SB3 PPO
        zip), or a shipped model by name (:func:`shipped_models`).

        Raises ``FileNotFoundError`` for a missing file and ``ValueError`` for a file that is
        not a readable SB3 PPO zip.
        """
        import torch
        from stable_baselines3 import PPO

        torch.set_num_threads(1)
        path = resolve_model_path(path)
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
        meta = read_model_metadata(path)
        normalizer = None
        norm = (meta or {}).get("observation_normalization")
        if norm is not None:
            if len(norm["mean"]) != int(np.prod(model.observation_space.shape)):
                raise ValueError(f"ppo policy: {str(path)!r}: observation normalisation has "
                                 f"{len(norm['mean'])} entries, the model observes "
                                 f"{model.observation_space.shape}")
            normalizer = ObservationNormalizer(norm["mean"], norm["var"], norm["epsilon"],
                                               norm["clip"])
        policy = cls(model, agents=agents, deterministic=deterministic, normalizer=normalizer)
        policy.path = path
        policy.metadata = meta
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

    def _forward(self, batch: np.ndarray, deterministic: bool) -> np.ndarray:
        if self.normalizer is not None:
            batch = self.normalizer(batch)
        actions, _ = self.model.predict(batch, deterministic=deterministic)
        return np.clip(np.asarray(actions, dtype=np.float32), self.action_low, self.action_high)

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
        actions = self._forward(batch, self.deterministic)
        return {a: actions[i] for i, a in enumerate(agents)}

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        """SB3-style predict: a dict of observations -> dict of actions, an array of raw
        observations (one per row, or a single one) -> array of actions. Returns ``(a, None)``.
        """
        if isinstance(observation, Mapping):
            saved, self.deterministic = self.deterministic, bool(deterministic)
            try:
                return self.act(observation), None
            finally:
                self.deterministic = saved
        obs = np.asarray(observation, dtype=np.float32)
        return self._forward(obs, deterministic), None
