"""PPO training: config loading, reproducibility (issue #3 acceptance), resume, PPOPolicy."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest
import yaml
from test_vec_env import HAVE_FORMATION, ToyParallelEnv

from formation_marl.configio import ConfigError
from formation_marl.train.config import (
    TrainConfig,
    default_config_path,
    load_train_config,
    with_overrides,
)

torch = pytest.importorskip("torch")
needs_formation = pytest.mark.skipif(not HAVE_FORMATION, reason="formation_v0 not available")

TINY = {"n_envs": 2, "n_steps": 16, "batch_size": 32, "n_epochs": 2, "net_arch": (16,),
        "total_timesteps": 192, "tensorboard": False, "eval_episodes": 0}


def toy_fn():
    return ToyParallelEnv(max_cycles=5)


def tiny(**kw) -> TrainConfig:
    return with_overrides(TrainConfig(), **{**TINY, **kw})


def params(path):
    from stable_baselines3 import PPO

    return PPO.load(path, device="cpu").policy.state_dict()


def same_params(a, b) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


# ---------------------------------------------------------------- config
def test_default_config_loads_and_roundtrips(tmp_path):
    cfg = load_train_config()
    assert default_config_path().name == "ppo_default.yaml"
    assert cfg.device == "cpu" and cfg.torch_threads == 1
    assert isinstance(cfg.net_arch, tuple)
    from formation_marl import configio

    configio.dump_yaml(cfg, tmp_path / "c.yaml")
    assert load_train_config(tmp_path / "c.yaml") == cfg


def test_config_rejects_unknown_and_out_of_range(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"n_env": 3}))
    with pytest.raises(ConfigError, match="n_env"):
        load_train_config(bad)
    bad.write_text(yaml.safe_dump({"gamma": 1.5}))
    with pytest.raises(ConfigError, match=r"gamma.*\[0.0, 1.0\]"):
        load_train_config(bad)
    with pytest.raises(ConfigError, match="n_envs"):
        with_overrides(TrainConfig(), n_envs=0)
    with pytest.raises(ConfigError, match="allowed keys"):
        with_overrides(TrainConfig(), not_a_field=1)
    with pytest.raises(ConfigError, match="activation"):
        with_overrides(TrainConfig(), activation="sigmoid")
    assert with_overrides(TrainConfig(), seed=None).seed == TrainConfig().seed


# ---------------------------------------------------------------- training on the toy env
def test_toy_training_is_reproducible_and_seed_sensitive(tmp_path):
    from formation_marl.train.ppo import train

    a = train(tiny(seed=3), tmp_path / "a", env_fn=toy_fn)
    b = train(tiny(seed=3), tmp_path / "b", env_fn=toy_fn)
    c = train(tiny(seed=4), tmp_path / "c", env_fn=toy_fn)
    assert same_params(params(a), params(b))
    assert not same_params(params(a), params(c))
    run = json.loads((tmp_path / "a" / "run.json").read_text())
    assert run["seed"] == 3 and run["num_timesteps"] == 192 and run["n_slots"] == 6
    assert set(run["versions"]) >= {"formation_marl", "stable_baselines3", "torch", "pettingzoo"}
    assert load_train_config(tmp_path / "a" / "config.yaml") == tiny(seed=3)


def test_checkpoint_resume_continues_timesteps(tmp_path):
    from formation_marl.train.ppo import train

    first = tiny(total_timesteps=192, checkpoint_every=96)
    train(first, tmp_path / "r1", env_fn=toy_fn)
    ckpts = sorted((tmp_path / "r1" / "checkpoints").glob("ppo_*_steps.zip"))
    assert [p.name for p in ckpts] == ["ppo_192_steps.zip", "ppo_96_steps.zip"]
    longer = with_overrides(first, total_timesteps=384, checkpoint_every=0)
    out1 = train(longer, tmp_path / "r2", resume=tmp_path / "r1" / "model.zip", env_fn=toy_fn)
    out2 = train(longer, tmp_path / "r3", resume=tmp_path / "r1" / "model.zip", env_fn=toy_fn)
    from stable_baselines3 import PPO

    assert PPO.load(out1).num_timesteps == 384
    run = json.loads((tmp_path / "r2" / "run.json").read_text())
    assert run["start_timesteps"] == 192 and run["resumed_from"].endswith("model.zip")
    assert same_params(params(out1), params(out2))           # resume is reproducible
    assert not same_params(params(out1), params(tmp_path / "r1" / "model.zip"))  # it trained
    with pytest.raises(FileNotFoundError, match="resume"):
        train(longer, tmp_path / "r4", resume=tmp_path / "missing.zip", env_fn=toy_fn)


def test_eval_and_tensorboard(tmp_path):
    from formation_marl.train.ppo import train

    train(tiny(eval_episodes=2, tensorboard=True, total_timesteps=96), tmp_path, env_fn=toy_fn)
    run = json.loads((tmp_path / "run.json").read_text())
    assert run["eval"]["episodes"] == 2 and run["eval"]["mean_length"] == 5.0
    assert np.isfinite(run["eval"]["mean_return"]) and run["eval"]["mean_return"] <= 0.0
    if run["tensorboard_dir"] is not None:
        assert any((tmp_path / "tb").rglob("events.out.tfevents*"))


# ---------------------------------------------------------------- PPOPolicy
def test_ppo_policy_loads_and_acts(tmp_path):
    from formation_marl.baselines.ppo_policy import PPOPolicy
    from formation_marl.train.ppo import train

    path = train(tiny(total_timesteps=96), tmp_path, env_fn=toy_fn)
    policy = PPOPolicy.load(path)
    env = toy_fn()
    obs, infos = env.reset(seed=0)
    policy.reset(seed=0)
    act = policy.act(obs, infos)
    assert set(act) == set(obs)
    for a in act:
        assert act[a].shape == (2,) and act[a].dtype == np.float32
        assert np.all(np.abs(act[a]) <= 1.0)
    again = policy.act(obs)
    assert all(np.array_equal(act[a], again[a]) for a in act)            # deterministic
    batch, _ = policy.predict(np.stack([obs[a] for a in env.possible_agents]))
    np.testing.assert_array_equal(batch[1], act["follower_1"])          # shared network
    from formation_marl.baselines import Policy, make_policy

    assert isinstance(policy, Policy)
    via_registry = make_policy(f"ppo:{path}", env, ["follower_0"])
    # batch of 1 vs 3 may differ in the last float32 bits (different matmul kernels)
    np.testing.assert_allclose(via_registry.act(obs)["follower_0"], act["follower_0"],
                               rtol=1e-5, atol=1e-7)
    sub = PPOPolicy.load(path, agents=["follower_2"])
    assert list(sub.act(obs)) == ["follower_2"] and sub.agents == ("follower_2",)
    with pytest.raises(ValueError, match="observation shape"):
        policy.act({"follower_0": np.zeros(3, np.float32)})
    with pytest.raises(ValueError, match="non-finite"):
        policy.act({"follower_0": np.full(4, np.nan, np.float32)})


def test_ppo_policy_missing_or_corrupt_file(tmp_path):
    from formation_marl.baselines.ppo_policy import PPOPolicy

    with pytest.raises(FileNotFoundError, match="does not exist"):
        PPOPolicy.load(tmp_path / "nope.zip")
    junk = tmp_path / "junk.zip"
    junk.write_bytes(b"not a zip at all")
    with pytest.raises(ValueError, match="not a zip"):
        PPOPolicy.load(junk)
    import zipfile

    fake = tmp_path / "fake.zip"
    with zipfile.ZipFile(fake, "w") as zf:
        zf.writestr("hello.txt", "hi")
    with pytest.raises(ValueError, match="cannot load"):
        PPOPolicy.load(fake)


# ---------------------------------------------------------------- formation_v0 (issue #3)
def _formation_cfg(**kw) -> TrainConfig:
    # 2 rollouts of n_steps=64 per slot
    return tiny(scenario="paper_static", max_cycles=20, n_steps=64, batch_size=64,
                n_epochs=1, n_envs=1, **kw)


@needs_formation
def test_formation_ppo_smoke_is_reproducible(tmp_path):
    """Issue #3 acceptance: shared policy over followers, two seeded runs, identical params."""
    from formation_marl.envs import formation_v0
    from formation_marl.train.ppo import train

    n_followers = len(formation_v0.parallel_env(scenario="paper_static").possible_agents)
    cfg = _formation_cfg(total_timesteps=2 * 64 * n_followers, seed=0)
    a = train(cfg, tmp_path / "a")
    b = train(cfg, tmp_path / "b")
    c = train(with_overrides(cfg, seed=1), tmp_path / "c")
    assert same_params(params(a), params(b))
    assert not same_params(params(a), params(c))
    run = json.loads((tmp_path / "a" / "run.json").read_text())
    assert run["num_timesteps"] == 2 * 64 * n_followers and run["n_slots"] == n_followers

    from formation_marl.baselines.ppo_policy import PPOPolicy

    env = formation_v0.parallel_env(scenario="paper_static", max_cycles=5)
    obs, infos = env.reset(seed=1)
    policy = PPOPolicy.load(a, agents=env.possible_agents)
    while env.agents:
        actions = policy.act(obs, infos)
        assert set(actions) == set(env.agents)
        obs, _, _, _, infos = env.step(actions)


@needs_formation
def test_cli_train_runs(tmp_path, capsys):
    from formation_marl import configio
    from formation_marl.cli import build_parser, main

    build_parser()
    cfg_path = tmp_path / "cfg.yaml"
    configio.dump_yaml(_formation_cfg(total_timesteps=64), cfg_path)
    out = tmp_path / "run"
    assert main(["train", "--config", str(cfg_path), "--seed", "2", "--timesteps", "64",
                 "--out", str(out)]) == 0
    assert "saved model" in capsys.readouterr().out
    assert load_train_config(out / "config.yaml").seed == 2
    assert (out / "model.zip").is_file()
    assert main(["train", "--config", str(cfg_path), "--n-envs", "0"]) == 2
    assert "n_envs" in capsys.readouterr().err
    assert main(["train", "--config", str(cfg_path), "--n-workers", "9"]) == 2
    assert "n_workers" in capsys.readouterr().err
    assert main(["train", "--config", str(cfg_path), "--out", str(out),
                 "--resume", str(tmp_path / "missing.zip")]) == 2
    assert "missing.zip" in capsys.readouterr().err


def test_train_parser_defaults():
    from formation_marl.commands import train as cmd

    parser = argparse.ArgumentParser()
    cmd.add_arguments(parser)
    args = parser.parse_args([])
    assert args.config is None and args.resume is None and args.out == "runs/ppo"
    assert (args.scenario, args.timesteps, args.seed, args.n_envs, args.n_workers) == (None,) * 5


@needs_formation
def test_cli_module_run_applies_overrides(tmp_path, capsys):
    from formation_marl import configio
    from formation_marl.commands import train as cmd

    cfg_path = tmp_path / "cfg.yaml"
    configio.dump_yaml(_formation_cfg(total_timesteps=64), cfg_path)
    parser = argparse.ArgumentParser()
    cmd.add_arguments(parser)
    args = parser.parse_args(["--config", str(cfg_path), "--seed", "5", "--max-cycles", "7",
                              "--out", str(tmp_path / "run")])
    assert cmd.run(args) == 0
    assert "saved model" in capsys.readouterr().out
    saved = load_train_config(tmp_path / "run" / "config.yaml")
    assert (saved.seed, saved.max_cycles, saved.total_timesteps) == (5, 7, 64)


def test_packaged_default_yaml_equals_the_dataclass_defaults():
    """One source of defaults: a partial --config falls back to exactly ppo_default.yaml."""
    from formation_marl.train.config import load_train_config

    assert load_train_config() == TrainConfig()


def test_batch_size_must_divide_the_rollout(tmp_path):
    from formation_marl.train.ppo import train

    cfg = tiny(batch_size=25)  # 16 steps * 2 copies * n_agents is never a multiple of 25
    with pytest.raises(ConfigError, match=r"batch_size: 25 must divide n_steps \* slots"):
        train(cfg, tmp_path / "run", env_fn=toy_fn)


def test_run_json_records_the_model_hyperparameters(tmp_path):
    from formation_marl.train.ppo import train

    path = train(tiny(), tmp_path / "run", env_fn=toy_fn)
    run = json.loads((path.parent / "run.json").read_text())
    assert run["model_hyperparameters"]["n_steps"] == 16
    assert run["model_hyperparameters"]["batch_size"] == 32


def test_mixed_team_expert_beside_a_trained_ppo_follower(tmp_path):
    """A learned follower and the GOACM expert side by side in formation_v0, scored alike."""
    from formation_marl.evaluation.runner import evaluate
    from formation_marl.evaluation.schema import validate_episode
    from formation_marl.train.ppo import train

    model = train(tiny(scenario="paper_static", max_cycles=40, total_timesteps=128),
                  tmp_path / "run")
    spec = {"default": "expert", "follower_1": f"ppo:{model}"}
    res = evaluate("paper_static", spec, episodes=2, seed=100, out_dir=tmp_path / "eval",
                   max_cycles=60, make_plots=False, save_timeseries=False, quiet=True,
                   n_resamples=50)
    for doc in res.documents:
        validate_episode(doc)
        assert doc["policies"] == {"follower_0": "expert", "follower_1": f"ppo:{model}"}
        assert set(doc["metrics"]["agents"]) == {"follower_0", "follower_1"}
    again = evaluate("paper_static", spec, episodes=2, seed=100, out_dir=None, max_cycles=60,
                     make_plots=False, save_timeseries=False, quiet=True, n_resamples=50)
    assert [d["metrics"] for d in again.documents] == [d["metrics"] for d in res.documents]
