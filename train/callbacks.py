"""SB3 callbacks of :func:`formation_marl.train.ppo.train`: progress, validation, checkpoints.

* :class:`TrainingProgress` -- a tqdm bar over the run's agent steps with the live rolling
  episode return (the env's reward), follower collision rate and formation distance RMS of the
  last episodes that ended (``info["episode"]`` from VecMonitor, ``info["formation"]`` from
  :class:`~formation_marl.train.wrappers.VecEpisodeMetrics`), logged every rollout to SB3's
  logger (TensorBoard) as ``rollout/collision_rate`` and ``rollout/distance_rms``. When stderr
  is not a terminal it prints one plain line about every ``log_every_s`` seconds instead.
* :class:`Validation` -- every ``every`` agent steps (and at the end) deterministic episodes on
  the validation worlds; logs ``validation/collision_free``, ``validation/distance_rms``,
  ``validation/mean_return`` and ``validation/score``; keeps ``best_model.zip`` (highest
  validation score, :func:`formation_marl.train.validation.episode_score`: collision-free AND
  tracking, which a policy that stands still cannot win; ties: lower distance RMS) and the
  history for the learning curve.
* :class:`Checkpoints` -- ``checkpoints/ppo_<steps>_steps.zip`` every ``every`` agent steps,
  saved with the normalisation statistics (:func:`formation_marl.baselines.ppo_policy.
  save_model`).
"""

from __future__ import annotations

import sys
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

__all__ = ["ActorFreeze", "Checkpoints", "LinearSchedule", "TrainingProgress", "Validation",
           "validation_score"]


def _mean(values) -> float | None:
    return float(np.mean(values)) if len(values) else None


class TrainingProgress(BaseCallback):
    """Progress bar with live episode metrics (module docstring)."""

    def __init__(self, total_timesteps: int, show_bar: bool = True, window: int = 100,
                 log_every_s: float = 30.0, stream=None):
        super().__init__()
        self.total = int(total_timesteps)
        self.window = int(window)
        self.show_bar = bool(show_bar)
        self.log_every_s = float(log_every_s)
        self.stream = stream if stream is not None else sys.stderr
        self.returns: deque = deque(maxlen=window)
        self.collided: deque = deque(maxlen=window)
        self.rms: deque = deque(maxlen=window)
        self.lost: deque = deque(maxlen=window)
        self.lengths: deque = deque(maxlen=window)
        self.episodes = 0
        self.bar = None
        self.extra: dict[str, str] = {}  # e.g. the last validation, shown in the postfix
        self._last_print = 0.0
        self._t0 = time.time()
        self._steps0 = 0

    def _on_training_start(self) -> None:
        self._t0 = time.time()
        self._steps0 = int(self.model.num_timesteps)
        self._last_print = self._t0
        if self.show_bar and getattr(self.stream, "isatty", lambda: False)():
            from tqdm import tqdm

            self.bar = tqdm(total=self.total, initial=self._steps0, unit="step",
                            unit_scale=True, dynamic_ncols=True, file=self.stream,
                            desc="ppo")

    def metrics(self) -> dict[str, float | None]:
        """Rolling means over the last ``window`` follower episodes."""
        return {"episode_return": _mean(self.returns), "collision_rate": _mean(self.collided),
                "distance_rms": _mean(self.rms), "formation_lost_rate": _mean(self.lost),
                "episode_length": _mean(self.lengths)}

    def _text(self) -> str:
        m = self.metrics()
        parts = []
        if m["episode_return"] is not None:
            parts.append(f"return {m['episode_return']:.0f}")
            parts.append(f"coll {100 * m['collision_rate']:.0f}%")
            parts.append(f"rms {m['distance_rms']:.2f}m")
            parts.append(f"len {m['episode_length']:.0f}")
            if m["formation_lost_rate"]:
                parts.append(f"lost {100 * m['formation_lost_rate']:.0f}%")
        parts += [f"{k} {v}" for k, v in self.extra.items()]
        return ", ".join(parts)

    def _on_step(self) -> bool:
        for info, done in zip(self.locals["infos"], self.locals["dones"], strict=True):
            if not done:
                continue
            if "episode" in info:
                self.returns.append(float(info["episode"]["r"]))
            f = info.get("formation")
            if f is not None:
                self.collided.append(float(f["collided"]))
                self.rms.append(float(f["distance_rms"]))
                self.lost.append(float(f.get("formation_lost", False)))
                self.lengths.append(float(f["steps"]))
                self.episodes += 1
        n = self.training_env.num_envs
        if self.bar is not None:
            self.bar.update(n)
            if self.n_calls % 20 == 0:
                self.bar.set_postfix_str(self._text(), refresh=False)
        elif self.show_bar:
            now = time.time()
            if now - self._last_print >= self.log_every_s:
                self._last_print = now
                steps = int(self.model.num_timesteps)
                fps = (steps - self._steps0) / max(now - self._t0, 1e-9)
                print(f"ppo {steps}/{self.total} steps ({100 * steps / self.total:.0f}%), "
                      f"{fps:.0f} steps/s, {self._text()}", file=self.stream, flush=True)
        return True

    def _on_rollout_end(self) -> None:
        m = self.metrics()
        if m["collision_rate"] is not None:
            self.logger.record("rollout/collision_rate", m["collision_rate"])
            self.logger.record("rollout/distance_rms", m["distance_rms"])
            self.logger.record("rollout/formation_lost_rate", m["formation_lost_rate"])

    def _on_training_end(self) -> None:
        if self.bar is not None:
            self.bar.set_postfix_str(self._text(), refresh=True)
            self.bar.close()
            self.bar = None


def validation_score(summary: dict[str, Any]) -> tuple[float, float]:
    """Best-model order: higher ``score`` (mean per-episode score of
    :func:`formation_marl.train.validation.summarize_episodes` with ``rms_target``:
    collision-free and tracking together), ties broken by lower distance RMS (by a higher
    return for envs without distance errors). Not the collision-free rate first: a policy that
    stands still out of everyone's way would win that (docs/training.md)."""
    if summary.get("score") is None:
        raise ValueError("summary: has no 'score' (summarize_episodes(..., rms_target=...))")
    rms = summary.get("distance_rms")
    second = -float(rms) if rms is not None else float(summary["mean_return"])
    return (float(summary["score"]), second)


class Validation(BaseCallback):
    """Periodic deterministic validation and best-model selection (module docstring).

    :param run: ``run(model) -> summary`` (``collision_free``, ``distance_rms``,
        ``mean_return``, ...; :func:`formation_marl.train.validation.summarize_episodes`).
    :param save_best: ``save_best(path)`` saves the current model (with its normalisation).
    :param at_start: also validate the model as training starts (a warm-started model: the
        behaviour-cloned policy is a candidate for the best model too).
    """

    def __init__(self, run: Callable[[Any], dict[str, Any]], every: int, best_path: Path,
                 save_best: Callable[[Path], Any], progress: TrainingProgress | None = None,
                 at_start: bool = False):
        super().__init__()
        self.at_start = bool(at_start)
        self.run, self.every, self.best_path = run, int(every), Path(best_path)
        self.save_best = save_best
        self.progress = progress
        self.history: list[dict[str, Any]] = []
        self.best: dict[str, Any] | None = None
        self._last = None
        self._t0 = time.time()

    def _on_training_start(self) -> None:
        self._last = int(self.model.num_timesteps)
        if self.at_start:
            self.validate()

    def _on_step(self) -> bool:
        if self.every and self.model.num_timesteps - self._last >= self.every:
            self.validate()
        return True

    def validate(self) -> dict[str, Any]:
        """Run the validation episodes now; log, record and keep the best model."""
        steps = int(self.model.num_timesteps)
        self._last = steps
        t = time.time()
        summary = dict(self.run(self.model))
        summary.update(timesteps=steps, wall_time_s=round(time.time() - self._t0, 1),
                       validation_s=round(time.time() - t, 1))
        self.history.append(summary)
        for key in ("score", "collision_free", "distance_rms", "mean_return"):
            if summary.get(key) is not None:
                self.logger.record(f"validation/{key}", summary[key])
        self.logger.dump(steps)
        if self.best is None or validation_score(summary) > validation_score(self.best):
            self.best = summary
            self.save_best(self.best_path)
        if self.progress is not None:
            rms = summary.get("distance_rms")
            self.progress.extra["val"] = (f"score {summary.get('score', float('nan')):.2f}, "
                                          f"{100 * summary['collision_free']:.0f}% free"
                                          + ("" if rms is None else f" / {rms:.2f}m"))
        return summary

    def _on_training_end(self) -> None:
        if self.model.num_timesteps != self._last or not self.history:
            self.validate()


class ActorFreeze(BaseCallback):
    """Critic-only PPO updates for the first ``steps`` agent steps (BC+PPO's warm-up).

    The actor's parameters (``log_std`` included) get ``requires_grad = False`` until the
    first update after ``steps`` agent steps, so those PPO updates fit only the value net,
    to the warm-started policy's own returns; the cloned actor stays as it is meanwhile.
    SB3's optimizer skips parameters without gradients, so nothing else changes."""

    def __init__(self, steps: int):
        super().__init__()
        self.steps = int(steps)
        self.frozen = False

    def _set(self, frozen: bool) -> None:
        from formation_marl.train.bc import actor_parameters

        for p in actor_parameters(self.model.policy):
            p.requires_grad_(not frozen)
        self.frozen = frozen

    def _on_training_start(self) -> None:
        if self.model.num_timesteps < self.steps:
            self._set(True)

    def _on_rollout_end(self) -> None:
        # PPO updates on this rollout next; it counts towards the warm-up while
        # num_timesteps <= steps
        if self.frozen and self.model.num_timesteps > self.steps:
            self._set(False)
        self.logger.record("train/actor_frozen", float(self.frozen))

    def _on_step(self) -> bool:
        return True

    def _on_training_end(self) -> None:
        if self.frozen:
            self._set(False)


class Checkpoints(BaseCallback):
    """``<folder>/ppo_<steps>_steps.zip`` whenever the agent-step count crosses a multiple of
    ``every``."""

    def __init__(self, every: int, folder: Path, save: Callable[[Path], Any]):
        super().__init__()
        self.every, self.folder, self.save = int(every), Path(folder), save
        self._k = None

    def _on_training_start(self) -> None:
        self._k = int(self.model.num_timesteps) // self.every

    def _on_step(self) -> bool:
        k = int(self.model.num_timesteps) // self.every
        if k > self._k:
            self._k = k
            self.folder.mkdir(parents=True, exist_ok=True)
            self.save(self.folder / f"ppo_{int(self.model.num_timesteps)}_steps.zip")
        return True


def plot_learning_curve(history: list[dict[str, Any]], rollout: list[dict[str, Any]],
                        path: Path, title: str = "") -> Path | None:
    """``learning_curve.png``: validation collision-free rate and distance RMS, and the
    training rollouts' rolling metrics, against agent steps. ``None`` if nothing to plot."""
    if not history and not rollout:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    if rollout:
        x = [r["timesteps"] for r in rollout]
        axes[0].plot(x, [r["episode_return"] for r in rollout], label="train (rolling)")
        axes[1].plot(x, [1.0 - r["collision_rate"] for r in rollout], label="train follower")
        axes[2].plot(x, [r["distance_rms"] for r in rollout], label="train (rolling)")
    if history:
        x = [h["timesteps"] for h in history]
        axes[0].plot(x, [h["mean_return"] for h in history], "o-", label="validation")
        axes[1].plot(x, [h["collision_free"] for h in history], "o-", label="validation team")
        axes[2].plot(x, [np.nan if h["distance_rms"] is None else h["distance_rms"]
                         for h in history], "o-", label="validation")
    for ax, name in zip(axes, ("episode return (env reward)", "collision-free episodes",
                               "formation distance RMS (m)"), strict=True):
        ax.set_xlabel("agent steps")
        ax.set_title(name, fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[1].set_ylim(-0.02, 1.02)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return Path(path)


class RolloutHistory(BaseCallback):
    """Records the progress bar's rolling metrics at every rollout end (learning curve)."""

    def __init__(self, progress: TrainingProgress):
        super().__init__()
        self.progress = progress
        self.rows: list[dict[str, Any]] = []

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        m = self.progress.metrics()
        if m["episode_return"] is not None and m["collision_rate"] is not None:
            self.rows.append({"timesteps": int(self.model.num_timesteps), **m})


class LinearSchedule(BaseCallback):
    """Sets ``attribute`` of every env copy (``VecEnv.set_attr``) to a value moving linearly
    from ``start`` to ``end`` over the first ``ramp`` agent steps, at every rollout start
    (e.g. :class:`~formation_marl.train.wrappers.FormationLostTermination`'s
    ``max_distance_error``). Deterministic: it depends on the step count only."""

    def __init__(self, attribute: str, start: float, end: float, ramp: int):
        super().__init__()
        self.attribute, self.start, self.end, self.ramp = attribute, float(start), float(end), \
            int(ramp)
        self.value = self.start

    def value_at(self, steps: int) -> float:
        if self.ramp <= 0:
            return self.end
        frac = min(max(steps / self.ramp, 0.0), 1.0)
        return self.start + frac * (self.end - self.start)

    def _on_rollout_start(self) -> None:
        self.value = self.value_at(int(self.model.num_timesteps))
        self.training_env.set_attr(self.attribute, self.value)
        self.logger.record(f"train/{self.attribute}", self.value)

    def _on_step(self) -> bool:
        return True
