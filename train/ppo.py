"""Reproducible SB3 PPO with one MLP policy shared by every follower (parameter sharing).

Learned baseline of the project (the paper, Dai & Lee, designs the GOACM controller by hand;
the RL policy replaces the follower controller of eqs. (8)-(41) with a learned map from the
same onboard observation to the normalised wheel torques ``tau / tau_max in [-1, 1]^2``).
Read top to bottom: env factories, the training VecEnv stack, :func:`train`, evaluation.

:func:`train` writes into ``out_dir``::

    model.zip            final model: SB3 PPO zip + normalisation + training record
                         (formation_marl.json member; load with PPOPolicy / ppo:PATH)
    best_model.zip       the model with the best validation score (if validation is on;
                         collision-free AND tracking, train/validation.py)
    config.yaml          the resolved TrainConfig
    run.json             seed, steps (PPO + demonstrations), wall time, machine load,
                         fps, versions, commit, validation history, optional evaluation
    learning_curve.png   validation and rolling training metrics against agent steps
    checkpoints/*.zip    every ``checkpoint_every`` agent steps (if > 0)
    tb/                  TensorBoard: SB3's scalars + rollout/collision_rate,
                         rollout/distance_rms, validation/* (if ``tensorboard``)

Training stack (:func:`make_training_env`): the env copies -> per-follower episode metrics ->
VecMonitor (the env's own returns) -> training-only reward terms (alive bonus, termination
penalty) -> VecNormalize (observation / return scaling, if enabled). See
:mod:`formation_marl.train.wrappers`.

Worlds: with ``resample_world`` on a generator scenario, ``world_pool: N`` trains on generator
worlds ``world_seed_base ..`` (>= 10^6 by default) through
:class:`~formation_marl.train.worlds.GeneratedWorlds`; validation plays worlds
``validation.seed ..`` (5000.. by default); evaluation / the leaderboard use 0-999.

Reproducibility: Python / numpy / torch are seeded through SB3's ``set_random_seed`` (which
also seeds the action space and, via :meth:`ParallelEnvVecEnv.seed`, every env copy), torch
runs with ``config.torch_threads`` (default 1) CPU threads, so two runs with the same config
give bit-identical parameters -- for any ``n_workers`` (the multi-process VecEnv reproduces the
in-process one exactly, so ``n_workers`` only changes wall time). Validation, the progress bar
and checkpoints draw no random numbers. A resumed run is reproducible given its checkpoint (it
reseeds with ``seed + num_timesteps``) but is not bit-identical to an uninterrupted run: the
rollout's env state and RNG states are not stored in the checkpoint.
"""

from __future__ import annotations

import functools
import importlib.util
import json
import os
import platform
import subprocess
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from formation_marl import configio
from formation_marl.configio import ConfigError
from formation_marl.train.config import TrainConfig

__all__ = ["evaluate", "make_env_fn", "make_training_env", "make_validation_env_fn",
           "make_vec_env", "train"]

EnvFn = Callable[[], Any]


# ---------------------------------------------------------------------------- env factories
def _formation_env(scenario: str, max_cycles: int | None, resample_world: bool,
                   world_pool: int = 0, world_seed_base: int = 0,
                   overrides: tuple[tuple[str, Any], ...] = (), max_distance_error: float = 0.0):
    kw = dict(overrides)
    if world_pool:
        from formation_marl.train.worlds import GeneratedWorlds

        env = GeneratedWorlds(scenario, pool=world_pool, seed_base=world_seed_base,
                              max_cycles=max_cycles, overrides=kw)
    else:
        from formation_marl.envs import formation_v0

        if max_cycles is not None:
            kw["max_cycles"] = max_cycles
        if resample_world:
            kw["resample_world"] = True
        env = formation_v0.parallel_env(scenario=scenario, **kw)
    if max_distance_error > 0.0:
        from formation_marl.train.wrappers import FormationLostTermination

        env = FormationLostTermination(env, max_distance_error)
    return env


def _validation_env(scenario: str, max_cycles: int | None,
                    overrides: tuple[tuple[str, Any], ...] = ()):
    from formation_marl.sim.scenarios import scenario_sampler

    if scenario_sampler(scenario) is not None:
        from formation_marl.train.worlds import GeneratedWorlds

        return GeneratedWorlds(scenario, pool=None, max_cycles=max_cycles,
                               overrides=dict(overrides))
    from formation_marl.envs import formation_v0

    kw = dict(overrides)
    if max_cycles is not None:
        kw["max_cycles"] = max_cycles
    return formation_v0.parallel_env(scenario=scenario, **kw)


def _frozen(mapping: dict[str, Any]) -> tuple[tuple[str, Any], ...]:
    return tuple(sorted(mapping.items()))


def make_env_fn(config: TrainConfig) -> EnvFn:
    """Factory of the TRAINING env of ``config`` (task overrides plus the training-only
    ones; a :class:`~formation_marl.train.worlds.GeneratedWorlds` pool if ``world_pool``).

    A :func:`functools.partial` of a module-level function, hence picklable (the
    multi-process VecEnv pickles it into its workers).
    """
    return functools.partial(_formation_env, config.scenario, config.max_cycles,
                             config.resample_world, config.world_pool, config.world_seed_base,
                             _frozen({**config.env_overrides, **config.train_env_overrides}),
                             config.max_distance_error)


def make_validation_env_fn(config: TrainConfig) -> EnvFn:
    """Factory of the VALIDATION env: the task (``env_overrides`` only) where ``reset(seed=s)``
    plays generator world ``s`` (generator scenarios) or the fixed world with env seed ``s``."""
    return functools.partial(_validation_env, config.scenario,
                             config.validation.max_cycles or config.max_cycles,
                             _frozen(config.env_overrides))


def check_env_config(config: TrainConfig) -> None:
    """The training boundary: build the training and validation envs once, so a bad scenario,
    override or generator parameter raises :class:`ConfigError` / ``ValueError`` naming it,
    before any training or run directory (the CLI and both backends rely on it)."""
    from formation_marl.sim.scenarios import scenario_sampler

    # an unknown name or unreadable file: ConfigError naming it and the known scenarios
    generator = scenario_sampler(config.scenario) is not None
    if (config.world_pool or config.validation.episodes) and config.resample_world \
            and not generator:
        raise ConfigError(f"resample_world: scenario {config.scenario!r} is a fixed world, "
                          "not a generator (e.g. random_clutter)")
    train_label = ("env_overrides / train_env_overrides"
                   if config.env_overrides or config.train_env_overrides else "scenario")
    for label, fn in ((train_label, make_env_fn(config)),
                      ("env_overrides" if config.env_overrides else "scenario",
                       make_validation_env_fn(config))):
        try:
            fn().close()
        except (ConfigError, ValueError) as exc:
            raise ConfigError(f"{label}: {exc}") from None


def make_vec_env(config: TrainConfig, env_fn: EnvFn | None = None):
    """``VecMonitor`` over per-follower metrics over the VecEnv of ``config``'s env copies.

    ``config.n_workers == 1``: ``ParallelEnvVecEnv(env_fn, config.n_envs)`` in this process;
    otherwise ``SubprocParallelVecEnv(env_fn, config.n_envs, config.n_workers)`` (same slots
    and bit-identical results; ``env_fn`` must then be picklable).
    """
    from stable_baselines3.common.vec_env import VecMonitor

    from formation_marl.train.wrappers import VecEpisodeMetrics

    env_fn = env_fn or make_env_fn(config)
    if config.n_workers == 1:
        from formation_marl.train.vec_env import ParallelEnvVecEnv

        venv = ParallelEnvVecEnv(env_fn, config.n_envs)
    else:
        from formation_marl.train.subproc_vec_env import SubprocParallelVecEnv

        venv = SubprocParallelVecEnv(env_fn, config.n_envs, config.n_workers)
    return VecMonitor(VecEpisodeMetrics(venv))


def make_training_env(config: TrainConfig, env_fn: EnvFn | None = None):
    """The full training stack (module docstring); returns ``(venv, vecnormalize or None)``."""
    from stable_baselines3.common.vec_env import VecNormalize

    from formation_marl.train.wrappers import VecRewardShaping

    venv = make_vec_env(config, env_fn)
    terms = training_reward(config)
    if terms.active:
        venv = VecRewardShaping(venv, terms)
    norm = None
    if config.normalize_observations or config.normalize_rewards:
        venv = norm = VecNormalize(venv, norm_obs=config.normalize_observations,
                                   norm_reward=config.normalize_rewards,
                                   clip_obs=config.clip_observations,
                                   clip_reward=config.clip_rewards, gamma=config.gamma)
    return venv, norm


def _restore_normalization(norm, meta: dict[str, Any] | None) -> None:
    """Load the running statistics saved in a model file into ``norm`` (resume)."""
    if norm is None or meta is None:
        return
    o, r = meta.get("observation_normalization"), meta.get("reward_normalization")
    if norm.norm_obs and o is not None:
        norm.obs_rms.mean = np.asarray(o["mean"], dtype=np.float64)
        norm.obs_rms.var = np.asarray(o["var"], dtype=np.float64)
        norm.obs_rms.count = float(o["count"])
    if norm.norm_reward and r is not None:
        norm.ret_rms.mean = np.float64(r["mean"])
        norm.ret_rms.var = np.float64(r["var"])
        norm.ret_rms.count = float(r["count"])


# ---------------------------------------------------------------------------- bookkeeping
def _policy_kwargs(config: TrainConfig) -> dict[str, Any]:
    import torch

    activation = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[config.activation]
    kw = {"net_arch": list(config.net_arch), "activation_fn": activation,
          "log_std_init": config.log_std_init}
    if config.use_sde:
        kw["squash_output"] = config.squash_output
    return kw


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


def _commit() -> dict[str, Any]:
    """The source checkout's git commit (and whether it had local changes), if any."""
    here = Path(__file__).resolve().parent
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True,
                             text=True, timeout=10)
        if sha.returncode != 0:
            return {"commit": None, "dirty": None}
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=here, capture_output=True, text=True, timeout=10)
        return {"commit": sha.stdout.strip(), "dirty": bool(dirty.stdout.strip())}
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}


def _loadavg() -> list[float] | None:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:  # pragma: no cover - platforms without getloadavg
        return None


def _tensorboard_dir(config: TrainConfig, out: Path) -> str | None:
    if not config.tensorboard:
        return None
    if importlib.util.find_spec("tensorboard") is None:
        warnings.warn("tensorboard: enabled in the config but the 'tensorboard' package is not "
                      "installed (pip install tensorboard); training without TensorBoard logs",
                      stacklevel=3)
        return None
    return str(out / "tb")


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
        "max_grad_norm": float(model.max_grad_norm), "use_sde": bool(model.use_sde),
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


def _policy_fn(model, norm) -> Callable[[np.ndarray], np.ndarray]:
    """Deterministic actions of ``model`` on raw observations (normalised like in training)."""
    def act(raw: np.ndarray) -> np.ndarray:
        obs = norm.normalize_obs(raw) if norm is not None else raw
        actions, _ = model.predict(obs, deterministic=True)
        return np.clip(actions, -1.0, 1.0)
    return act


def _demo_seeds(config: TrainConfig, count: int, stream: int) -> list[int]:
    """Episode seeds of demonstrations / DAgger (a stream of their own per purpose)."""
    rng = np.random.default_rng(np.random.SeedSequence([config.seed, 0xDE305, stream]))
    return [int(s) for s in rng.integers(0, 2**31 - 1, size=count)]


def training_reward(config: TrainConfig):
    """The training-only reward terms of ``config`` (:class:`~formation_marl.train.wrappers.
    TrainingReward`)."""
    from formation_marl.train.wrappers import TrainingReward

    return TrainingReward(config.alive_bonus, config.termination_penalty,
                          config.clearance_margin, config.clearance_penalty)


def _imitation(config: TrainConfig, model, norm, env_fn: EnvFn) -> dict[str, Any]:
    """BC (+ DAgger) warm start of ``model`` in place (:mod:`formation_marl.train.bc`)."""
    from formation_marl.train import bc

    im = config.imitation
    t = time.time()

    def say(text: str) -> None:
        if config.progress_bar:
            print(f"imitation: {text} ({time.time() - t:.0f} s)", file=sys.stderr, flush=True)

    say(f"collecting {im.demo_episodes} {im.expert} episodes")
    demos = bc.collect_demonstrations(env_fn, _demo_seeds(config, im.demo_episodes, 0),
                                      im.expert, reward_fn=training_reward(config))
    demo_steps = demos.n_steps
    if norm is not None:
        bc.init_normalization(norm, demos)
    record = bc.warm_start(model.policy, norm, demos, gamma=config.gamma, epochs=im.epochs,
                           critic_epochs=im.critic_epochs, batch_size=im.batch_size,
                           learning_rate=im.learning_rate, log_std=None, seed=config.seed)
    say(f"{demos.n_steps} demonstration steps; behaviour cloning done, loss "
        f"{record['bc_loss'][-1]:.4f}")
    rounds = []
    if im.dagger_rounds:
        seeds = [_demo_seeds(config, im.dagger_episodes, k + 1) for k in range(im.dagger_rounds)]
        demos, rounds = bc.dagger(model.policy, norm, demos, env_fn, seeds, im.expert,
                                  reward_fn=training_reward(config), epochs=im.epochs,
                                  batch_size=im.batch_size, learning_rate=im.learning_rate,
                                  seed=config.seed)
        say(f"DAgger: {len(rounds)} rounds, {sum(r['steps'] for r in rounds)} steps")
    import torch

    if hasattr(model.policy, "log_std") and not config.use_sde:
        with torch.no_grad():
            model.policy.log_std.fill_(im.log_std)
    return {"expert": im.expert, "demo_episodes": im.demo_episodes,
            "demo_agent_steps": demo_steps, "dagger_rounds": rounds,
            "dagger_agent_steps": int(sum(r["steps"] for r in rounds)),
            "bc_final_loss": record["bc_loss"][-1] if record["bc_loss"] else None,
            "critic_final_loss": record["critic_loss"][-1] if record["critic_loss"] else None,
            "wall_time_s": round(time.time() - t, 1)}


# ---------------------------------------------------------------------------- train
def check_additional_timesteps(additional_timesteps: int | None, resume) -> None:
    """``additional_timesteps`` (train N more steps) needs ``resume`` and is an integer >= 1;
    shared by both training backends."""
    if additional_timesteps is None:
        return
    if resume is None:
        raise ValueError("additional_timesteps: needs resume (a checkpoint to continue); "
                         "without it use total_timesteps")
    if isinstance(additional_timesteps, bool) or not isinstance(additional_timesteps, int) \
            or additional_timesteps < 1:
        raise ValueError(f"additional_timesteps: {additional_timesteps!r} must be an "
                         "integer >= 1")


def train(config: TrainConfig, out_dir: str | Path, resume: str | Path | None = None, *,
          additional_timesteps: int | None = None, env_fn: EnvFn | None = None,
          validation_env_fn: EnvFn | None = None) -> Path:
    """Train PPO with a shared policy over all followers; return the final model's path.

    :param config: the training config (saved as ``config.yaml``).
    :param out_dir: run directory (created).
    :param resume: model zip to continue from (its network, hyperparameters and normalisation
        statistics). Training runs up to ``config.total_timesteps`` agent steps IN TOTAL
        (counting the checkpoint's), or ``additional_timesteps`` more if that is given.
    :param additional_timesteps: with ``resume``, train this many agent steps beyond the
        checkpoint's count (instead of up to ``total_timesteps``).
    :param env_fn: env factory (default: the training env of ``config``).
    :param validation_env_fn: validation env factory (default: :func:`make_validation_env_fn`).
    """
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import CallbackList
    from stable_baselines3.common.utils import set_random_seed

    from formation_marl.baselines.ppo_policy import read_model_metadata, save_model
    from formation_marl.train import callbacks as cb
    from formation_marl.train.validation import run_episodes, summarize_episodes

    configio.validate(config)
    check_additional_timesteps(additional_timesteps, resume)
    out = Path(out_dir)
    if resume is not None and not Path(resume).is_file():
        raise FileNotFoundError(f"resume: checkpoint {str(resume)!r} does not exist")
    if env_fn is None:
        check_env_config(config)
    out.mkdir(parents=True, exist_ok=True)
    configio.dump_yaml(config, out / "config.yaml")
    threads = torch.get_num_threads()
    torch.set_num_threads(config.torch_threads)
    started = time.time()
    load_start = _loadavg()
    source = _commit()  # the code that runs, read before training
    venv, norm = make_training_env(config, env_fn)
    try:
        rollout = config.n_steps * venv.num_envs
        if resume is None and rollout % config.batch_size:
            raise ConfigError(
                f"batch_size: {config.batch_size} must divide n_steps * slots = "
                f"{config.n_steps} * {venv.num_envs} = {rollout} (one rollout)")
        tb_dir = _tensorboard_dir(config, out)
        imitation = None
        if resume is None:
            set_random_seed(config.seed)
            model = PPO(
                "MlpPolicy", venv, learning_rate=config.learning_rate, n_steps=config.n_steps,
                batch_size=config.batch_size, n_epochs=config.n_epochs, gamma=config.gamma,
                gae_lambda=config.gae_lambda, clip_range=config.clip_range,
                ent_coef=config.ent_coef, vf_coef=config.vf_coef,
                max_grad_norm=config.max_grad_norm, target_kl=config.target_kl,
                use_sde=config.use_sde, sde_sample_freq=config.sde_sample_freq,
                policy_kwargs=_policy_kwargs(config), tensorboard_log=tb_dir,
                verbose=config.verbose, seed=config.seed, device=config.device)
            start_steps = 0
            if config.imitation.enabled:
                imitation = _imitation(config, model, norm, env_fn or make_env_fn(config))
            previous = None
        else:
            model = _load_checkpoint(PPO, resume, venv, config, tb_dir)
            previous = read_model_metadata(resume)
            _restore_normalization(norm, previous)
            start_steps = int(model.num_timesteps)
            resume_seed = (config.seed + start_steps) % (2**31 - 1)
            set_random_seed(resume_seed)
            model.set_random_seed(resume_seed)
        target = (start_steps + additional_timesteps if additional_timesteps is not None
                  else config.total_timesteps)
        remaining = target - start_steps
        if 0 < remaining < rollout:
            warnings.warn(f"total_timesteps: {remaining} agent steps to train is less than one "
                          f"rollout (n_steps * slots = {rollout}); PPO trains whole rollouts, "
                          f"so {rollout} agent steps will run", stacklevel=2)
        if remaining <= 0:
            warnings.warn(f"total_timesteps: the checkpoint already holds {start_steps} agent "
                          f"steps >= total_timesteps = {config.total_timesteps}; nothing to "
                          "train (use additional_timesteps / --additional-timesteps to train "
                          "beyond it)", stacklevel=2)

        demo_steps = int((previous or {}).get("training", {}).get(
            "demonstration_agent_steps", 0))
        if imitation is not None:
            demo_steps += imitation["demo_agent_steps"] + imitation["dagger_agent_steps"]
        record: dict[str, Any] = {"seed": config.seed, "scenario": config.scenario,
                                  "algorithm": "PPO" if not demo_steps else "BC+PPO"}

        def save(path: Path) -> Path:
            steps = int(model.num_timesteps)
            return save_model(model, path, norm, {
                **record, "num_timesteps": steps, "ppo_agent_steps": steps,
                "demonstration_agent_steps": demo_steps,
                "env_agent_steps": steps + demo_steps,
                "wall_time_s": round(time.time() - started, 1),
                "config": configio.to_dict(config)})

        progress = cb.TrainingProgress(target, show_bar=config.progress_bar)
        history = cb.RolloutHistory(progress)
        callbacks: list[Any] = [progress, history]
        validation = None
        if config.validation.episodes > 0:
            seeds = range(config.validation.seed,
                          config.validation.seed + config.validation.episodes)
            val_env = validation_env_fn or make_validation_env_fn(config)

            def run_validation(m) -> dict[str, Any]:
                return summarize_episodes(run_episodes(_policy_fn(m, norm), val_env, seeds),
                                          rms_target=config.validation.rms_target)

            validation = cb.Validation(run_validation, config.validation.every,
                                       out / "best_model.zip", save, progress,
                                       at_start=imitation is not None)
            callbacks.append(validation)
        if imitation is not None and config.imitation.critic_warmup_steps:
            callbacks.append(cb.ActorFreeze(config.imitation.critic_warmup_steps))
        if config.checkpoint_every > 0:
            callbacks.append(cb.Checkpoints(config.checkpoint_every, out / "checkpoints", save))
        if config.max_distance_error and config.max_distance_error_final:
            callbacks.append(cb.LinearSchedule("max_distance_error", config.max_distance_error,
                                               config.max_distance_error_final,
                                               config.max_distance_error_ramp))
        learn_start = time.time()
        if remaining > 0:
            model.learn(total_timesteps=remaining, callback=CallbackList(callbacks),
                        reset_num_timesteps=resume is None, tb_log_name="ppo",
                        progress_bar=False)
        learn_s = time.time() - learn_start
        trained = int(model.num_timesteps) - start_steps
        model_path = out / "model.zip"
        save(model_path)
        wall = time.time() - started
        run: dict[str, Any] = {
            "algorithm": record["algorithm"],
            "policy": "MlpPolicy (shared by all followers)",
            "seed": config.seed, "scenario": config.scenario,
            "num_timesteps": int(model.num_timesteps), "start_timesteps": start_steps,
            "trained_timesteps": trained,
            "demonstration_agent_steps": demo_steps,
            "env_agent_steps": int(model.num_timesteps) + demo_steps,
            "resumed_from": None if resume is None else str(resume),
            "n_envs": config.n_envs, "n_workers": config.n_workers,
            "n_slots": venv.num_envs,
            "agents": list(venv.unwrapped.agents),
            "checkpoints": sorted(p.name for p in (out / "checkpoints").glob("*.zip"))
            if (out / "checkpoints").is_dir() else [],
            "tensorboard_dir": tb_dir, "wall_time_s": round(wall, 3),
            "learn_time_s": round(learn_s, 3),
            "fps": round(trained / learn_s, 1) if trained and learn_s > 0 else None,
            "loadavg_start": load_start, "loadavg_end": _loadavg(),
            "cpu_count": os.cpu_count(),
            "versions": _versions(), **source,
            # what the model actually trained with (a resumed run keeps the checkpoint's)
            "model_hyperparameters": _model_hyperparameters(model),
            "imitation": imitation,
            "validation": None if validation is None else {
                "seeds": [config.validation.seed,
                          config.validation.seed + config.validation.episodes - 1],
                "history": validation.history, "best": validation.best},
        }
        if config.eval_episodes > 0:
            run["eval"] = evaluate(model, env_fn or make_env_fn(config), config.eval_episodes,
                                   seed=config.seed + 1_000_003, normalizer=norm)
        curve = cb.plot_learning_curve(
            [] if validation is None else validation.history, history.rows,
            out / "learning_curve.png",
            title=f"{run['algorithm']} {config.scenario} seed {config.seed}")
        run["learning_curve"] = None if curve is None else curve.name
        run["rollout_history"] = history.rows
        (out / "run.json").write_text(json.dumps(run, indent=2, allow_nan=False) + "\n",
                                      encoding="utf-8")
    finally:
        venv.close()
        torch.set_num_threads(threads)
    return model_path


def evaluate(model, env_fn: EnvFn, episodes: int, seed: int = 0,
             normalizer=None) -> dict[str, Any]:
    """Run ``episodes`` deterministic episodes of the shared policy; episode returns.

    One env; episode ``k`` resets with ``seed + k``; one batched ``model.predict`` per step for
    every live agent. The return of an episode is the sum of the followers' rewards averaged
    over followers (the team return per follower). ``normalizer``: the run's VecNormalize
    (observations are normalised as in training). Validation uses
    :func:`formation_marl.train.validation.run_episodes` (several worlds in lockstep).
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
                if normalizer is not None:
                    batch = normalizer.normalize_obs(batch)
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
