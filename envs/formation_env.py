"""``formation_v0``: leader-follower formation control among obstacles as a PettingZoo env.

The PettingZoo adapter: it checks actions, maps them to wheel torques for the physics
:class:`formation_marl.sim.world.World`, and hands observations, rewards, episode end and infos
over from the task layer :mod:`formation_marl.envs.task` (where every one of them is computed
from the paper's math). The docstring of :class:`FormationEnv` is the specification;
``tests/test_env_docs.py`` checks its observation table against the real observation spaces.
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Mapping
from math import isfinite
from typing import Any

import gymnasium
import numpy as np
from pettingzoo import ParallelEnv

from formation_marl.envs.spec import AgentSpec
from formation_marl.envs.task import (
    OBS_BLOCKS,
    POS_CLIP_M,
    REWARD_TERMS,
    WAYPOINT_VEL_CLIP,
    FormationTask,
    agent_specs,
    observation_bounds,
    reward_weights,
)
from formation_marl.sim.config import check_seed
from formation_marl.sim.scenarios import UnbuildableWorld, first_buildable, resolve_scenario

__all__ = ["OBS_BLOCKS", "POS_CLIP_M", "REWARD_TERMS", "WAYPOINT_VEL_CLIP", "FormationEnv"]


class FormationEnv(ParallelEnv):
    r"""Followers keep an eq. (8) formation with a scripted leader among obstacles.

    The paper's setting (Dai & Lee, GOACM): a leader robot drives a scripted trajectory
    (e.g. eq. (42)); each follower ``R_i`` must hold distance ``l_i0`` and bearing ``beta_i0``
    to its leader ``R_{i-1}`` (eq. (8)) while avoiding static and moving obstacles that only its
    onboard range finder sees. Robots are torque-driven differential-drive bodies (eqs. (6)-(7))
    simulated with pymunk.

    **Agents.** The followers only, ``possible_agents = ["follower_0", "follower_1", ...]``
    (scenario order). The leader runs inside the World. All agents start and end together:
    on termination or truncation *every* agent gets the flag in the same step and ``agents``
    becomes ``[]`` (so fixed-size vectorisation, e.g. SuperSuit / SB3, needs no padding).

    **Action space** (per agent): ``Box(-1, 1, (2,), float32)``, normalised wheel torques
    ``(right, left)``; the World applies ``tau = a * tau_max`` N m (zero-order hold for one
    control period ``dt``). Finite values outside ``[-1, 1]`` are clipped silently. NaN / inf,
    a wrong shape, a missing agent or an unknown agent name raise ``ValueError`` naming the
    agent, the expected shape ``(2,)`` and the range ``[-1, 1]``.

    **Observation space** (per agent): ``Box(low, high, (D,), float32)`` with FINITE bounds;
    values are clipped into the bounds and are exactly ``float32``. The same space object is
    returned on every call. Read entries through ``env.obs_slices[name]`` (or
    ``env.agent_spec(agent).obs_slices``); never hard-code indices. Symbols:

    | symbol | value                  |
    |--------|------------------------|
    | N      | n_rays                 |
    | K      | n_followers - 1        |
    | P      | 10                     |
    | V      | max_v_max              |
    | W      | max_w_max              |
    | Wc     | 2*(V + b*W)/r          |

    (``n_rays``, ``r_d`` from the ``AgentSpec``; ``max_v_max`` / ``max_w_max`` are the largest
    ``v_max`` / ``w_max`` over the scenario's followers, so every agent has the SAME observation
    space (parameter sharing); ``b``, ``r`` from the (homogeneous) ``RobotParams``; ``P`` is
    ``POS_CLIP_M``.)

    | name              | slice         | unit         | low                | high             |
    |-------------------|---------------|--------------|--------------------|------------------|
    | ranges            | 0 : N         | 1            | 0                  | 1                |
    | error             | N : N+3       | m, m, rad    | -P, -P, -pi        | P, P, pi         |
    | waypoint_velocity | N+3 : N+5     | m/s, rad/s   | -2*V, -2*W         | 2*V, 2*W         |
    | wheel_velocity    | N+5 : N+7     | rad/s, rad/s | -Wc, -Wc           | Wc, Wc           |
    | comms             | N+7 : N+8     | 1            | 0                  | 1                |
    | neighbours        | N+8 : N+8+4*K | m, m, rad, 1 | (-P, -P, -pi, 0)*K | (P, P, pi, 1)*K  |

    * ``ranges``: range-finder reading of ray ``k`` divided by ``r_d``, rays in
      ``agent_spec.ray_angles`` order (body frame, ascending); ``1`` means no hit within
      ``r_d``.
    * ``error``: ``E_q = (x_E, y_E, theta_E)`` of eq. (24): the follower's eq. (8) formation
      waypoint expressed in its own body frame (x forward, y left), ``theta_E`` wrapped.
    * ``waypoint_velocity``: the waypoint inputs ``(v_w, w_w)`` of the waypoint model
      (21)-(23), from the leader's velocity (``formation.waypoint_velocity``).
    * ``wheel_velocity``: the follower's own wheel speeds ``(right, left)`` (encoders).
    * ``comms``: ``1`` while the radio link to the formation leader is up (within
      ``comms_range``), else ``0``. While the link is down, ``error`` and ``waypoint_velocity``
      are computed from the LAST RECEIVED leader message: the held waypoint pose (world frame)
      is re-expressed in the follower's current body frame (own odometry is always known) and
      the held ``(v_w, w_w)`` is repeated. At reset the first message is always received.
    * ``neighbours``: for each other follower in the fixed order ``agent_spec.neighbours``
      (``possible_agents`` without self): ``(dx, dy, dtheta, present)``: its position in this
      follower's body frame (m), its heading minus this follower's heading (rad, wrapped) and
      ``present = 1``, when the two are within ``comms_range``; all four are ``0`` otherwise.
      Empty when there is a single follower.

    **Rewards** (per agent, every step): ``r = sum_k w_k * term_k`` over the named terms below,
    weights ``w_k`` from the scenario's reward config (``env.reward_weights``). The unweighted
    terms are reported in ``infos[agent]["reward_terms"]``.

    * ``formation = -(|e_d| + l |e_b|)`` (m): ``e_d`` distance error, ``e_b`` bearing error
      (``formation.formation_errors``, true leader pose); ``l |e_b|`` is the arc length of the
      bearing error at the desired distance, so both parts are metres.
    * ``collision = -1`` in a step in which the follower touched an obstacle, a wall or another
      robot (the leader included), else ``0`` (``World.collisions_this_step``).
    * ``intrusion = -max(0, r_p - (c + body_radius)) / r_p`` (1): ``c`` = the World's
      ``min_clearance`` (m, hull to the nearest obstacle / wall surface), so ``c + body_radius``
      is the distance from M, the sensor origin; the protected shell of radius ``r_p`` is centred
      on M as in the paper (an obstacle is "inside the shell" when a measured range is below
      ``r_p``). The penalty grows linearly from 0 at the shell boundary.
    * ``effort = -(tau_R^2 + tau_L^2) / (2 tau_max^2)`` (1), applied torques: the control
      energy ``sum tau^2 dt`` of the step normalised by its maximum ``2 tau_max^2 dt``.

    **Episode end.** *Termination* (all agents): if ``scenario.terminate_on_collision`` and any
    follower collided in this step. *Truncation* (all agents): after ``max_cycles`` steps
    (unless terminated in that same step). Both are Python ``bool``.

    **Infos** (per agent, after ``reset`` and every ``step``): ``distance_error`` (m, float),
    ``bearing_error`` (rad, float), ``min_clearance`` (m, float), ``collision`` (bool, this
    step), ``collisions`` (int, cumulative), ``path_length`` (m travelled so far, float),
    ``comms`` (bool), ``reward_terms`` (dict name -> float), ``pose`` (x, y, theta; ndarray
    (3,)), ``waypoint`` (true eq. (8) waypoint x, y, theta; ndarray (3,)), ``wheel_velocity``
    (rad/s, ndarray (2,)), ``torque`` (applied N m, ndarray (2,)), ``time`` (s, float),
    ``nearest_obstacle`` (World obstacle id or -1, int), ``leader_pose`` (the root leader's
    pose, ndarray (3,)). These are for logging and evaluation, never for policies.

    **State** (centralised critics): ``state()`` is the concatenation of all followers'
    observations in ``possible_agents`` order followed by ``t / (max_cycles dt)`` in
    ``[0, 1]``; ``state_space`` is the matching finite float32 ``Box``.

    **Arguments** (``parallel_env(**kwargs)``, ``env(**kwargs)``):

    * ``scenario``: scenario name (``list_scenarios()``), YAML path or ``ScenarioConfig``;
      default ``"paper_static"``.
    * ``max_cycles``: steps before truncation; default the scenario's ``max_cycles``.
    * ``render_mode``: ``None``, ``"human"`` (pygame window) or ``"rgb_array"``.
    * ``resample_world``: ``False`` (default) keeps one world; ``True`` (generator scenarios
      such as ``random_clutter`` only) draws a new world every ``reset`` from the generator
      with a world seed taken from the env's Generator, so ``reset(seed=s)`` selects the
      world and training sees a different one every episode. A drawn seed that names no
      world with these parameters (``UnbuildableWorld``: crowded parameters on a short
      horizon) is skipped for the Generator's next draw; after ``BUILD_TRIES`` (64) such seeds
      in a row the parameters are reported (``ConfigError``). Agents and spaces never change;
      ``agent_spec`` (e.g. its ``obstacle_radius`` hint) and ``scenario`` follow the current
      world.
    * any other keyword: a scenario override passed to ``load_scenario`` (e.g.
      ``terminate_on_collision=True``).

    **Randomness.** ``reset(seed=s)`` builds a fresh World with ``numpy.random.default_rng(s)``
    (one Generator per env, no global RNG); the same seed gives a bit-identical episode for
    the same actions. ``reset(seed=None)`` reseeds from the previous Generator, or from OS
    entropy on the first reset. A seed must be ``None`` or an integer ``>= 0`` (Python or
    numpy); anything else (``-1``, ``1.5``, ``True``) raises ``ValueError`` naming the seed.

    **Copies.** The env pickles (``pickle``, ``cloudpickle``) and deep-copies at any point;
    the copy continues bit-identically (same observations, rewards, infos, random stream).
    The pymunk World is not pickled: the copy rebuilds it by replaying the current episode
    from its start (the Generator state at ``reset`` and the checked torques of every step),
    so unpickling costs one env step per step already taken in the episode. Attributes set
    on the env from outside are not carried over.

    **Version history.**

    * v0: initial version.
    """

    metadata = {
        "name": "formation_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 50,  # real time at the default control period of 0.02 s
        "is_parallelizable": True,
    }

    def __init__(self, scenario: Any = "paper_static", max_cycles: int | None = None,
                 render_mode: str | None = None, resample_world: bool = False,
                 **overrides: Any) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode: {render_mode!r} is not one of "
                             f"{[None, *self.metadata['render_modes']]}")
        if not isinstance(resample_world, bool):
            raise ValueError(f"resample_world: expected True or False, got {resample_world!r}")
        self.render_mode = render_mode
        # the constructor's arguments and the episode so far (pickling replays them, below)
        self._init_kwargs = dict(scenario=scenario, max_cycles=max_cycles,
                                 render_mode=render_mode, resample_world=resample_world,
                                 **overrides)
        self._episode_rng_state: dict | None = None
        self._episode_torques: list[dict[str, tuple[float, float]]] = []
        self._replaying = False
        self._sampler = None
        self._max_cycles_arg = max_cycles
        if resample_world:
            from formation_marl.sim.scenarios import scenario_sampler

            if not isinstance(scenario, (str, os.PathLike)):
                raise ValueError("resample_world: needs a generator scenario given by name or "
                                 f"path (e.g. 'random_clutter'), got {type(scenario).__name__}")
            self._sampler = scenario_sampler(scenario, **overrides)
            if self._sampler is None:
                raise ValueError(f"resample_world: scenario {scenario!r} is a fixed world, not "
                                 "a generator (e.g. 'random_clutter')")
        try:
            cfg = resolve_scenario(scenario, max_cycles=max_cycles, **overrides)
        except UnbuildableWorld:
            if self._sampler is None:
                raise
            # the file's own seed names no world; agents and spaces come from the next one
            _, world = first_buildable(self._sampler, itertools.count(1), "resample_world")
            cfg = resolve_scenario(world, max_cycles=max_cycles)
        self._set_scenario(cfg)
        self.possible_agents = list(self.scenario.follower_names)
        self.agents: list[str] = []
        self.dt = float(self.scenario.control_dt)
        self.obs_slices = self._specs[self.possible_agents[0]].obs_slices
        lo, hi = observation_bounds(list(self._specs.values()))
        F = len(self.possible_agents)
        # the same space objects on every call
        self._obs_spaces = {a: gymnasium.spaces.Box(lo.copy(), hi.copy(), dtype=np.float32)
                            for a in self.possible_agents}
        self._action_spaces = {a: gymnasium.spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
                               for a in self.possible_agents}
        self.state_space = gymnasium.spaces.Box(
            np.concatenate([*([lo] * F), np.zeros(1, np.float32)]),
            np.concatenate([*([hi] * F), np.ones(1, np.float32)]), dtype=np.float32)
        self._all_false = dict.fromkeys(self.possible_agents, False)
        self.world = None
        self._rng: np.random.Generator | None = None
        self._renderer = None
        self._trails: dict[str, list] | None = None

    def _set_scenario(self, cfg) -> None:
        """Make ``cfg`` the current world's config: specs, reward weights, the task."""
        self.scenario = cfg
        self.max_cycles = int(cfg.max_cycles)
        self._specs = agent_specs(cfg)
        self._tau_max = [s.tau_max for s in self._specs.values()]
        self.reward_weights = reward_weights(cfg)  # name -> weight (read, do not modify)
        self._task = FormationTask(cfg, self._specs)

    # ------------------------------------------------------------------ PettingZoo API
    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        try:
            return self._obs_spaces[agent]
        except KeyError:
            raise KeyError(f"unknown agent {agent!r}; agents: {self.possible_agents}") from None

    def action_space(self, agent: str) -> gymnasium.spaces.Box:
        try:
            return self._action_spaces[agent]
        except KeyError:
            raise KeyError(f"unknown agent {agent!r}; agents: {self.possible_agents}") from None

    def agent_spec(self, agent: str) -> AgentSpec:
        """The public :class:`AgentSpec` of ``agent`` (nothing privileged)."""
        try:
            return self._specs[agent]
        except KeyError:
            raise KeyError(f"unknown agent {agent!r}; agents: {self.possible_agents}") from None

    def _resample_scenario(self) -> None:
        """``resample_world``: a new generator world, its seed drawn from the env's Generator
        (seeds naming no world are skipped); agents and spaces stay, specs follow."""
        seeds = (self._rng.integers(0, 2 ** 31 - 1) for _ in itertools.count())
        _, world = first_buildable(self._sampler, seeds, "resample_world")
        cfg = resolve_scenario(world, max_cycles=self._max_cycles_arg)
        if list(cfg.follower_names) != self.possible_agents:
            raise RuntimeError("resample_world: the generator changed the agents")
        lo, hi = observation_bounds(list(agent_specs(cfg).values()))
        space = self._obs_spaces[self.possible_agents[0]]
        if not (np.array_equal(lo, space.low) and np.array_equal(hi, space.high)):
            raise RuntimeError("resample_world: the generator changed the observation space")
        self._set_scenario(cfg)

    def reset(self, seed: int | None = None, options: dict | None = None):
        seed = check_seed(seed, "reset: seed")
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        elif self._rng is None:
            self._rng = np.random.default_rng()
        else:
            # deterministic continuation of this env's stream, independent of the global RNG
            self._rng = np.random.default_rng(self._rng.integers(0, 2 ** 63))
        self._episode_rng_state = self._rng.bit_generator.state
        self._episode_torques = []
        return self._start_episode()

    def _start_episode(self):
        """The episode's start from ``self._rng`` (as :meth:`reset` left it): world, first
        observations and infos."""
        from formation_marl.sim.world import World

        if self._sampler is not None:
            self._resample_scenario()
        self.world = World(self.scenario, self._rng)
        self.agents = list(self.possible_agents)
        self._cycle = 0
        obs, infos = self._task.reset(self.world)
        self._obs32 = obs
        if self.render_mode is not None:
            self._trails = {n: [] for n in self.world.names}
            self._record_trails()
            if self.render_mode == "human" and not self._replaying:
                self.render()
        return dict(zip(self.possible_agents, obs, strict=True)), \
            dict(zip(self.possible_agents, infos, strict=True))

    def step(self, actions: Mapping[str, Any]):
        if self.world is None:
            raise RuntimeError("formation_v0: call reset() before step()")
        if not self.agents:
            raise RuntimeError("formation_v0: the episode has ended (agents is empty); "
                               "call reset()")
        torques = self._check_actions(actions)
        self._episode_torques.append(torques)
        return self._advance(torques)

    def _advance(self, torques: dict[str, tuple[float, float]]):
        """One step with the checked torques (:meth:`_check_actions`)."""
        names = self.possible_agents
        self.world.step(torques)
        self._cycle += 1
        task = self._task
        obs, infos = task.step(self.world)
        self._obs32 = obs
        terminated, truncated = task.episode_end(self._cycle)
        rewards = dict(zip(names, task.rewards, strict=True))
        terminations = dict.fromkeys(names, True) if terminated else self._all_false.copy()
        truncations = dict.fromkeys(names, True) if truncated else self._all_false.copy()
        if terminated or truncated:
            self.agents = []
        if self.render_mode is not None:
            self._record_trails()
            if self.render_mode == "human" and not self._replaying:
                self.render()
        return (dict(zip(names, obs, strict=True)), rewards, terminations, truncations,
                dict(zip(names, infos, strict=True)))

    # ------------------------------------------------------------------ pickling
    def __getstate__(self) -> dict:
        """What rebuilds this env exactly: the constructor's arguments, the Generator state at
        the current episode's start, the episode's checked torques and the Generator state
        now (the pymunk World itself is not pickled: its C handles cannot be)."""
        return {"version": 0, "init_kwargs": self._init_kwargs,
                "episode_rng_state": self._episode_rng_state,
                "episode_torques": self._episode_torques,
                "rng_state": None if self._rng is None else self._rng.bit_generator.state}

    def __setstate__(self, state: dict) -> None:
        """Rebuild by replay: construct, restart the episode from its Generator state and
        repeat its torques; the copy then continues bit-identically (same World, same
        Generator). Costs one env step per step already taken in the episode."""
        self.__init__(**state["init_kwargs"])
        if state["episode_rng_state"] is not None:
            self._rng = np.random.default_rng()
            self._rng.bit_generator.state = state["episode_rng_state"]
            self._episode_rng_state = state["episode_rng_state"]
            self._episode_torques = list(state["episode_torques"])
            self._replaying = True
            try:
                self._start_episode()
                for torques in self._episode_torques:
                    self._advance(torques)
            finally:
                self._replaying = False
            if self._rng.bit_generator.state != state["rng_state"]:
                raise RuntimeError("formation_v0: replaying the pickled episode did not "
                                   "reproduce its random stream (a changed env version?)")
        elif state["rng_state"] is not None:
            self._rng = np.random.default_rng()
            self._rng.bit_generator.state = state["rng_state"]

    def state(self) -> np.ndarray:
        if self.world is None:
            raise RuntimeError("formation_v0: call reset() before state()")
        t_frac = min(1.0, self._cycle / self.max_cycles)
        return np.concatenate([self._obs32.reshape(-1),
                               np.array([t_frac], dtype=np.float32)])

    def render(self):
        if self.render_mode is None:
            gymnasium.logger.warn("formation_v0: render() called with render_mode=None; "
                                  "pass render_mode='human' or 'rgb_array'")
            return None
        if self.world is None:
            raise RuntimeError("formation_v0: call reset() before render()")
        if self._renderer is None:
            from formation_marl.envs.rendering import Renderer
            self._renderer = Renderer(self.scenario, self.render_mode, round(1.0 / self.dt))
        return self._renderer.draw(self.world, self._render_info())

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __str__(self) -> str:
        return "formation_v0"

    # ------------------------------------------------------------------ internals
    def _check_actions(self, actions: Mapping[str, Any]) -> dict[str, tuple[float, float]]:
        """Validate ``actions`` (class docstring) and return the World's torque mapping: agent
        -> ``(tau_R, tau_L) = a * tau_max`` (N m) with ``a`` clipped into ``[-1, 1]``, as Python
        floats in ``possible_agents`` order.

        The common case, a float ndarray of shape ``(2,)``, is read with ``tolist()`` (the
        exact float64 values ``np.asarray(a, dtype=float)`` would give); anything else goes
        through ``np.asarray(a, dtype=float)``. The clip is written as comparisons: what
        ``min(max(a, -1.0), 1.0)`` returns (NaN and ``-0.0`` included) without two builtin
        calls."""
        if type(actions) is not dict and not isinstance(actions, Mapping):
            raise ValueError(f"actions: expected a dict agent -> action of shape (2,) in "
                             f"[-1, 1], got {type(actions).__name__}")
        specs = self._specs
        known = (actions.keys() <= specs.keys() if type(actions) is dict
                 else all(a in specs for a in actions))
        if len(actions) != len(self.agents) or not known:
            unknown = sorted(str(a) for a in actions if a not in specs)
            if unknown:
                raise ValueError(f"actions: unknown agent(s) {unknown}; agents: {self.agents}")
        out = {}
        first_bad = None  # the first agent with NaN / inf, reported after every shape check
        ndarray = np.ndarray
        for name, tau_max in zip(self.possible_agents, self._tau_max, strict=True):
            try:
                a = actions[name]
            except KeyError:
                raise ValueError(f"actions: missing action for agent {name!r}; every live "
                                 f"agent needs an action of shape (2,) in [-1, 1]") from None
            if a.__class__ is ndarray and a.shape == (2,) and a.dtype.char in "efd":
                a_r, a_l = a.tolist()
            else:
                try:
                    arr = np.asarray(a, dtype=float)
                except (TypeError, ValueError):
                    raise ValueError(f"actions[{name!r}]: {a!r} is not numeric; expected shape "
                                     f"(2,) in [-1, 1]") from None
                if arr.shape != (2,):
                    raise ValueError(f"actions[{name!r}]: shape {arr.shape}, expected shape "
                                     f"(2,) with values in [-1, 1] (right, left wheel torque)")
                a_r, a_l = arr.tolist()
            if not (-1.0 <= a_r <= 1.0 and -1.0 <= a_l <= 1.0):  # NaN fails the comparisons
                if first_bad is None and not (isfinite(a_r) and isfinite(a_l)):
                    first_bad = name
                # np.clip(a, -1, 1) on Python floats (the same values)
                a_r = -1.0 if a_r < -1.0 else 1.0 if a_r > 1.0 else a_r
                a_l = -1.0 if a_l < -1.0 else 1.0 if a_l > 1.0 else a_l
            out[name] = (a_r * tau_max, a_l * tau_max)  # tau = a * tau_max (N m)
        if first_bad is not None:
            raise ValueError(f"actions[{first_bad!r}]: {actions[first_bad]!r} contains NaN or "
                             f"inf; expected finite values of shape (2,) in [-1, 1]")
        return out

    def _poses(self) -> dict[str, np.ndarray]:
        return dict(zip(self.world.names, self.world.states().poses, strict=True))

    def _record_trails(self) -> None:
        for n, q in self._poses().items():
            self._trails[n].append((float(q[0]), float(q[1])))

    def _render_info(self) -> dict:
        return {
            "followers": self.possible_agents,
            "leader": "leader",
            "poses": self._poses(),
            "waypoints": dict(zip(self.possible_agents, self._task.waypoints, strict=True)),
            "specs": self._specs,
            "trails": self._trails,
            "time": float(self.world.t),
            "cycle": self._cycle,
        }
