"""Batched / scalar fast paths of the World and range finder (issue #3, round 2) against the
one-at-a-time reference paths: identical values, not timings."""

from __future__ import annotations

import numpy as np
import pytest

from formation_marl.commands.bench import clutter_scenario
from formation_marl.sim.world import World


@pytest.fixture(scope="module")
def world() -> World:
    w = World(clutter_scenario(4, 60, 24, seed=2), np.random.default_rng(3))
    for _ in range(25):
        w.step({n: np.array([0.3, 0.2]) for n in w.followers})
    return w


@pytest.mark.parametrize("walls", [True, False])
def test_candidate_rays_many_equals_one_sensor_prefilter(world, walls):
    rf = world.range_finder
    bounds = world.scenario.arena.bounds if walls else None
    xmin, xmax, ymin, ymax = world.scenario.arena.bounds
    circles = world._current_ray_circles()  # noqa: SLF001 - the prefilter's own input
    rng = np.random.default_rng(11)
    n_rays_seen = n_empty = 0
    for _ in range(60):
        k = int(rng.integers(1, 7))
        xs = rng.uniform(xmin - 0.3, xmax + 0.3, k).tolist()
        ys = rng.uniform(ymin - 0.3, ymax + 0.3, k).tolist()
        hs = rng.uniform(-7.0, 7.0, k).tolist()
        near = rng.random((k, len(circles))) < rng.choice([0.0, 0.5, 1.0])
        many = rf.candidate_rays_many(xs, ys, hs, circles, near, bounds)
        for j in range(k):
            one = rf._candidate_rays(xs[j], ys[j], hs[j], circles[near[j]], bounds)  # noqa: SLF001
            assert many[j] == one
            n_rays_seen += len(one)
            n_empty += not one
    assert n_rays_seen > 100 and n_empty > 5  # both kinds of sensor really exercised


def test_cast_with_precomputed_rays_equals_cast_of_every_ray(world):
    rf = world.range_finder
    for name in world.names:
        rb = world._robots[name]  # noqa: SLF001 - the robot's own ray filter
        x, y = rb.body.position
        a = rb.body.angle
        rays = world._candidate_rays_all()[world.names.index(name)]  # noqa: SLF001
        full = rf.cast(world.space, x, y, a, rb.ray_filter)
        np.testing.assert_array_equal(rf.cast(world.space, x, y, a, rb.ray_filter, rays=rays),
                                      full)
        # rays=[] casts nothing: every range is max_range
        assert (rf.cast(world.space, x, y, a, rb.ray_filter, rays=[]) == rf.max_range).all()
    assert any((world.scan(n) < rf.max_range).any() for n in world.followers)


@pytest.mark.parametrize("n_followers", [2, 3, 5])
def test_env_neighbour_block_scalar_path_is_bit_identical_to_numpy(n_followers):
    from formation_marl.envs.formation_env import FormationEnv

    env = FormationEnv(scenario=clutter_scenario(n_followers, 10, 8, seed=0))
    env.reset(seed=0)
    r = env.agent_spec(env.possible_agents[0]).comms_range
    rng = np.random.default_rng(n_followers)
    n_absent = n_present = n_neg_zero = 0
    for _ in range(200):
        P = rng.uniform(-r, r, (n_followers, 3))
        P[:, 2] *= 4.0 / r  # headings in (-4, 4) rad: the wrap is exercised
        ref = env._neighbours_numpy(P).copy()  # noqa: SLF001 - the two internal paths
        fast = np.array(env._neighbours_scalar(P))  # noqa: SLF001
        assert fast.tobytes() == ref.tobytes()  # same bits, signed zeros included
        present = ref[:, 3::4]
        n_present += int(present.sum())
        n_absent += int((present == 0).sum())
        n_neg_zero += int(np.signbit(ref[ref == 0.0]).sum())
    assert n_present > 50 and n_absent > 50 and n_neg_zero > 10
