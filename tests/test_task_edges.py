"""Edges of ``envs/task.py`` found by mutation testing (scripts/mutation.py, target ``env``).

Expected values come from the scenario (poses, obstacle geometry, config fields) or from the
``FormationEnv`` docstring, never from the task code.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from formation_marl.configio import from_mapping
from formation_marl.envs.formation_v0 import parallel_env
from formation_marl.envs.task import REWARD_TERMS
from formation_marl.sim.config import ScenarioConfig

F0, F1 = "follower_0", "follower_1"


def two_followers(**kw) -> ScenarioConfig:
    """follower_0 with a circle 0.4 m from its hull, follower_1 3 m away, a parked leader."""
    data = dict(
        name="edges",
        leader=dict(trajectory=dict(kind="static", x0=3.0, y0=0.0)),
        followers=[dict(l=1.0, beta=math.pi / 2, initial_pose=[0.0, 0.0, 0.0]),
                   dict(l=1.0, beta=-math.pi / 2, initial_pose=[0.0, -3.0, math.pi / 2])],
        obstacles=[dict(shape="circle", position=[0.0, 0.8], radius=0.2)],
        sensor=dict(n_rays=8), max_cycles=50)
    data.update(kw)
    return from_mapping(ScenarioConfig, data)


@pytest.fixture  # per test: mutation testing maps tests to the code they run
def env():
    e = parallel_env(scenario=two_followers())
    yield e
    e.close()


def test_reset_infos_report_no_collision_zero_terms_and_the_start(env):
    """After reset nothing has happened yet: no contact, every reward term exactly 0.0, no
    path, time 0, the link up (the first message is always received)."""
    _, infos = env.reset(seed=3)
    for agent in (F0, F1):
        info = infos[agent]
        assert info["collision"] is False and info["collisions"] == 0
        assert info["reward_terms"] == dict.fromkeys(REWARD_TERMS, 0.0)
        assert all(type(v) is float for v in info["reward_terms"].values())
        assert info["path_length"] == 0.0 and info["time"] == 0.0
        assert info["comms"] is True
    # follower_0's hull (0.2 m default) is 0.8 - 0.2 - 0.2 = 0.4 m from the circle's surface
    assert infos[F0]["min_clearance"] == pytest.approx(0.4, abs=1e-9)
    assert infos[F0]["nearest_obstacle"] == 0
    np.testing.assert_array_equal(infos[F1]["pose"], [0.0, -3.0, math.pi / 2])


def test_a_non_finite_reading_is_clipped_or_raises_naming_the_follower(env, monkeypatch):
    """+inf in a range is clipped into the bound 1; NaN raises ``FloatingPointError`` naming
    the follower whose observation it reached (docstring: NaN never leaks)."""
    env.reset(seed=0)
    acts = {a: np.zeros(2, dtype=np.float32) for a in env.agents}
    real_scans = env.world.scans

    def scans_with(value, row):
        def scans():
            out = np.array(real_scans(), dtype=float)
            out[row, 5] = value
            return out
        return scans

    monkeypatch.setattr(env.world, "scans", scans_with(np.inf, 0))
    obs, *_ = env.step(acts)
    assert obs[F0][env.obs_slices["ranges"]][5] == 1.0
    assert np.isfinite(obs[F1]).all()
    monkeypatch.setattr(env.world, "scans", scans_with(np.nan, 1))
    with pytest.raises(FloatingPointError, match=r"non-finite observation for 'follower_1' at "
                                                 r"t = 0\.040 s"):
        env.step(acts)
