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


# prefix -> loader(rest, env, agents) -> Policy, for specs "prefix:REST" (``ppo:PATH``; other
# backends register theirs, e.g. ``rllib:PATH``). Any other "a.b:c" is a plug-in factory.
PolicyLoader = Callable[[str, Any, Sequence[str]], Policy]
_LOADERS: dict[str, PolicyLoader] = {}


def register_policy(name: str, factory: PolicyFactory) -> None:
    """Make ``make_policy(name, ...)`` build a policy with ``factory(env, agents)``."""
    _REGISTRY[name] = factory


def register_policy_loader(prefix: str, loader: PolicyLoader) -> None:
    """Make ``make_policy("prefix:REST", ...)`` build ``loader(REST, env, agents)``."""
    if not prefix.isidentifier():
        raise ValueError(f"policy loader prefix {prefix!r} must be an identifier")
    _LOADERS[prefix] = loader


def _load_ppo(path: str, env: Any, agents: Sequence[str]) -> Policy:
    from formation_marl.baselines.ppo_policy import PPOPolicy

    return PPOPolicy.load(path, agents=agents)


def _load_rllib(path: str, env: Any, agents: Sequence[str]) -> Policy:
    from formation_marl.baselines.rllib_policy import RLlibPolicy

    return RLlibPolicy.load(path, agents=agents)


register_policy_loader("ppo", _load_ppo)
register_policy_loader("rllib", _load_rllib)

_SPEC_FORMS = "'NAME', 'PREFIX:PATH' or 'package.module:factory'"


def check_policy_spec(spec: Any) -> None:
    """Raise ValueError (naming the allowed forms) unless ``spec`` is a policy spec
    :func:`make_policy` accepts: a registered name, ``PREFIX:PATH`` of a registered loader
    (``ppo:PATH``), or a plug-in ``package.module:factory``. Nothing is imported or loaded."""
    _load_builtin()
    if not isinstance(spec, str) or not spec.strip():
        raise ValueError(f"policy: expected a non-empty string ({_SPEC_FORMS}), got {spec!r}")
    if ":" not in spec:
        if spec not in _REGISTRY:
            raise ValueError(f"policy: unknown name {spec!r}; allowed: {sorted(_REGISTRY)}, "
                             f"or {sorted(p + ':PATH' for p in _LOADERS)}, or a plug-in "
                             "'package.module:factory' (factory(env, agents) -> policy)")
        return
    prefix, rest = spec.split(":", 1)
    if prefix in _LOADERS:
        if not rest:
            example = "runs/x/model.zip" if prefix == "ppo" else "runs/x"
            raise ValueError(f"policy: {spec!r} needs a model path after '{prefix}:', "
                             f"e.g. {prefix}:{example}")
        return
    if not (all(part.isidentifier() for part in prefix.split("."))
            and all(part.isidentifier() for part in rest.split("."))):
        raise ValueError(f"policy: {spec!r} is neither a loader spec "
                         f"{sorted(p + ':PATH' for p in _LOADERS)} nor a plug-in "
                         "'package.module:factory'")


def plugin_factory(spec: str) -> Callable[[Any, Sequence[str]], Policy]:
    """Import the factory of a plug-in spec ``package.module:factory`` (attribute paths allowed,
    ``module:Class.make``); ValueError naming the spec if the module or attribute is missing or
    not callable."""
    import importlib

    module_name, attr = spec.split(":", 1)
    try:
        obj: Any = importlib.import_module(module_name)
    except ImportError as exc:
        raise ValueError(f"policy {spec!r}: cannot import module {module_name!r} "
                         f"({type(exc).__name__}: {exc})") from None
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ValueError(f"policy {spec!r}: module {module_name!r} has no attribute "
                             f"{attr!r}")
        obj = getattr(obj, part)
    if not callable(obj):
        raise ValueError(f"policy {spec!r}: {attr!r} is not callable; expected "
                         "factory(env, agents) -> policy")
    return obj


def _plugin_policy(spec: str, env: Any, agents: Sequence[str]) -> Policy:
    """``package.module:factory`` -> ``factory(env, agents)``, checked to be a policy."""
    policy = plugin_factory(spec)(env, list(agents))
    for meth in ("reset", "act"):
        if not callable(getattr(policy, meth, None)):
            raise ValueError(f"policy {spec!r}: the factory returned {type(policy).__name__}, "
                             f"which has no {meth}() method (see docs/architecture.md)")
    return policy


def available_policies() -> list[str]:
    """Names accepted by :func:`make_policy`."""
    _load_builtin()
    return sorted(_REGISTRY)


def make_policy(name: str, env: Any, agents: Sequence[str]) -> Policy:
    """Build the policy called ``name`` for ``agents`` of ``env`` (a formation_v0 env).

    ``name`` is a registered name (:func:`available_policies`), ``PREFIX:PATH`` of a registered
    loader (``ppo:PATH`` loads a trained SB3 model, ``rllib:PATH`` a policy trained with Ray
    RLlib: a run directory, its ``policy.pt`` or a checkpoint), or a plug-in
    ``package.module:factory`` called as ``factory(env, agents)``. Anything else is a
    ValueError naming the allowed forms.
    """
    check_policy_spec(name)
    if ":" in name:
        prefix, rest = name.split(":", 1)
        if prefix in _LOADERS:
            return _LOADERS[prefix](rest, env, agents)
        return _plugin_policy(name, env, agents)
    return _REGISTRY[name](env, list(agents))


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
