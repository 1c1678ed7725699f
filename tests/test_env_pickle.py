"""formation_v0 pickles and deep-copies at any point, and the copy continues bit-identically
(issue #14 item 12); PettingZoo's SuperSuit + SB3 recipe runs on it end to end."""

from __future__ import annotations

import copy
import pickle

import cloudpickle
import numpy as np
import pytest
from test_env_fastpaths import step_bytes

from formation_marl.envs.formation_env import FormationEnv
from formation_marl.envs.formation_v0 import parallel_env

COPIERS = {"pickle": lambda e: pickle.loads(pickle.dumps(e)), "deepcopy": copy.deepcopy,
           "cloudpickle": lambda e: cloudpickle.loads(cloudpickle.dumps(e))}


def _noisy_env() -> FormationEnv:
    # noise, dropout, disturbances and jitter: every random draw of the env is exercised
    return FormationEnv(scenario="paper_dynamic", max_cycles=60, seed_jitter=0.05,
                        **{"sensor.noise_std": 0.01, "sensor.dropout_prob": 0.05})


def _actions(env, rng):
    return {a: rng.uniform(-1.0, 1.0, 2).astype(np.float32) for a in env.agents}


def _run_both(a, b, steps, seed):
    """Step ``a`` and ``b`` with the same actions; every output must match byte for byte."""
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        if not a.agents:
            assert not b.agents
            out_a, out_b = a.reset(), b.reset()  # seed=None: each env's own stream
        else:
            acts = _actions(a, rng)
            out_a, out_b = a.step(acts), b.step(acts)
        assert step_bytes(out_a) == step_bytes(out_b)
        np.testing.assert_array_equal(a.state(), b.state())


@pytest.mark.parametrize("copier", sorted(COPIERS))
@pytest.mark.parametrize("point", ["fresh", "after_reset", "mid_episode", "after_end"])
def test_copy_at_any_point_continues_bit_identically(copier, point):
    env = _noisy_env()
    rng = np.random.default_rng(1)
    if point != "fresh":
        env.reset(seed=7)
    if point in ("mid_episode", "after_end"):
        for _ in range(25 if point == "mid_episode" else 60):
            env.step(_actions(env, rng))
    assert (env.agents == []) == (point in ("fresh", "after_end"))
    clone = COPIERS[copier](env)
    assert clone is not env and (clone.world is None or clone.world is not env.world)
    if point == "fresh":
        env.reset(seed=3)
        clone.reset(seed=3)
    else:
        np.testing.assert_array_equal(clone.state(), env.state())
        assert clone.agents == env.agents
    _run_both(env, clone, 80, seed=2)  # through an episode end and a reset(seed=None)


def test_resample_world_env_copies_its_current_world():
    env = parallel_env(scenario="random_clutter", resample_world=True, max_cycles=30)
    env.reset(seed=11)
    rng = np.random.default_rng(0)
    for _ in range(10):
        env.step(_actions(env, rng))
    clone = copy.deepcopy(env)
    assert clone.scenario == env.scenario
    _run_both(env, clone, 45, seed=4)


def test_world_stays_unpicklable_and_the_env_pickle_omits_it():
    env = _noisy_env()
    env.reset(seed=0)
    with pytest.raises(TypeError, match="World cannot be pickled"):
        pickle.dumps(env.world)
    assert b"pymunk" not in pickle.dumps(env)


def test_supersuit_sb3_recipe_trains_ppo_end_to_end():
    """PettingZoo's SB3 tutorial recipe: SuperSuit copies the env with cloudpickle."""
    ss = pytest.importorskip("supersuit")
    sb3 = pytest.importorskip("stable_baselines3")
    import torch

    torch.set_num_threads(1)
    env = parallel_env(scenario="paper_static", max_cycles=40)
    venv = ss.pettingzoo_env_to_vec_env_v1(env)
    venv = ss.concat_vec_envs_v1(venv, 2, num_cpus=0, base_class="stable_baselines3")
    assert venv.num_envs == 2 * len(env.possible_agents)
    assert venv.observation_space.shape == env.observation_space("follower_0").shape
    model = sb3.PPO("MlpPolicy", venv, n_steps=40, batch_size=40, n_epochs=1, verbose=0,
                    device="cpu")
    model.learn(total_timesteps=2 * 40 * venv.num_envs)  # two rollouts, episodes end in both
    obs = venv.reset()
    actions, _ = model.predict(obs, deterministic=True)
    obs, rewards, dones, infos = venv.step(actions)
    assert obs.shape == (venv.num_envs, *venv.observation_space.shape)
    assert np.all(np.isfinite(rewards)) and len(infos) == venv.num_envs
    venv.close()
