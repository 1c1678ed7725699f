"""Imitation warm start (issue #12): demonstrations, BC of the PPO actor, critic warm-up,
normalisation seeding, DAgger, and BC+PPO through ``train``."""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_train import params, same_params, tiny
from test_vec_env import HAVE_FORMATION, ToyParallelEnv

torch = pytest.importorskip("torch")
needs_formation = pytest.mark.skipif(not HAVE_FORMATION, reason="formation_v0 not available")


@pytest.fixture(autouse=True)
def one_torch_thread():
    """As training does (torch_threads = 1): the default thread count is many times slower
    for these tiny networks on a loaded 2-core machine."""
    saved = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(saved)


class LinearTeacher:
    """A stateless 'expert' for the toy env: a = clip(W o) for every agent."""

    W = np.array([[-0.8, 0.3, 0.0, 0.5], [0.2, -0.4, 0.6, 0.0]], dtype=np.float32)

    def __init__(self, agents):
        self.agents = tuple(agents)
        self.resets = []

    def reset(self, seed=None):
        self.resets.append(seed)

    def act(self, observations, infos=None):
        return {a: np.clip(self.W @ o, -1, 1).astype(np.float32) for a, o in observations.items()}


def teacher_factory(name, env, agents):
    assert name == "linear"
    return LinearTeacher(agents)


def test_collect_demonstrations_layout_and_rewards():
    from formation_marl.train import bc

    demos = bc.collect_demonstrations(lambda: ToyParallelEnv(n_agents=2, max_cycles=4),
                                      [3, 4], "linear", policy_factory=teacher_factory,
                                      reward_fn=lambda r, info, term: r + 1.0)
    assert demos.n_steps == 2 * 2 * 4  # episodes x agents x steps
    assert demos.trajectories == [(0, 4), (4, 8), (8, 12), (12, 16)]
    env = ToyParallelEnv(n_agents=2, max_cycles=4)
    obs, _ = env.reset(seed=3)
    a0 = LinearTeacher.W @ obs["follower_0"]
    np.testing.assert_allclose(demos.actions[0], np.clip(a0, -1, 1), rtol=1e-6)
    np.testing.assert_array_equal(demos.observations[0], obs["follower_0"])
    _, rewards, _, _, _ = env.step({a: np.clip(LinearTeacher.W @ o, -1, 1)
                                    for a, o in obs.items()})
    assert demos.rewards[0] == pytest.approx(rewards["follower_0"] + 1.0)
    assert not demos.terminated.any()  # the toy episodes are truncated, not terminated


def test_discounted_returns_closed_form():
    from formation_marl.train.bc import discounted_returns

    np.testing.assert_allclose(discounted_returns(np.ones(3), 0.5), [1.75, 1.5, 1.0])


def test_init_normalization_matches_vecnormalize_own_updates():
    from stable_baselines3.common.vec_env import VecNormalize

    from formation_marl.train import bc
    from formation_marl.train.vec_env import ParallelEnvVecEnv

    demos = bc.collect_demonstrations(lambda: ToyParallelEnv(n_agents=1, max_cycles=6), [1],
                                      "linear", policy_factory=teacher_factory)
    # replay the same episode through a real VecNormalize
    venv = VecNormalize(ParallelEnvVecEnv(lambda: ToyParallelEnv(n_agents=1, max_cycles=6), 1),
                        gamma=0.9)
    fresh = VecNormalize(ParallelEnvVecEnv(lambda: ToyParallelEnv(n_agents=1, max_cycles=6), 1),
                         gamma=0.9)
    venv.venv.seed(1)
    venv.reset()
    ret_before = (venv.ret_rms.mean, venv.ret_rms.var, venv.ret_rms.count)
    for t in range(6):
        venv.step(demos.actions[t:t + 1])
    bc.init_normalization(fresh, demos)
    # returns: the same running update
    assert fresh.ret_rms.count == pytest.approx(venv.ret_rms.count)
    assert fresh.ret_rms.mean == pytest.approx(venv.ret_rms.mean)
    assert fresh.ret_rms.var == pytest.approx(venv.ret_rms.var)
    assert ret_before[2] < venv.ret_rms.count
    # observations: the demonstration batch
    np.testing.assert_allclose(fresh.obs_rms.mean, demos.observations.mean(0), rtol=1e-5,
                               atol=1e-4)


def _toy_model():
    from stable_baselines3 import PPO

    from formation_marl.train.vec_env import ParallelEnvVecEnv

    venv = ParallelEnvVecEnv(lambda: ToyParallelEnv(n_agents=2, max_cycles=50), 1)
    return PPO("MlpPolicy", venv, n_steps=16, batch_size=16, seed=0, device="cpu",
               policy_kwargs={"net_arch": [32, 32]})


def test_behaviour_cloning_fits_the_teacher_and_critic_fits_targets():
    from formation_marl.train import bc

    model = _toy_model()
    demos = bc.collect_demonstrations(lambda: ToyParallelEnv(n_agents=2, max_cycles=50),
                                      range(3), "linear", policy_factory=teacher_factory)
    before = model.policy.state_dict()
    critic_before = {k: v.clone() for k, v in before.items() if "value" in k}
    losses = bc.behaviour_clone(model.policy, demos.observations, demos.actions, epochs=50,
                                batch_size=64, learning_rate=5e-3, seed=0)
    assert losses[-1] < 0.1 * losses[0] and losses[-1] < 5e-3
    after = model.policy.state_dict()
    assert all(torch.equal(critic_before[k], after[k]) for k in critic_before)  # actor only
    pred, _ = model.predict(demos.observations[:20], deterministic=True)
    np.testing.assert_allclose(pred, demos.actions[:20], atol=0.15)
    targets = bc.discounted_returns(demos.rewards[:50], 0.9)
    vloss = bc.fit_critic(model.policy, demos.observations[:50], targets, epochs=100,
                          batch_size=50, learning_rate=5e-3, seed=0)
    assert vloss[-1] < 0.1 * vloss[0]


def test_dagger_adds_policy_driven_labelled_data():
    from formation_marl.train import bc

    model = _toy_model()
    fn = lambda: ToyParallelEnv(n_agents=2, max_cycles=8)  # noqa: E731
    demos = bc.collect_demonstrations(fn, [0], "linear", policy_factory=teacher_factory)
    agg, rounds = bc.dagger(model.policy, None, demos, fn, [[1, 2], [3]], "linear",
                            epochs=3, batch_size=16, learning_rate=1e-3, seed=0,
                            policy_factory=teacher_factory)
    assert [r["steps"] for r in rounds] == [2 * 2 * 8, 1 * 2 * 8]
    assert agg.n_steps == demos.n_steps + 48
    # the new rows are labelled by the teacher on the states the policy visited
    new_obs, new_act = agg.observations[demos.n_steps:], agg.actions[demos.n_steps:]
    np.testing.assert_allclose(new_act, np.clip(new_obs @ LinearTeacher.W.T, -1, 1), atol=1e-6)


@needs_formation
def test_bc_ppo_train_counts_demonstrations_and_is_reproducible(tmp_path):
    from formation_marl.baselines.ppo_policy import read_model_metadata
    from formation_marl.train.ppo import train

    cfg = tiny(scenario="paper_static", max_cycles=25, n_envs=1, n_steps=16, batch_size=16,
               total_timesteps=32, normalize_observations=True, normalize_rewards=True,
               imitation={"enabled": True, "demo_episodes": 1, "dagger_rounds": 1,
                          "dagger_episodes": 1, "epochs": 3, "critic_epochs": 2,
                          "batch_size": 16, "log_std": -2.0, "critic_warmup_steps": 16},
               validation={"every": 0, "episodes": 1, "max_cycles": 10})
    a = train(cfg, tmp_path / "a")
    b = train(cfg, tmp_path / "b")
    assert same_params(params(a), params(b))
    run = json.loads((tmp_path / "a" / "run.json").read_text())
    # the cloned policy itself is validated (step 0) and is a best-model candidate
    assert [h["timesteps"] for h in run["validation"]["history"]] == [0, 32]
    assert all("score" in h for h in run["validation"]["history"])
    assert (tmp_path / "a" / "best_model.zip").is_file()
    im = run["imitation"]
    n_followers = len(run["agents"])
    assert im["demo_agent_steps"] == 25 * n_followers
    assert im["dagger_agent_steps"] == 25 * n_followers
    assert run["demonstration_agent_steps"] == 50 * n_followers
    assert run["env_agent_steps"] == run["num_timesteps"] + 50 * n_followers
    assert run["algorithm"] == "BC+PPO"
    meta = read_model_metadata(a)
    assert meta["training"]["demonstration_agent_steps"] == 50 * n_followers
    # seeded with the demonstrations, then PPO's observations (+ the reset batch)
    assert meta["observation_normalization"]["count"] == pytest.approx(
        25 * n_followers + run["num_timesteps"] + n_followers, abs=1e-3)


def test_toy_bc_warm_start_sets_log_std(tmp_path):
    from formation_marl.train import bc

    model = _toy_model()
    demos = bc.collect_demonstrations(lambda: ToyParallelEnv(n_agents=2, max_cycles=5), [0],
                                      "linear", policy_factory=teacher_factory)
    rec = bc.warm_start(model.policy, None, demos, gamma=0.9, epochs=2, critic_epochs=2,
                        batch_size=8, learning_rate=1e-3, log_std=-1.5, seed=0)
    assert len(rec["bc_loss"]) == 2 and len(rec["critic_loss"]) == 2
    assert torch.allclose(model.policy.log_std, torch.full_like(model.policy.log_std, -1.5))


def _actor_critic(model):
    from formation_marl.train.bc import actor_parameters, critic_parameters

    return ([p.detach().clone() for p in actor_parameters(model.policy)],
            [p.detach().clone() for p in critic_parameters(model.policy)])


def _changed(before, model, which):
    now = _actor_critic(model)[which]
    return any(not torch.equal(a, b) for a, b in zip(before[which], now, strict=True))


def test_actor_freeze_trains_only_the_critic_during_the_warm_up():
    """Rollouts of 32 agent steps: with a 64-step warm-up the first two updates move only the
    critic (actor and log_std exactly as warm-started); the third update moves the actor."""
    from formation_marl.train.callbacks import ActorFreeze

    model = _toy_model()
    before = _actor_critic(model)
    freeze = ActorFreeze(64)
    model.learn(64, callback=freeze)
    assert not _changed(before, model, 0) and _changed(before, model, 1)
    assert all(p.requires_grad for p in model.policy.parameters())  # released at the end
    model = _toy_model()
    freeze = ActorFreeze(64)
    model.learn(96, callback=freeze)
    assert _changed(before, model, 0) and not freeze.frozen
    # no warm-up: the actor moves in the first update already
    model = _toy_model()
    model.learn(32, callback=ActorFreeze(0))
    assert _changed(before, model, 0)
