"""PettingZoo's own conformance tests on formation_v0 (AEC and parallel), on the default
scenario and on a random_clutter world. Few rays and short episodes keep them fast."""

from __future__ import annotations

import functools
import types

import numpy as np
import pettingzoo
import pytest
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
    seed_test,
    state_test,
)

from formation_marl.envs import ENV_ID, formation_v0
from formation_marl.envs.formation_env import FormationEnv
from formation_marl.sim.scenarios import random_clutter

SMALL = {"sensor.n_rays": 8}
CASES = {
    "paper_static": dict(scenario="paper_static", **SMALL),
    "random_clutter": dict(scenario=random_clutter(seed=3, n_followers=3, n_static=6,
                                                   n_moving=2), **SMALL),
}


def _kwargs(case: str, **extra):
    return {**CASES[case], **extra}


@pytest.fixture(params=list(CASES))
def case(request):
    return request.param


def test_api_test_aec(case):
    env = formation_v0.env(**_kwargs(case, max_cycles=40))
    api_test(env, num_cycles=40)


def test_parallel_api_test(case):
    env = formation_v0.parallel_env(**_kwargs(case))
    parallel_api_test(env, num_cycles=40)


def test_seed_test_aec(case):
    seed_test(functools.partial(formation_v0.env, **_kwargs(case, max_cycles=30)),
              num_cycles=30)


def test_parallel_seed_test(case):
    parallel_seed_test(functools.partial(formation_v0.parallel_env,
                                         **_kwargs(case, max_cycles=30)), num_cycles=30)


def test_max_cycles_test(case):
    mod = types.SimpleNamespace(
        env=functools.partial(formation_v0.env, **_kwargs(case)),
        parallel_env=functools.partial(formation_v0.parallel_env, **_kwargs(case)),
    )
    max_cycles_test(mod)


def test_max_cycles_test_on_the_module_itself():
    max_cycles_test(formation_v0)


def test_render_test(case, monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    render_test(functools.partial(formation_v0.env, **_kwargs(case, max_cycles=20)))


def test_state_test(case):
    state_test(formation_v0.env(**_kwargs(case, max_cycles=20)),
               formation_v0.parallel_env(**_kwargs(case, max_cycles=20)), num_cycles=10)


def test_entry_points_and_unwrapped():
    par = formation_v0.parallel_env(**SMALL)
    assert isinstance(par, FormationEnv) and isinstance(par, pettingzoo.ParallelEnv)
    aec = formation_v0.env(**SMALL)
    assert isinstance(aec, pettingzoo.AECEnv)
    assert isinstance(aec.unwrapped, FormationEnv)
    assert isinstance(formation_v0.raw_env(**SMALL).unwrapped, FormationEnv)
    assert par.scenario.name == "paper_static" and par.possible_agents == ["follower_0",
                                                                           "follower_1"]
    assert par.metadata is formation_v0.metadata


def test_registered_with_pettingzoo_registry():
    assert hasattr(pettingzoo, "make"), "pettingzoo >= 1.28 has a registry"
    par = pettingzoo.make("parallel", ENV_ID, max_cycles=5, **SMALL)
    assert isinstance(par, FormationEnv) and par.max_cycles == 5
    aec = pettingzoo.make("aec", "formation_marl/formation_v0", **SMALL)
    assert isinstance(aec.unwrapped, FormationEnv)


def test_aec_and_parallel_agree():
    """The AEC view steps the same World as the parallel env (same seed, same actions)."""
    kw = _kwargs("random_clutter", max_cycles=15)
    par = formation_v0.parallel_env(**kw)
    aec = formation_v0.env(**kw)
    obs, _ = par.reset(seed=4)
    aec.reset(seed=4)
    rng = np.random.default_rng(0)
    while par.agents:
        actions = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in par.agents}
        for agent in aec.agent_iter(len(par.agents)):
            o, *_ = aec.last()
            np.testing.assert_array_equal(o, obs[agent])
            aec.step(actions[agent])
        obs, rewards, *_ = par.step(actions)
        for agent in par.possible_agents:
            assert aec.rewards[agent] == rewards[agent]


def test_render_command_writes_gif_and_frames(tmp_path, capsys):
    import argparse

    from PIL import Image

    from formation_marl.commands import render

    parser = argparse.ArgumentParser()
    render.add_arguments(parser)
    gif = tmp_path / "run.gif"
    assert render.run(parser.parse_args(["--steps", "6", "--policy", "random", "--every", "2",
                                         "--out", str(gif)])) == 0
    with Image.open(gif) as im:
        assert im.n_frames == 4  # reset frame + steps 2, 4, 6
    frames = tmp_path / "frames"
    assert render.run(parser.parse_args(["--steps", "3", "--every", "1",
                                         "--out", str(frames)])) == 0
    assert sorted(p.name for p in frames.iterdir()) == [f"frame_{i:05d}.png" for i in range(4)]
    assert "GIF with 4 frames" in capsys.readouterr().out
    with pytest.raises(ValueError, match="--policy"):
        render.run(parser.parse_args(["--policy", "nope"]))


def test_bench_command_quick_cell_runs(capsys):
    import argparse

    from formation_marl.commands import bench

    parser = argparse.ArgumentParser()
    bench.add_arguments(parser)
    assert bench.run(parser.parse_args(["--followers", "2", "--obstacles", "10", "--rays", "8",
                                        "--steps", "5"])) == 0
    out = capsys.readouterr().out
    assert "env step/s" in out and "agent step/s" in out and "pymunk step/s" in out
    lines = out.strip().splitlines()
    row = lines[3].split()
    assert row[:2] == ["2", "10"] and all(float(v) > 0 for v in row[2:9])
    assert int(row[-2]) >= 0
    if row[-1] != bench.UNTRUSTED:  # on a busy machine the floor ratios are withheld
        assert float(row[-1]) > 1.0  # the env is slower than pymunk's C work
    assert lines[-1].startswith("targets (issue #3): agent-steps/s >= 10,000 in ")
    assert "cells with a trustworthy floor" in lines[-1]
    assert len(bench.clutter_scenario(2, 60, 8).obstacles) == 60
