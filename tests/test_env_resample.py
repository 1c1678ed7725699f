"""``resample_world``: a generator scenario gives a new, seed-selected world every episode."""

from __future__ import annotations

import numpy as np
import pytest

from formation_marl.configio import to_dict
from formation_marl.envs import formation_v0


def _obstacles(env):
    return to_dict(env.scenario.obstacles)


def test_each_reset_draws_a_world_and_the_seed_selects_it():
    env = formation_v0.parallel_env(scenario="random_clutter", resample_world=True,
                                    max_cycles=20)
    space = env.observation_space("follower_0")
    env.reset(seed=1)
    w1 = _obstacles(env)
    env.reset(seed=2)
    w2 = _obstacles(env)
    assert w1 != w2
    obs, _ = env.reset(seed=1)
    assert _obstacles(env) == w1
    assert env.observation_space("follower_0") is space
    assert all(space.contains(o) for o in obs.values())
    assert env.max_cycles == 20
    # episodes from the same seed are identical, and run to truncation
    for _ in range(20):
        obs, *_rest = env.step({a: np.zeros(2, np.float32) for a in env.agents})
    assert env.agents == []


def test_fixed_world_by_default_and_errors():
    env = formation_v0.parallel_env(scenario="random_clutter", max_cycles=5)
    env.reset(seed=1)
    w1 = _obstacles(env)
    env.reset(seed=2)
    assert _obstacles(env) == w1
    with pytest.raises(ValueError, match="resample_world: scenario 'paper_static' is a fixed"):
        formation_v0.parallel_env(scenario="paper_static", resample_world=True)
    with pytest.raises(ValueError, match="resample_world: expected True or False"):
        formation_v0.parallel_env(scenario="random_clutter", resample_world="yes")


def test_generator_overrides_apply_to_every_sample():
    env = formation_v0.parallel_env(scenario="random_clutter", resample_world=True,
                                    n_static=3, n_moving=0, max_cycles=5)
    for seed in (0, 1, 2):
        env.reset(seed=seed)
        assert len(env.scenario.obstacles) == 3


def test_train_env_factory_passes_resample_world():
    from formation_marl.train.config import TrainConfig
    from formation_marl.train.ppo import make_env_fn

    env = make_env_fn(TrainConfig(scenario="random_clutter", resample_world=True,
                                  max_cycles=5))()
    env.reset(seed=3)
    w3 = _obstacles(env)
    env.reset(seed=4)
    assert _obstacles(env) != w3
