"""ParallelEnvVecEnv: SB3 VecEnv semantics, parameter-sharing slots, seeding, mixed teams."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium import spaces
from pettingzoo import ParallelEnv

from formation_marl.train.vec_env import AgentEndError, FunctionPolicy, ParallelEnvVecEnv


class ToyParallelEnv(ParallelEnv):
    """Each agent i has a scalar x_i; x_i += 0.1 a_i[0]; reward -x_i^2.

    Observation (float32): [x_i, t / max_cycles, i / n, a_i,prev[1]]. All agents truncate after
    ``max_cycles`` steps; all terminate when any |x_i| > ``x_term``. ``individual_end`` ends
    agent 0 alone after one step (breaks the all-end-together rule on purpose).
    """

    metadata = {"name": "toy_v0", "render_modes": ["rgb_array"]}

    def __init__(self, n_agents=3, max_cycles=5, x_term=10.0, individual_end=False,
                 obs_dim=4, render_mode=None, per_agent_bounds=False, act_high=1.0):
        self.possible_agents = [f"follower_{i}" for i in range(n_agents)]
        self.agents = []
        self.max_cycles = max_cycles
        self.x_term = x_term
        self.individual_end = individual_end
        self.render_mode = render_mode
        self._obs_dim = obs_dim
        self.per_agent_bounds = per_agent_bounds
        self.act_high = act_high
        self._rng = None
        self.reset_seeds = []          # seeds passed to reset, for the tests
        self.last_actions = {}
        self.n_state_calls = 0

    def observation_space(self, agent):
        dim = self._obs_dim + (1 if agent == "follower_1" and self._obs_dim < 0 else 0)
        if self.per_agent_bounds:   # agent i: [-(i+1), i+1] (like per-follower v_max bounds)
            b = 1.0 + self.possible_agents.index(agent)
            return spaces.Box(-b, b, (abs(dim),), np.float32)
        return spaces.Box(-np.inf, np.inf, (abs(dim),), np.float32)

    def action_space(self, agent):
        high = self.act_high if agent == "follower_2" else 1.0
        return spaces.Box(-high, high, (2,), np.float32)

    def _obs(self):
        n = len(self.possible_agents)
        return {a: np.array([self.x[i], self.t / self.max_cycles, i / n, self.prev[i]],
                            dtype=np.float32)
                for i, a in enumerate(self.possible_agents)}

    def reset(self, seed=None, options=None):
        self.reset_seeds.append(seed)
        if seed is not None or self._rng is None:
            self._rng = np.random.default_rng(seed)
        n = len(self.possible_agents)
        self.x = self._rng.uniform(-1.0, 1.0, n)
        if options and "x0" in options:
            self.x[:] = options["x0"]
        self.prev = np.zeros(n)
        self.t = 0
        self.agents = list(self.possible_agents)
        return self._obs(), {a: {"reset": True} for a in self.agents}

    def step(self, actions):
        self.last_actions = {a: np.array(v) for a, v in actions.items()}
        for i, a in enumerate(self.possible_agents):
            self.x[i] += 0.1 * float(actions[a][0])
            self.prev[i] = float(actions[a][1])
        self.t += 1
        obs = self._obs()
        rewards = {a: -float(self.x[i] ** 2) for i, a in enumerate(self.agents)}
        term_all = bool(np.any(np.abs(self.x) > self.x_term))
        trunc_all = (not term_all) and self.t >= self.max_cycles
        terms = dict.fromkeys(self.agents, term_all)
        truncs = dict.fromkeys(self.agents, trunc_all)
        if self.individual_end:
            terms["follower_0"] = True
        infos = {a: {"x": float(self.x[i])} for i, a in enumerate(self.agents)}
        if term_all or trunc_all:
            self.agents = []
        return obs, rewards, terms, truncs, infos

    def state(self):
        self.n_state_calls += 1
        return np.concatenate([self.x, [self.t]]).astype(np.float32)

    def render(self):
        return np.full((4, 6, 3), int(self.t), dtype=np.uint8)


def make_vec(n_envs=2, **kw):
    return ParallelEnvVecEnv(lambda: ToyParallelEnv(**kw), n_envs)


def test_spaces_and_slot_layout():
    venv = make_vec(n_envs=2)
    assert venv.num_envs == 6 and venv.n_agents == 3 and venv.n_copies == 2
    assert venv.observation_space == spaces.Box(-np.inf, np.inf, (4,), np.float32)
    assert venv.action_space.shape == (2,)
    assert [venv.copy_of_slot(s) for s in range(6)] == [0, 0, 0, 1, 1, 1]
    assert [venv.agent_of_slot(s) for s in range(6)] == ["follower_0", "follower_1",
                                                          "follower_2"] * 2
    assert venv.seed(7) == [7, 7, 7, 8, 8, 8]
    obs = venv.reset()
    assert obs.shape == (6, 4) and obs.dtype == np.float32
    # copy i reset with seed 7 + i exactly: compare with a directly seeded env
    for copy in range(2):
        ref, _ = ToyParallelEnv().reset(seed=7 + copy)
        for j, a in enumerate(venv.agents):
            np.testing.assert_array_equal(obs[3 * copy + j], ref[a])
    # agent-index feature sits in the right slot
    np.testing.assert_allclose(obs[:, 2], [0, 1 / 3, 2 / 3] * 2, rtol=1e-6)
    assert venv.reset_infos[4] == {"reset": True}


def test_observation_space_is_envelope_of_agent_bounds():
    venv = make_vec(n_envs=2, per_agent_bounds=True)
    np.testing.assert_array_equal(venv.observation_space.low, np.full(4, -3.0, np.float32))
    np.testing.assert_array_equal(venv.observation_space.high, np.full(4, 3.0, np.float32))


def test_step_routes_actions_and_rewards_per_slot():
    venv = make_vec(n_envs=2)
    venv.seed(0)
    obs0 = venv.reset()
    actions = np.zeros((6, 2), np.float32)
    actions[:, 0] = np.linspace(-1, 1, 6)
    obs, rew, done, infos = venv.step(actions)
    assert not done.any()
    np.testing.assert_allclose(obs[:, 0], obs0[:, 0] + 0.1 * actions[:, 0], rtol=1e-6)
    np.testing.assert_allclose(rew, -obs[:, 0].astype(np.float64) ** 2, rtol=1e-5)
    assert [i["x"] for i in infos] == pytest.approx(obs[:, 0].tolist(), rel=1e-6)
    env1 = venv.envs[1]
    np.testing.assert_array_equal(env1.last_actions["follower_2"], actions[5])


def test_auto_reset_truncation_terminal_observation():
    venv = make_vec(n_envs=2, max_cycles=3)
    venv.seed(3)
    venv.reset()
    act = np.full((6, 2), 0.5, np.float32)
    for _ in range(2):
        _, _, done, infos = venv.step(act)
        assert not done.any() and all("terminal_observation" not in i for i in infos)
    obs, _, done, infos = venv.step(act)
    assert done.all()
    for s, info in enumerate(infos):
        assert info["TimeLimit.truncated"] is True
        term_obs = info["terminal_observation"]
        assert term_obs.dtype == np.float32 and term_obs[1] == pytest.approx(1.0)  # t = T
        assert obs[s, 1] == 0.0                                  # already the next episode
        assert obs[s, 3] == 0.0 and term_obs[3] == pytest.approx(0.5)
    # the auto-reset got an explicit (derived) seed, not None and not the first seed again
    seeds = venv.envs[0].reset_seeds
    assert seeds[0] == 3 and seeds[1] is not None and seeds[1] != 3


def test_termination_is_not_flagged_as_truncation():
    venv = make_vec(n_envs=1, x_term=0.05, max_cycles=100)
    venv.set_options({"x0": 0.0})
    venv.reset()
    _, _, done, infos = venv.step(np.ones((3, 2), np.float32))  # x = 0.1 > x_term
    assert done.all()
    assert all(i["TimeLimit.truncated"] is False for i in infos)
    assert all(i["terminal_observation"][0] == pytest.approx(0.1) for i in infos)


def _stream(seed, n_steps=12, n_envs=2):
    venv = make_vec(n_envs=n_envs, max_cycles=4)
    venv.seed(seed)
    out = [venv.reset()]
    rng = np.random.default_rng(123)
    for _ in range(n_steps):
        obs, rew, done, _ = venv.step(rng.uniform(-1, 1, (venv.num_envs, 2)).astype(np.float32))
        out += [obs, rew, done.astype(np.float32)]
    return out


def test_seeding_reproducible_across_episodes_and_seed_sensitive():
    a, b, c = _stream(11), _stream(11), _stream(12)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not np.array_equal(a[0], c[0])
    # episodes 2 and 3 (after auto-resets) are reproducible and differ from episode 1
    assert not np.array_equal(a[0][:, 0], a[-3][:, 0])


def test_unseeded_reset_passes_none():
    venv = make_vec(n_envs=1)
    venv.reset()
    assert venv.envs[0].reset_seeds == [None]
    venv.seed(4)
    venv.reset()
    venv.reset()
    assert venv.envs[0].reset_seeds[1] == 4 and venv.envs[0].reset_seeds[2] not in (None, 4)


def test_individual_agent_end_raises():
    venv = make_vec(n_envs=1, individual_end=True)
    venv.reset()
    with pytest.raises(AgentEndError, match="follower_0"):
        venv.step(np.zeros((3, 2), np.float32))


def test_bad_construction_and_use():
    with pytest.raises(ValueError, match="parameter sharing"):
        ParallelEnvVecEnv(lambda: ToyParallelEnv(obs_dim=-4), 1)  # follower_1 obs differs
    with pytest.raises(ValueError, match="identical action spaces"):
        make_vec(n_envs=1, act_high=2.0)
    with pytest.raises(ValueError, match="n_envs"):
        make_vec(n_envs=0)
    with pytest.raises(ValueError, match="controlled_agents"):
        ParallelEnvVecEnv(ToyParallelEnv, 1, controlled_agents=["nobody"])
    with pytest.raises(ValueError, match="fixed_policy_fn"):
        ParallelEnvVecEnv(ToyParallelEnv, 1, controlled_agents=["follower_1"])
    venv = make_vec(n_envs=1)
    with pytest.raises(RuntimeError, match="before reset"):
        venv.step(np.zeros((3, 2), np.float32))
    venv.reset()
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((2, 2), np.float32))


def test_mixed_team_fixed_policy_drives_other_agents():
    fixed = FunctionPolicy({"follower_0": lambda o: np.array([1.0, -0.25], np.float32),
                            "follower_2": lambda o: np.array([-1.0, 0.75], np.float32)})
    venv = ParallelEnvVecEnv(lambda: ToyParallelEnv(max_cycles=2), 2,
                             controlled_agents=["follower_1"],
                             fixed_policy_fn=lambda env, agents: fixed)
    assert venv.num_envs == 2 and venv.agents == ["follower_1"]
    assert venv.fixed_agents == ["follower_0", "follower_2"]
    venv.seed(0)
    obs = venv.reset()
    np.testing.assert_allclose(obs[:, 2], 1 / 3, rtol=1e-6)   # only follower_1 slots
    venv.step(np.array([[0.5, 0.0], [0.3, 0.0]], np.float32))
    last = venv.envs[1].last_actions
    np.testing.assert_array_equal(last["follower_0"], [1.0, -0.25])
    np.testing.assert_array_equal(last["follower_2"], [-1.0, 0.75])
    np.testing.assert_allclose(last["follower_1"], [0.3, 0.0])
    _, _, done, _ = venv.step(np.zeros((2, 2), np.float32))
    assert done.all()


def test_attr_method_render_and_state():
    venv = make_vec(n_envs=2, render_mode="rgb_array")
    assert venv.render_mode == "rgb_array"
    venv.seed(0)
    venv.reset()
    assert venv.get_attr("max_cycles") == [5] * 6
    venv.set_attr("max_cycles", 9, indices=[4])
    assert venv.get_attr("max_cycles") == [5, 5, 5, 9, 9, 9]
    venv.env_method("state", indices=[0, 1, 2, 3])
    assert [e.n_state_calls for e in venv.envs] == [1, 1]    # once per copy, not per slot
    assert venv.states().shape == (2, 4)
    assert venv.env_is_wrapped(ToyParallelEnv) == [True] * 6
    assert len(venv.get_images()) == 2
    assert venv.render().shape[2] == 3
    with pytest.raises(AttributeError):
        venv.get_attr("no_such_attribute")


def test_sb3_ppo_seed_and_vecmonitor():
    """The SuperSuit failure mode: PPO(seed=0) must seed the VecEnv and learn."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    torch.set_num_threads(1)
    venv = VecMonitor(make_vec(n_envs=2, max_cycles=4))
    model = PPO("MlpPolicy", venv, n_steps=8, batch_size=16, n_epochs=1, seed=0,
                policy_kwargs={"net_arch": [8]}, device="cpu")
    assert venv.unwrapped._seeds == [0, 0, 0, 1, 1, 1]  # set by PPO(seed=0), used by reset
    model.learn(48)
    assert model.num_timesteps == 48
    assert venv.unwrapped.envs[0].reset_seeds[0] == 0
    assert venv.unwrapped.envs[1].reset_seeds[0] == 1
    assert venv.unwrapped._seeds == [None] * 6  # used once
    venv.close()


# ---------------------------------------------------------------- formation_v0 (H4's env)
def _formation_available() -> bool:
    """formation_v0 is part of the package: a broken import must fail, not skip."""
    from formation_marl.envs import formation_v0

    formation_v0.parallel_env().close()
    return True


HAVE_FORMATION = _formation_available()
needs_formation = pytest.mark.skipif(not HAVE_FORMATION, reason="formation_v0 not available")


def _formation_fn(max_cycles=6):
    from formation_marl.envs import formation_v0

    return lambda: formation_v0.parallel_env(max_cycles=max_cycles)


@needs_formation
def test_formation_v0_vec_env_semantics():
    venv = ParallelEnvVecEnv(_formation_fn(max_cycles=4), 2)
    env0 = venv.envs[0]
    assert venv.agents == list(env0.possible_agents)
    assert venv.num_envs == 2 * len(env0.possible_agents)
    assert venv.observation_space.dtype == np.float32
    assert venv.action_space == spaces.Box(-1.0, 1.0, (2,), np.float32)
    venv.seed(5)
    obs = venv.reset()
    assert obs.shape == (venv.num_envs, *venv.observation_space.shape)
    assert np.all(np.isfinite(obs))
    n_slots = venv.num_envs
    steps = 0
    while steps < 4:
        obs, rew, done, infos = venv.step(np.zeros((n_slots, 2), np.float32))
        steps += 1
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(rew))
        if done.any():
            break
    assert done.all(), "an episode ends for every slot of a copy at once, within max_cycles"
    assert infos[0]["TimeLimit.truncated"] == (steps == 4)
    for info in infos:
        assert info["terminal_observation"].shape == venv.observation_space.shape
        assert "distance_error" in info
    assert venv.states().shape[0] == 2
    venv.close()


@needs_formation
def test_formation_v0_seeded_streams():
    def stream(seed):
        venv = ParallelEnvVecEnv(_formation_fn(max_cycles=3), 2)
        venv.seed(seed)
        out = [venv.reset()]
        rng = np.random.default_rng(0)
        for _ in range(5):
            out.append(venv.step(rng.uniform(-1, 1, (venv.num_envs, 2)).astype(np.float32))[0])
        venv.close()
        return out

    a, b = stream(1), stream(1)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


@needs_formation
def test_formation_v0_mixed_team_with_baseline_policy():
    """Only follower_1 learns; follower_0 is driven by the baselines' zero-torque floor."""
    from formation_marl.baselines import make_policy

    venv = ParallelEnvVecEnv(_formation_fn(max_cycles=3), 2, controlled_agents=["follower_1"],
                             fixed_policy_fn=lambda env, agents: make_policy("zero", env, agents))
    assert venv.num_envs == 2 and venv.fixed_agents == ["follower_0"]
    venv.seed(0)
    venv.reset()
    tau_max = venv.envs[0].agent_spec("follower_1").tau_max
    _, _, done, infos = venv.step(np.ones((2, 2), np.float32))
    assert not done.any()
    for copy in range(2):   # applied torques (N m): learner's action * tau_max, fixed agent 0
        np.testing.assert_allclose(infos[copy]["torque"], [tau_max, tau_max])
        np.testing.assert_allclose(venv._fixed_infos[copy]["follower_0"]["torque"], [0.0, 0.0])
    for _ in range(2):
        obs, _, done, _ = venv.step(np.ones((2, 2), np.float32))
    assert done.all() and np.all(np.isfinite(obs))
