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


# crowded parameters: many of their world seeds name no world (UnbuildableWorld); seeds 0-3 and
# 6 among them, 4 and 5 build
CROWDED = dict(horizon_s=10.0, n_moving=1, n_static=4)


def _builds(sample, seed):
    from formation_marl.sim.scenarios import UnbuildableWorld

    try:
        return to_dict(sample(seed).obstacles)
    except UnbuildableWorld:
        return None


def test_resample_world_skips_seeds_that_name_no_world():
    from formation_marl.sim.scenarios import scenario_sampler

    sample = scenario_sampler("random_clutter", **CROWDED)
    assert _builds(sample, 0) is None  # the file's own seed: the constructor must look further
    env = formation_v0.parallel_env(scenario="random_clutter", resample_world=True,
                                    max_cycles=5, **CROWDED)
    for seed in (0, 1):
        # the env's draws, replayed: the first world seed that builds is the episode's world
        rng = np.random.default_rng(seed)
        draws = [int(rng.integers(0, 2 ** 31 - 1)) for _ in range(2)]
        worlds = [_builds(sample, d) for d in draws]
        assert worlds[0] is None and worlds[1] is not None  # precondition: one skip
        env.reset(seed=seed)
        assert _obstacles(env) == worlds[1]
        env.step({a: np.zeros(2, np.float32) for a in env.agents})


def test_first_buildable_names_the_caller_after_its_tries():
    from formation_marl.configio import ConfigError
    from formation_marl.sim.scenarios import UnbuildableWorld, first_buildable

    asked = []

    def sample(seed):
        asked.append(seed)
        if seed < 7:
            raise UnbuildableWorld(f"seed {seed}")
        return f"world {seed}"

    assert first_buildable(sample, iter(range(3, 100)), "x") == (7, "world 7")
    assert asked == [3, 4, 5, 6, 7]
    with pytest.raises(ConfigError, match=r"resample_world: none of 4 world seeds "
                                          r"\(0, 1, 2, 3\).*last: seed 3"):
        first_buildable(sample, range(100), "resample_world", tries=4)
    with pytest.raises(ConfigError, match=r"pool: none of 2 world seeds"):
        first_buildable(sample, [1, 2], "pool")
