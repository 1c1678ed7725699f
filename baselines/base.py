"""The policy protocol every team member follows, a registry, and the trivial floors.

A policy maps a dict of observations (agent -> flat float32 vector, read only through the
env's ``AgentSpec.obs_slices``) to a dict of actions (agent -> ``[-1, 1]^2`` normalised wheel
torques, right then left). Policies may keep memory between calls; ``reset(seed)`` starts a
new episode. A policy may plan for several agents at once (the paper's server PC does, for the
multi-robot rule of section 3.1.4): it is built for a list of agents and answers for all.

Policies are built from public, per-agent knowledge (``env.agent_spec(agent)``), never from
simulator state.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Policy(Protocol):
    """What the evaluation runner and mixed teams need from a policy."""

    agents: tuple[str, ...]

    def reset(self, seed: int | None = None) -> None: ...

    def act(self, observations: Mapping[str, np.ndarray],
            infos: Mapping[str, Any] | None = None) -> dict[str, np.ndarray]: ...


class BasePolicy:
    """Convenience base: stores the agents and offers SB3-style :meth:`predict`."""

    name = "base"

    def __init__(self, agents: Sequence[str]):
        if not agents:
            raise ValueError("a policy needs at least one agent")
        self.agents = tuple(agents)

    def reset(self, seed: int | None = None) -> None:  # noqa: B027 - optional hook
        """Start a new episode (stateless policies need nothing)."""

    def act(self, observations, infos=None) -> dict[str, np.ndarray]:  # pragma: no cover
        raise NotImplementedError

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        """SB3-style: a dict of observations -> (dict of actions, None)."""
        return self.act(observation), None

    def diagnostics(self) -> dict[str, dict]:
        """Per-agent diagnostics of the last call (empty unless a policy has any)."""
        return {}


class ZeroPolicy(BasePolicy):
    """Zero torque on every wheel: the robots coast and stop (a floor)."""

    name = "zero"

    def act(self, observations, infos=None):
        return {a: np.zeros(2, dtype=np.float32) for a in self.agents if a in observations}


class RandomPolicy(BasePolicy):
    """Uniform random normalised torques, seeded through :meth:`reset` (a floor)."""

    name = "random"

    def __init__(self, agents: Sequence[str], seed: int | None = None):
        super().__init__(agents)
        self._rng = np.random.default_rng(seed)

    def reset(self, seed: int | None = None) -> None:
        self._rng = np.random.default_rng(seed)

    def act(self, observations, infos=None):
        return {a: self._rng.uniform(-1.0, 1.0, size=2).astype(np.float32)
                for a in self.agents if a in observations}


# name -> factory(env, agents) -> Policy. Modules register their policies on import.
PolicyFactory = Callable[[Any, Sequence[str]], Policy]
_REGISTRY: dict[str, PolicyFactory] = {
    "zero": lambda env, agents: ZeroPolicy(agents),
    "random": lambda env, agents: RandomPolicy(agents),
}


def register_policy(name: str, factory: PolicyFactory) -> None:
    """Make ``make_policy(name, ...)`` build a policy with ``factory(env, agents)``."""
    _REGISTRY[name] = factory


def available_policies() -> list[str]:
    """Names accepted by :func:`make_policy`."""
    _load_builtin()
    return sorted(_REGISTRY)


def make_policy(name: str, env: Any, agents: Sequence[str]) -> Policy:
    """Build the policy called ``name`` for ``agents`` of ``env`` (a formation_v0 env).

    ``name`` may also be ``ppo:PATH`` to load a trained SB3 model, or ``rllib:PATH`` for a
    policy trained with Ray RLlib (a run directory, its ``policy.pt`` or a checkpoint).
    """
    _load_builtin()
    if name.startswith("ppo:"):
        from formation_marl.baselines.ppo_policy import PPOPolicy

        return PPOPolicy.load(name[4:], agents=agents)
    if name.startswith("rllib:"):
        from formation_marl.baselines.rllib_policy import RLlibPolicy

        return RLlibPolicy.load(name[6:], agents=agents)
    try:
        factory = _REGISTRY[name]
    except KeyError:
        raise ValueError(f"policy: unknown name {name!r}; allowed: "
                         f"{sorted(_REGISTRY) + ['ppo:PATH', 'rllib:PATH']}") from None
    return factory(env, list(agents))


def _load_builtin() -> None:
    """Import the modules that register the classical policies (kept lazy)."""
    import importlib

    for module in ("formation_marl.baselines.expert", "formation_marl.baselines.apfm"):
        try:
            importlib.import_module(module)
        except ModuleNotFoundError as exc:  # not written yet in this checkout
            if exc.name != module:
                raise


class Team:
    """A mixed team: several policies, each answering for its own agents.

    Built from ``agent -> policy`` (the same object may serve several agents) or from a list of
    policies (each serving its ``agents``; an agent claimed twice is an error). Each distinct
    policy gets exactly its own agents' observations and infos, is reset once per episode with
    the episode seed, and only its own agents' actions are kept.
    """

    def __init__(self, members: Mapping[str, Any] | Sequence[Policy]):
        if isinstance(members, Mapping):
            assignment = dict(members)
        else:
            assignment = {}
            for p in members:
                for a in p.agents:
                    if a in assignment:
                        raise ValueError(f"team: agent {a!r} is assigned to two policies")
                    assignment[a] = p
        if not assignment:
            raise ValueError("team: no agents assigned")
        groups: dict[int, tuple[Any, list[str]]] = {}
        for agent, policy in assignment.items():
            for meth in ("reset", "act"):
                if not callable(getattr(policy, meth, None)):
                    raise TypeError(f"team: policy for {agent!r} ({type(policy).__name__}) has "
                                    f"no {meth}() method (see docs/architecture.md)")
            groups.setdefault(id(policy), (policy, []))[1].append(agent)
        self.groups = [(p, tuple(a)) for p, a in groups.values()]
        self.members = tuple(p for p, _ in self.groups)
        self.agents = tuple(assignment)

    def reset(self, seed: int | None = None) -> None:
        for policy, _ in self.groups:
            policy.reset(seed)

    def act(self, observations, infos=None) -> dict[str, np.ndarray]:
        actions: dict[str, np.ndarray] = {}
        for policy, agents in self.groups:
            obs = {a: observations[a] for a in agents if a in observations}
            if not obs:
                continue
            sub = None if infos is None else {a: infos.get(a, {}) for a in obs}
            out = policy.act(obs, sub)
            actions.update({a: out[a] for a in obs if a in out})
        return actions

    def diagnostics(self) -> dict[str, dict]:
        out: dict[str, dict] = {}
        for policy, agents in self.groups:
            diag = getattr(policy, "diagnostics", None)
            if callable(diag):
                d = diag() or {}
                out.update({a: d[a] for a in agents if a in d})
        return out
