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

__all__ = ["ImitationConfig", "RLlibConfig", "TrainConfig", "ValidationConfig", "config_path",
           "default_config_path", "list_train_configs", "load_train_config", "with_overrides"]

#: First generator seed of the training world pool: training worlds are seeds >= 10**6, far
#: from the validation worlds (5000-5999) and the evaluation / leaderboard worlds (0-999).
TRAIN_WORLD_SEED_BASE = 1_000_000


@dataclass(frozen=True)
class ValidationConfig:
    """Periodic deterministic evaluation on held-out VALIDATION worlds (best-model selection).

    Worlds are generator seeds ``seed .. seed + episodes - 1`` (generator scenarios; a fixed
    world is played with those env seeds). Keep them disjoint from the training pool
    (``world_seed_base``) and from the evaluation / leaderboard seeds (0-999).
    """

    every: int = field(default=0, metadata=bounds(0, None))  # agent steps; 0 = at the end only
    episodes: int = field(default=0, metadata=bounds(0, 10_000))  # 0 = no validation
    seed: int = field(default=5000, metadata=bounds(0, 2**31 - 2))
    max_cycles: int | None = field(default=None, metadata=bounds(1, None))  # None = the task's
    # m: a collision-free validation episode scores min(1, rms_target / its distance RMS), a
    # colliding one 0; best_model.zip has the highest mean score (train/validation.py)
    rms_target: float = field(default=0.55, metadata=bounds(0.0, 100.0, lo_open=True))


@dataclass(frozen=True)
class ImitationConfig:
    """Warm start by behaviour cloning of an expert before PPO (``formation_marl.train.bc``).

    Demonstrations are whole expert episodes on training worlds (same env as PPO); their agent
    steps count towards the run's environment budget. DAgger rounds run the current policy,
    label its states with the expert and retrain on the aggregate.
    """

    enabled: bool = False
    expert: str = "expert"                                       # policy name of the teacher
    demo_episodes: int = field(default=16, metadata=bounds(1, 100_000))
    dagger_rounds: int = field(default=0, metadata=bounds(0, 100))
    dagger_episodes: int = field(default=8, metadata=bounds(1, 100_000))  # per round
    epochs: int = field(default=30, metadata=bounds(1, 10_000))
    batch_size: int = field(default=256, metadata=bounds(1, None))
    learning_rate: float = field(default=1e-3, metadata=bounds(0.0, 1.0, lo_open=True))
    log_std: float = field(default=-1.6, metadata=bounds(-20.0, 2.0))  # exploration after BC
    critic_epochs: int = field(default=10, metadata=bounds(0, 10_000))  # value warm-up on MC
    # PPO agent steps at the start of fine-tuning during which only the critic learns (the
    # actor, log_std included, is frozen): the value net adapts to the cloned policy's own
    # returns before its advantages move the actor
    critic_warmup_steps: int = field(default=0, metadata=bounds(0, None))


@dataclass(frozen=True)
class RLlibConfig:
    """Settings read only by the Ray RLlib backend (``formation-marl train --backend rllib``,
    :mod:`formation_marl.train.rllib_backend`); the SB3 path ignores them.

    The env copies are ``max(num_env_runners, 1) * envs_per_runner``; they replace the SB3
    path's ``n_envs`` / ``n_workers``. The PPO hyperparameters apply to both backends.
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
    # with resample_world: 0 = the env draws a fresh world every episode; N = one of N cached
    # training worlds (generator seeds world_seed_base .. +N-1), start jitter fresh each time
    world_pool: int = field(default=0, metadata=bounds(0, 10_000_000))
    world_seed_base: int = field(default=TRAIN_WORLD_SEED_BASE, metadata=bounds(0, 2**31 - 2))
    # the TASK: scenario overrides / generator parameters as load_scenario takes them (e.g.
    # {difficulty: 0.5, n_moving: 2}); used in training and in validation
    env_overrides: dict[str, Any] = field(default_factory=dict)
    # TRAINING ONLY, on top of env_overrides (e.g. {seed_jitter: 0.1, terminate_on_collision:
    # true, reward.collision: 20}); validation plays the task without them
    train_env_overrides: dict[str, Any] = field(default_factory=dict)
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
    use_sde: bool = False      # state-dependent exploration (gSDE); squash_output: tanh-squashed
    squash_output: bool = False  # needs use_sde (SB3); actions never saturate the [-1, 1] clip
    sde_sample_freq: int = field(default=-1, metadata=bounds(-1, None))
    # VecNormalize: running mean / std of observations and of the discounted return; saved in
    # the model file and applied by PPOPolicy at evaluation
    normalize_observations: bool = False
    normalize_rewards: bool = False
    clip_observations: float = field(default=10.0, metadata=bounds(0.0, None, lo_open=True))
    clip_rewards: float = field(default=10.0, metadata=bounds(0.0, None, lo_open=True))
    # training-only reward terms on top of the env's (not in the env's reported returns):
    # a constant per step, and a penalty on a terminated (not truncated) episode's last step
    alive_bonus: float = field(default=0.0, metadata=bounds(None, None))
    termination_penalty: float = field(default=0.0, metadata=bounds(0.0, None))
    # and -clearance_penalty * max(0, 1 - clearance / clearance_margin) (hull clearance, m)
    clearance_margin: float = field(default=0.0, metadata=bounds(0.0, None))
    clearance_penalty: float = field(default=0.0, metadata=bounds(0.0, None))
    # training episodes terminate when a follower's |distance error| exceeds this (m; 0 = off);
    # with max_distance_error_final > 0 the limit moves linearly to that value over the first
    # max_distance_error_ramp agent steps (a curriculum: quick restarts while the policy cannot
    # track yet, whole episodes and recovery later)
    max_distance_error: float = field(default=0.0, metadata=bounds(0.0, None))
    max_distance_error_final: float = field(default=0.0, metadata=bounds(0.0, None))
    max_distance_error_ramp: int = field(default=0, metadata=bounds(0, None))
    device: Literal["cpu", "cuda", "auto"] = "cpu"
    torch_threads: int = field(default=1, metadata=bounds(1, 256))     # 1 for bit-reproducibility
    # bookkeeping
    checkpoint_every: int = field(default=50_000, metadata=bounds(0, None))  # agent steps; 0 = off
    tensorboard: bool = True
    eval_episodes: int = field(default=5, metadata=bounds(0, 10_000))  # deterministic, after train
    verbose: int = field(default=0, metadata=bounds(0, 2))
    progress_bar: bool = True  # live bar on stderr (only when stderr is a terminal)
    validation: ValidationConfig = field(default_factory=ValidationConfig)
    imitation: ImitationConfig = field(default_factory=ImitationConfig)
    rllib: RLlibConfig = field(default_factory=RLlibConfig)  # --backend rllib only

    def __post_init__(self) -> None:
        if not self.scenario:
            raise ConfigError("scenario: must be a non-empty scenario name or path")
        if not self.net_arch:
            raise ConfigError("net_arch: needs at least one hidden layer size")
        if self.squash_output and not self.use_sde:
            raise ConfigError("squash_output: needs use_sde: true (SB3 squashes only gSDE)")
        if self.world_pool and not self.resample_world:
            raise ConfigError(f"world_pool: {self.world_pool} needs resample_world: true (a "
                              "pool of generator worlds)")
        if self.world_pool and self.world_seed_base + self.world_pool > 2**31 - 1:
            raise ConfigError(f"world_pool: world_seed_base + world_pool must be <= {2**31 - 1}")
        if self.max_distance_error_final and not self.max_distance_error:
            raise ConfigError("max_distance_error_final: needs max_distance_error > 0 (the "
                              "starting limit)")
        for name in ("env_overrides", "train_env_overrides"):
            bad = sorted(str(k) for k in getattr(self, name) if not isinstance(k, str) or not k)
            if bad:
                raise ConfigError(f"{name}: keys must be non-empty strings, got {bad}")
        if self.n_workers > self.n_envs:
            raise ConfigError(f"n_workers: {self.n_workers} must be <= n_envs = {self.n_envs} "
                              "(each worker process holds at least one env copy)")


def default_config_path() -> Path:
    """Path of the packaged default ``ppo_default.yaml``."""
    return config_path("ppo_default")


def list_train_configs() -> list[str]:
    """Names of the packaged training configs (``configs/train/*.yaml``)."""
    folder = resources.files("formation_marl.configs") / "train"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))


def config_path(name_or_path: str | Path) -> Path:
    """A packaged config by name (``"ppo_clutter"``) or a YAML file by path."""
    s = str(name_or_path)
    if isinstance(name_or_path, Path) or "/" in s or "\\" in s or s.endswith((".yaml", ".yml")):
        return Path(name_or_path)
    if s not in list_train_configs():
        raise ConfigError(f"config {s!r} is neither a file nor a packaged training config; "
                          f"packaged: {list_train_configs()}")
    return Path(str(resources.files("formation_marl.configs") / "train" / f"{s}.yaml"))


def load_train_config(path: str | Path | None = None) -> TrainConfig:
    """Load a :class:`TrainConfig` from YAML: a path, a packaged name (``ppo_clutter``) or
    ``None`` for the packaged ``ppo_default.yaml``."""
    return configio.load_yaml(TrainConfig, default_config_path() if path is None
                              else config_path(path))


def with_overrides(config: TrainConfig, **overrides: Any) -> TrainConfig:
    """Copy of ``config`` with the non-``None`` ``overrides`` applied, re-checked strictly."""
    changes = {k: v for k, v in overrides.items() if v is not None}
    if not changes:
        return config
    data = configio.to_dict(config)
    data.update(changes)
    return configio.from_mapping(TrainConfig, data)
