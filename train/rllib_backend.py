"""PPO on Ray RLlib: the same task, config and output layout as the SB3 path, on one machine or
a Ray cluster (``formation-marl train --backend rllib``; ``pip install ".[distributed]"``).

One RLModule (RLlib's default PPO MLP) is shared by every follower (parameter sharing, as in
:mod:`formation_marl.train.ppo`). The env copies are spread over ``rllib.num_env_runners`` Ray
actors with ``rllib.envs_per_runner`` copies each (``num_env_runners = 0`` samples in the
driver); the learner runs in the driver. The PPO hyperparameters of
:class:`~formation_marl.train.config.TrainConfig` keep their SB3 meaning:

====================  ======================================================================
TrainConfig           RLlib
====================  ======================================================================
``n_steps``           env steps per copy per iteration (``rollout_fragment_length`` = n_steps *
                      followers agent steps, RLlib counting agent steps); one
                      iteration = ``n_steps * copies * followers`` agent steps, SB3's rollout
``batch_size``        ``minibatch_size`` (agent steps, rows of the shared module's batch)
``n_epochs``          ``num_epochs``
``learning_rate``,    ``lr``, ``gamma``, ``lambda_``, ``clip_param``, ``entropy_coeff``,
``gamma``, ...        ``vf_loss_coeff``, ``grad_clip`` (global norm); no KL penalty and no
                      value clipping (as SB3's defaults)
``net_arch``,         ``fcnet_hiddens``, ``fcnet_activation``, separate actor / critic MLPs,
``activation``,       a state-independent log std (``free_log_std``) set to ``log_std_init``
``log_std_init``
``total_timesteps``,  agent steps (whole iterations, as SB3 trains whole rollouts)
``checkpoint_every``
====================  ======================================================================

``target_kl`` (SB3's early stop) has no RLlib counterpart and must be ``null``. RLlib
standardises advantages over the whole train batch (SB3: per minibatch).

:func:`train` writes into ``out_dir``::

    policy.pt                 the shared actor as plain torch (``rllib:OUT`` loads it, no Ray)
    checkpoint/               final RLlib algorithm checkpoint (``--resume`` it), + policy.pt
    checkpoints/rllib_<N>_steps/  every ``checkpoint_every`` agent steps (if > 0), + policy.pt
    config.yaml               the resolved TrainConfig
    run.json                  seed, steps, agents, versions, Ray set-up, optional evaluation
    progress.csv              one row per iteration (agent steps, returns, losses, speed)
    tb/rllib_1/               TensorBoard scalars, SB3's names (rollout/ep_rew_mean, ...)
    ray/                      a local Ray's temp dir: session logs, worker stdout/stderr

Ray writes nothing under the home directory: the local instance's temp dir is ``out/ray``
(through a short symlink in ``/tmp`` if ``out`` is too long for Unix sockets, removed after),
its auth token is kept in the environment, RLlib's trainable log dir goes to
``out/ray/results``.

Seeding. RLlib seeds sub-env ``i`` of runner ``w`` with ``seed + w + i``, so two runners would
build the same worlds. :class:`FormationMultiAgentEnv` maps that seed back to the global copy
index ``g`` (local runner: ``g = i``; remote runner ``w >= 1``: ``g = (w - 1) * E + i``) and
resets copy ``g`` exactly like the SB3 path's copy ``g``: first with ``seed + g``, then with
episode seeds from ``SeedSequence([seed + g, 0x5EED])``. Episodes keep their seeds for any
split of the same copies over runners. The torch RNG of each runner is seeded by RLlib with
``seed + w``; torch runs with ``torch_threads`` threads in every process (``OMP_NUM_THREADS``
for the workers); ``PYTHONHASHSEED`` is pinned for the workers (RLlib keeps agent ids in sets).
With the same config, seed and runner layout two runs give identical metrics and weights; see
``docs/training.md`` for what changes with the number of runners.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import functools
import json
import logging
import math
import os
import secrets
import shutil
import socket
import sys
import tempfile
import time
import warnings
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from formation_marl import configio
from formation_marl.baselines.rllib_policy import EXPORT_FILE
from formation_marl.configio import ConfigError
from formation_marl.train.config import TrainConfig

try:  # the distributed extra; train() explains how to install it when it is missing
    from ray.rllib.env.multi_agent_env import MultiAgentEnv as _MultiAgentEnv
except ImportError:  # pragma: no cover - exercised where Ray is not installed
    _MultiAgentEnv = object

__all__ = ["FormationMultiAgentEnv", "INSTALL_HINT", "MODULE_ID", "algorithm_config",
           "copy_index", "train"]

EnvFn = Callable[[], Any]
INSTALL_HINT = 'pip install "formation-marl[distributed]" (or pip install ".[distributed]")'
MODULE_ID = "shared"
_SEED_MAX = 2**31 - 1
#: longest temp dir Ray accepts here: session dirs add ~45 chars, socket names ~25 (limit 107)
_MAX_TEMP_DIR = 36


def _require_ray() -> None:
    try:
        import ray  # noqa: F401
        import ray.rllib  # noqa: F401
    except ImportError as exc:
        raise ConfigError(f"backend: 'rllib' needs Ray RLlib, which is not installed "
                          f"({exc.name} missing): {INSTALL_HINT}") from None


# ----------------------------------------------------------------------------------------------
# The env on the runners
# ----------------------------------------------------------------------------------------------
def copy_index(worker_index: int, vector_index: int, envs_per_runner: int) -> int:
    """Global env-copy index of sub-env ``vector_index`` of runner ``worker_index``.

    Worker 0 is the driver's local runner (it samples only when ``num_env_runners = 0``);
    remote runners are numbered from 1.
    """
    if worker_index <= 0:
        return vector_index
    return (worker_index - 1) * envs_per_runner + vector_index


class FormationMultiAgentEnv(_MultiAgentEnv):
    """A PettingZoo parallel env (default ``formation_v0``) as an RLlib ``MultiAgentEnv``.

    Agent ids are the follower indices ``0 .. F-1`` (``names[i]`` is the env's name): RLlib
    keeps agent ids in sets, whose order for strings changes with ``PYTHONHASHSEED`` (and
    with it the learner's batch order); small ints hash to themselves, so every process
    iterates them in the same order.

    ``env_context`` (RLlib's ``EnvContext``: the ``env_config`` dict plus ``worker_index``)
    holds ``env_fn`` (a picklable factory of the parallel env), ``seed`` (the run's RLlib
    seed) and ``envs_per_runner``. Seeding is described in the module docstring. Infos are
    not passed on (training does not read them; they would be shipped to the learner).
    All agents share the observation space (the envelope of their bounds) and the action
    space, as for the SB3 VecEnv.
    """

    def __init__(self, env_context: Mapping[str, Any]):
        super().__init__()
        from formation_marl.train.vec_env import _shared_spaces

        self.par_env = env_context["env_fn"]()
        self.names = list(self.par_env.possible_agents)
        self._index = {name: i for i, name in enumerate(self.names)}
        self.possible_agents = list(range(len(self.names)))
        self.agents = list(self.possible_agents)
        obs_space, act_space = _shared_spaces([self.par_env], self.names)
        self.observation_spaces = dict.fromkeys(self.possible_agents, obs_space)
        self.action_spaces = dict.fromkeys(self.possible_agents, act_space)
        self._base_seed = env_context.get("seed")
        self._envs_per_runner = int(env_context.get("envs_per_runner", 1))
        self._worker = int(getattr(env_context, "worker_index", 0) or 0)
        self._episode_rng: np.random.Generator | None = None
        self.copy: int | None = None

    def _copy_of(self, seed: int) -> int | None:
        """Global copy index if ``seed`` is RLlib's ``base + worker + i``, else ``None``."""
        if self._base_seed is None:
            return None
        i = int(seed) - int(self._base_seed) - self._worker
        if 0 <= i < self._envs_per_runner:
            return copy_index(self._worker, i, self._envs_per_runner)
        return None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            copy = self._copy_of(seed)
            if copy is None:  # a seed from elsewhere (e.g. RLlib's env checker): used as is
                episode_seed, self._episode_rng = int(seed), None
            else:  # as ParallelEnvVecEnv.seed: copy g starts with seed + g, then its stream
                self.copy = copy
                episode_seed = int(self._base_seed) + copy
                self._episode_rng = np.random.default_rng(
                    np.random.SeedSequence([episode_seed, 0x5EED]))
        elif self._episode_rng is not None:
            episode_seed = int(self._episode_rng.integers(0, _SEED_MAX))
        else:
            episode_seed = None
        obs, _ = self.par_env.reset(seed=episode_seed, options=options)
        self.agents = [self._index[a] for a in self.par_env.agents]
        return self._by_index(obs), {}

    def step(self, action_dict):
        names = self.names
        obs, rewards, terms, truncs, _ = self.par_env.step(
            {names[i]: a for i, a in action_dict.items()})
        terms, truncs = self._by_index(terms), self._by_index(truncs)
        terms["__all__"] = all(terms.values())
        truncs["__all__"] = all(truncs.values())
        self.agents = [self._index[a] for a in self.par_env.agents]
        return self._by_index(obs), self._by_index(rewards), terms, truncs, {}

    def _by_index(self, per_name: Mapping[str, Any]) -> dict[int, Any]:
        index = self._index
        return {index[a]: v for a, v in per_name.items()}

    def close(self) -> None:
        self.par_env.close()


# ----------------------------------------------------------------------------------------------
# Config
# ----------------------------------------------------------------------------------------------
def n_copies(config: TrainConfig) -> int:
    """Env copies of an RLlib run: ``max(num_env_runners, 1) * envs_per_runner``."""
    return max(config.rllib.num_env_runners, 1) * config.rllib.envs_per_runner


#: TrainConfig fields this backend reads (the task ones through ``ppo.make_env_fn``).
RLLIB_FIELDS = frozenset({
    "scenario", "max_cycles", "resample_world", "world_pool", "world_seed_base",
    "env_overrides", "train_env_overrides", "max_distance_error", "total_timesteps", "seed",
    "n_steps", "batch_size", "n_epochs", "learning_rate", "gamma", "gae_lambda", "clip_range",
    "ent_coef", "vf_coef", "max_grad_norm", "target_kl", "net_arch", "activation",
    "log_std_init", "device", "torch_threads", "checkpoint_every", "tensorboard",
    "eval_episodes", "verbose", "progress_bar", "rllib"})
#: Not read here, and harmless: the SB3 path's layout (``rllib.*`` replaces it) and settings
#: that only tune a feature this backend refuses unless it is off (the clips of the
#: normalisation, gSDE's resampling period, the ramp of a distance limit that does not move).
IGNORED_FIELDS = frozenset({"n_envs", "n_workers", "clip_observations", "clip_rewards",
                            "sde_sample_freq", "max_distance_error_ramp"})


def _check(config: TrainConfig, n_agents: int) -> None:
    configio.validate(config)
    default = type(config)()
    for f in dataclasses.fields(config):
        if f.name in RLLIB_FIELDS or f.name in IGNORED_FIELDS:
            continue
        if getattr(config, f.name) != getattr(default, f.name):
            raise ConfigError(f"{f.name}: {getattr(config, f.name)!r} is an SB3-path feature "
                              f"that --backend rllib does not implement; set it to "
                              f"{getattr(default, f.name)!r} or train with --backend sb3 "
                              "(docs/training.md lists what the RLlib backend reads)")
    if config.target_kl is not None:
        raise ConfigError(f"target_kl: {config.target_kl} is SB3's early stop, which RLlib has "
                          "no counterpart for; set target_kl: null for --backend rllib")
    rows = config.n_steps * n_copies(config) * n_agents
    if config.batch_size > rows:
        raise ConfigError(f"batch_size: {config.batch_size} must be <= the agent steps of one "
                          f"iteration, n_steps * copies * followers = {config.n_steps} * "
                          f"{n_copies(config)} * {n_agents} = {rows}")


def algorithm_config(config: TrainConfig, env_fn: EnvFn | None = None, *,
                     seed: int | None = None, n_agents: int | None = None):
    """The ``PPOConfig`` of ``config`` (see the module docstring for the mapping).

    Steps are counted in agent steps (``count_steps_by="agent_steps"``): a runner's fragment
    of ``n_steps * n_agents`` agent steps per copy is ``n_steps`` env steps, and
    ``minibatch_size`` (rows of the shared module's batch) is checked against the
    iteration's agent steps, as SB3's ``batch_size`` against its rollout. ``n_agents``
    (followers) is read from the env if not given.
    """
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig

    from formation_marl.train.ppo import make_env_fn

    env_fn = env_fn or make_env_fn(config)
    if n_agents is None:
        probe = env_fn()
        n_agents = len(probe.possible_agents)
        probe.close()
    _check(config, n_agents)
    seed = config.seed if seed is None else seed
    r = config.rllib
    device = config.device
    if device == "auto":
        import torch

        device = "cuda" if torch.cuda.is_available() else "cpu"
    log_level = {0: "ERROR", 1: "WARN", 2: "INFO"}[config.verbose]
    env_config = {"env_fn": env_fn, "seed": seed,
                  "envs_per_runner": r.envs_per_runner}
    return (
        PPOConfig()
        .environment(FormationMultiAgentEnv, env_config=env_config)
        .env_runners(num_env_runners=r.num_env_runners, num_envs_per_env_runner=r.envs_per_runner,
                     rollout_fragment_length=config.n_steps * n_agents,
                     batch_mode="truncate_episodes",
                     num_cpus_per_env_runner=1, sample_timeout_s=None)
        .callbacks(on_environment_created=_ThreadPin(config.torch_threads))
        .training(lr=config.learning_rate, gamma=config.gamma, lambda_=config.gae_lambda,
                  clip_param=config.clip_range, vf_clip_param=float("inf"),
                  entropy_coeff=config.ent_coef, vf_loss_coeff=config.vf_coef,
                  grad_clip=config.max_grad_norm, grad_clip_by="global_norm",
                  num_epochs=config.n_epochs, minibatch_size=config.batch_size,
                  train_batch_size_per_learner=config.n_steps * n_copies(config) * n_agents,
                  use_kl_loss=False, kl_coeff=0.0)
        .rl_module(model_config=DefaultModelConfig(
            fcnet_hiddens=list(config.net_arch), fcnet_activation=config.activation,
            vf_share_layers=False, free_log_std=True))
        .multi_agent(policies={MODULE_ID}, policy_mapping_fn=_to_shared_module,
                     count_steps_by="agent_steps")
        .learners(num_learners=0, num_gpus_per_learner=1 if device == "cuda" else 0)
        .debugging(seed=seed, log_level=log_level)
        .reporting(metrics_num_episodes_for_smoothing=100)
    )


def _to_shared_module(agent_id, episode=None, **kwargs) -> str:
    return MODULE_ID


class _ThreadPin:
    """Picklable ``on_environment_created`` callback: torch threads in every runner process."""

    def __init__(self, threads: int):
        self.threads = threads

    def __call__(self, **kwargs: Any) -> None:
        import torch

        torch.set_num_threads(self.threads)


# ----------------------------------------------------------------------------------------------
# Ray session
# ----------------------------------------------------------------------------------------------
@contextlib.contextmanager
def _environ(**values: str | None) -> Iterator[None]:
    saved = {k: os.environ.get(k) for k in values}
    try:
        for k, v in values.items():
            if v is not None:
                os.environ[k] = v
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@contextlib.contextmanager
def _log_level(level: int | None, names=("ray", "ray.rllib", "ray.tune")) -> Iterator[None]:
    """Ray's and RLlib's Python loggers at ``level`` (``None``: unchanged) for a while."""
    loggers = [logging.getLogger(n) for n in names]
    saved = [lg.level for lg in loggers]
    try:
        if level is not None:
            for lg in loggers:
                lg.setLevel(level)
        yield
    finally:
        for lg, old in zip(loggers, saved, strict=True):
            lg.setLevel(old)


@functools.cache
def _local_token() -> str:
    """Auth token of the local Ray instances this process starts (Ray would otherwise write
    one to ~/.ray/auth_token). One per process: Ray's client caches the first it reads."""
    return secrets.token_hex(32)


@contextlib.contextmanager
def _ray_results_dir(path: Path) -> Iterator[None]:
    """RLlib's Algorithm (a Tune Trainable) makes an (empty) log dir under ~/ray_results;
    point it at ``path`` for a while."""
    from ray.tune.trainable import trainable

    path.mkdir(parents=True, exist_ok=True)
    saved = trainable.DEFAULT_STORAGE_PATH
    trainable.DEFAULT_STORAGE_PATH = str(path)
    try:
        yield
    finally:
        trainable.DEFAULT_STORAGE_PATH = saved


@contextlib.contextmanager
def _short_path(path: Path) -> Iterator[Path]:
    """``path``, or a short symlink to it in /tmp (removed after) if it is too long for the
    Unix sockets Ray puts under its temp dir."""
    if len(str(path)) <= _MAX_TEMP_DIR:
        yield path
        return
    base = "/tmp" if os.path.isdir("/tmp") else tempfile.gettempdir()
    link = Path(tempfile.mkdtemp(prefix="fmray-", dir=base))
    link.rmdir()
    link.symlink_to(path, target_is_directory=True)
    try:
        yield link
    finally:
        if link.is_symlink():
            link.unlink()


@contextlib.contextmanager
def ray_session(out: Path, config: TrainConfig, address: str | None = None, *,
                num_cpus: int | None = None) -> Iterator[dict[str, Any]]:
    """Connect to ``address`` or start a local Ray whose every file lives under ``out/ray``.

    A local Ray gets ``num_cpus`` logical CPUs (default: the cores, at least one per runner of
    ``config``) and runs its workers at niceness 0 (Ray's default 15 starves the runners
    behind any other busy process).

    An already initialised Ray (``ray.init`` by the caller) is used as it is and left running
    (its workers keep the caller's environment; torch threads are still pinned per runner).
    Yields a description of the session for ``run.json``. Worker processes get
    ``OMP_NUM_THREADS = torch_threads`` and ``PYTHONHASHSEED = 0``.
    """
    import ray

    threads = str(config.torch_threads)
    # PYTHONHASHSEED: belt and braces (agent ids are ints, see FormationMultiAgentEnv)
    runtime_env = {"env_vars": {"OMP_NUM_THREADS": threads, "MKL_NUM_THREADS": threads,
                                "PYTHONHASHSEED": "0"}}
    quiet = config.verbose < 2
    level = {0: "error", 1: "warning", 2: "info"}[config.verbose]
    backend = None if config.verbose else "fatal"  # the C++ core worker's stderr lines
    info: dict[str, Any] = {}
    with contextlib.ExitStack() as stack:
        stack.enter_context(_ray_results_dir(out / "ray" / "results"))
        if ray.is_initialized():
            info.update(address="existing session (ray.init by the caller)", temp_dir=None)
            yield _with_resources(info, ray)
            return
        if address is not None:
            _check_reachable(address)
            try:
                with _environ(RAY_USAGE_STATS_ENABLED="0", RAY_BACKEND_LOG_LEVEL=backend):
                    ray.init(address=address, runtime_env=runtime_env, log_to_driver=not quiet,
                             logging_level=level)
            except (ConnectionError, RuntimeError, ValueError) as exc:
                raise ValueError(f"--address: cannot connect to the Ray cluster at {address!r} "
                                 f"({type(exc).__name__}: {exc}); start it with ray start "
                                 "--head and pass the address it prints") from None
            info.update(address=address, temp_dir="the cluster's (ray start --temp-dir)")
        else:
            temp = (out / "ray").resolve()
            short = stack.enter_context(_short_path(temp))
            token = None if (os.environ.get("RAY_AUTH_TOKEN")
                             or os.environ.get("RAY_AUTH_TOKEN_PATH")) else _local_token()
            if num_cpus is None:
                num_cpus = max(os.cpu_count() or 1, config.rllib.num_env_runners)
            with _environ(RAY_USAGE_STATS_ENABLED="0", RAY_AUTH_TOKEN=token,
                          RAY_BACKEND_LOG_LEVEL=backend, RAY_worker_niceness="0"):
                ray.init(num_cpus=num_cpus, include_dashboard=False, _temp_dir=str(short),
                         runtime_env=runtime_env, log_to_driver=not quiet, logging_level=level)
            info.update(address="local", temp_dir=str(temp),
                        temp_dir_symlink=None if short == temp else str(short))
        stack.callback(ray.shutdown)
        yield _with_resources(info, ray)


def _check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """Fail fast on a ``HOST:PORT`` nobody listens on (Ray itself retries for minutes)."""
    host, sep, port = address.rpartition(":")
    if not sep or "://" in address or not port.isdigit():
        return  # "auto", "ray://..." and the like: left to Ray
    try:
        socket.create_connection((host, int(port)), timeout=timeout_s).close()
    except OSError as exc:
        raise ValueError(f"--address: nothing answers at {address!r} ({exc.strerror or exc}); "
                         "start the head with ray start --head --port=PORT and pass the "
                         "address it prints") from None


def _with_resources(info: dict[str, Any], ray) -> dict[str, Any]:
    resources = ray.cluster_resources()
    info["cluster_cpus"] = float(resources.get("CPU", 0.0))
    info["cluster_nodes"] = len([n for n in ray.nodes() if n.get("Alive")])
    return info


# ----------------------------------------------------------------------------------------------
# Progress: progress.csv, TensorBoard (SB3's tag names), a progress bar
# ----------------------------------------------------------------------------------------------
_COLUMNS = ("iteration", "agent_steps", "env_steps", "episodes", "ep_rew_mean", "ep_len_mean",
            "policy_loss", "value_loss", "entropy", "explained_variance",
            "iteration_s", "agent_steps_per_s")
_TB_TAGS = {"ep_rew_mean": "rollout/ep_rew_mean", "ep_len_mean": "rollout/ep_len_mean",
            "policy_loss": "train/policy_gradient_loss", "value_loss": "train/value_loss",
            "entropy": "train/entropy",
            "explained_variance": "train/explained_variance",
            "agent_steps_per_s": "time/agent_steps_per_s"}


def _num(value: Any) -> float | None:
    """A finite float or ``None`` (RLlib reports NaN before the first finished episode)."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def _total(value: Any) -> int:
    """Sum of RLlib's per-agent step counts (or the count itself)."""
    if isinstance(value, Mapping):
        return int(round(sum(float(v) for v in value.values())))
    return int(round(float(value or 0)))


def progress_row(result: Mapping[str, Any], previous_agent_steps: int) -> dict[str, Any]:
    """One ``progress.csv`` row from an ``Algorithm.train()`` result.

    Agent steps are counted from ``previous_agent_steps`` with this iteration's samples (a
    resumed run keeps counting from its checkpoint).
    """
    er = result["env_runners"]
    lr = result.get("learners", {}).get(MODULE_ID, {})
    per_agent = er.get("agent_episode_returns_mean") or {}
    returns = [v for v in (_num(x) for x in per_agent.values()) if v is not None]
    sampled = _total(er.get("num_agent_steps_sampled", 0))
    agent_steps = previous_agent_steps + sampled
    seconds = float(result.get("time_this_iter_s", 0.0))
    return {
        "iteration": int(result["training_iteration"]), "agent_steps": agent_steps,
        "env_steps": int(round(er.get("num_env_steps_sampled_lifetime", 0))),
        "episodes": int(er.get("num_episodes_lifetime", 0)),
        # per follower, as SB3's per-slot ep_rew_mean
        "ep_rew_mean": float(np.mean(returns)) if returns else None,
        "ep_len_mean": _num(er.get("episode_len_mean")),
        "policy_loss": _num(lr.get("policy_loss")), "value_loss": _num(lr.get("vf_loss")),
        "entropy": _num(lr.get("entropy")),
        "explained_variance": _num(lr.get("vf_explained_var")),
        "iteration_s": round(seconds, 4),
        "agent_steps_per_s": round(sampled / seconds, 1)
        if seconds > 0 else None,
    }


class _Progress:
    """progress.csv, TensorBoard, and what the SB3 path shows: with ``progress_bar`` a bar on
    a terminal, else a line on stderr every ``log_every_s``; ``verbose >= 1`` a line per
    iteration on stdout."""

    def __init__(self, out: Path, config: TrainConfig, start_steps: int, target: int,
                 tb_dir: Path | None, log_every_s: float = 30.0):
        new = not (out / "progress.csv").is_file() or start_steps == 0
        self._file = (out / "progress.csv").open("w" if new else "a", newline="",
                                                 encoding="utf-8")
        self._csv = csv.DictWriter(self._file, fieldnames=_COLUMNS)
        if new:
            self._csv.writeheader()
        self._tb = None
        if tb_dir is not None:
            from torch.utils.tensorboard import SummaryWriter

            self._tb = SummaryWriter(str(tb_dir))
        self._verbose, self._show = config.verbose, config.progress_bar
        self._target, self._every = target, log_every_s
        self._t0 = self._last = time.time()
        self._steps0 = start_steps
        self._bar = None
        if self._show and not self._verbose and sys.stderr.isatty():
            from tqdm import tqdm

            self._bar = tqdm(total=target, initial=start_steps, unit="step", unit_scale=True,
                             dynamic_ncols=True, desc="rllib ppo")

    def log(self, row: Mapping[str, Any]) -> None:
        self._csv.writerow({k: "" if row[k] is None else row[k] for k in _COLUMNS})
        self._file.flush()
        if self._tb is not None:
            for key, tag in _TB_TAGS.items():
                if row[key] is not None:
                    self._tb.add_scalar(tag, row[key], row["agent_steps"])
            self._tb.flush()
        ret = "" if row["ep_rew_mean"] is None else f", return {row['ep_rew_mean']:.0f}"
        now, steps = time.time(), row["agent_steps"]
        if self._bar is not None:
            self._bar.update(steps - self._bar.n)
            self._bar.set_postfix_str(ret[2:], refresh=False)
        elif self._show and not self._verbose and now - self._last >= self._every:
            self._last = now
            rate = (steps - self._steps0) / max(now - self._t0, 1e-9)
            print(f"rllib ppo {steps}/{self._target} steps ({100 * steps / self._target:.0f}%), "
                  f"{rate:.0f} steps/s{ret}", file=sys.stderr, flush=True)
        if self._verbose:
            print(f"iteration {row['iteration']}: {steps} agent steps{ret}, "
                  f"{row['agent_steps_per_s']} agent-steps/s", flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
        self._file.close()
        if self._tb is not None:
            self._tb.close()


# ----------------------------------------------------------------------------------------------
# Checkpoints
# ----------------------------------------------------------------------------------------------
_META = "formation_marl.json"


def save_checkpoint(algo, path: Path, config: TrainConfig, agent_steps: int) -> Path:
    """RLlib checkpoint at ``path`` plus the plain-torch ``policy.pt`` and our metadata."""
    from formation_marl.baselines.rllib_policy import export_rl_module

    if path.exists():
        shutil.rmtree(path)
    algo.save_to_path(str(path.resolve()))
    module = _module_from_checkpoint(path)
    export_rl_module(module, path / EXPORT_FILE, action_space=module.action_space,
                     module_id=MODULE_ID, source=str(path))
    meta = {"agent_steps": agent_steps, "seed": config.seed, "module_id": MODULE_ID,
            "config": configio.to_dict(config)}
    (path / _META).write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
    return path


def _module_from_checkpoint(path: Path):
    from ray.rllib.core.rl_module.rl_module import RLModule

    return RLModule.from_checkpoint(
        (path / "learner_group" / "learner" / "rl_module" / MODULE_ID).resolve())


def _resume_steps(path: Path) -> int:
    if not path.is_dir():
        raise FileNotFoundError(f"resume: RLlib checkpoint directory {str(path)!r} does not "
                                "exist (pass OUT/checkpoint or OUT/checkpoints/rllib_<N>_steps)")
    if not (path / "learner_group").is_dir():
        raise ValueError(f"resume: {str(path)!r} is not an RLlib algorithm checkpoint (no "
                         "learner_group/ inside)")
    meta = path / _META
    if meta.is_file():
        try:
            return int(json.loads(meta.read_text(encoding="utf-8"))["agent_steps"])
        except (ValueError, KeyError, TypeError) as exc:
            raise ValueError(f"resume: unreadable {meta}: {exc}") from None
    return 0


def _set_log_std(algo, value: float) -> None:
    """Start the free log std at ``log_std_init`` (RLlib starts it at 0)."""
    group = algo.learner_group
    weights = group.get_weights([MODULE_ID])
    weights[MODULE_ID]["pi.log_std"] = np.full_like(
        np.asarray(weights[MODULE_ID]["pi.log_std"]), value)
    group.set_weights(weights)


def _push_weights(algo) -> None:
    """The learner's weights to every runner, waiting for each.

    RLlib's own sync after ``build_algo`` / ``restore_from_path`` is fire-and-forget and
    drops a request while the previous one is in flight, so restored runners could keep
    their fresh weights (seen here: two resumes of one checkpoint sampled differently).
    Called once before the first iteration of every run.
    """
    state = algo.learner_group.get_state(components=[f"learner/rl_module/{MODULE_ID}"],
                                         inference_only=True)["learner"]
    algo.env_runner_group.foreach_env_runner(lambda runner: runner.set_state(state),
                                             local_env_runner=True)


# ----------------------------------------------------------------------------------------------
# Training
# ----------------------------------------------------------------------------------------------
def train(config: TrainConfig, out_dir: str | Path, resume: str | Path | None = None, *,
          additional_timesteps: int | None = None, address: str | None = None,
          env_fn: EnvFn | None = None) -> Path:
    """Train PPO with one RLModule shared by all followers on Ray RLlib; return ``policy.pt``.

    :param config: the training config (``config.rllib`` holds the runner layout).
    :param out_dir: run directory (created); layout in the module docstring.
    :param resume: an RLlib checkpoint directory written by this function; training continues
        its agent-step count up to ``config.total_timesteps`` in total with ``config``'s
        settings (the network must match the checkpoint's; runner counts may change),
        reseeded with ``seed + agent steps`` as the SB3 path does.
    :param additional_timesteps: with ``resume``, train this many agent steps beyond the
        checkpoint's count (instead of up to ``total_timesteps``).
    :param address: Ray cluster address (``ray start --head`` prints it); ``None`` starts a
        local Ray with every file under ``out_dir/ray``.
    :param env_fn: picklable factory of the PettingZoo parallel env (default: ``formation_v0``
        built from ``config``).
    """
    _require_ray()
    import torch

    from formation_marl.train.ppo import (
        _commit,
        _loadavg,
        _tensorboard_dir,
        check_additional_timesteps,
        check_env_config,
        evaluate,
        make_env_fn,
    )

    check_additional_timesteps(additional_timesteps, resume)
    out = Path(out_dir)
    start_steps = 0 if resume is None else _resume_steps(Path(resume))
    seed = config.seed if resume is None else (config.seed + start_steps) % _SEED_MAX
    target = (start_steps + additional_timesteps if additional_timesteps is not None
              else config.total_timesteps)
    if env_fn is None:
        check_env_config(config)
    env_fn = env_fn or make_env_fn(config)
    probe = env_fn()
    agents = list(probe.possible_agents)
    probe.close()
    _check(config, len(agents))
    out.mkdir(parents=True, exist_ok=True)
    configio.dump_yaml(config, out / "config.yaml")
    per_iteration = config.n_steps * n_copies(config) * len(agents)
    left = target - start_steps
    if 0 < left < per_iteration:
        warnings.warn(f"total_timesteps: {left} agent steps left "
                      f"is less than one iteration (n_steps * copies * followers = "
                      f"{per_iteration}); RLlib trains whole iterations, so {per_iteration} "
                      "agent steps will run", stacklevel=2)
    if left <= 0:
        warnings.warn(f"total_timesteps: the checkpoint already holds {start_steps} agent "
                      f"steps >= {target}; nothing to train (use additional_timesteps / "
                      "--additional-timesteps to train beyond it)", stacklevel=2)
    load_start, source = _loadavg(), _commit()
    threads = torch.get_num_threads()
    torch.set_num_threads(config.torch_threads)
    started = time.time()
    tb = _tensorboard_dir(config, out)
    tb_dir = None if tb is None else Path(tb) / "rllib_1"
    quiet = {0: logging.ERROR, 1: logging.WARNING}.get(config.verbose)
    try:
        with ray_session(out, config, address) as session, _log_level(quiet):
            _check_cluster(config, session)
            algo = algorithm_config(config, env_fn, seed=seed,
                                    n_agents=len(agents)).build_algo()
            try:
                if resume is not None:
                    _restore(algo, Path(resume))
                elif config.log_std_init != 0.0:
                    _set_log_std(algo, config.log_std_init)
                _push_weights(algo)
                rows = _train_loop(algo, config, out, start_steps, target, tb_dir)
            finally:
                algo.stop()
        steps = rows[-1]["agent_steps"] if rows else start_steps
        policy_path = out / EXPORT_FILE
        shutil.copyfile(out / "checkpoint" / EXPORT_FILE, policy_path)
        run = _run_record(config, out, resume, session, agents, start_steps, steps, rows,
                          tb_dir, started, seed)
        run.update(loadavg_start=load_start, loadavg_end=_loadavg(), cpu_count=os.cpu_count(),
                   **source)
        if config.eval_episodes > 0:
            from formation_marl.baselines.rllib_policy import RLlibPolicy

            run["eval"] = evaluate(RLlibPolicy.load(policy_path), env_fn, config.eval_episodes,
                                   seed=config.seed + 1_000_003)
        (out / "run.json").write_text(json.dumps(run, indent=2, allow_nan=False) + "\n",
                                      encoding="utf-8")
    finally:
        torch.set_num_threads(threads)
    return policy_path


def _restore(algo, path: Path) -> None:
    try:
        algo.restore_from_path(str(path.resolve()))
    except Exception as exc:  # another network, corrupt files
        raise ValueError(f"resume: cannot restore RLlib checkpoint {str(path)!r} with this "
                         f"config (the network must match): {type(exc).__name__}: {exc}") from None


def _train_loop(algo, config: TrainConfig, out: Path, start_steps: int, target: int,
                tb_dir: Path | None) -> list[dict[str, Any]]:
    """Iterate until ``target`` agent steps; log, checkpoint; the final checkpoint."""
    progress = _Progress(out, config, start_steps, target, tb_dir)
    steps, rows = start_steps, []
    next_ckpt = _next_multiple(steps, config.checkpoint_every)
    try:
        while steps < target:
            row = progress_row(algo.train(), steps)
            steps = row["agent_steps"]
            rows.append(row)
            progress.log(row)
            if next_ckpt is not None and steps >= next_ckpt:
                save_checkpoint(algo, out / "checkpoints" / f"rllib_{steps}_steps", config,
                                steps)
                next_ckpt = _next_multiple(steps, config.checkpoint_every)
        save_checkpoint(algo, out / "checkpoint", config, steps)
    finally:
        progress.close()
    return rows


def _next_multiple(steps: int, every: int) -> int | None:
    return None if every <= 0 else (steps // every + 1) * every


def _check_cluster(config: TrainConfig, session: Mapping[str, Any]) -> None:
    need = config.rllib.num_env_runners
    have = session.get("cluster_cpus", 0.0)
    if need > have:
        raise ConfigError(f"rllib.num_env_runners: {need} runners need {need} CPUs but the Ray "
                          f"cluster has {have:g}; add nodes (ray start --address=...) or lower "
                          "--num-env-runners")
    cores = os.cpu_count() or 1
    if session.get("address") == "local" and need > cores:
        warnings.warn(f"rllib.num_env_runners: {need} runners on {cores} cores share them; "
                      f"expect no speed-up over {cores} runners", stacklevel=3)


def _run_record(config, out, resume, session, agents, start_steps, steps, rows, tb_dir, started,
                seed) -> dict[str, Any]:
    import ray

    from formation_marl.train.ppo import _versions

    return {
        "algorithm": "PPO (Ray RLlib)", "backend": "rllib",
        "policy": "one RLModule (MLP) shared by all followers",
        "seed": config.seed, "rllib_seed": seed, "scenario": config.scenario,
        "num_timesteps": steps, "start_timesteps": start_steps,
        "env_steps": rows[-1]["env_steps"] if rows else None,
        "iterations": len(rows), "resumed_from": None if resume is None else str(resume),
        "num_env_runners": config.rllib.num_env_runners,
        "envs_per_runner": config.rllib.envs_per_runner, "n_copies": n_copies(config),
        "agent_steps_per_iteration": config.n_steps * n_copies(config) * len(agents),
        "agents": agents,
        "checkpoints": sorted(p.name for p in (out / "checkpoints").iterdir())
        if (out / "checkpoints").is_dir() else [],
        "final_checkpoint": str(out / "checkpoint"), "policy_file": str(out / "policy.pt"),
        "tensorboard_dir": None if tb_dir is None else str(tb_dir),
        "wall_time_s": round(time.time() - started, 3), "ray": dict(session),
        "versions": {**_versions(), "ray": ray.__version__},
        "final_iteration": rows[-1] if rows else None,
    }
