"""Batched / scalar fast paths of the World and range finder (issue #3, round 2) against the
one-at-a-time reference paths: identical values, not timings."""

from __future__ import annotations

import numpy as np
import pytest
import world_facts as wf

from formation_marl.commands.bench import clutter_scenario
from formation_marl.sim.world import World


@pytest.fixture(scope="module")
def world() -> World:
    w = World(clutter_scenario(4, 60, 24, seed=2), np.random.default_rng(3))
    for _ in range(25):
        w.step({n: np.array([0.3, 0.2]) for n in w.followers})
    return w


# The static-obstacle grid of the ray prefilter is checked through its public effect, the
# World's scans, against a closed-form caster over every shape: tests/test_world_geometry.py.


def test_cast_with_precomputed_rays_equals_cast_of_every_ray(world):
    rf = world.sensing.range_finder
    space = world.physics.space
    for rb, ray_filter in zip(world.physics.robots, world.sensing.ray_filters, strict=True):
        x, y = rb.body.position
        a = rb.body.angle
        rays = rf.candidate_rays(x, y, a, world.sensing.ray_circles(rb.index, x, y),
                                 world.scenario.arena.bounds)
        full = rf.cast(space, x, y, a, ray_filter)
        np.testing.assert_array_equal(rf.cast(space, x, y, a, ray_filter, rays=rays), full)
        # rays=[] casts nothing: every range is max_range
        assert (rf.cast(space, x, y, a, ray_filter, rays=[]) == rf.max_range).all()
    assert any((wf.scan(world, n) < rf.max_range).any() for n in world.followers)
