"""Training throughput, SB3 against Ray RLlib, side by side in one run.

``python -m formation_marl.train.rllib_bench [--config FILE] [--rounds N] [--copies C]``

Every variant trains PPO with the same :class:`~formation_marl.train.config.TrainConfig` (the
packaged ``ppo_default.yaml`` unless ``--config``: network, ``n_steps``, ``batch_size``,
``n_epochs``) on the same number of env copies ``C``:

* ``sb3``: SB3 PPO over :class:`~formation_marl.train.vec_env.ParallelEnvVecEnv` (one process);
* ``sb3 w=2``: the same over :class:`~formation_marl.train.subproc_vec_env.SubprocParallelVecEnv`
  with 2 worker processes;
* ``rllib r=0``: RLlib sampling in the driver (``C`` copies);
* ``rllib r=1``, ``rllib r=2``: 1 or 2 env-runner actors (``C / r`` copies each).

Start-up (Ray, actors, models) is not timed. The variants run one PPO iteration (a rollout of
``n_steps`` per copy, then ``n_epochs`` of minibatch updates) in turn, ``--rounds`` times after
a warm-up round, so each round's ratios are measured side by side while the machine's speed
drifts. RLlib's sampling is timed in a separate call of the runners' ``sample`` just before
the iteration (RLlib's own timers are smoothed over iterations), SB3's by a rollout callback.
The table shows the median and range over rounds of agent-steps/s (training: sampling plus
learning), of the sampling share, of the sampling rate, and of the ratio to ``sb3`` in the
same round.
The last lines project the runner scaling to more cores from the measured split (Amdahl:
the learner in the driver does not scale with runners). Numbers are in ``docs/training.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from formation_marl.configio import ConfigError
from formation_marl.train.config import TrainConfig, load_train_config, with_overrides

_TICK = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100

def _cpu_seconds(pids: list[int]) -> float | None:
    """User + system CPU seconds of the processes ``pids`` (Linux ``/proc``; else ``None``)."""
    total = 0
    try:
        for pid in pids:
            with open(f"/proc/{pid}/stat", encoding="ascii") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            total += int(fields[11]) + int(fields[12])       # utime, stime
    except (OSError, IndexError, ValueError):
        return None
    return total / _TICK


class _Variant:
    """One way of training. ``step()`` runs one PPO iteration and returns ``(agent_steps,
    seconds, sampling_seconds, learner_seconds, cpu_seconds)``; the CPU time is summed over the
    driver and every worker process during the iteration (``None`` where it cannot be read).
    ``before()`` (untimed for the CPU) runs first, e.g. RLlib's separately timed sampling."""

    def __init__(self, name: str, step: Callable[[], tuple[int, float, float, float]],
                 close: Callable[[], None], pids: Callable[[], list[int]],
                 before: Callable[[], None] | None = None):
        self.name, self.close = name, close
        self._step, self._pids, self._before = step, pids, before

    def step(self) -> tuple:
        if self._before is not None:
            self._before()
        pids = [os.getpid(), *self._pids()]
        cpu0 = _cpu_seconds(pids)
        measured = self._step()
        cpu1 = _cpu_seconds(pids)
        return (*measured, None if cpu0 is None or cpu1 is None else cpu1 - cpu0)


def _sb3_variant(config: TrainConfig, n_workers: int) -> _Variant:
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback

    from formation_marl.train.ppo import _policy_kwargs, make_vec_env

    cfg = with_overrides(config, n_workers=n_workers)
    venv = make_vec_env(cfg)

    class RolloutTimer(BaseCallback):
        def _on_rollout_start(self) -> None:
            self.t0 = time.perf_counter()

        def _on_rollout_end(self) -> None:
            self.seconds = time.perf_counter() - self.t0

        def _on_step(self) -> bool:
            return True

    model = PPO("MlpPolicy", venv, learning_rate=cfg.learning_rate, n_steps=cfg.n_steps,
                batch_size=cfg.batch_size, n_epochs=cfg.n_epochs, gamma=cfg.gamma,
                gae_lambda=cfg.gae_lambda, clip_range=cfg.clip_range, ent_coef=cfg.ent_coef,
                vf_coef=cfg.vf_coef, max_grad_norm=cfg.max_grad_norm,
                policy_kwargs=_policy_kwargs(cfg), seed=cfg.seed, device="cpu", verbose=0)
    rollout = cfg.n_steps * venv.num_envs
    timer = RolloutTimer()

    def step():
        t0 = time.perf_counter()
        model.learn(total_timesteps=rollout, callback=timer, reset_num_timesteps=False,
                    progress_bar=False)
        seconds = time.perf_counter() - t0
        return rollout, seconds, timer.seconds, seconds - timer.seconds

    name = "sb3" if n_workers == 1 else f"sb3 w={n_workers}"
    inner = venv  # down the wrappers to SubprocParallelVecEnv, whose workers we count
    while inner is not None and not hasattr(inner, "_procs"):
        inner = getattr(inner, "venv", None)
    procs = getattr(inner, "_procs", [])
    return _Variant(name, step, venv.close, lambda: [p.pid for p in procs])


def _rllib_variant(config: TrainConfig, runners: int, copies: int, n_agents: int) -> _Variant:
    from formation_marl.train import rllib_backend

    per_runner = copies // max(runners, 1)
    cfg = with_overrides(config, rllib={"num_env_runners": runners,
                                        "envs_per_runner": per_runner})
    algo = rllib_backend.algorithm_config(cfg, n_agents=n_agents).build_algo()
    rllib_backend._push_weights(algo)

    group = algo.env_runner_group
    sampled = {}
    update = algo.learner_group.update

    def timed_update(*args, **kwargs):  # the learner's share of the iteration, unsmoothed
        t0 = time.perf_counter()
        try:
            return update(*args, **kwargs)
        finally:
            sampled["learner"] = time.perf_counter() - t0

    algo.learner_group.update = timed_update

    def sample_only():  # what one iteration samples, timed alone (RLlib's timers smooth)
        t0 = time.perf_counter()
        if runners:
            group.foreach_env_runner(lambda runner: runner.sample(), local_env_runner=False)
        else:
            group.local_env_runner.sample()
        sampled["seconds"] = time.perf_counter() - t0

    def step():
        t0 = time.perf_counter()
        result = algo.train()
        seconds = time.perf_counter() - t0
        agent_steps = rllib_backend._total(result["env_runners"]["num_agent_steps_sampled"])
        return agent_steps, seconds, sampled["seconds"], sampled["learner"]

    pids = group.foreach_env_runner(lambda runner: os.getpid(), local_env_runner=False) \
        if runners else []
    return _Variant(f"rllib r={runners}", step, algo.stop, lambda: pids, before=sample_only)


def _fmt_range(values: list[float], digits: int = 0) -> str:
    lo, mid, hi = min(values), statistics.median(values), max(values)
    return f"{mid:,.{digits}f} [{lo:,.{digits}f}-{hi:,.{digits}f}]"


def run_bench(config: TrainConfig, rounds: int, copies: int, out: Path) -> dict[str, Any]:
    """Build every variant, run the interleaved rounds, return the measurements."""
    import torch

    from formation_marl.train import rllib_backend
    from formation_marl.train.ppo import make_env_fn

    if copies % 2:
        raise ConfigError(f"--copies: {copies} must be even (2 runners share them)")
    torch.set_num_threads(config.torch_threads)
    probe = make_env_fn(config)()
    n_agents = len(probe.possible_agents)
    probe.close()
    config = with_overrides(config, n_envs=copies, tensorboard=False, eval_episodes=0,
                            rllib={"num_env_runners": 2, "envs_per_runner": copies // 2})
    results: dict[str, list[tuple[int, float, float]]] = {}
    runners = (0, 1, 2)
    with rllib_backend.ray_session(out, config, num_cpus=max(sum(runners), 2)):
        variants = [_sb3_variant(config, 1), _sb3_variant(config, 2)]
        variants += [_rllib_variant(config, r, copies, n_agents) for r in runners]
        try:
            for k in range(rounds + 1):          # round 0 warms up
                for v in variants:
                    measured = v.step()
                    if k:
                        results.setdefault(v.name, []).append(measured)
        finally:
            for v in variants:
                v.close()
    return {"config": {"scenario": config.scenario, "copies": copies, "followers": n_agents,
                       "n_steps": config.n_steps, "batch_size": config.batch_size,
                       "n_epochs": config.n_epochs, "net_arch": list(config.net_arch),
                       "agent_steps_per_iteration": config.n_steps * copies * n_agents},
            "rounds": rounds, "results": {k: [list(m) for m in v] for k, v in results.items()}}


def print_table(report: dict[str, Any]) -> None:
    res = report["results"]
    base = [m[0] / m[1] for m in res["sb3"]]
    c = report["config"]
    print(f"PPO training throughput, {c['scenario']}, {c['followers']} followers, "
          f"{c['copies']} env copies, {c['agent_steps_per_iteration']} agent steps per "
          f"iteration ({c['n_epochs']} epochs, minibatch {c['batch_size']}, net "
          f"{c['net_arch']}); median [min-max] over {report['rounds']} rounds")
    print(f"{'variant':<11} {'agent-steps/s (train)':>24} {'x sb3 (same round)':>20} "
          f"{'sampling agent-steps/s':>24} {'sampling share':>16} {'CPU ms / 1k agent-st':>22}")
    for name, ms in res.items():
        rate = [m[0] / m[1] for m in ms]
        ratio = [r / b for r, b in zip(rate, base, strict=True)]
        sampling = [m[0] / m[2] for m in ms if m[2] > 0]
        share = [100.0 * min(m[2] / m[1], 1.0) for m in ms]
        cpu = [1e6 * m[4] / m[0] for m in ms if m[4] is not None]
        print(f"{name:<11} {_fmt_range(rate):>24} {_fmt_range(ratio, 2):>20} "
              f"{_fmt_range(sampling):>24} {_fmt_range(share) + ' %':>16} "
              f"{_fmt_range(cpu) if cpu else '-':>22}")
    ms = res.get("rllib r=1")
    if ms:
        learn = statistics.median(m[3] for m in ms)
        sample = statistics.median(m[1] - m[3] for m in ms)
        steps = ms[0][0]
        proj = ", ".join(f"r={r}: {steps / (learn + sample / r):,.0f}" for r in (2, 4, 8, 16))
        print(f"projection from rllib r=1 (learner {learn:.2f} s + the rest {sample:.2f} s / r "
              f"per iteration, one free core per runner, no network cost): {proj} "
              f"agent-steps/s; the learner alone caps it at {steps / max(learn, 1e-9):,.0f}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m formation_marl.train.rllib_bench",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--config", default=None, help="training YAML (default ppo_default)")
    parser.add_argument("--rounds", type=int, default=5, help="timed rounds (default 5)")
    parser.add_argument("--copies", type=int, default=4, help="env copies (default 4, even)")
    parser.add_argument("--out", default="runs/rllib_bench",
                        help="Ray's files go under OUT/ray (default runs/rllib_bench)")
    parser.add_argument("--json", default=None, metavar="FILE", help="also save the raw rounds")
    args = parser.parse_args(argv)
    if args.rounds < 1:
        parser.error(f"--rounds: {args.rounds} must be >= 1")
    if args.copies < 2:
        parser.error(f"--copies: {args.copies} must be >= 2")
    report = run_bench(load_train_config(args.config), args.rounds, args.copies, Path(args.out))
    print_table(report)
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
