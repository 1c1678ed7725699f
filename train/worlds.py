"""Procedural worlds named by seed: a training pool and held-out evaluation worlds.

:class:`GeneratedWorlds` is a PettingZoo ``ParallelEnv`` over a generator scenario (e.g.
``random_clutter``) that plays every episode in a world chosen at ``reset``:

* ``pool=None`` (evaluation): ``reset(seed=s)`` plays generator world ``s`` (the world of
  ``load_scenario(scenario, seed=s)``), and the env itself also resets with seed ``s`` (start
  jitter, sensor noise). Seeds thus *name* worlds, so evaluation, validation and training seed
  ranges are disjoint sets of worlds by construction.
* ``pool=N`` (training): ``reset(seed=s)`` draws, from ``numpy.random.default_rng(s)``, a world
  ``seed_base + k`` with ``k`` uniform in ``[0, N)`` and a fresh env seed, so the start jitter
  and any sensor noise stay new every episode. A drawn seed that names no world
  (``UnbuildableWorld``: crowded parameters) is redrawn from the same stream, so the pool's
  worlds are its seeds that build; an evaluation seed (``pool=None``) without a world raises.

Worlds are generated once per process: the generator costs ~0.1-0.2 s per world and building
a ``formation_v0`` env on it ~0.02-0.04 s, together as much as a few hundred env steps (with
early termination that would dominate training). Built envs are kept in a process-wide idle
list per world (:data:`_IDLE`): an instance switching worlds hands its env back and takes an
idle one of the new world, so several env copies in one process share the built worlds
instead of building every world once per copy. A reset rebuilds the env's World from its
config, so a reused env carries nothing over from its previous episode.

Spaces, agents and observation layout are those of ``formation_v0`` for the scenario (they do
not depend on the world; a world that changed them raises ``RuntimeError``). ``scenario``,
``world``, ``agent_spec`` and every other attribute follow the current world's env
(``unwrapped``). Layer: a training/evaluation helper above the env; it only uses the env's
public constructor and the scenario catalogue.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from pettingzoo import ParallelEnv

from formation_marl.sim.scenarios import BUILD_TRIES, UnbuildableWorld, first_buildable

__all__ = ["GeneratedWorlds", "WORLD_SEED_MAX"]

#: Generator / env seeds stay below this (int32 range, accepted everywhere).
WORLD_SEED_MAX = 2**31 - 1

#: Idle built envs per (scenario, overrides, max_cycles, world seed), shared by every
#: :class:`GeneratedWorlds` of this process (module docstring); at most :data:`IDLE_WORLDS`
#: worlds are kept (the oldest is dropped first).
_IDLE: dict[tuple, list[Any]] = {}
IDLE_WORLDS = 2048
#: Generator seeds known to name no world (seed -> the generator's message), per
#: (scenario, overrides, max_cycles).
_UNBUILDABLE: dict[tuple, dict[int, str]] = {}


def _give_back(key: tuple, env: Any) -> None:
    _IDLE.setdefault(key, []).append(env)
    while len(_IDLE) > IDLE_WORLDS:
        del _IDLE[next(iter(_IDLE))]


class GeneratedWorlds(ParallelEnv):
    """Episodes on generator worlds named by seed (module docstring).

    :param scenario: a generator scenario name or YAML path (``"random_clutter"``).
    :param pool: ``None`` -- the world of ``reset(seed=s)`` is generator seed ``s``; an int
        ``N >= 1`` -- each reset draws one of the ``N`` worlds ``seed_base .. seed_base+N-1``.
    :param seed_base: first generator seed of the pool (training worlds; keep it disjoint
        from validation / evaluation seeds).
    :param max_cycles: episode length (default: the world's ``max_cycles``).
    :param overrides: generator parameters (e.g. ``difficulty=0.7``) and scenario overrides
        (e.g. ``seed_jitter=0.1``, ``terminate_on_collision=True``) as ``load_scenario`` takes
        them; checked once here.
    """

    metadata = {"name": "formation_v0_generated_worlds", "render_modes": [],
                "is_parallelizable": True}

    def __init__(self, scenario: str | Path = "random_clutter", *, pool: int | None = None,
                 seed_base: int = 0, max_cycles: int | None = None,
                 overrides: Mapping[str, Any] | None = None):
        from formation_marl.sim.scenarios import scenario_sampler

        if pool is not None and (isinstance(pool, bool) or not isinstance(pool, int)
                                 or pool < 1):
            raise ValueError(f"pool: {pool!r} must be None or an integer >= 1")
        if isinstance(seed_base, bool) or not isinstance(seed_base, int) or not (
                0 <= seed_base and seed_base + (pool or 1) <= WORLD_SEED_MAX):
            raise ValueError(f"seed_base: {seed_base!r} must be an integer with 0 <= seed_base "
                             f"and seed_base + pool <= {WORLD_SEED_MAX}")
        self._overrides = dict(overrides or {})
        self._key = (str(scenario), repr(sorted(self._overrides.items())), max_cycles)
        self._sampler = scenario_sampler(scenario, **self._overrides)
        if self._sampler is None:
            raise ValueError(f"scenario: {str(scenario)!r} is a fixed world, not a generator "
                             "(e.g. 'random_clutter'); GeneratedWorlds needs a generator")
        self.scenario_name = str(scenario)
        self.pool, self.seed_base, self._max_cycles = pool, int(seed_base), max_cycles
        self.world_seed: int | None = None
        self._env = None
        # spaces and agents from the first world that builds (of the pool, if there is one)
        self._take_first(range(self.seed_base, self.seed_base + (pool or BUILD_TRIES)))
        self.possible_agents = list(self._env.possible_agents)
        self._spaces = ({a: self._env.observation_space(a) for a in self.possible_agents},
                        {a: self._env.action_space(a) for a in self.possible_agents})
        self.built: list[int] = []  # worlds this instance had to build (not found idle)
        self.render_mode = None

    def _take_first(self, seeds) -> None:
        """:meth:`_take` the first of ``seeds`` that names a world (``first_buildable``'s
        error after ``BUILD_TRIES`` seeds without one)."""
        first_buildable(self._take, seeds, f"GeneratedWorlds({self.scenario_name})")

    def _take(self, world_seed: int) -> None:
        """Make an idle env of ``world_seed`` (built if there is none) the current one; the
        current one goes idle. A seed naming no world raises ``UnbuildableWorld`` (remembered
        per process, so a pool pays for each such seed once)."""
        if self._env is not None:
            _give_back((*self._key, self.world_seed), self._env)
            self._env, self.world_seed = None, None
        idle = _IDLE.get((*self._key, world_seed))
        if idle:
            self._env, self.world_seed = idle.pop(), world_seed
            return
        known = _UNBUILDABLE.setdefault(self._key, {})
        if world_seed in known:
            raise UnbuildableWorld(known[world_seed])
        try:
            scenario = self._sampler(world_seed)
        except UnbuildableWorld as exc:
            known[world_seed] = str(exc)
            raise
        from formation_marl.envs import formation_v0

        kwargs = {} if self._max_cycles is None else {"max_cycles": self._max_cycles}
        env = formation_v0.parallel_env(scenario=scenario, **kwargs)
        spaces = getattr(self, "_spaces", None)
        if spaces is not None:
            if list(env.possible_agents) != self.possible_agents or any(
                    env.observation_space(a) != spaces[0][a] for a in env.possible_agents):
                raise RuntimeError(f"GeneratedWorlds: world {world_seed} changes the agents or "
                                   "the observation space")
            self.built.append(world_seed)
        self._env, self.world_seed = env, world_seed

    # ------------------------------------------------------------------ PettingZoo API
    @property
    def agents(self) -> list[str]:
        return self._env.agents

    @property
    def unwrapped(self):
        return self._env

    def observation_space(self, agent: str):
        return self._spaces[0][agent]

    def action_space(self, agent: str):
        return self._spaces[1][agent]

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer))
                                 or not 0 <= seed < WORLD_SEED_MAX):
            raise ValueError(f"seed: {seed!r} must be an integer in [0, {WORLD_SEED_MAX})")
        if self.pool is None:
            if seed is None:
                raise ValueError("seed: GeneratedWorlds(pool=None) plays world <seed>; "
                                 "reset needs an explicit seed")
            world, env_seed = int(seed), int(seed)
            if world != self.world_seed:
                self._take(world)
        else:
            rng = np.random.default_rng(seed)
            world = self.seed_base + int(rng.integers(self.pool))
            env_seed = int(rng.integers(WORLD_SEED_MAX))
            if world != self.world_seed:
                # the pool's worlds are its seeds that build: redraw from the same stream
                redraws = (self.seed_base + int(rng.integers(self.pool))
                           for _ in itertools.count())
                self._take_first(itertools.chain([world], redraws))
        return self._env.reset(seed=env_seed, options=options)

    def step(self, actions):
        return self._env.step(actions)

    def state(self):
        return self._env.state()

    def render(self):
        return self._env.render()

    def close(self) -> None:
        """Close the current world's env and hand it back to the idle list."""
        if self._env is not None:
            self._env.close()
            _give_back((*self._key, self.world_seed), self._env)
            self._env, self.world_seed = None, None

    def __getattr__(self, name: str):
        # scenario, world, agent_spec, obs_slices, max_cycles, dt ... of the current world
        if name.startswith("__") or name in ("_env", "_spaces"):
            raise AttributeError(name)
        env = self.__dict__.get("_env")
        if env is None:
            raise AttributeError(f"GeneratedWorlds: {name!r} (closed, or not built yet)")
        return getattr(env, name)

    def __str__(self) -> str:
        return f"GeneratedWorlds({self.scenario_name}, pool={self.pool})"
