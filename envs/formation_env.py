"""``formation_v0``: leader-follower formation control among obstacles as a PettingZoo env.

A thin adapter over the physics :class:`formation_marl.sim.world.World`: it validates actions,
maps them to wheel torques, builds observations / rewards / infos from the World's public
accessors and the paper's formation math (:mod:`formation_marl.core.formation`, eq. (8);
:func:`formation_marl.core.controllers.kinematic_error`, eq. (24)). The docstring of
:class:`FormationEnv` is the specification; ``tests/test_env_docs.py`` checks its observation
table against the real observation spaces.
"""

from __future__ import annotations

import dataclasses
import os
import struct
from collections.abc import Mapping
from math import atan2, cos, floor, hypot, isfinite, sin
from typing import Any

import gymnasium
import numpy as np
from pettingzoo import ParallelEnv

from formation_marl.core.angles import TWO_PI, wrap_angle_scalar
from formation_marl.envs.spec import AgentSpec, ObsSlices
from formation_marl.sim.config import check_seed

#: Observation clip of body-frame positions (waypoint error, neighbour offsets), m.
POS_CLIP_M = 10.0
#: Observation clip of the waypoint velocity, as a multiple of the follower's (v_max, w_max).
WAYPOINT_VEL_CLIP = 2.0
#: Reward term names, in the order they are summed.
REWARD_TERMS = ("formation", "collision", "intrusion", "effort")
#: Observation block names, in layout order.
OBS_BLOCKS = ("ranges", "error", "waypoint_velocity", "wheel_velocity", "comms", "neighbours")

#: Up to this many followers the neighbour block is built with Python floats (bit-identical
#: to the numpy form, cheaper for small teams).
_SCALAR_NEIGHBOURS_MAX = 6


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
      world and training sees a different one every episode. Agents and spaces never change;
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
        self.scenario = _resolve_scenario(scenario, overrides, max_cycles)
        cfg = self.scenario
        self.max_cycles = int(cfg.max_cycles)

        # A probe World (never stepped) gives the authoritative names and ray geometry.
        probe = _make_world(cfg, np.random.default_rng(0))
        self.possible_agents = list(probe.followers)
        self.agents: list[str] = []
        self._leader_name = probe.names[0]  # the root leader, "leader"
        self.dt = float(cfg.control_dt)
        self.reward_weights = _reward_weights(cfg)  # name -> weight (read, do not modify)
        self._w = tuple(self.reward_weights[k] for k in REWARD_TERMS)

        F = len(self.possible_agents)
        n_rays = len(probe.ray_angles)
        self.obs_slices = ObsSlices(_layout(n_rays, F))
        self._obs_size = self.obs_slices["neighbours"].stop
        self._specs = {name: self._build_spec(name, i, probe) for i, name in
                       enumerate(self.possible_agents)}
        self._build_spaces()
        self._build_arrays()

        self.world = None
        self._rng: np.random.Generator | None = None
        self._renderer = None
        self._trails: dict[str, list] | None = None

    # ------------------------------------------------------------------ construction
    def _build_spec(self, name: str, index: int, probe) -> AgentSpec:
        cfg = self.scenario
        fc = cfg.followers[index]
        return AgentSpec(
            agent=name,
            robot=cfg.robot.robot_params(),
            dt=self.dt,
            tau_max=float(cfg.robot.tau_max),
            v_max=float(fc.v_max),
            w_max=float(fc.w_max),
            ray_angles=tuple(float(a) for a in probe.ray_angles),
            r_d=float(cfg.sensor.max_range),
            r_p=float(fc.r_p),
            r_s=float(fc.r_s),
            leader=str(fc.leader),
            l=float(fc.l),
            beta=float(fc.beta),
            comms_range=float(cfg.comms.range_m),
            body_radius=float(cfg.robot.body_radius),
            obstacle_radius=_obstacle_radius_hint(cfg),
            neighbours=tuple(a for a in self.possible_agents if a != name),
            obs_slices=self.obs_slices,
            obs_size=self._obs_size,
        )

    def _build_spaces(self) -> None:
        F = len(self.possible_agents)
        lo, hi = _obs_bounds([self._specs[a] for a in self.possible_agents], F)
        self._action_spaces = {}
        self._obs_spaces = {}
        for name in self.possible_agents:
            self._obs_spaces[name] = gymnasium.spaces.Box(lo.copy(), hi.copy(), dtype=np.float32)
            self._action_spaces[name] = gymnasium.spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        # float64 copies of the float32 bounds: clipping in float64 then casting stays inside.
        self._lo = np.tile(lo.astype(np.float64), (F, 1))
        self._hi = np.tile(hi.astype(np.float64), (F, 1))
        self.state_space = gymnasium.spaces.Box(
            np.concatenate([*([lo] * F), np.zeros(1, np.float32)]),
            np.concatenate([*([hi] * F), np.ones(1, np.float32)]), dtype=np.float32)

    def _build_arrays(self) -> None:
        """Per-follower constants as Python lists (scalar hot path) and numpy buffers."""
        F = len(self.possible_agents)
        specs = [self._specs[a] for a in self.possible_agents]
        self._tau_max_l = [s.tau_max for s in specs]
        self._all_false = dict.fromkeys(self.possible_agents, False)
        self._inv_rd = np.array([1.0 / s.r_d for s in specs])[:, None]
        self._comms_r2 = np.array([s.comms_range ** 2 for s in specs])[:, None]
        self._comms_r2_l = self._comms_r2[:, 0].tolist()
        self._robot_names = (self._leader_name, *self.possible_agents)
        # per follower: (leader row in poses(_robot_names), l, beta, l sin(beta)) for eq. (8),
        # (21)-(23), and (l, r_p, body_radius, 1 / (2 tau_max^2)) for the reward terms
        self._formation_consts = [(self._robot_names.index(s.leader), s.l, s.beta,
                                   s.l * sin(s.beta)) for s in specs]
        self._reward_consts = [(s.l, s.r_p, s.body_radius, 1.0 / (2.0 * s.tau_max ** 2))
                               for s in specs]
        robot = specs[0].robot
        self._b, self._inv_r = robot.b, 1.0 / robot.r
        # flat (i, j) indices into an (F, F) plane of the pairs i != j, i major, j in
        # possible_agents order: the neighbour order of every follower
        self._nb_flat = np.array([i * F + j for i in range(F) for j in range(F) if j != i],
                                 dtype=np.intp)
        self._nb_planes = np.zeros((4, F, F))
        self._obs = np.zeros((F, self._obs_size))
        sl = self.obs_slices
        # ranges first, then error, waypoint_velocity, wheel_velocity, comms (one 8-wide
        # block) and neighbours: everything after the ranges is written in one assignment
        assert sl["ranges"].start == 0 and sl["error"].start == sl["ranges"].stop
        assert sl["neighbours"].start == sl["comms"].stop == sl["error"].start + 8
        self._obs_ranges = self._obs[:, sl["ranges"]]  # views into the float64 work buffer
        self._obs_rest = self._obs[:, sl["ranges"].stop:]
        self._obs_mid = self._obs[:, sl["error"].start:sl["comms"].stop]
        self._obs_nb = self._obs[:, sl["neighbours"]]
        # The block after the ranges is written from Python floats with struct.pack_into (the
        # exact float64 bits, no numpy sequence coercion): byte offset of each follower's block.
        n_rest = self._obs_size - sl["ranges"].stop
        self._pack_rest = struct.Struct(f"{n_rest}d").pack_into
        self._rest_offsets = [(i * self._obs_size + sl["ranges"].stop) * 8 for i in range(F)]
        # infos arrays of every follower from two packed float64 buffers per step:
        # (3 F, 3) rows pose_i, true waypoint_i, leader pose (one copy per follower) and
        # (2 F, 2) rows wheel_velocity_i, torque_i
        self._pack_infos3 = struct.Struct(f"{9 * F}d").pack_into
        self._pack_infos2 = struct.Struct(f"{4 * F}d").pack_into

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

    def _resample_scenario(self, world_seed: int) -> None:
        """``resample_world``: a new generator world; spaces stay, specs are rebuilt."""
        cfg = _resolve_scenario(self._sampler(world_seed), {}, self._max_cycles_arg)
        old_specs = self._specs
        self.scenario = cfg
        probe = _make_world(cfg, np.random.default_rng(0))
        if list(probe.followers) != self.possible_agents or len(probe.ray_angles) != len(
                old_specs[self.possible_agents[0]].ray_angles):
            raise RuntimeError("resample_world: the generator changed the agents or the sensor")
        self._specs = {name: self._build_spec(name, i, probe) for i, name in
                       enumerate(self.possible_agents)}
        lo, hi = _obs_bounds([self._specs[a] for a in self.possible_agents],
                             len(self.possible_agents))
        space = self._obs_spaces[self.possible_agents[0]]
        if not (np.array_equal(lo, space.low) and np.array_equal(hi, space.high)):
            raise RuntimeError("resample_world: the generator changed the observation bounds")
        self.max_cycles = int(cfg.max_cycles)
        self._build_arrays()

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
        if self._sampler is not None:
            self._resample_scenario(int(self._rng.integers(0, 2 ** 31 - 1)))
        self.world = _make_world(self.scenario, self._rng)
        if self.world.names != self._robot_names:  # robot_states() rows are in names order
            raise RuntimeError(f"formation_v0: world robots {self.world.names} differ from "
                               f"the env's {self._robot_names}")
        self.agents = list(self.possible_agents)
        F = len(self.possible_agents)
        self._cycle = 0
        self._path = [0.0] * F
        self._held_wp_l = [(0.0, 0.0, 0.0)] * F
        self._held_wpv_l = [(0.0, 0.0)] * F
        self._prev_q = None
        self._read_world(first=True)
        obs = self._make_obs()
        infos = self._make_infos([dict.fromkeys(REWARD_TERMS, 0.0) for _ in range(F)],
                                 [False] * F)
        if self.render_mode is not None:
            self._trails = {n: [] for n in self.world.names}
            self._record_trails()
            if self.render_mode == "human" and not self._replaying:
                self.render()
        return obs, infos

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
        self._read_world(first=False)

        collided = self._readout.collided
        rewards = dict(zip(names, self._rewards, strict=False))
        terminated = bool(self.scenario.terminate_on_collision and any(collided))
        truncated = (not terminated) and self._cycle >= self.max_cycles
        obs = self._make_obs()
        infos = self._make_infos(self._terms, collided)
        all_false = self._all_false  # agent -> False (a copy per dict: callers may mutate)
        terminations = dict.fromkeys(names, True) if terminated else all_false.copy()
        truncations = dict.fromkeys(names, True) if truncated else all_false.copy()
        if terminated or truncated:
            self.agents = []
        if self.render_mode is not None:
            self._record_trails()
            if self.render_mode == "human" and not self._replaying:
                self.render()
        return obs, rewards, terminations, truncations, infos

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
        for name, tau_max in zip(self.possible_agents, self._tau_max_l, strict=False):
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

    def _read_world(self, first: bool) -> None:
        """Pull everything the step needs from the World (one call per accessor and robot) and
        evaluate eqs. (8), (21)-(23) and (24) for every follower.

        Per-follower scalar math uses :mod:`math` on Python floats: on these tiny sizes one
        numpy ufunc call costs more than the whole scalar expression. The formulas are those
        of :mod:`formation_marl.core.formation` and
        :func:`formation_marl.core.controllers.kinematic_error`; ``tests/test_env_behaviour.py``
        checks the results against those functions.
        """
        world = self.world
        names = self.possible_agents
        F = len(names)
        q, vw = world.robot_states()  # rows in world.names order == self._robot_names
        readout = world.follower_readout()  # comms, torques, clearances, contacts
        comms = [True] * F if first else readout.comms
        torque, clear, collided = readout.torque, readout.clearance, readout.collided
        held_wp, held_wpv = self._held_wp_l, self._held_wpv_l
        b_r, inv_r, wrap = self._b, self._inv_r, _wrap
        w_f, w_c, w_i, w_e = self._w
        prev, path = self._prev_q, self._path
        wp_true, e_d, e_b, mid, rewards, terms = [], [], [], [], [], []
        poses, waypoints, wheels_torques = [], [], []  # flat float args of the infos arrays
        for i, ((k, l, beta, l_sin_beta), (_, r_p, body_radius, inv_2tau2)) in enumerate(
                zip(self._formation_consts, self._reward_consts, strict=False)):
            xl, yl, thl = q[k]
            x, y, th = pose = q[i + 1]
            a = beta + thl
            wp = (xl - l * cos(a), yl - l * sin(a), wrap(thl))  # eq. (8)
            wp_true.append(wp)
            dx, dy = xl - x, yl - y
            ed = hypot(dx, dy) - l
            eb = wrap(wrap(atan2(dy, dx) - thl) - beta)
            e_d.append(ed)
            e_b.append(eb)
            up = comms[i]
            if up:
                held_wp[i] = wp
                v_l, w_l = vw[k]
                held_wpv[i] = (v_l + l_sin_beta * w_l, w_l)  # eqs. (21)-(23)
            hx, hy, hth = held_wp[i]
            c, s = cos(th), sin(th)
            ex, ey = hx - x, hy - y
            v, w = vw[i + 1]
            hv, hw = held_wpv[i]
            w_r, w_lw = (v + b_r * w) * inv_r, (v - b_r * w) * inv_r  # wheel speeds, eq. (2)
            # E_q of eq. (24), waypoint inputs, wheel speeds, comms flag
            mid.append((c * ex + s * ey, -s * ex + c * ey, wrap(hth - th), hv, hw, w_r, w_lw,
                        1.0 if up else 0.0))
            t_r, t_l = tq = torque[i]
            poses += pose
            waypoints += wp
            wheels_torques += (w_r, w_lw, *tq)
            if prev is not None:
                px, py, _ = prev[i + 1]
                path[i] += hypot(x - px, y - py)
            if not first:
                # unweighted reward terms (class docstring)
                formation = -(abs(ed) + l * abs(eb))
                collision = -1.0 if collided[i] else 0.0
                # distance from M (the sensor origin) to the nearest obstacle / wall surface
                intrusion = min(0.0, clear[i] + body_radius - r_p) / r_p
                effort = 0.0 - (t_r * t_r + t_l * t_l) * inv_2tau2
                terms.append({"formation": formation, "collision": collision,
                              "intrusion": intrusion, "effort": effort})
                rewards.append(w_f * formation + w_c * collision + w_i * intrusion
                               + w_e * effort)
        # Fresh arrays each step whose rows are the infos' arrays: P3 rows 0 : F the
        # followers' poses (also the neighbour block's headings), F : 2 F the true waypoints,
        # 2 F : 3 F the leader pose (one copy per follower); P2 rows 2 i, 2 i + 1 follower i's
        # wheel speeds and applied torque.
        P3 = np.empty((3 * F, 3))
        self._pack_infos3(P3, 0, *poses, *waypoints, *(q[0] * F))
        P2 = np.empty((2 * F, 2))
        self._pack_infos2(P2, 0, *wheels_torques)
        self._P3, self._P2, self._q, self._mid = P3, P2, q, mid
        self._comms = comms
        self._wp_true, self._e_d, self._e_b = wp_true, e_d, e_b
        self._rewards, self._terms = rewards, terms
        self._clear = clear
        self._readout = readout
        self._prev_q = q
        if self.render_mode is not None:
            self._poses = dict(zip(self._robot_names, np.array(q), strict=True))

    def _make_obs(self) -> dict[str, np.ndarray]:
        """Observations of every follower (class docstring) as rows of one fresh float32 array.

        Built in the reused float64 buffer ``_obs``, clipped there in float64, then cast: the
        ranges by one numpy multiply, the rest of each row (8-wide block and neighbours) from
        Python floats with one ``struct.pack_into`` per follower (the exact float64 bits)."""
        names = self.possible_agents
        F = len(names)
        buf = self._obs
        np.multiply(self.world.scans(names), self._inv_rd, out=self._obs_ranges)
        mid = self._mid
        if F <= _SCALAR_NEIGHBOURS_MAX:
            if F == 1:
                rows = mid
            else:
                th = self._P3[:F, 2]  # the followers' headings
                rows = self._neighbour_rows(self._q[1:], np.cos(th).tolist(),
                                            np.sin(th).tolist(), mid)
            pack = self._pack_rest
            for off, row in zip(self._rest_offsets, rows, strict=False):
                pack(buf, off, *row)
        else:
            self._obs_mid[:] = mid
            self._obs_nb[:] = self._neighbours_numpy(self._P3[:F])
        # np.clip(buf, lo, hi) (NaN propagates through both), without clip's dispatch overhead
        np.minimum(np.maximum(buf, self._lo, out=buf), self._hi, out=buf)
        # The World raises on a non-finite state; belt and braces. After the clip every entry
        # is NaN or inside the finite bounds, so the dot product (one BLAS call, cheaper than
        # a sum) is finite unless some entry is NaN.
        if not isfinite(_vdot(buf, buf)):
            bad = self.possible_agents[int(np.flatnonzero(~np.isfinite(buf).all(axis=1))[0])]
            raise FloatingPointError(f"formation_v0: non-finite observation for {bad!r} at "
                                     f"t = {self.world.t:.3f} s")
        obs32 = buf.astype(np.float32)  # a fresh array each step: rows are the observations
        self._obs32 = obs32
        return dict(zip(names, obs32, strict=False))

    def _neighbours_numpy(self, P: np.ndarray) -> np.ndarray:
        """``neighbours`` block (class docstring) of every follower, ``(F, 4 (F - 1))``, from
        the followers' poses ``P`` (``(F, 3)``: x, y, theta).

        Built as four contiguous ``(F, F)`` planes ``(dx, dy, dtheta, present)[i, j]`` (pair
        ``i`` observes ``j``), then the off-diagonal pairs are gathered with one ``take``."""
        F = len(P)
        x, y, th = P[:, 0], P[:, 1], P[:, 2]
        c = np.cos(th)[:, None]
        s = np.sin(th)[:, None]
        dx = x[None, :] - x[:, None]  # world offset p_j - p_i
        dy = y[None, :] - y[:, None]
        nb = self._nb_planes  # (4, F, F)
        np.add(c * dx, s * dy, out=nb[0])  # rotated into follower i's body frame
        np.subtract(c * dy, s * dx, out=nb[1])
        dth = th[None, :] - th[:, None]  # in (-2 pi, 2 pi): one wrap step
        np.subtract(dth, TWO_PI * np.floor((dth + np.pi) / TWO_PI), out=nb[2])
        present = (dx * dx + dy * dy) <= self._comms_r2
        nb[3] = present
        nb *= present
        out = np.take(nb.reshape(4, F * F), self._nb_flat, axis=1)  # (4, F (F - 1))
        return out.T.reshape(F, -1)

    def _neighbours_scalar(self, P: np.ndarray) -> list[list[float]]:
        """:meth:`_neighbours_numpy` on Python floats (few followers: cheaper than numpy).

        The same IEEE operations in the same order, the headings' cos/sin from the same numpy
        call, and absent neighbours multiplied by 0.0 (keeping the sign of zero), so the
        values are bit-identical."""
        th = P[:, 2]
        return self._neighbour_rows(P.tolist(), np.cos(th).tolist(), np.sin(th).tolist(),
                                    [()] * len(P))

    def _neighbour_rows(self, q, cs: list[float], sn: list[float], heads) -> list[list[float]]:
        """Row ``i``: ``heads[i]`` followed by follower ``i``'s neighbour block, from the
        followers' poses ``q`` (x, y, theta) and the headings' cos ``cs`` / sin ``sn``."""
        r2 = self._comms_r2_l
        pi, two_pi = np.pi, TWO_PI
        out = []
        for i, (xi, yi, ti) in enumerate(q):
            c, s, r2i = cs[i], sn[i], r2[i]
            row = [*heads[i]]
            for j, (xj, yj, tj) in enumerate(q):
                if j == i:
                    continue
                dx, dy = xj - xi, yj - yi
                dth = tj - ti  # in (-2 pi, 2 pi): one wrap step
                u, v = c * dx + s * dy, c * dy - s * dx
                w = dth - two_pi * floor((dth + pi) / two_pi)
                if dx * dx + dy * dy <= r2i:
                    row += (u, v, w, 1.0)
                else:
                    row += (u * 0.0, v * 0.0, w * 0.0, 0.0)
            out.append(row)
        return out

    def _make_infos(self, terms: list[dict], collided: list[bool]) -> dict[str, dict]:
        t = float(self.world.t)
        names = self.possible_agents
        F = len(names)
        # every array is a row of P3 / P2 (_read_world): rows never overlap, so no two infos
        # arrays share memory, and both are fresh each step
        P3, P2 = self._P3, self._P2
        readout = self._readout
        collisions, nearest = readout.collisions, readout.nearest
        clear = self._clear
        e_d, e_b, path, comms = self._e_d, self._e_b, self._path, self._comms
        infos = {}
        for i, name in enumerate(names):
            infos[name] = {
                "distance_error": e_d[i],
                "bearing_error": e_b[i],
                "min_clearance": clear[i],
                "collision": collided[i],
                "collisions": collisions[i],
                "path_length": path[i],
                "comms": comms[i],
                "reward_terms": terms[i],
                "pose": P3[i],
                "waypoint": P3[F + i],
                "wheel_velocity": P2[2 * i],
                "torque": P2[2 * i + 1],
                "time": t,
                "nearest_obstacle": nearest[i],
                "leader_pose": P3[2 * F + i],
            }
        return infos

    def _record_trails(self) -> None:
        for n, q in self._poses.items():
            self._trails[n].append((float(q[0]), float(q[1])))

    def _render_info(self) -> dict:
        return {
            "followers": self.possible_agents,
            "leader": self._leader_name,
            "poses": self._poses,
            "waypoints": dict(zip(self.possible_agents, self._wp_true, strict=True)),
            "specs": self._specs,
            "trails": self._trails,
            "time": float(self.world.t),
            "cycle": self._cycle,
        }


# ---------------------------------------------------------------------- helpers
_wrap = wrap_angle_scalar
_vdot = np.vdot


def _layout(n_rays: int, n_followers: int) -> dict[str, slice]:
    sizes = {"ranges": n_rays, "error": 3, "waypoint_velocity": 2, "wheel_velocity": 2,
             "comms": 1, "neighbours": 4 * (n_followers - 1)}
    out, start = {}, 0
    for name in OBS_BLOCKS:
        out[name] = slice(start, start + sizes[name])
        start += sizes[name]
    return out


def _obs_bounds(specs: list[AgentSpec], n_followers: int) -> tuple[np.ndarray, np.ndarray]:
    """Observation bounds (float32), identical for every agent (docstring table)."""
    spec = specs[0]
    n = spec.obs_size
    lo = np.zeros(n, dtype=np.float32)
    hi = np.zeros(n, dtype=np.float32)
    sl = spec.obs_slices
    P, pi = POS_CLIP_M, np.pi
    V = max(s.v_max for s in specs)
    W = max(s.w_max for s in specs)
    wc = 2.0 * (V + spec.robot.b * W) / spec.robot.r
    k = WAYPOINT_VEL_CLIP
    lo[sl["ranges"]], hi[sl["ranges"]] = 0.0, 1.0
    lo[sl["error"]], hi[sl["error"]] = (-P, -P, -pi), (P, P, pi)
    lo[sl["waypoint_velocity"]], hi[sl["waypoint_velocity"]] = (-k * V, -k * W), (k * V, k * W)
    lo[sl["wheel_velocity"]], hi[sl["wheel_velocity"]] = (-wc, -wc), (wc, wc)
    lo[sl["comms"]], hi[sl["comms"]] = 0.0, 1.0
    K = n_followers - 1
    lo[sl["neighbours"]] = np.tile([-P, -P, -pi, 0.0], K)
    hi[sl["neighbours"]] = np.tile([P, P, pi, 1.0], K)
    return lo, hi


def _resolve_scenario(scenario: Any, overrides: dict[str, Any], max_cycles: int | None):
    """ScenarioConfig from a name / path / config plus overrides (and ``max_cycles``)."""
    from formation_marl.sim.config import ScenarioConfig

    if isinstance(scenario, ScenarioConfig):
        cfg = scenario.with_overrides(**overrides) if overrides else scenario
    elif isinstance(scenario, (str, os.PathLike)):
        from formation_marl.sim.scenarios import load_scenario

        cfg = load_scenario(scenario, **overrides)
    else:
        raise ValueError(f"scenario: expected a scenario name, a YAML path or a ScenarioConfig, "
                         f"got {type(scenario).__name__} {scenario!r}")
    if max_cycles is not None:
        if isinstance(max_cycles, bool) or not isinstance(max_cycles, (int, np.integer)) \
                or max_cycles < 1:
            raise ValueError(f"max_cycles: {max_cycles!r} must be an integer >= 1")
        if int(max_cycles) != cfg.max_cycles:
            # re-validated: the leader's velocity limits are checked over the new horizon
            cfg = cfg.with_overrides(max_cycles=int(max_cycles))
    return cfg


def _make_world(cfg, rng: np.random.Generator):
    from formation_marl.sim.world import World

    return World(cfg, rng)


def _reward_weights(cfg) -> dict[str, float]:
    rw = dataclasses.asdict(cfg.reward)
    return {k: float(rw[k]) for k in REWARD_TERMS}


def _obstacle_radius_hint(cfg) -> float | None:
    """Largest radius (m) of the scenario's moving circular obstacles, ``None`` if none.

    Paper Section 3.1.2 assumes a moving obstacle is a circle of known radius; this is the
    sensor-model assumption handed to the follower (the largest one when radii differ, which
    is conservative for GOACM's obstacle-centre estimate)."""
    radii = [float(o.radius) for o in cfg.obstacles if o.is_moving and o.shape == "circle"]
    return max(radii) if radii else None
