"""Stable-Baselines3 ``VecEnv`` over PettingZoo parallel envs, one slot per (copy, agent).

Parameter sharing: ``n_envs`` copies of a :class:`pettingzoo.ParallelEnv` are flattened into
``n_envs * n_agents`` VecEnv slots, slot ``s = copy * n_agents + j`` holding agent
``agents[j]`` of copy ``copy``. One SB3 policy therefore drives every follower (all agents must
share one observation shape / dtype and one action space; the VecEnv observation space is
the envelope of the agents' observation bounds). This replaces SuperSuit's
``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1``, whose seeding is broken with SB3 2.x
(``PPO(seed=...)`` fails with ``'ConcatVecEnv' object has no attribute 'seed'`` and ``reset``
drops the seed).

Seeding (reproducible training): :meth:`ParallelEnvVecEnv.seed` (called by SB3's
``set_random_seed``) makes the *next* reset of copy ``i`` use ``seed + i`` exactly, and seeds a
per-copy episode-seed generator; every later reset of copy ``i`` (explicit or automatic at the
end of an episode) passes ``env.reset`` a seed drawn from that generator. A seeded run is thus
reproducible even if an env were to draw fresh entropy on ``reset(seed=None)``. Without a call
to ``seed`` all resets pass ``seed=None`` (the env's own randomness).

Episode ends follow SB3 semantics: on the step where an episode ends the slot reports
``done=True``, its info holds ``terminal_observation`` (the agent's last observation) and
``TimeLimit.truncated`` (truncated and not terminated), and the returned observation is already
the first observation of the next episode. The formation env ends all agents together
(termination / truncation set for every agent on the same step, then ``env.agents`` empty);
an env that ends agents individually raises :class:`AgentEndError`.

Mixed teams (hook): ``controlled_agents`` selects the learner agents that get VecEnv slots; the
remaining agents of each copy are driven by a fixed policy built per copy by
``fixed_policy_fn(env_copy, fixed_agents)`` (the ``formation_marl.baselines`` factory
signature, e.g. ``lambda env, agents: make_policy("expert", env, agents)``; any object with the
policy protocol ``reset(seed)`` / ``act(observations, infos) -> actions`` works, and a plain
``{agent: callable(obs) -> action}`` mapping can be wrapped with :class:`FunctionPolicy`).
One instance per copy, so stateful controllers (e.g. adaptive GOACM followers) keep their own
state; it is reset with the copy's episode seed.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)

__all__ = ["AgentEndError", "FunctionPolicy", "ParallelEnvVecEnv", "SlotVecEnv", "envelope"]

_SEED_MAX = 2**31 - 1  # episode seeds stay in the int32 range every env accepts


class AgentEndError(RuntimeError):
    """The wrapped env ended some agents but not others (all must end on the same step)."""


class FunctionPolicy:
    """Stateless policy protocol adapter over ``{agent: callable(obs) -> action}``."""

    def __init__(self, functions: Mapping[str, Callable[[np.ndarray], np.ndarray]]):
        self.functions = dict(functions)
        self.agents = tuple(self.functions)

    def reset(self, seed: int | None = None) -> None:  # noqa: D102 - protocol method
        del seed

    def act(self, observations: dict[str, np.ndarray], infos: dict | None = None
            ) -> dict[str, np.ndarray]:
        """Apply each agent's function to its own observation."""
        del infos
        missing = sorted(set(observations) - set(self.functions))
        if missing:
            raise KeyError(f"FunctionPolicy has no function for agent(s) {missing}")
        return {a: np.asarray(self.functions[a](o)) for a, o in observations.items()}


def _box_text(space: Any) -> str:
    if isinstance(space, spaces.Box):
        return f"Box(shape={space.shape}, dtype={space.dtype})"
    return type(space).__name__


def _shared_spaces(envs: Sequence[Any], agents: Sequence[str]) -> tuple[spaces.Box, spaces.Box]:
    """Observation / action space shared by ``agents`` of every env copy.

    Parameter sharing needs one observation shape and dtype and one action space. Observation
    *bounds* may differ per agent (e.g. followers with different ``v_max``): PPO's MLP does
    not use them, so the shared space is their envelope (elementwise min of lows, max of highs).
    Action spaces must be identical, because SB3 clips actions to them.
    """
    ref = agents[0]
    obs0, act0 = envs[0].observation_space(ref), envs[0].action_space(ref)
    if not isinstance(obs0, spaces.Box) or not isinstance(act0, spaces.Box):
        raise TypeError("ParallelEnvVecEnv needs Box observation and action spaces, got "
                        f"{type(obs0).__name__} and {type(act0).__name__} for agent {ref!r}")
    for i, env in enumerate(envs):
        for a in agents:
            obs, act = env.observation_space(a), env.action_space(a)
            if (not isinstance(obs, spaces.Box) or obs.shape != obs0.shape
                    or obs.dtype != obs0.dtype):
                raise ValueError(f"agent {a!r} (copy {i}) has observation space {_box_text(obs)},"
                                 f" agent {ref!r} has {_box_text(obs0)}; parameter sharing "
                                 "needs one observation shape and dtype")
            if act != act0:
                raise ValueError(f"agent {a!r} (copy {i}) has action space {act}, agent {ref!r} "
                                 f"has {act0}; parameter sharing needs identical action spaces")
    return envelope([env.observation_space(a) for env in envs for a in agents]), act0


def envelope(boxes: Sequence[spaces.Box]) -> spaces.Box:
    """The ``Box`` holding every box of ``boxes`` (one shape and dtype): elementwise min of
    the lows, max of the highs."""
    low, high = boxes[0].low.copy(), boxes[0].high.copy()
    for box in boxes[1:]:
        np.minimum(low, box.low, out=low)
        np.maximum(high, box.high, out=high)
    return spaces.Box(low, high, boxes[0].shape, boxes[0].dtype)


class SlotVecEnv(VecEnv):
    """What both VecEnvs share: ``n_copies`` env copies x ``n_agents`` learner agents flattened
    into slots ``s = copy * n_agents + j`` (agent ``agents[j]`` of that copy), the action check
    and the base seed."""

    def _init_slots(self, n_copies: int, agents: Sequence[str], observation_space: spaces.Box,
                    action_space: spaces.Box) -> None:
        self.n_copies = n_copies
        self.agents: list[str] = list(agents)  # learner agents, slot order within a copy
        self.n_agents = len(self.agents)
        self._slot_copy = np.repeat(np.arange(n_copies), self.n_agents)
        VecEnv.__init__(self, n_copies * self.n_agents, observation_space, action_space)

    def copy_of_slot(self, slot: int) -> int:
        """Index of the env copy that owns VecEnv slot ``slot``."""
        return int(self._slot_copy[slot])

    def agent_of_slot(self, slot: int) -> str:
        """Agent name driven by VecEnv slot ``slot``."""
        return self.agents[slot % self.n_agents]

    def _checked_actions(self, actions) -> np.ndarray:
        actions = np.asarray(actions)
        expected = (self.num_envs, *self.action_space.shape)
        if actions.shape != expected:
            raise ValueError(f"actions: shape {actions.shape}, expected {expected}")
        return actions

    @staticmethod
    def _base_seed(seed: int | None) -> int:
        """``seed`` as an int; ``None`` draws a random base seed (as SB3 does)."""
        if seed is None:
            return int(np.random.default_rng().integers(0, _SEED_MAX))
        return int(seed)


class ParallelEnvVecEnv(SlotVecEnv):
    """``n_envs`` copies of a PettingZoo ParallelEnv as one SB3 VecEnv, one slot per agent.

    :param env_fn: factory returning a fresh (not yet reset) ``ParallelEnv``; called ``n_envs``
        times.
    :param n_envs: number of env copies (>= 1). ``num_envs = n_envs * len(controlled_agents)``.
    :param controlled_agents: agents that get VecEnv slots (the learners), in slot order;
        default all ``possible_agents``.
    :param fixed_policy_fn: ``fixed_policy_fn(env_copy, fixed_agents) -> policy`` (protocol
        ``reset(seed)`` / ``act(obs, infos)``) driving the other agents, called once per copy;
        required iff ``controlled_agents`` is a strict subset.
    """

    def __init__(
        self,
        env_fn: Callable[[], Any],
        n_envs: int = 1,
        *,
        controlled_agents: Sequence[str] | None = None,
        fixed_policy_fn: Callable[[Any, list[str]], Any] | None = None,
    ):
        if isinstance(n_envs, bool) or not isinstance(n_envs, int) or n_envs < 1:
            raise ValueError(f"n_envs: {n_envs!r} must be an integer >= 1")
        self.envs = [env_fn() for _ in range(n_envs)]
        possible = list(self.envs[0].possible_agents)
        for i, env in enumerate(self.envs[1:], start=1):
            if list(env.possible_agents) != possible:
                raise ValueError(f"env copy {i} has possible_agents {list(env.possible_agents)}, "
                                 f"copy 0 has {possible}; env_fn must build identical envs")
        if controlled_agents is None:
            controlled = possible
        else:
            controlled = list(controlled_agents)
            unknown = [a for a in controlled if a not in possible]
            if unknown or not controlled or len(set(controlled)) != len(controlled):
                raise ValueError(f"controlled_agents: {controlled} must be a non-empty list of "
                                 f"distinct agents from possible_agents {possible}")
        self.possible_agents = possible
        self.fixed_agents: list[str] = [a for a in possible if a not in controlled]
        if self.fixed_agents and fixed_policy_fn is None:
            raise ValueError(f"agents {self.fixed_agents} are not in controlled_agents; pass "
                             "fixed_policy_fn to drive them")
        if not self.fixed_agents and fixed_policy_fn is not None:
            raise ValueError("fixed_policy_fn given but every agent is controlled")
        self.fixed_policies = ([fixed_policy_fn(env, list(self.fixed_agents)) for env in self.envs]
                               if self.fixed_agents else [])
        obs_space, act_space = _shared_spaces(self.envs, controlled)
        num_slots = n_envs * len(controlled)
        self._obs_buf = np.zeros((num_slots, *obs_space.shape), dtype=obs_space.dtype)
        self._rew_buf = np.zeros(num_slots, dtype=np.float32)
        self._done_buf = np.zeros(num_slots, dtype=bool)
        self._actions: np.ndarray | None = None
        self._needs_reset = True
        self._copy_seeds: list[int | None] = [None] * n_envs  # used once, at the next reset
        self._episode_rngs: list[np.random.Generator | None] = [None] * n_envs
        self._fixed_obs: list[dict[str, Any]] = [{} for _ in range(n_envs)]
        self._fixed_infos: list[dict[str, Any]] = [{} for _ in range(n_envs)]
        self._init_slots(n_envs, controlled, obs_space, act_space)

    # ----------------------------------------------------------------- seeding
    def seed(self, seed: int | None = None) -> list[int | None]:
        """Seed the next reset: copy ``i`` resets with ``seed + i``; returns per-slot seeds.

        Also seeds each copy's episode-seed generator, so every later episode (auto-reset) is
        reproducible too. ``seed=None`` draws a random base seed (as SB3 does).
        """
        seed = self._base_seed(seed)
        self._copy_seeds = [seed + i for i in range(self.n_copies)]
        self._episode_rngs = [np.random.default_rng(np.random.SeedSequence([seed + i, 0x5EED]))
                              for i in range(self.n_copies)]
        self._seeds = [seed + int(c) for c in self._slot_copy]
        return list(self._seeds)

    def _next_seed(self, copy: int) -> int | None:
        seed = self._copy_seeds[copy]
        if seed is not None:
            self._copy_seeds[copy] = None
            return seed
        rng = self._episode_rngs[copy]
        return None if rng is None else int(rng.integers(0, _SEED_MAX))

    # ----------------------------------------------------------------- reset / step
    def _reset_copy(self, copy: int) -> list[dict[str, Any]]:
        env = self.envs[copy]
        seed = self._next_seed(copy)
        options = self._options[copy * self.n_agents]
        obs, infos = env.reset(seed=seed, options=options) if options else env.reset(seed=seed)
        missing = [a for a in self.possible_agents if a not in obs]
        if missing:
            raise RuntimeError(f"env copy {copy}: reset() returned no observation for {missing}")
        base = copy * self.n_agents
        for j, a in enumerate(self.agents):
            self._obs_buf[base + j] = obs[a]
        if self.fixed_agents:
            self._fixed_obs[copy] = {a: obs[a] for a in self.fixed_agents}
            self._fixed_infos[copy] = {a: infos.get(a, {}) for a in self.fixed_agents}
            self.fixed_policies[copy].reset(seed=seed)
        return [dict(infos.get(a, {})) for a in self.agents]

    def reset(self) -> VecEnvObs:
        """Reset every copy (using pending seeds / options once) and return stacked obs."""
        for i in range(self.n_copies):
            self.reset_infos[i * self.n_agents:(i + 1) * self.n_agents] = self._reset_copy(i)
        self._reset_seeds()
        self._reset_options()
        self._needs_reset = False
        return self._obs_buf.copy()

    def step_async(self, actions: np.ndarray) -> None:
        """Store the actions, shape ``(num_envs, *action_shape)``."""
        if self._needs_reset:
            raise RuntimeError("ParallelEnvVecEnv.step called before reset()")
        self._actions = self._checked_actions(actions)

    def step_wait(self) -> VecEnvStepReturn:
        """Step every copy; auto-reset copies whose episode ended (SB3 semantics)."""
        if self._actions is None:
            raise RuntimeError("step_wait called without step_async")
        actions = self._actions.reshape(self.n_copies, self.n_agents, *self.action_space.shape)
        self._actions = None
        infos_out: list[dict[str, Any]] = []
        for i, env in enumerate(self.envs):
            act = {a: actions[i, j] for j, a in enumerate(self.agents)}
            if self.fixed_agents:
                act.update(self.fixed_policies[i].act(self._fixed_obs[i], self._fixed_infos[i]))
            obs, rewards, terms, truncs, infos = env.step(act)
            ended = [a for a in terms if terms[a] or truncs.get(a, False)]
            done = bool(ended)
            if done and len(ended) != len(terms):
                running = [a for a in terms if a not in ended]
                raise AgentEndError(
                    f"env copy {i} ended agents {ended} while {running} keep running; "
                    "ParallelEnvVecEnv requires all agents to terminate/truncate on the same step")
            if not done and len(env.agents) != len(self.possible_agents):
                raise AgentEndError(f"env copy {i} removed agents without ending them: agents "
                                    f"{list(env.agents)}, expected {self.possible_agents}")
            base = i * self.n_agents
            for j, a in enumerate(self.agents):
                s = base + j
                self._rew_buf[s] = rewards[a]
                info = dict(infos.get(a, {}))
                if done:
                    term = bool(terms[a])
                    info["TimeLimit.truncated"] = bool(truncs.get(a, False)) and not term
                    info["terminal_observation"] = np.asarray(obs[a], dtype=self._obs_buf.dtype)
                else:
                    self._obs_buf[s] = obs[a]
                infos_out.append(info)
            self._done_buf[base:base + self.n_agents] = done
            if done:
                self.reset_infos[base:base + self.n_agents] = self._reset_copy(i)
            elif self.fixed_agents:
                self._fixed_obs[i] = {a: obs[a] for a in self.fixed_agents}
                self._fixed_infos[i] = {a: infos.get(a, {}) for a in self.fixed_agents}
        return self._obs_buf.copy(), self._rew_buf.copy(), self._done_buf.copy(), infos_out

    # ----------------------------------------------------------------- misc VecEnv API
    def close(self) -> None:
        """Close every env copy."""
        for env in self.envs:
            env.close()

    def states(self) -> np.ndarray:
        """Global ``env.state()`` of every copy, stacked (for centralised critics later)."""
        return np.stack([np.asarray(env.state()) for env in self.envs])

    def get_images(self) -> Sequence[np.ndarray | None]:
        """One ``rgb_array`` frame per env copy (not per slot)."""
        if self.render_mode != "rgb_array":
            warnings.warn(f"render_mode is {self.render_mode!r}; get_images needs 'rgb_array'",
                          stacklevel=2)
            return [None for _ in self.envs]
        return [env.render() for env in self.envs]

    def _copies(self, indices: VecEnvIndices) -> list[int]:
        return [self.copy_of_slot(s) for s in self._get_indices(indices)]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """Attribute of the env copy behind each requested slot."""
        if attr_name == "render_mode":
            return [getattr(self.envs[c], "render_mode", None) for c in self._copies(indices)]
        return [getattr(self.envs[c], attr_name) for c in self._copies(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute on the env copies behind the requested slots (shared by agents)."""
        for c in dict.fromkeys(self._copies(indices)):
            setattr(self.envs[c], attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None,
                   **method_kwargs) -> list[Any]:
        """Call a method once per distinct env copy; the result is repeated for each slot."""
        copies = self._copies(indices)
        results = {c: getattr(self.envs[c], method_name)(*method_args, **method_kwargs)
                   for c in dict.fromkeys(copies)}
        return [results[c] for c in copies]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper],
                       indices: VecEnvIndices = None) -> list[bool]:
        """Whether the env copy behind each slot has ``wrapper_class`` in its ``.env`` chain."""
        out = []
        for c in self._copies(indices):
            env, found = self.envs[c], False
            while env is not None and not found:
                found = isinstance(env, wrapper_class)
                env = getattr(env, "env", None)
            out.append(found)
        return out
