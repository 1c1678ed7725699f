"""The PPO training stack of issue #12: worlds, wrappers, model files with normalisation,
validation / best model, progress, --additional-timesteps, configs."""

from __future__ import annotations

import io
import json
import zipfile

import numpy as np
import pytest
from test_train import params, same_params, tiny, toy_fn
from test_vec_env import HAVE_FORMATION, ToyParallelEnv

from formation_marl.configio import ConfigError
from formation_marl.train.config import (
    TrainConfig,
    list_train_configs,
    load_train_config,
    with_overrides,
)

torch = pytest.importorskip("torch")
needs_formation = pytest.mark.skipif(not HAVE_FORMATION, reason="formation_v0 not available")


# ---------------------------------------------------------------- configs
def test_packaged_training_configs_load_and_name_errors():
    names = list_train_configs()
    assert {"ppo_default", "ppo_clutter", "ppo_clutter_bc"} <= set(names)
    clutter = load_train_config("ppo_clutter")
    assert clutter.scenario == "random_clutter" and clutter.resample_world
    assert clutter.world_seed_base >= 10**6 and clutter.normalize_observations
    assert clutter.validation.seed >= 1000  # disjoint from the evaluation seeds 0-999
    assert not load_train_config("ppo_clutter").imitation.enabled
    assert load_train_config("ppo_clutter_bc").imitation.enabled
    with pytest.raises(ConfigError, match="packaged"):
        load_train_config("no_such_config")


def test_config_cross_field_errors():
    with pytest.raises(ConfigError, match="squash_output"):
        with_overrides(TrainConfig(), squash_output=True)
    with pytest.raises(ConfigError, match="world_pool"):
        with_overrides(TrainConfig(), world_pool=10)
    with pytest.raises(ConfigError, match=r"validation.episodes"):
        with_overrides(TrainConfig(), validation={"episodes": -1})
    with pytest.raises(ConfigError, match=r"imitation.*unknown key"):
        with_overrides(TrainConfig(), imitation={"demo_episode": 3})


@needs_formation
def test_bad_env_override_is_named_before_training(tmp_path):
    from formation_marl.train.ppo import train

    cfg = tiny(scenario="random_clutter", resample_world=True, world_pool=2,
               env_overrides={"difficulty": 3.0})
    with pytest.raises(ConfigError, match="difficulty"):
        train(cfg, tmp_path / "run")
    assert not (tmp_path / "run" / "model.zip").exists()
    cfg = tiny(scenario="paper_static", resample_world=True, world_pool=2)
    with pytest.raises(ConfigError, match="resample_world"):
        train(cfg, tmp_path / "run2")


# ---------------------------------------------------------------- worlds
@needs_formation
def test_generated_worlds_name_worlds_by_seed_and_pool_stays_in_range():
    from formation_marl.sim.scenarios import load_scenario
    from formation_marl.train.worlds import GeneratedWorlds

    ev = GeneratedWorlds("random_clutter", pool=None, max_cycles=5)
    obs, _ = ev.reset(seed=7)
    want = load_scenario("random_clutter", seed=7)
    assert ev.world_seed == 7 and ev.scenario.obstacles == want.obstacles
    again, _ = GeneratedWorlds("random_clutter", pool=None, max_cycles=5).reset(seed=7)
    assert all(np.array_equal(obs[a], again[a]) for a in obs)
    with pytest.raises(ValueError, match="explicit seed"):
        ev.reset()
    tr = GeneratedWorlds("random_clutter", pool=3, seed_base=10**6, max_cycles=5,
                         overrides={"seed_jitter": 0.1})
    seen = set()
    for s in range(12):
        tr.reset(seed=s)
        seen.add(tr.world_seed)
        assert tr.observation_space("follower_0") == ev.observation_space("follower_0")
        while tr.agents:
            tr.step({a: np.zeros(2, np.float32) for a in tr.agents})
    assert seen <= {10**6, 10**6 + 1, 10**6 + 2} and len(seen) >= 2
    assert len(set(tr.built)) == len(tr.built)  # each world built once
    other = GeneratedWorlds("random_clutter", pool=3, seed_base=10**6, max_cycles=5,
                            overrides={"seed_jitter": 0.1})
    for s in range(12):
        other.reset(seed=s)
    assert other.built == []  # a second instance in the process reuses the idle worlds
    # same world, different start jitter (fresh env seed every episode)
    starts = {}
    for s in range(30):
        o, infos = tr.reset(seed=s)
        starts.setdefault(tr.world_seed, set()).add(tuple(infos["follower_0"]["pose"]))
    assert any(len(v) > 1 for v in starts.values())
    with pytest.raises(ValueError, match="pool"):
        GeneratedWorlds("random_clutter", pool=0)
    with pytest.raises(ValueError, match="fixed world"):
        GeneratedWorlds("paper_static", pool=2)
    with pytest.raises(ValueError, match="seed_base"):
        GeneratedWorlds("random_clutter", pool=2, seed_base=-1)



def test_generated_worlds_pool_is_its_seeds_that_build():
    from formation_marl.sim.scenarios import UnbuildableWorld, scenario_sampler
    from formation_marl.train.worlds import GeneratedWorlds

    crowded = dict(horizon_s=10.0, n_moving=1, n_static=4)
    sample = scenario_sampler("random_clutter", **crowded)

    def builds(seed):
        try:
            sample(seed)
        except UnbuildableWorld:
            return False
        return True

    # pool 3..6: worlds 3 and 6 do not exist (4 and 5 do)
    assert not builds(3) and not builds(6)
    tr = GeneratedWorlds("random_clutter", pool=4, seed_base=3, max_cycles=3,
                         overrides=crowded)
    assert tr.world_seed == 4  # spaces from the pool's first world that builds
    first_draws = set()
    for s in range(8):
        first_draws.add(3 + int(np.random.default_rng(s).integers(4)))
        tr.reset(seed=s)
        assert tr.world_seed in (4, 5)
        tr.step({a: np.zeros(2, np.float32) for a in tr.agents})
    assert first_draws & {3, 6}  # precondition: some reset drew a missing world and redrew
    ev = GeneratedWorlds("random_clutter", pool=None, seed_base=5, max_cycles=3,
                         overrides=crowded)
    with pytest.raises(UnbuildableWorld, match="seed=6"):
        ev.reset(seed=6)  # an evaluation seed names its world: no silent substitute
    ev.reset(seed=5)
    assert ev.world_seed == 5
    ev.close()
    ev.reset(seed=5)  # a closed instance takes its world back
    assert ev.world_seed == 5 and ev.agents

# ---------------------------------------------------------------- wrappers
def test_training_reward_terms():
    from formation_marl.train.wrappers import TrainingReward

    t = TrainingReward(alive_bonus=2.0, termination_penalty=50.0, clearance_margin=0.2,
                       clearance_penalty=1.0)
    assert t(-0.5, {"min_clearance": 1.0}, False) == pytest.approx(1.5)
    assert t(-0.5, {"min_clearance": 0.05}, False) == pytest.approx(1.5 - 0.75)
    assert t(-0.5, {"min_clearance": -0.01}, False) == pytest.approx(0.5)  # capped at contact
    assert t(-0.5, {}, True) == pytest.approx(-48.5)
    assert not TrainingReward().active and t.active
    with pytest.raises(ValueError, match="termination_penalty"):
        TrainingReward(termination_penalty=-1.0)


def test_reward_shaping_penalises_terminations_not_truncations():
    from formation_marl.train.vec_env import ParallelEnvVecEnv
    from formation_marl.train.wrappers import TrainingReward, VecRewardShaping

    def run(x_term):
        venv = VecRewardShaping(ParallelEnvVecEnv(
            lambda: ToyParallelEnv(n_agents=1, max_cycles=3, x_term=x_term), 1),
            TrainingReward(alive_bonus=1.0, termination_penalty=10.0))
        venv.seed(0)
        venv.reset()
        out = []
        for _ in range(3):
            _, r, d, infos = venv.step(np.full((1, 2), 1.0, np.float32))
            out.append((float(r[0]), bool(d[0]), infos[0]))
        return out

    truncated = run(x_term=100.0)
    assert truncated[-1][1] and truncated[-1][2]["TimeLimit.truncated"]
    assert truncated[-1][0] > 0.0  # alive bonus, no penalty at a time limit
    terminated = run(x_term=0.0)  # |x| > 0 at once: terminates on the first step
    assert terminated[0][1] and terminated[0][0] < -8.0


@needs_formation
def test_episode_metrics_and_formation_lost_termination():
    from formation_marl.envs import formation_v0
    from formation_marl.train.vec_env import ParallelEnvVecEnv
    from formation_marl.train.wrappers import FormationLostTermination, VecEpisodeMetrics

    venv = VecEpisodeMetrics(ParallelEnvVecEnv(
        lambda: formation_v0.parallel_env(scenario="paper_static", max_cycles=6), 1))
    venv.seed(3)
    venv.reset()
    errors, finals = [], None
    for _ in range(6):
        _, _, d, infos = venv.step(np.zeros((venv.num_envs, 2), np.float32))
        errors.append(infos[0]["distance_error"])
        if d[0]:
            finals = infos[0]["formation"]
    assert finals["steps"] == 6 and not finals["collided"]
    assert finals["distance_rms"] == pytest.approx(float(np.sqrt(np.mean(np.square(errors)))))

    env = FormationLostTermination(
        formation_v0.parallel_env(scenario="paper_static", max_cycles=400), 0.05)
    env.reset(seed=0)
    steps = 0
    while env.agents:
        _, _, terms, truncs, infos = env.step({a: np.array([-1.0, 1.0], np.float32)
                                               for a in env.agents})
        steps += 1
    assert steps < 400 and all(terms.values()) and not any(truncs.values())
    assert all(i["formation_lost"] for i in infos.values())
    assert any(abs(i["distance_error"]) > 0.05 for i in infos.values())


# ---------------------------------------------------------------- model files
def test_normalisation_is_saved_in_the_model_and_applied_by_ppo_policy(tmp_path):
    from formation_marl.baselines.ppo_policy import META_MEMBER, PPOPolicy, read_model_metadata
    from formation_marl.train.ppo import train

    cfg = tiny(normalize_observations=True, normalize_rewards=True)
    path = train(cfg, tmp_path / "run", env_fn=toy_fn)
    with zipfile.ZipFile(path) as zf:
        assert META_MEMBER in zf.namelist()
    meta = read_model_metadata(path)
    norm = meta["observation_normalization"]
    assert len(norm["mean"]) == 4 and norm["count"] > 1 and norm["clip"] == 10.0
    assert meta["reward_normalization"]["gamma"] == cfg.gamma
    assert meta["training"]["seed"] == cfg.seed and meta["training"]["num_timesteps"] == 192
    assert meta["training"]["config"]["normalize_observations"] is True
    policy = PPOPolicy.load(path)
    assert torch.get_num_threads() == 1
    env = toy_fn()
    obs, _ = env.reset(seed=1)
    batch = np.stack([obs[a] for a in env.possible_agents])
    z = np.clip((batch - np.array(norm["mean"])) / np.sqrt(np.array(norm["var"]) + 1e-8),
                -10, 10).astype(np.float32)
    want, _ = policy.model.predict(z, deterministic=True)
    got = policy.act(obs)
    np.testing.assert_allclose(np.stack([got[a] for a in env.possible_agents]),
                               np.clip(want, -1, 1), rtol=1e-6, atol=1e-6)
    raw, _ = policy.model.predict(batch, deterministic=True)
    assert not np.allclose(raw, want)  # the normalisation matters for this model


def test_resume_restores_normalisation_and_additional_timesteps(tmp_path):
    from formation_marl.baselines.ppo_policy import read_model_metadata
    from formation_marl.train.ppo import train

    cfg = tiny(normalize_observations=True, normalize_rewards=True)
    first = train(cfg, tmp_path / "a", env_fn=toy_fn)
    count0 = read_model_metadata(first)["observation_normalization"]["count"]
    more = train(cfg, tmp_path / "b", resume=first, additional_timesteps=96, env_fn=toy_fn)
    meta = read_model_metadata(more)
    assert meta["training"]["num_timesteps"] == 192 + 96
    # the statistics continue: + 96 stepped observations + the 6 slots' reset observations
    assert meta["observation_normalization"]["count"] == pytest.approx(count0 + 96 + 6)
    run = json.loads((tmp_path / "b" / "run.json").read_text())
    assert run["start_timesteps"] == 192 and run["trained_timesteps"] == 96
    with pytest.warns(UserWarning, match="nothing to train"):
        same = train(cfg, tmp_path / "c", resume=first, env_fn=toy_fn)  # total 192 reached
    assert json.loads((tmp_path / "c" / "run.json").read_text())["trained_timesteps"] == 0
    assert same_params(params(same), params(first))
    with pytest.raises(ValueError, match="additional_timesteps: needs resume"):
        train(cfg, tmp_path / "d", additional_timesteps=10, env_fn=toy_fn)


def test_cli_additional_timesteps_rules(tmp_path, capsys):
    from formation_marl.cli import main

    assert main(["train", "--additional-timesteps", "10"]) == 2
    assert "--resume" in capsys.readouterr().err
    assert main(["train", "--resume", "x.zip", "--timesteps", "5",
                 "--additional-timesteps", "10"]) == 2
    assert "not both" in capsys.readouterr().err


# ---------------------------------------------------------------- progress / validation
def test_progress_prints_live_metrics_without_a_terminal():
    from formation_marl.train.callbacks import TrainingProgress

    stream = io.StringIO()
    prog = TrainingProgress(100, show_bar=True, log_every_s=0.0, stream=stream)

    class Env:
        num_envs = 2

    class Model:
        num_timesteps = 40

        def get_env(self):
            return Env()

    prog.model = Model()
    prog.locals = {"infos": [{"episode": {"r": -5.0}, "formation": {
        "collided": True, "distance_rms": 0.5, "steps": 7}}, {}], "dones": [True, False]}
    prog._on_training_start()
    prog._on_step()
    text = stream.getvalue()
    assert "40/100 steps" in text and "return -5" in text and "coll 100%" in text
    assert "rms 0.50m" in text
    assert prog.metrics() == {"episode_return": -5.0, "collision_rate": 1.0,
                              "distance_rms": 0.5, "formation_lost_rate": 0.0,
                              "episode_length": 7.0}


@needs_formation
def test_validation_best_model_tensorboard_and_learning_curve(tmp_path):
    from formation_marl.train.ppo import train

    cfg = tiny(scenario="random_clutter", resample_world=True, world_pool=2, max_cycles=12,
               n_envs=1, n_steps=16, batch_size=32, total_timesteps=64, tensorboard=True,
               normalize_observations=True, validation={"every": 32, "episodes": 2,
                                                        "seed": 5000, "max_cycles": 10})
    path = train(cfg, tmp_path / "run")
    run = json.loads((tmp_path / "run" / "run.json").read_text())
    hist = run["validation"]["history"]
    assert [h["timesteps"] for h in hist] == [32, 64]
    for h in hist:
        assert h["episodes"] == 2 and 0.0 <= h["collision_free"] <= 1.0
        assert h["distance_rms"] >= 0.0 and h["mean_length"] == 10
    assert run["validation"]["seeds"] == [5000, 5001]
    assert (tmp_path / "run" / "best_model.zip").is_file() and path.is_file()
    assert (tmp_path / "run" / "learning_curve.png").stat().st_size > 1000
    assert run["commit"] is None or len(run["commit"]) == 40
    assert run["loadavg_start"] is None or len(run["loadavg_start"]) == 3
    assert run["fps"] > 0 and run["env_agent_steps"] == 64
    if run["tensorboard_dir"] is not None:
        from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

        files = list((tmp_path / "run" / "tb").rglob("events.out.tfevents*"))
        tags = set()
        for f in files:
            acc = EventAccumulator(str(f))
            acc.Reload()
            tags |= set(acc.Tags()["scalars"])
        assert {"validation/collision_free", "validation/distance_rms"} <= tags


@needs_formation
def test_training_with_the_full_stack_is_reproducible(tmp_path):
    """Same seed and config -> identical parameters, with normalisation, reward terms,
    formation-lost termination, a world pool and validation all on."""
    from formation_marl.train.ppo import train

    cfg = tiny(scenario="random_clutter", resample_world=True, world_pool=3, max_cycles=30,
               n_envs=2, n_steps=16, batch_size=32, total_timesteps=128,
               normalize_observations=True, normalize_rewards=True, alive_bonus=1.0,
               termination_penalty=5.0, clearance_margin=0.3, clearance_penalty=1.0,
               max_distance_error=0.3, train_env_overrides={"seed_jitter": 0.1,
                                                            "terminate_on_collision": True},
               validation={"episodes": 1, "max_cycles": 5})
    a = train(cfg, tmp_path / "a")
    b = train(cfg, tmp_path / "b")
    c = train(with_overrides(cfg, seed=1), tmp_path / "c")
    assert same_params(params(a), params(b)) and not same_params(params(a), params(c))
    from formation_marl.baselines.ppo_policy import read_model_metadata

    assert read_model_metadata(a) == {**read_model_metadata(b), "training": {
        **read_model_metadata(b)["training"],
        "wall_time_s": read_model_metadata(a)["training"]["wall_time_s"]}}


# ---------------------------------------------------------------- shipped models
@needs_formation
def test_shipped_model_loads_by_name_with_its_training_record():
    from formation_marl.baselines import make_policy
    from formation_marl.baselines.ppo_policy import shipped_models
    from formation_marl.envs import formation_v0

    assert "clutter" in shipped_models()
    env = formation_v0.parallel_env(scenario="random_clutter", max_cycles=20)
    policy = make_policy("ppo:clutter", env, env.possible_agents)
    training = policy.metadata["training"]
    assert training["config"]["scenario"] == "random_clutter"
    assert {"seed", "ppo_agent_steps", "env_agent_steps", "wall_time_s"} <= set(training)
    assert policy.normalizer is not None and policy.path.stat().st_size < 150_000
    obs, infos = env.reset(seed=3)
    while env.agents:
        actions = policy.act(obs, infos)
        assert all(a.shape == (2,) and np.all(np.abs(a) <= 1) for a in actions.values())
        obs, _, _, _, infos = env.step(actions)
    with pytest.raises(FileNotFoundError, match="shipped model"):
        make_policy("ppo:no_such_model", env, env.possible_agents)


def test_slim_copy_acts_identically_and_is_smaller(tmp_path):
    from formation_marl.baselines.ppo_policy import PPOPolicy, slim_model
    from formation_marl.train.ppo import train

    src = train(tiny(normalize_observations=True, net_arch=(64, 64)), tmp_path / "run",
                env_fn=toy_fn)
    dst = slim_model(src, tmp_path / "slim.zip", note="shipped")
    assert dst.stat().st_size < 0.75 * src.stat().st_size
    a, b = PPOPolicy.load(src), PPOPolicy.load(dst)
    obs = np.random.default_rng(0).normal(size=(5, 4)).astype(np.float32)
    np.testing.assert_array_equal(a.predict(obs)[0], b.predict(obs)[0])
    assert b.metadata["training"]["note"] == "shipped"
    assert b.metadata["observation_normalization"] == a.metadata["observation_normalization"]


def test_linear_schedule_values_and_formation_limit_curriculum(tmp_path):
    from formation_marl.train.callbacks import LinearSchedule

    s = LinearSchedule("max_distance_error", 1.0, 5.0, 100)
    assert [s.value_at(t) for t in (0, 50, 100, 400)] == [1.0, 3.0, 5.0, 5.0]
    assert LinearSchedule("x", 1.0, 5.0, 0).value_at(0) == 5.0
    with pytest.raises(ConfigError, match="max_distance_error_final"):
        with_overrides(TrainConfig(), max_distance_error_final=3.0)


@needs_formation
def test_formation_limit_schedule_reaches_the_env_copies(tmp_path):
    from formation_marl.train import ppo

    cfg = tiny(scenario="paper_static", max_cycles=20, n_envs=2, n_steps=16, batch_size=32,
               total_timesteps=128, max_distance_error=0.5, max_distance_error_final=2.5,
               max_distance_error_ramp=64)
    seen = []
    real = ppo.make_training_env

    def spy(config, env_fn=None):
        venv, norm = real(config, env_fn)
        seen.append(venv)
        return venv, norm

    ppo.make_training_env = spy
    try:
        ppo.train(cfg, tmp_path / "run")
    finally:
        ppo.make_training_env = real
    assert seen[0].get_attr("max_distance_error") == [2.5] * seen[0].num_envs
