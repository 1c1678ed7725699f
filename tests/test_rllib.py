"""Ray RLlib backend (train/rllib_backend.py, issue #13).

The unit tests build envs, configs and RLModules without starting Ray. The acceptance test
(slow) trains for real on a local Ray with 2 env runners, twice, and evaluates the result with
``evaluate --policy rllib:...``; CI installs the ``distributed`` extra, so nothing here skips
there.
"""

from __future__ import annotations

import csv
import functools
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_vec_env import ToyParallelEnv

pytest.importorskip("ray.rllib", reason="Ray RLlib is not installed: pip install "
                    "'.[distributed]' (CI installs it)")
torch = pytest.importorskip("torch")

from formation_marl.configio import ConfigError  # noqa: E402
from formation_marl.train import rllib_backend as rb  # noqa: E402
from formation_marl.train.config import TrainConfig, with_overrides  # noqa: E402


def toy_fn(max_cycles=4):
    return ToyParallelEnv(n_agents=3, max_cycles=max_cycles)


class _Context(dict):
    """Stands in for RLlib's EnvContext: the env_config dict plus the runner's index."""

    def __init__(self, worker_index, **kw):
        super().__init__(**kw)
        self.worker_index = worker_index


def _runner_env(worker, seed=10, envs_per_runner=2, max_cycles=4):
    return rb.FormationMultiAgentEnv(_Context(
        worker, env_fn=functools.partial(toy_fn, max_cycles), seed=seed,
        envs_per_runner=envs_per_runner))


# ---------------------------------------------------------------- the env on the runners
def test_copy_index_spreads_runners_over_distinct_copies():
    assert [rb.copy_index(0, i, 3) for i in range(3)] == [0, 1, 2]        # local runner
    copies = [rb.copy_index(w, i, 2) for w in (1, 2, 3) for i in range(2)]
    assert copies == [0, 1, 2, 3, 4, 5]


def test_runner_envs_reset_like_the_sb3_vecenv_copies():
    """RLlib resets sub-env i of runner w with seed + w + i; each copy g then sees exactly the
    episode seeds of the SB3 VecEnv's copy g (and no two copies share a world)."""
    from formation_marl.train.vec_env import ParallelEnvVecEnv

    seed, episodes, cycles = 10, 3, 4
    venv = ParallelEnvVecEnv(functools.partial(toy_fn, cycles), 4)
    venv.seed(seed)
    venv.reset()
    for _ in range(cycles * (episodes - 1)):
        venv.step(np.zeros((venv.num_envs, 2), np.float32))
    want = [env.reset_seeds for env in venv.envs]
    got = {}
    for w in (1, 2):
        for i in range(2):
            env = _runner_env(w, seed)
            env.reset(seed=seed + w + i)                  # RLlib's seeding of sub-env i
            for _ in range(episodes - 1):
                env.reset()                               # RLlib's auto-reset: no seed
            got[env.copy] = env.par_env.reset_seeds
    assert got == dict(enumerate(want))
    assert len({tuple(s) for s in want}) == 4
    checker = _runner_env(1, seed)
    checker.reset(seed=42)                                # RLlib's env checker: used as is
    assert checker.par_env.reset_seeds == [42] and checker.copy is None


def test_agent_ids_are_follower_indices():
    env = _runner_env(1)
    obs, infos = env.reset(seed=11)
    assert env.names == ["follower_0", "follower_1", "follower_2"]
    assert list(obs) == [0, 1, 2] == env.agents == env.possible_agents and infos == {}
    assert set(env.observation_spaces) == set(env.action_spaces) == {0, 1, 2}
    for _ in range(4):
        obs, rew, term, trunc, infos = env.step({i: np.array([0.5 * i, 0.0], np.float32)
                                                 for i in range(3)})
    assert env.par_env.last_actions["follower_2"][0] == pytest.approx(1.0)
    assert trunc["__all__"] and not term["__all__"] and env.agents == [] and infos == {}
    assert set(rew) == {0, 1, 2}


def test_rllib_env_checker_accepts_the_formation_env():
    from ray.rllib.utils.pre_checks.env import check_multiagent_environments

    from formation_marl.train.ppo import make_env_fn

    env = rb.FormationMultiAgentEnv(_Context(1, env_fn=make_env_fn(
        with_overrides(TrainConfig(), max_cycles=5)), seed=0, envs_per_runner=1))
    check_multiagent_environments(env)
    obs, _ = env.reset(seed=1)
    assert all(env.observation_spaces[i].contains(o) for i, o in obs.items())


# ---------------------------------------------------------------- config
def _tiny(**kw) -> TrainConfig:
    base = {"scenario": "paper_static", "max_cycles": 20, "n_steps": 16, "batch_size": 32,
            "n_epochs": 1, "net_arch": (16,), "total_timesteps": 128, "eval_episodes": 1,
            "checkpoint_every": 64, "tensorboard": True,
            "rllib": {"num_env_runners": 2, "envs_per_runner": 1}}
    return with_overrides(TrainConfig(), **{**base, **kw})


def test_algorithm_config_keeps_the_sb3_meaning_of_the_hyperparameters():
    cfg = _tiny(learning_rate=1e-3, gamma=0.9, ent_coef=0.01, rllib={"num_env_runners": 3,
                                                                     "envs_per_runner": 2})
    algo = rb.algorithm_config(cfg, functools.partial(toy_fn), n_agents=3)
    assert algo.count_steps_by == "agent_steps"
    assert algo.rollout_fragment_length == 16 * 3                # n_steps env steps per copy
    assert algo.train_batch_size_per_learner == 16 * 6 * 3       # SB3's rollout, agent steps
    assert algo.minibatch_size == 32 and algo.num_epochs == 1
    assert (algo.num_env_runners, algo.num_envs_per_env_runner) == (3, 2)
    assert (algo.lr, algo.gamma, algo.entropy_coeff, algo.clip_param) == (1e-3, 0.9, 0.01, 0.2)
    assert algo.grad_clip == 0.5 and algo.grad_clip_by == "global_norm"
    assert algo.use_kl_loss is False and algo.vf_clip_param == float("inf")
    assert algo.model_config["fcnet_hiddens"] == [16] and algo.model_config["free_log_std"]
    assert algo.seed == 0 and algo.policy_mapping_fn(2) == rb.MODULE_ID


def test_config_errors_name_the_field():
    with pytest.raises(ConfigError, match=r"rllib.num_env_runners: -1 is outside"):
        _tiny(rllib={"num_env_runners": -1})
    with pytest.raises(ConfigError, match=r"rllib.envs_per_runner: 0 is outside"):
        _tiny(rllib={"envs_per_runner": 0})
    with pytest.raises(ConfigError, match="rllib: unknown key"):
        _tiny(rllib={"runners": 2})
    with pytest.raises(ConfigError, match="target_kl"):
        rb.algorithm_config(_tiny(target_kl=0.02), toy_fn, n_agents=3)
    with pytest.raises(ConfigError, match=r"batch_size: 200 must be <= .* = 16 \* 2 \* 3 = 96"):
        rb.algorithm_config(_tiny(batch_size=200), toy_fn, n_agents=3)


def test_fields_added_for_the_sb3_path_are_refused_unless_default():
    """A TrainConfig field this backend does not read must keep its default (never ignored)."""
    import dataclasses

    @dataclasses.dataclass(frozen=True)
    class Extended(TrainConfig):
        some_future_option: bool = False

    rb._check(Extended(), 3)
    rb._check(Extended(n_envs=8, n_workers=2), 3)        # the SB3 layout: rllib.* replaces it
    with pytest.raises(ConfigError, match="some_future_option: True is an SB3-path feature "
                                          "that --backend rllib does not implement"):
        rb._check(Extended(some_future_option=True), 3)
    for field, value in (("normalize_observations", True), ("alive_bonus", 1.0),
                         ("use_sde", True), ("validation", {"episodes": 2}),
                         ("imitation", {"enabled": True})):
        with pytest.raises(ConfigError, match=f"^{field}: "):
            rb._check(with_overrides(TrainConfig(), **{field: value}), 3)
    rb._check(with_overrides(TrainConfig(), clip_observations=5.0, max_distance_error=1.0), 3)


def test_cli_refuses_options_of_the_other_backend(capsys):
    from formation_marl.cli import main

    assert main(["train", "--backend", "rllib", "--n-envs", "2"]) == 2
    assert "--n-envs: applies to --backend sb3" in capsys.readouterr().err
    assert main(["train", "--num-env-runners", "2"]) == 2
    assert "--num-env-runners: applies to --backend rllib" in capsys.readouterr().err
    assert main(["train", "--backend", "rllib", "--num-env-runners", "-1"]) == 2
    assert "rllib.num_env_runners" in capsys.readouterr().err


def test_unreachable_cluster_address_fails_fast(tmp_path, capsys):
    import socket

    from formation_marl.cli import main

    with socket.socket() as sock:      # a port nobody listens on
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    assert main(["train", "--backend", "rllib", "--max-cycles", "5", "--address",
                 f"127.0.0.1:{port}", "--out", str(tmp_path / "run")]) == 2
    assert f"--address: nothing answers at '127.0.0.1:{port}'" in capsys.readouterr().err


def test_resume_needs_an_rllib_checkpoint(tmp_path):
    with pytest.raises(FileNotFoundError, match="resume"):
        rb.train(_tiny(), tmp_path / "run", resume=tmp_path / "missing")
    (tmp_path / "not_ckpt").mkdir()
    with pytest.raises(ValueError, match="not an RLlib algorithm checkpoint"):
        rb.train(_tiny(), tmp_path / "run", resume=tmp_path / "not_ckpt")


# ---------------------------------------------------------------- export of a real RLModule
def _module(free_log_std=True, share=False):
    import gymnasium as gym
    from ray.rllib.algorithms.ppo.torch.default_ppo_torch_rl_module import (
        DefaultPPOTorchRLModule,
    )
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec

    torch.manual_seed(3)
    spec = RLModuleSpec(
        module_class=DefaultPPOTorchRLModule,
        observation_space=gym.spaces.Box(-2.0, 2.0, (6,), np.float32),
        action_space=gym.spaces.Box(-1.0, 1.0, (2,), np.float32),
        model_config=DefaultModelConfig(fcnet_hiddens=[8, 8], vf_share_layers=share,
                                        free_log_std=free_log_std))
    module = spec.build()
    if free_log_std:
        with torch.no_grad():
            module.pi.log_std.copy_(torch.tensor([-0.5, 0.3]))
    return module


@pytest.mark.parametrize(("free_log_std", "share"), [(True, False), (False, True)])
def test_export_reproduces_rllibs_deterministic_actions(tmp_path, free_log_std, share):
    from ray.rllib.utils.spaces.space_utils import unsquash_action

    from formation_marl.baselines.rllib_policy import RLlibPolicy, export_rl_module

    module = _module(free_log_std, share)
    path = tmp_path / "policy.pt"
    export_rl_module(module, path, action_space=module.action_space)
    policy = RLlibPolicy.load(path)
    obs = np.random.default_rng(0).uniform(-2, 2, (7, 6)).astype(np.float32)
    with torch.no_grad():
        inputs = module.forward_inference({"obs": torch.from_numpy(obs)})["action_dist_inputs"]
    dist = module.get_inference_action_dist_cls().from_logits(inputs)
    mean = dist.to_deterministic().sample().numpy()
    want = unsquash_action(mean, module.action_space)
    got, _ = policy.predict(obs)
    np.testing.assert_array_equal(got, want)


def test_checkpoint_without_export_is_read_with_ray(tmp_path):
    from formation_marl.baselines.rllib_policy import RLlibPolicy, export_rl_module

    module = _module()
    ckpt = tmp_path / "ckpt"
    module.save_to_path(str(ckpt / "learner_group" / "learner" / "rl_module" / "shared"))
    obs = {"follower_0": np.full(6, 0.3, np.float32)}
    via_ray = RLlibPolicy.load(ckpt)
    direct = RLlibPolicy(export_rl_module(module, action_space=module.action_space))
    np.testing.assert_array_equal(via_ray.act(obs)["follower_0"], direct.act(obs)["follower_0"])
    module.save_to_path(str(ckpt / "learner_group" / "learner" / "rl_module" / "other"))
    with pytest.raises(ValueError, match=r"holds modules \['other', 'shared'\]"):
        RLlibPolicy.load(ckpt)


# ---------------------------------------------------------------- the real thing (issue #13)
def _metrics(run: Path) -> list[dict[str, str]]:
    """progress.csv without the wall-clock columns."""
    with (run / "progress.csv").open(encoding="utf-8") as f:
        return [{k: v for k, v in row.items() if k not in ("iteration_s", "agent_steps_per_s")}
                for row in csv.DictReader(f)]


def _other_hash_seed() -> str:
    """A PYTHONHASHSEED under which a set of the agent names iterates in the other order than
    in this process (so the two drivers of the repeat disagree about string-set order)."""
    names = "{'follower_0', 'follower_1'}"
    mine = list({"follower_0", "follower_1"})
    for seed in range(50):
        order = subprocess.run([sys.executable, "-c", f"print(list({names}))"], text=True,
                               capture_output=True, env={**os.environ, "PYTHONHASHSEED": str(seed)}
                               ).stdout.strip()
        if order != str(mine):
            return str(seed)
    raise AssertionError("no hash seed reorders the set")  # pragma: no cover


def _train_cli(config: Path, out: Path, home: Path, hash_seed: str, *extra: str):
    env = {**os.environ, "HOME": str(home), "PYTHONHASHSEED": hash_seed}
    env.pop("RAY_AUTH_TOKEN", None)
    proc = subprocess.run(["formation-marl", "train", "--backend", "rllib", "--config",
                           str(config), "--out", str(out), *extra],
                          capture_output=True, text=True, env=env, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


@pytest.fixture
def ray_session_in_this_process(monkeypatch):
    """A local Ray started by the caller (short temp dir, token in the environment)."""
    import secrets
    import shutil
    import tempfile

    import ray

    monkeypatch.setenv("RAY_AUTH_TOKEN", secrets.token_hex(16))
    temp = tempfile.mkdtemp(prefix="fmray-test-", dir="/tmp")
    ray.init(num_cpus=2, include_dashboard=False, logging_level="error", _temp_dir=temp)
    try:
        yield
    finally:
        ray.shutdown()
        shutil.rmtree(temp, ignore_errors=True)


@pytest.mark.slow
def test_two_runners_train_repeatably_and_evaluate_like_any_policy(
        tmp_path, ray_session_in_this_process):
    """Issue #13 acceptance. ``train --backend rllib`` with 2 env runners on a local Ray it
    starts (all Ray output under --out, nothing under $HOME); the same config again in another
    Ray session (Ray started by this process, other hash seeds) gives identical metrics and
    weights; a resume continues the step count; the result scores through ``evaluate --policy
    rllib:...`` and in a mixed team, in an interpreter that never imports Ray."""
    from formation_marl import configio

    cfg = _tiny()
    config = tmp_path / "tiny.yaml"
    configio.dump_yaml(cfg, config)
    home = tmp_path / "home"
    home.mkdir()
    run_a, run_b = tmp_path / "run_a", tmp_path / "run_b"
    proc = _train_cli(config, run_a, home, _other_hash_seed())
    assert "saved policy to" in proc.stdout and "rllib:" in proc.stdout
    rb.train(cfg, run_b)

    a, b = _metrics(run_a), _metrics(run_b)
    assert [row["agent_steps"] for row in a] == ["64", "128"]     # 16 steps * 2 copies * 2
    assert a == b                                                  # the repeat is identical
    pa, pb = (torch.load(r / "policy.pt", weights_only=True)["state_dict"] for r in (run_a,
                                                                                     run_b))
    assert pa.keys() == pb.keys() and all(torch.equal(pa[k], pb[k]) for k in pa)
    ckpt64 = run_a / "checkpoints" / "rllib_64_steps"
    p64 = torch.load(ckpt64 / "policy.pt", weights_only=True)["state_dict"]
    assert not all(torch.equal(pa[k], p64[k]) for k in pa)        # the second iteration learnt

    run = json.loads((run_a / "run.json").read_text(encoding="utf-8"))
    assert run["num_timesteps"] == 128 and run["n_copies"] == 2 and run["iterations"] == 2
    assert run["agents"] == ["follower_0", "follower_1"] and run["versions"]["ray"]
    assert run["checkpoints"] == ["rllib_128_steps", "rllib_64_steps"]
    assert run["ray"]["address"] == "local"
    assert run["ray"]["temp_dir"] == str((run_a / "ray").resolve())
    assert np.isfinite(run["eval"]["mean_return"])
    assert any((run_a / "ray").glob("session_*/logs/*"))           # Ray's files: under --out
    assert any((run_a / "tb" / "rllib_1").glob("events.out.tfevents*"))
    assert sorted(os.listdir(home)) == []                          # nothing under $HOME
    link = run["ray"]["temp_dir_symlink"]
    assert link is None or not os.path.lexists(link)               # the short link is gone

    resumed = tmp_path / "run_c"     # the driver samples now: runner counts may change
    rb.train(with_overrides(cfg, eval_episodes=0, rllib={"num_env_runners": 0,
                                                         "envs_per_runner": 2}),
             resumed, resume=ckpt64)
    rc = json.loads((resumed / "run.json").read_text(encoding="utf-8"))
    assert (rc["start_timesteps"], rc["num_timesteps"], rc["rllib_seed"]) == (64, 128, 64)
    assert [row["agent_steps"] for row in _metrics(resumed)] == ["128"]

    from formation_marl.cli import main

    eval_dir = tmp_path / "eval"
    assert main(["evaluate", "--scenario", "paper_static", "--policy", f"rllib:{run_a}",
                 "--episodes", "2", "--seed", "100", "--max-cycles", "30", "--out",
                 str(eval_dir), "--no-plots", "--no-timeseries", "--quiet"]) == 0
    docs = sorted(eval_dir.glob("episode_*.json"))
    assert len(docs) == 2 and (eval_dir / "summary.json").is_file()
    doc = json.loads(docs[0].read_text(encoding="utf-8"))
    assert doc["policies"] == dict.fromkeys(["follower_0", "follower_1"], f"rllib:{run_a}")
    # a mixed team, scored alike, in a fresh interpreter that never imports Ray
    script = (
        "import sys, json\n"
        "from formation_marl.evaluation.runner import evaluate\n"
        f"spec = {{'default': 'expert', 'follower_1': 'rllib:{run_a / 'checkpoint'}'}}\n"
        "res = evaluate('paper_static', spec, episodes=1, seed=100, out_dir=None, "
        "max_cycles=30, make_plots=False, save_timeseries=False, quiet=True, n_resamples=50)\n"
        "print(json.dumps([res.documents[0]['policies'], 'ray' in sys.modules]))\n")
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         timeout=300, cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-3000:]
    policies, ray_imported = json.loads(out.stdout.strip().splitlines()[-1])
    assert policies == {"follower_0": "expert", "follower_1": f"rllib:{run_a / 'checkpoint'}"}
    assert ray_imported is False


def test_bench_table_ratios_and_projection(capsys):
    """The benchmark's arithmetic on made-up rounds (the timing itself runs in
    ``python -m formation_marl.train.rllib_bench``, never in a unit test)."""
    from formation_marl.train.rllib_bench import print_table

    # (agent steps, seconds, sampling s, learner s, CPU s) per round
    report = {"config": {"scenario": "paper_static", "copies": 4, "followers": 2, "n_steps": 8,
                         "batch_size": 16, "n_epochs": 1, "net_arch": [8],
                         "agent_steps_per_iteration": 64},
              "rounds": 2,
              "results": {"sb3": [[64, 1.0, 0.5, 0.5, 0.032], [64, 2.0, 1.0, 1.0, 0.032]],
                          "rllib r=1": [[64, 2.0, 1.5, 0.5, None], [64, 2.0, 1.5, 0.5, None]]}}
    print_table(report)
    lines = capsys.readouterr().out.splitlines()
    sb3 = lines[2].split()
    assert sb3[:3] == ["sb3", "48", "[32-64]"] and sb3[-2] == "500"  # 64/2, 64/1; CPU ms / 1k
    rllib = lines[3]
    assert "0.75 [0.50-1.00]" in rllib and rllib.rstrip().endswith("-")  # 32/64, 32/32; no CPU
    # learner 0.5 s + 1.5 s / r: r=2 -> 64 / 1.25
    assert "r=2: 51" in lines[4] and "caps it at 128" in lines[4]
