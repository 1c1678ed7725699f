"""SB3 VecEnv wrappers of the training stack (formation_v0 slots, one per follower).

Stack built by :func:`formation_marl.train.ppo.make_training_env`, innermost first::

    ParallelEnvVecEnv / SubprocParallelVecEnv   one slot per (env copy, follower)
    VecEpisodeMetrics                           info["formation"] at each episode end
    VecMonitor                                  info["episode"]: the ENV's return and length
    VecRewardShaping                            training-only alive bonus / termination penalty
    VecNormalize                                observation and return scaling (optional)

* :class:`VecEpisodeMetrics` adds, on the step a slot's episode ends, ``info["formation"] =
  {"collided": bool, "collisions": int, "distance_rms": float, "steps": int,
  "formation_lost": bool}`` for that follower (``formation_lost``: ended by
  :class:`FormationLostTermination`), from the env's per-step infos (``collision``,
  ``distance_error``). The team-level collision-free rate of an evaluation is computed from
  these per follower (a team episode is collision-free iff none of its followers collided).
* :class:`VecRewardShaping` adds ``alive_bonus`` to every step's reward, subtracts
  ``termination_penalty`` on the last step of an episode that TERMINATED (an env termination,
  e.g. ``terminate_on_collision``; not a time-limit truncation; with a cost-only reward such
  as formation_v0's, ending an episode early would otherwise *raise* the return) and, with
  ``clearance_margin > 0``, subtracts ``clearance_penalty * max(0, 1 - c / clearance_margin)``
  where ``c`` is the follower's hull clearance ``info["min_clearance"]`` (m): a ramp that
  starts ``clearance_margin`` before contact (the env's own ``intrusion`` term starts at the
  protected shell ``r_p - body_radius``, 0.15 m on random_clutter, about 20 steps before
  contact at cruise speed).
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper

__all__ = ["FormationLostTermination", "TrainingReward", "VecEpisodeMetrics",
           "VecRewardShaping"]


class FormationLostTermination:
    """PettingZoo parallel-env wrapper (training only): the episode TERMINATES for every
    follower on the step any follower's ``|distance_error|`` exceeds ``max_distance_error``
    (m), with ``info["formation_lost"] = True``. Early in training this restarts the
    followers near their formation instead of letting them collect thousands of steps far
    from it; with a positive ``alive_bonus`` (:class:`TrainingReward`) it is also a penalty.
    Every other attribute is the wrapped env's."""

    def __init__(self, env, max_distance_error: float):
        if not (np.isfinite(max_distance_error) and max_distance_error > 0.0):
            raise ValueError(f"max_distance_error: {max_distance_error!r} must be > 0 (m)")
        self.env = env
        self.max_distance_error = float(max_distance_error)
        self._ended = False

    @property
    def agents(self) -> list[str]:
        return [] if self._ended else self.env.agents

    @property
    def unwrapped(self):
        return getattr(self.env, "unwrapped", self.env)

    def reset(self, seed=None, options=None):
        self._ended = False
        return self.env.reset(seed=seed, options=options)

    def step(self, actions):
        obs, rewards, terms, truncs, infos = self.env.step(actions)
        if self.env.agents and any(
                abs(infos.get(a, {}).get("distance_error", 0.0)) > self.max_distance_error
                for a in terms):
            self._ended = True
            terms = dict.fromkeys(terms, True)
            for a in infos:
                infos[a]["formation_lost"] = True
        return obs, rewards, terms, truncs, infos

    def __getattr__(self, name: str):
        if name.startswith("__") or name == "env":
            raise AttributeError(name)
        return getattr(self.env, name)


class VecEpisodeMetrics(VecEnvWrapper):
    """Per-follower episode metrics in ``info["formation"]`` at each episode end."""

    def __init__(self, venv):
        super().__init__(venv)
        n = self.num_envs
        self._sq = np.zeros(n)
        self._steps = np.zeros(n, dtype=np.int64)
        self._hits = np.zeros(n, dtype=np.int64)

    def reset(self):
        self._sq[:] = 0.0
        self._steps[:] = 0
        self._hits[:] = 0
        return self.venv.reset()

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        sq, steps, hits = self._sq, self._steps, self._hits
        for i, info in enumerate(infos):
            e = info.get("distance_error")
            if e is not None:
                sq[i] += float(e) * float(e)
            hits[i] += bool(info.get("collision", False))
            steps[i] += 1
            if dones[i]:
                n = max(int(steps[i]), 1)
                info["formation"] = {"collided": bool(hits[i] > 0), "collisions": int(hits[i]),
                                     "distance_rms": float(np.sqrt(sq[i] / n)),
                                     "steps": int(steps[i]),
                                     "formation_lost": bool(info.get("formation_lost", False))}
                sq[i], steps[i], hits[i] = 0.0, 0, 0
        return obs, rewards, dones, infos


class TrainingReward:
    """The training-only reward terms of one follower step (module docstring): the single
    definition used by :class:`VecRewardShaping` and by the demonstrations of
    :mod:`formation_marl.train.bc`."""

    def __init__(self, alive_bonus: float = 0.0, termination_penalty: float = 0.0,
                 clearance_margin: float = 0.0, clearance_penalty: float = 0.0):
        values = {"alive_bonus": alive_bonus, "termination_penalty": termination_penalty,
                  "clearance_margin": clearance_margin, "clearance_penalty": clearance_penalty}
        for name, v in values.items():
            if not np.isfinite(v) or (name != "alive_bonus" and v < 0.0):
                raise ValueError(f"{name}: {v!r} must be finite"
                                 + ("" if name == "alive_bonus" else " and >= 0"))
        self.alive_bonus = float(alive_bonus)
        self.termination_penalty = float(termination_penalty)
        self.clearance_margin = float(clearance_margin)
        self.clearance_penalty = float(clearance_penalty)

    @property
    def active(self) -> bool:
        """Whether any term is non-zero."""
        return bool(self.alive_bonus or self.termination_penalty
                    or (self.clearance_margin and self.clearance_penalty))

    def __call__(self, reward: float, info: dict, terminated: bool) -> float:
        """Training reward of a step with env reward ``reward``, env info ``info``."""
        r = float(reward) + self.alive_bonus
        if self.clearance_margin > 0.0 and self.clearance_penalty:
            c = info.get("min_clearance")
            if c is not None and c < self.clearance_margin:
                r -= self.clearance_penalty * (1.0 - max(float(c), 0.0) / self.clearance_margin)
        if terminated:
            r -= self.termination_penalty
        return r


class VecRewardShaping(VecEnvWrapper):
    """Rewards replaced by :class:`TrainingReward` of each slot's step (module docstring)."""

    def __init__(self, venv, terms: TrainingReward):
        super().__init__(venv)
        self.terms = terms

    def reset(self):
        return self.venv.reset()

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        terms = self.terms
        out = np.empty(len(rewards), dtype=np.float32)
        for i, info in enumerate(infos):
            terminated = bool(dones[i]) and not info.get("TimeLimit.truncated", False)
            out[i] = terms(rewards[i], info, terminated)
        return obs, out, dones, infos
