"""A policy trained with Ray RLlib (``formation-marl train --backend rllib``) as a project policy.

RLlib trains one PPO ``RLModule`` shared by every follower (parameter sharing, as the SB3 path
does). Its actor -- the MLP from a follower's flat observation to the Gaussian's mean (and log
standard deviation) over the normalised wheel torques ``tau / tau_max in [-1, 1]^2`` -- is
exported to a plain torch file, ``policy.pt``, next to every checkpoint the backend writes.
Loading that file needs torch only (no Ray), so ``evaluate``, mixed teams and the leaderboard
score an RLlib policy exactly as they score an SB3 model: the policy spec ``rllib:PATH``
(``formation_marl.baselines.make_policy``) accepts

* a run directory of ``train --backend rllib`` (its final ``policy.pt``),
* a ``policy.pt`` file,
* an RLlib algorithm checkpoint directory: its ``policy.pt`` if the backend wrote one, else
  (checkpoints from elsewhere) the shared module is read with Ray and exported in memory,
  which needs ``pip install ".[distributed]"``.

Actions are RLlib's own: the Gaussian mean at evaluation (``deterministic=True``, RLlib's
``explore=False``), or a sample from it (``reset(seed)`` seeds torch), then RLlib's
``unsquash_action`` into the action-space bounds (``normalize_actions=True``, its default).
torch runs with one CPU thread while the policy acts (see ``docs/training.md``).

File format (``torch.save`` of plain tensors and lists, read with ``weights_only=True``)::

    format        "formation_marl.rllib_actor/1"
    layers        [["linear", in, out] | ["tanh"] | ["relu"] | ...] in forward order
    state_dict    the nn.Sequential of ``layers`` (keys "0.weight", "0.bias", ...)
    log_std       free log standard deviation (tensor) or None (the net outputs it)
    log_std_clip  RLlib's clip of the log standard deviation
    obs_shape, action_low, action_high, normalize_actions, module_id, source
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from formation_marl.baselines.ppo_policy import PPOPolicy

__all__ = ["EXPORT_FILE", "EXPORT_FORMAT", "ExportedActor", "RLlibPolicy", "actor_payload",
           "export_rl_module"]

EXPORT_FORMAT = "formation_marl.rllib_actor/1"
EXPORT_FILE = "policy.pt"
_ACTIVATIONS = ("tanh", "relu", "silu", "elu", "sigmoid", "identity")


def _torch_one_thread():
    """torch with one CPU thread (the default made learned-policy evaluation ~10x slower)."""
    import torch

    if torch.get_num_threads() != 1:
        torch.set_num_threads(1)
    return torch


def _build_actor(layers: Sequence[Sequence[Any]]):
    torch = _torch_one_thread()
    modules = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU, "silu": torch.nn.SiLU,
               "elu": torch.nn.ELU, "sigmoid": torch.nn.Sigmoid, "identity": torch.nn.Identity}
    built = []
    for layer in layers:
        kind = layer[0]
        if kind == "linear":
            built.append(torch.nn.Linear(int(layer[1]), int(layer[2])))
        elif kind in modules:
            built.append(modules[kind]())
        else:
            raise ValueError(f"unknown layer {kind!r}; allowed: ['linear', *{_ACTIVATIONS}]")
    return torch.nn.Sequential(*built)


def _layers_of(sequential) -> list[list[Any]]:
    """``[["linear", in, out], ["tanh"], ...]`` of an ``nn.Sequential`` of Linear/activations."""
    torch = _torch_one_thread()
    names = {torch.nn.Tanh: "tanh", torch.nn.ReLU: "relu", torch.nn.SiLU: "silu",
             torch.nn.ELU: "elu", torch.nn.Sigmoid: "sigmoid", torch.nn.Identity: "identity"}
    out: list[list[Any]] = []
    for m in sequential:
        if isinstance(m, torch.nn.Linear):
            out.append(["linear", int(m.in_features), int(m.out_features)])
        elif type(m) in names:
            out.append([names[type(m)]])
        else:
            raise ValueError(f"cannot export layer {type(m).__name__} (supported: Linear and "
                             f"the activations {list(_ACTIVATIONS)}; no layer norm)")
    return out


def actor_payload(sequential, *, obs_shape: Sequence[int], action_low, action_high,
                  log_std=None, log_std_clip: float | None = None,
                  normalize_actions: bool = True, module_id: str = "shared",
                  source: str | None = None) -> dict[str, Any]:
    """The exported form of an actor MLP (``nn.Sequential`` of Linear and activations).

    ``sequential`` maps an observation to the mean (``log_std`` given: a free log standard
    deviation) or to the mean and log std concatenated (``log_std=None``), as RLlib's pi head.
    """
    return {
        "format": EXPORT_FORMAT, "layers": _layers_of(sequential),
        "state_dict": {k: v.detach().cpu().clone() for k, v in sequential.state_dict().items()},
        "log_std": None if log_std is None else log_std.detach().cpu().clone().reshape(-1),
        "log_std_clip": None if log_std_clip is None else float(log_std_clip),
        "obs_shape": [int(n) for n in obs_shape],
        "action_low": [float(v) for v in np.asarray(action_low).ravel()],
        "action_high": [float(v) for v in np.asarray(action_high).ravel()],
        "normalize_actions": bool(normalize_actions),
        "module_id": str(module_id), "source": None if source is None else str(source),
    }


def export_rl_module(module, path: str | Path | None = None, *, action_space,
                     module_id: str = "shared", source: str | None = None,
                     normalize_actions: bool = True) -> dict[str, Any]:
    """Export the actor of RLlib's default PPO torch module to the plain torch format.

    ``module`` is a ``DefaultPPOTorchRLModule`` with an MLP encoder (``fcnet_hiddens``; shared
    or separate value layers) and an MLP pi head (free or state-dependent log std). The
    export is checked against the module's own ``forward_inference`` on observations drawn
    from its observation space and refused if they differ. Returns the exported payload;
    writes it to ``path`` (``torch.save``) if given.
    """
    torch = _torch_one_thread()
    encoder = getattr(module, "encoder", None)
    actor_encoder = getattr(encoder, "actor_encoder", None) or getattr(encoder, "encoder", None)
    pi = getattr(module, "pi", None)
    try:
        enc_seq, pi_seq = actor_encoder.net.mlp, pi.net.mlp
    except AttributeError:
        raise ValueError(f"cannot export RLModule {type(module).__name__}: expected RLlib's "
                         "default PPO module with an MLP encoder and pi head") from None
    clip = getattr(pi, "log_std_clip_param_const", None)
    obs_space = module.observation_space
    payload = actor_payload(
        torch.nn.Sequential(*enc_seq, *pi_seq), obs_shape=obs_space.shape,
        action_low=action_space.low, action_high=action_space.high,
        log_std=getattr(pi, "log_std", None),
        log_std_clip=float(clip.item()) if clip is not None and getattr(
            pi, "clip_log_std", False) else None,
        normalize_actions=normalize_actions, module_id=module_id, source=source)
    actor = ExportedActor(payload)
    rng = np.random.default_rng(0)
    low = np.where(np.isfinite(obs_space.low), obs_space.low, -10.0)
    high = np.where(np.isfinite(obs_space.high), obs_space.high, 10.0)
    probe = rng.uniform(low, high, size=(32, *obs_space.shape)).astype(np.float32)
    with torch.no_grad():
        want = module.forward_inference({"obs": torch.from_numpy(probe)})["action_dist_inputs"]
    got = actor.dist_inputs(probe)
    if not torch.allclose(got, want.detach().cpu(), rtol=1e-6, atol=1e-6):
        raise ValueError("export check failed: the plain torch actor does not reproduce the "
                         f"RLModule's forward_inference (max diff "
                         f"{float((got - want).abs().max()):.3g})")
    if path is not None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        torch.save(payload, path)
    return payload


class ExportedActor:
    """The exported MLP as an SB3-like model (``predict``, Box ``observation_space`` /
    ``action_space``), with RLlib's action-distribution conventions."""

    def __init__(self, payload: Mapping[str, Any]):
        import gymnasium

        torch = _torch_one_thread()
        if payload.get("format") != EXPORT_FORMAT:
            raise ValueError(f"format {payload.get('format')!r}, expected {EXPORT_FORMAT!r}")
        self.net = _build_actor(payload["layers"])
        self.net.load_state_dict(payload["state_dict"])
        self.net.eval()
        self.log_std = payload["log_std"]
        self.log_std_clip = payload["log_std_clip"]
        obs_shape = tuple(int(n) for n in payload["obs_shape"])
        self.low = np.asarray(payload["action_low"], dtype=np.float32)
        self.high = np.asarray(payload["action_high"], dtype=np.float32)
        self.normalize_actions = bool(payload["normalize_actions"])
        self.observation_space = gymnasium.spaces.Box(-np.inf, np.inf, obs_shape, np.float32)
        self.action_space = gymnasium.spaces.Box(self.low, self.high, dtype=np.float32)
        self._torch = torch
        linears = [layer for layer in payload["layers"] if layer[0] == "linear"]
        outputs = self.low.size * (1 if self.log_std is not None else 2)
        if not linears or int(linears[-1][2]) != outputs:
            raise ValueError(f"the network must end in {outputs} outputs for a "
                             f"{self.low.size}-dimensional action")
        if int(linears[0][1]) != int(np.prod(obs_shape)):
            raise ValueError(f"the network takes {linears[0][1]} inputs, the observation "
                             f"shape is {obs_shape}")

    def dist_inputs(self, obs: np.ndarray):
        """RLlib's ``action_dist_inputs``: mean and log std, concatenated."""
        torch = self._torch
        with torch.no_grad():
            out = self.net(torch.as_tensor(obs, dtype=torch.float32))
            if self.log_std is not None:
                log_std = self.log_std
                if self.log_std_clip is not None:
                    log_std = torch.clamp(log_std, -self.log_std_clip, self.log_std_clip)
                out = torch.cat([out, log_std.unsqueeze(0).repeat([len(out), 1])], dim=1)
        return out

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        """SB3's ``predict``: observations (one per row, or a single one) -> ``(actions,
        None)``. Stochastic actions draw from torch's global RNG (``PPOPolicy.reset`` seeds
        it)."""
        obs = np.asarray(observation, dtype=np.float32)
        single = obs.shape == self.observation_space.shape
        batch = obs[None] if single else obs
        if batch.shape[1:] != self.observation_space.shape:
            raise ValueError(f"rllib policy: observation shape {batch.shape[1:]} does not match "
                             f"the policy's {self.observation_space.shape}")
        if not np.all(np.isfinite(batch)):
            raise ValueError("rllib policy: non-finite observation in rows "
                             f"{[i for i in range(len(batch)) if not np.isfinite(batch[i]).all()]}")
        mean, log_std = self._torch.chunk(self.dist_inputs(batch), 2, dim=-1)
        if not deterministic:
            mean = mean + self._torch.exp(log_std) * self._torch.randn(mean.shape)
        a = mean.numpy()
        if not np.all(np.isfinite(a)):
            raise ValueError("rllib policy: the network produced non-finite actions (diverged "
                             "weights?)")
        if self.normalize_actions:  # RLlib's unsquash_action (space_utils), same float ops
            a = self.low + (a + 1.0) * (self.high - self.low) / 2.0
        a = np.clip(a, self.low, self.high).astype(np.float32, copy=False)
        return (a[0] if single else a), None


def _payload_from_checkpoint(path: Path) -> dict[str, Any]:
    """Export the shared module of an RLlib algorithm checkpoint without a ``policy.pt``."""
    modules = path / "learner_group" / "learner" / "rl_module"
    if not modules.is_dir():
        raise ValueError(f"rllib policy: {str(path)!r} has neither {EXPORT_FILE} nor an RLlib "
                         "algorithm checkpoint (learner_group/learner/rl_module/)")
    ids = sorted(p.name for p in modules.iterdir() if p.is_dir())
    if len(ids) != 1:
        raise ValueError(f"rllib policy: checkpoint {str(path)!r} holds modules {ids}; expected "
                         "exactly one module shared by all followers")
    try:
        from ray.rllib.core.rl_module.rl_module import RLModule
    except ImportError:
        raise ValueError(f"rllib policy: {str(path)!r} has no exported {EXPORT_FILE}; reading "
                         "the RLlib checkpoint needs Ray: pip install \".[distributed]\"") from None
    try:
        module = RLModule.from_checkpoint(modules / ids[0])
    except Exception as exc:  # corrupt / incompatible checkpoint
        raise ValueError(f"rllib policy: cannot read RLlib module {ids[0]!r} from {str(path)!r}: "
                         f"{type(exc).__name__}: {exc}") from None
    return export_rl_module(module, None, action_space=module.action_space, module_id=ids[0],
                            source=str(path))


def _read_payload(path: Path) -> tuple[dict[str, Any], Path]:
    if not path.exists():
        raise FileNotFoundError(f"rllib policy: {str(path)!r} does not exist")
    if path.is_dir():
        if (path / EXPORT_FILE).is_file():
            path = path / EXPORT_FILE
        else:
            return _payload_from_checkpoint(path), path
    torch = _torch_one_thread()
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # not a torch file, truncated, pickled objects
        raise ValueError(f"rllib policy: cannot read {str(path)!r} as an exported policy "
                         f"({type(exc).__name__}: {exc})") from None
    if not isinstance(payload, Mapping) or payload.get("format") != EXPORT_FORMAT:
        raise ValueError(f"rllib policy: {str(path)!r} is not a {EXPORT_FORMAT!r} file written "
                         "by train --backend rllib")
    return dict(payload), path


class RLlibPolicy(PPOPolicy):
    """Policy protocol over an exported RLlib actor; deterministic (mean action) by default.

    The same policy as :class:`~formation_marl.baselines.ppo_policy.PPOPolicy` (one network
    for all its agents, batched; ``reset(seed)`` seeds stochastic mode), over
    :class:`ExportedActor` instead of an SB3 model.

    :param payload: the exported actor (:func:`export_rl_module`).
    :param agents: agents this policy answers for; ``None`` = every agent it is given.
    :param deterministic: the Gaussian mean (``True``) or a sample from it.
    """

    name = "rllib"

    def __init__(self, payload: Mapping[str, Any], agents: Sequence[str] | None = None,
                 deterministic: bool = True):
        try:
            actor = ExportedActor(payload)
        except (KeyError, TypeError, RuntimeError, ValueError) as exc:
            raise ValueError(f"rllib policy: malformed exported actor: {exc}") from None
        super().__init__(actor, agents=agents, deterministic=deterministic)
        self.module_id = payload.get("module_id")

    @classmethod
    def load(cls, path: str | Path, agents: Sequence[str] | None = None,
             deterministic: bool = True) -> RLlibPolicy:
        """Load a run directory, a ``policy.pt`` or an RLlib checkpoint directory.

        Raises ``FileNotFoundError`` for a missing path and ``ValueError`` for anything that is
        not an exported actor or a readable RLlib checkpoint.
        """
        payload, resolved = _read_payload(Path(path))
        policy = cls(payload, agents=agents, deterministic=deterministic)
        policy.path = resolved
        return policy
