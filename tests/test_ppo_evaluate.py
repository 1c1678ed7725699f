"""``train.ppo.evaluate`` against a stub model and a stub env with known per-seed returns.

The stub env pays ``seed + 0.1 * action`` per step to every agent for ``2 + seed % 3`` steps,
where ``action`` is the first entry of the agent's action; agent ``k`` is paid ``k`` extra per
step. The stub model acts ``1.0`` when asked for its deterministic action and ``-5.0``
otherwise. So every episode's return is known in closed form, and a stochastic evaluation, a
reused or shifted seed, a wrong average or a lost step changes the numbers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from formation_marl.train.ppo import evaluate

AGENTS = ("a0", "a1", "a2")


class StubEnv:
    """A minimal PettingZoo-parallel-style env whose returns depend only on seed and action."""

    def __init__(self):
        self.seeds: list = []
        self.agents: list[str] = []
        self.closed = False

    def reset(self, seed=None, options=None):
        self.seeds.append(seed)
        self.seed, self.t = seed, 0
        self.length = 2 + seed % 3
        self.agents = list(AGENTS)
        return self._obs(), {a: {} for a in AGENTS}

    def _obs(self):
        return {a: np.array([self.seed, self.t, k], np.float32) for k, a in enumerate(AGENTS)}

    def step(self, actions):
        assert set(actions) == set(self.agents)
        self.t += 1
        rewards = {a: self.seed + 0.1 * float(actions[a][0]) + k for k, a in enumerate(AGENTS)}
        done = self.t >= self.length
        flags = dict.fromkeys(AGENTS, done)
        if done:
            self.agents = []
        return self._obs(), rewards, dict.fromkeys(AGENTS, False), flags, {a: {} for a in AGENTS}

    def close(self):
        self.closed = True


class StubModel:
    """SB3-style ``predict(batch, deterministic)``; records what it was asked."""

    def __init__(self):
        self.calls: list[tuple[int, bool]] = []

    def predict(self, obs, deterministic=False):
        obs = np.asarray(obs)
        assert obs.shape == (len(AGENTS), 3)  # one row per agent, in agent order
        assert obs[:, 2].tolist() == list(range(len(AGENTS)))
        self.calls.append((len(obs), deterministic))
        value = 1.0 if deterministic else -5.0
        return np.full((len(obs), 2), value, np.float32), None


def expected_return(seed: int) -> float:
    """Team return per follower: mean over agents of sum over steps (agent k earns k more)."""
    length = 2 + seed % 3
    per_agent = [length * (seed + 0.1 * 1.0 + k) for k in range(len(AGENTS))]
    return sum(per_agent) / len(per_agent)


@pytest.mark.parametrize("seed, episodes", [(0, 1), (7, 4), (100, 5)])
def test_returns_are_the_known_per_seed_returns(seed, episodes):
    envs = []

    def env_fn():
        envs.append(StubEnv())
        return envs[-1]

    model = StubModel()
    out = evaluate(model, env_fn, episodes, seed=seed)
    want = [expected_return(seed + k) for k in range(episodes)]
    assert out["returns"] == pytest.approx(want, rel=1e-12)
    assert out["mean_return"] == pytest.approx(float(np.mean(want)), rel=1e-12)
    assert out["std_return"] == pytest.approx(float(np.std(want)), rel=1e-12, abs=1e-12)
    lengths = [2 + (seed + k) % 3 for k in range(episodes)]
    assert out["mean_length"] == pytest.approx(float(np.mean(lengths)))
    assert out["episodes"] == episodes and out["seed"] == seed
    # one env, episode k reset with seed + k: every episode its own seed, none reused
    assert len(envs) == 1 and envs[0].seeds == [seed + k for k in range(episodes)]
    assert envs[0].closed
    # deterministic actions only, one batched call per step
    assert model.calls == [(len(AGENTS), True)] * sum(lengths)


def test_a_stochastic_policy_would_change_the_returns():
    """The stub's non-deterministic action really moves the return (the test above has
    power): with deterministic=False every step would pay 0.6 less."""
    env = StubEnv()
    obs, _ = env.reset(seed=3)
    total = 0.0
    while env.agents:
        obs, rewards, *_ = env.step({a: np.array([-5.0, 0.0]) for a in env.agents})
        total += np.mean(list(rewards.values()))
    assert not math.isclose(total, expected_return(3))


def test_bad_episode_count_is_rejected_before_any_env_is_built():
    built = []
    with pytest.raises(ValueError, match="episodes"):
        evaluate(StubModel(), lambda: built.append(1), 0)
    assert not built


def test_env_is_closed_when_the_model_fails():
    env = StubEnv()

    class Broken(StubModel):
        def predict(self, obs, deterministic=False):
            raise RuntimeError("boom")

    with pytest.raises(RuntimeError, match="boom"):
        evaluate(Broken(), lambda: env, 2)
    assert env.closed


def test_real_env_episode_k_is_the_rollout_of_seed_plus_k():
    """On formation_v0 with disturbances (so seeds matter): each returned episode equals a
    hand-rolled episode reset with seed + k, and the episodes differ."""
    from formation_marl.envs.formation_v0 import parallel_env

    def env_fn():
        return parallel_env(scenario="paper_static", max_cycles=15,
                            **{"disturbance.max_torque": 3.0, "seed_jitter": 0.1})

    class Zero:
        def predict(self, obs, deterministic=False):
            assert deterministic
            return np.zeros((len(obs), 2), np.float32), None

    out = evaluate(Zero(), env_fn, 3, seed=11)
    for k, got in enumerate(out["returns"]):
        env = env_fn()
        env.reset(seed=11 + k)
        total = dict.fromkeys(env.possible_agents, 0.0)
        while env.agents:
            _, rewards, *_ = env.step({a: np.zeros(2, np.float32) for a in env.agents})
            for a, r in rewards.items():
                total[a] += r
        assert got == pytest.approx(float(np.mean(list(total.values()))), rel=1e-12)
    assert len(set(out["returns"])) == 3
    assert out["mean_length"] == 15.0
