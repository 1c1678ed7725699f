"""SubprocParallelVecEnv: bit-identical to ParallelEnvVecEnv over worker processes (issue #3)."""

from __future__ import annotations

import functools
import os
import signal

import numpy as np
import pytest
from gymnasium import spaces
from test_vec_env import HAVE_FORMATION, ToyParallelEnv

from formation_marl.configio import ConfigError
from formation_marl.train.subproc_vec_env import (
    SubprocParallelVecEnv,
    SubprocWorkerError,
    split_copies,
)
from formation_marl.train.vec_env import AgentEndError, FunctionPolicy, ParallelEnvVecEnv

needs_formation = pytest.mark.skipif(not HAVE_FORMATION, reason="formation_v0 not available")


# ---------------------------------------------------------------- picklable factories
class FailingEnv(ToyParallelEnv):
    """Toy env that raises in ``step`` once its episode (reset with seed ``fail_seed``) has
    run ``fail_step`` steps; only the copy reset with that seed fails."""

    def __init__(self, fail_seed=3, fail_step=2, **kw):
        super().__init__(**kw)
        self.fail_seed, self.fail_step = fail_seed, fail_step

    def step(self, actions):
        if self.reset_seeds[-1] == self.fail_seed and self.t + 1 >= self.fail_step:
            raise ValueError(f"boom at t={self.t + 1}")
        return super().step(actions)


def _fixed_toy_policy(env, agents):
    """Mixed-team factory: constant actions for the fixed agents (module-level: picklable)."""
    del env
    return FunctionPolicy({a: functools.partial(_const_action, i) for i, a in enumerate(agents)})


def _const_action(i, obs):
    return np.array([0.5 - i, float(obs[0])], np.float32)


def _broken_env_fn():
    raise OSError("no such scenario file")


# ---------------------------------------------------------------- helpers
def assert_same(a, b, where="value"):
    """Exact (bit-level) equality of nested dicts / lists / arrays / scalars."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), where
        for k in a:
            assert_same(a[k], b[k], f"{where}[{k!r}]")
    elif isinstance(a, (list, tuple)):
        assert type(a) is type(b) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_same(x, y, f"{where}[{i}]")
    elif isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape, where
        assert np.array_equal(a, b), where
    else:
        assert type(a) is type(b) and a == b, f"{where}: {a!r} != {b!r}"


def rollout(venv, steps, seed, action_seed=0):
    """Seeded reset then ``steps`` steps of uniform random actions; everything returned."""
    rng = np.random.default_rng(action_seed)
    out = [("seeds", venv.seed(seed)), ("reset", venv.reset()),
           ("reset_infos", list(venv.reset_infos))]
    n_done = 0
    for _ in range(steps):
        act = rng.uniform(-1.0, 1.0, (venv.num_envs, *venv.action_space.shape))
        obs, rew, done, infos = venv.step(act.astype(np.float32))
        n_done += int(done.sum())
        out.append(("step", (obs, rew, done, infos, list(venv.reset_infos))))
    return out, n_done


def compare(make_ref, make_sub, steps, seed=5, min_episode_ends=2):
    ref, sub = make_ref(), make_sub()
    try:
        assert sub.num_envs == ref.num_envs
        assert sub.observation_space == ref.observation_space
        assert sub.action_space == ref.action_space
        assert sub.agents == ref.agents and sub.fixed_agents == ref.fixed_agents
        a, ends = rollout(ref, steps, seed)
        b, _ = rollout(sub, steps, seed)
        assert ends >= min_episode_ends * ref.num_envs  # every slot saw >= 2 episode ends
        assert_same(a, b, "rollout")
        assert_same(ref.states(), sub.states(), "states")
    finally:
        sub.close()
        ref.close()
    return a


# ---------------------------------------------------------------- layout and identity
def test_split_copies_is_contiguous_and_balanced():
    assert split_copies(5, 2) == [(0, 3), (3, 2)]
    assert split_copies(4, 4) == [(0, 1), (1, 1), (2, 1), (3, 1)]
    assert split_copies(7, 3) == [(0, 3), (3, 2), (5, 2)]


def test_toy_rollout_identical_to_in_process_over_episode_ends():
    """5 copies over 2 workers (3 + 2), truncations and terminations, per-agent bounds."""
    fn = functools.partial(ToyParallelEnv, max_cycles=4, x_term=0.9, per_agent_bounds=True)
    out = compare(lambda: ParallelEnvVecEnv(fn, 5),
                  lambda: SubprocParallelVecEnv(fn, 5, n_workers=2), steps=12)
    infos = [info for kind, v in out if kind == "step" for info in v[3]]
    term_obs = [i for i in infos if "terminal_observation" in i]
    assert term_obs and all(i["terminal_observation"].dtype == np.float32 for i in term_obs)
    truncated = {i["TimeLimit.truncated"] for i in term_obs}
    assert truncated == {True, False}  # both episode-end kinds were compared


def test_seeds_slots_and_options_match_in_process():
    fn = functools.partial(ToyParallelEnv, max_cycles=4)
    sub = SubprocParallelVecEnv(fn, 3, n_workers=2)
    ref = ParallelEnvVecEnv(fn, 3)
    try:
        assert sub.seed(11) == ref.seed(11) == [11] * 3 + [12] * 3 + [13] * 3
        assert [sub.copy_of_slot(s) for s in range(9)] == [0] * 3 + [1] * 3 + [2] * 3
        assert [sub.worker_of_slot(s) for s in range(9)] == [0] * 6 + [1] * 3
        assert [sub.agent_of_slot(s) for s in range(9)] == ref.agents * 3
        assert_same(sub.reset(), ref.reset())
        # per-slot reset options reach the right copy (slot 7 -> copy 2, in worker 1)
        options = [{}] * 6 + [{"x0": 0.25}] * 3
        for venv in (sub, ref):
            venv.set_options(options)
        obs_sub, obs_ref = sub.reset(), ref.reset()
        assert_same(obs_sub, obs_ref)
        np.testing.assert_array_equal(obs_sub[6:, 0], 0.25)
        assert sub._options == [{}] * 9  # used once
        # unseeded next reset continues every copy's episode-seed stream identically
        assert_same(sub.reset(), ref.reset())
    finally:
        sub.close()
        ref.close()


@pytest.mark.slow
def test_spawn_start_method_identical():
    fn = functools.partial(ToyParallelEnv, max_cycles=3)
    compare(lambda: ParallelEnvVecEnv(fn, 3),
            lambda: SubprocParallelVecEnv(fn, 3, n_workers=2, start_method="spawn"), steps=7)


def test_mixed_team_toy_identical():
    fn = functools.partial(ToyParallelEnv, max_cycles=3)
    kw = {"controlled_agents": ["follower_1"], "fixed_policy_fn": _fixed_toy_policy}
    compare(lambda: ParallelEnvVecEnv(fn, 4, **kw),
            lambda: SubprocParallelVecEnv(fn, 4, n_workers=2, **kw), steps=7)


@needs_formation
def test_formation_v0_rollout_identical():
    from formation_marl.train.ppo import _formation_env

    fn = functools.partial(_formation_env, "paper_static", 4, False)
    compare(lambda: ParallelEnvVecEnv(fn, 3),
            lambda: SubprocParallelVecEnv(fn, 3, n_workers=2), steps=9)


@needs_formation
def test_formation_v0_mixed_team_with_expert_identical():
    """Learner follower_0 beside the GOACM expert (one stateful controller per copy)."""
    from formation_marl.baselines import make_policy
    from formation_marl.train.ppo import _formation_env

    fn = functools.partial(_formation_env, "paper_static", 4, False)
    kw = {"controlled_agents": ["follower_0"],
          "fixed_policy_fn": functools.partial(make_policy, "expert")}
    compare(lambda: ParallelEnvVecEnv(fn, 3, **kw),
            lambda: SubprocParallelVecEnv(fn, 3, n_workers=2, **kw), steps=9)


# ---------------------------------------------------------------- VecEnv API mapping
def test_attr_method_render_and_wrapped_map_to_copies():
    fn = functools.partial(ToyParallelEnv, max_cycles=5, render_mode="rgb_array")
    venv = SubprocParallelVecEnv(fn, 3, n_workers=2)
    try:
        assert venv.render_mode == "rgb_array"
        venv.seed(0)
        venv.reset()
        assert venv.get_attr("max_cycles") == [5] * 9
        venv.set_attr("max_cycles", 9, indices=[7])          # copy 2, worker 1
        venv.set_attr("max_cycles", 8, indices=4)            # copy 1, worker 0
        assert venv.get_attr("max_cycles") == [5] * 3 + [8] * 3 + [9] * 3
        assert venv.get_attr("max_cycles", [8, 0, 3]) == [9, 5, 8]  # request order kept
        venv.env_method("state", indices=[0, 1, 2, 3, 6])
        assert venv.get_attr("n_state_calls", [0, 3, 6]) == [1, 1, 1]  # once per copy
        assert venv.env_is_wrapped(ToyParallelEnv) == [True] * 9
        assert venv.env_is_wrapped(spaces.Box, indices=[5]) == [False]
        images = venv.get_images()
        assert len(images) == 3 and images[0].shape == (4, 6, 3)
        assert venv.states().shape == (3, 4)
        with pytest.raises(AttributeError, match="no_such_attribute"):
            venv.get_attr("no_such_attribute")
        assert not venv.has_attr("no_such_attribute") and venv.has_attr("max_cycles")
        with pytest.raises(IndexError, match="indices"):
            venv.get_attr("max_cycles", [9])
        venv.step(np.zeros((9, 2), np.float32))  # the attribute errors did not break it
    finally:
        venv.close()


def test_close_terminates_workers_and_is_idempotent():
    venv = SubprocParallelVecEnv(functools.partial(ToyParallelEnv), 2, n_workers=2)
    procs = list(venv._procs)
    venv.reset()
    venv.step_async(np.zeros((6, 2), np.float32))   # close with a step still pending
    venv.close()
    assert all(not p.is_alive() for p in procs)
    assert all(p.exitcode == 0 for p in procs)
    venv.close()
    with pytest.raises(RuntimeError, match="closed"):
        venv.reset()


def test_garbage_collected_vec_env_stops_its_workers():
    import gc

    venv = SubprocParallelVecEnv(ToyParallelEnv, 2, n_workers=2)
    procs = list(venv._procs)
    assert all(p.is_alive() for p in procs)
    del venv
    gc.collect()
    assert all(not p.is_alive() and p.exitcode == 0 for p in procs)


# ---------------------------------------------------------------- errors
def test_worker_exception_raises_clear_error_then_unusable():
    fn = functools.partial(FailingEnv, fail_seed=3, fail_step=2, max_cycles=5)
    venv = SubprocParallelVecEnv(fn, 4, n_workers=2)     # copy 3 (seed 0 + 3) is in worker 1
    try:
        venv.seed(0)
        venv.reset()
        venv.step(np.zeros((12, 2), np.float32))
        with pytest.raises(SubprocWorkerError,
                           match=r"worker 1 \(env copies 2-3\) raised ValueError during "
                                 r"'step': boom at t=2") as info:
            venv.step(np.zeros((12, 2), np.float32))
        assert isinstance(info.value.__cause__, ValueError)
        text = str(info.value)
        assert "worker traceback" in text and "test_subproc_vec_env.py" in text
        with pytest.raises(SubprocWorkerError, match="unusable"):
            venv.step(np.zeros((12, 2), np.float32))
    finally:
        venv.close()
    assert all(not p.is_alive() for p in venv._procs)


def test_agent_end_error_in_worker_is_reported():
    fn = functools.partial(ToyParallelEnv, individual_end=True)
    venv = SubprocParallelVecEnv(fn, 2, n_workers=2)
    try:
        venv.reset()
        with pytest.raises(SubprocWorkerError, match="AgentEndError") as info:
            venv.step(np.zeros((6, 2), np.float32))
        assert isinstance(info.value.__cause__, AgentEndError)
    finally:
        venv.close()


def test_killed_worker_raises_instead_of_hanging():
    venv = SubprocParallelVecEnv(functools.partial(ToyParallelEnv), 2, n_workers=2)
    try:
        venv.reset()
        os.kill(venv._procs[0].pid, signal.SIGKILL)
        venv._procs[0].join(timeout=5)
        with pytest.raises(SubprocWorkerError, match=r"worker 0 \(env copy 0\)"):
            venv.step(np.zeros((6, 2), np.float32))
        with pytest.raises(SubprocWorkerError):
            venv.reset()
    finally:
        venv.close()
    assert not venv._procs[1].is_alive()


def test_construction_errors():
    with pytest.raises(TypeError, match="env_fn: .* is not picklable"):
        SubprocParallelVecEnv(lambda: ToyParallelEnv(), 2, n_workers=2)
    with pytest.raises(TypeError, match="fixed_policy_fn: .* is not picklable"):
        SubprocParallelVecEnv(ToyParallelEnv, 2, n_workers=2, controlled_agents=["follower_0"],
                              fixed_policy_fn=lambda env, agents: None)
    for bad in (0, 3, 1.5, True):
        with pytest.raises(ValueError, match=r"n_workers: .* must be an integer in \[1, n_envs"):
            SubprocParallelVecEnv(ToyParallelEnv, 2, n_workers=bad)
    with pytest.raises(ValueError, match="start_method: 'fork'"):
        SubprocParallelVecEnv(ToyParallelEnv, 2, n_workers=2, start_method="fork")
    # errors while building the copies keep their type (as in-process)
    with pytest.raises(OSError, match="no such scenario file"):
        SubprocParallelVecEnv(_broken_env_fn, 2, n_workers=2)
    with pytest.raises(ValueError, match="controlled_agents"):
        SubprocParallelVecEnv(ToyParallelEnv, 2, n_workers=2, controlled_agents=["nobody"])


def test_config_n_workers_validated():
    from formation_marl import configio
    from formation_marl.train.config import TrainConfig

    assert TrainConfig().n_workers == 1
    assert configio.from_mapping(TrainConfig, {"n_envs": 4, "n_workers": 4}).n_workers == 4
    for bad in (0, 65):
        with pytest.raises(ConfigError, match="n_workers"):
            configio.from_mapping(TrainConfig, {"n_workers": bad})
    with pytest.raises(ConfigError, match=r"n_workers: 5 must be <= n_envs = 4"):
        configio.from_mapping(TrainConfig, {"n_envs": 4, "n_workers": 5})


# ---------------------------------------------------------------- PPO reproducibility
def test_ppo_runs_identical_across_worker_counts(tmp_path):
    """Issue #3: seeded PPO with n_workers=2 is reproducible and equals n_workers=1."""
    import json

    from test_train import params, same_params, tiny

    from formation_marl.train.config import with_overrides
    from formation_marl.train.ppo import train

    fn = functools.partial(ToyParallelEnv, max_cycles=5)
    cfg = tiny(seed=3, n_envs=3, batch_size=48, total_timesteps=288)  # 3 rollouts of 9 slots
    a = train(with_overrides(cfg, n_workers=2), tmp_path / "a", env_fn=fn)
    b = train(with_overrides(cfg, n_workers=2), tmp_path / "b", env_fn=fn)
    c = train(cfg, tmp_path / "c", env_fn=fn)
    assert same_params(params(a), params(b))
    assert same_params(params(a), params(c))
    run = json.loads((tmp_path / "a" / "run.json").read_text())
    assert run["n_workers"] == 2 and run["n_slots"] == 9 and run["num_timesteps"] == 288



@needs_formation
def test_formation_ppo_identical_across_worker_counts(tmp_path):
    """The real pipeline (make_env_fn -> picklable factory): n_workers=2 == n_workers=1."""
    from test_train import params, same_params, tiny

    from formation_marl.train.config import with_overrides
    from formation_marl.train.ppo import train

    cfg = tiny(scenario="paper_static", max_cycles=12, n_envs=2, n_steps=16, batch_size=32,
               n_epochs=1, total_timesteps=128, seed=1)  # 2 rollouts of 2 copies x 2 followers
    a = train(with_overrides(cfg, n_workers=2), tmp_path / "a")
    b = train(cfg, tmp_path / "b")
    assert same_params(params(a), params(b))


# ---------------------------------------------------------------- bench --workers
@pytest.mark.parametrize(("argv", "flag"), [
    (["--workers", "0"], "--workers"),
    (["--workers", "2", "--copies", "1"], "--copies"),
    (["--copies", "4"], "--copies"),
])
def test_bench_rejects_bad_worker_flags(argv, flag, capsys):
    from formation_marl.cli import main

    assert main(["bench", "--followers", "2", "--obstacles", "0", *argv]) == 2
    err = capsys.readouterr().err
    assert flag in err and "Traceback" not in err


@needs_formation
def test_bench_workers_table(capsys):
    import argparse

    from formation_marl.commands import bench

    parser = argparse.ArgumentParser()
    bench.add_arguments(parser)
    args = parser.parse_args(["--followers", "2", "--obstacles", "0", "--rays", "4",
                              "--steps", "10", "--workers", "2", "--copies", "3"])
    assert bench.run(args) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("formation_v0 bench: 4 rays, 10 timed steps")
    start = next(i for i, line in enumerate(lines) if line.startswith("training VecEnv: 3 env"))
    assert "2 workers" in lines[start + 1] and "speed-up" in lines[start + 1]
    row = lines[start + 3].split()
    assert row[:3] == ["2", "0", "3"] and float(row[3]) > 0 and float(row[4]) > 0
    # the speed-up is printed to 2 decimals: +-0.005 of rounding (a loaded machine gives ~0.1)
    assert float(row[5]) == pytest.approx(float(row[4]) / float(row[3]), rel=0.02, abs=0.006)


def test_workers_start_from_a_directory_holding_a_shadowing_checkout(tmp_path):
    """Run from a directory whose formation_marl/ folder lacks the mapped subpackages (a
    source checkout next to a non-editable install): the fork server must still import the
    installed package (the caller's directory is restored after starting it). Fails without
    the fix only for a non-editable install (`pip install .`, as CI runs it): an editable
    install's import hook finds formation_marl.train even under the shadowing folder."""
    import subprocess
    import sys

    shadow = tmp_path / "checkout"
    (shadow / "formation_marl").mkdir(parents=True)
    (shadow / "formation_marl" / "__init__.py").write_text("")  # no train/ inside
    script = tmp_path / "run.py"
    script.write_text(
        "import functools, os\n"
        "from test_vec_env import ToyParallelEnv\n"
        "from formation_marl.train.subproc_vec_env import SubprocParallelVecEnv\n"
        "if __name__ == '__main__':\n"
        "    v = SubprocParallelVecEnv(functools.partial(ToyParallelEnv, max_cycles=3), 2,\n"
        "                              n_workers=2)\n"
        "    v.seed(0); obs = v.reset()\n"
        f"    print('ok', obs.shape[0], os.getcwd() == {str(shadow)!r})\n"
        "    v.close()\n")
    env = {**os.environ, "PYTHONPATH": os.path.dirname(os.path.abspath(__file__))}
    out = subprocess.run([sys.executable, str(script)], cwd=shadow, env=env,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "ok 6 True" in out.stdout  # 2 copies x 3 toy agents; the caller's directory restored
