"""Batched / scalar fast paths of the World and range finder (issue #3, round 2) against the
one-at-a-time reference paths: identical values, not timings."""

from __future__ import annotations

import math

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


def _all_circles_for(world: World, name: str) -> list[tuple[float, float, float]]:
    """Brute-force prefilter input: every static obstacle (no grid), moving ones, robots."""
    static = [tuple(row) for row in world._ray_static.tolist()]  # noqa: SLF001
    x, y = world._snapshot(world._robots[name])[:2]  # noqa: SLF001
    grid = world._ray_circles_for(name, x, y)  # noqa: SLF001
    dynamic = grid[len(world._static_ray_circles(  # noqa: SLF001
        math.floor(x / world._ray_cell_m), math.floor(y / world._ray_cell_m))):]  # noqa: SLF001
    return static + dynamic


@pytest.mark.parametrize("walls", [True, False])
def test_grid_prefilter_equals_brute_force_circles(world, walls):
    """The static-obstacle grid drops only circles no ray can reach: the candidate rays from
    the grid's circles equal those from every circle, for random sensor poses."""
    rf = world.range_finder
    bounds = world.scenario.arena.bounds if walls else None
    xmin, xmax, ymin, ymax = world.scenario.arena.bounds
    rng = np.random.default_rng(11)
    n_rays_seen = n_empty = 0
    for name in world.names:
        everything = _all_circles_for(world, name)
        n_dyn = len(everything) - len(world._ray_static)  # noqa: SLF001
        for _ in range(60):
            x, y = rng.uniform((xmin - 0.3, ymin - 0.3), (xmax + 0.3, ymax + 0.3)).tolist()
            h = float(rng.uniform(-7.0, 7.0))
            grid = world._ray_circles_for(name, x, y)  # noqa: SLF001
            assert grid[len(grid) - n_dyn:] == everything[len(everything) - n_dyn:]
            assert len(grid) < len(everything)  # the grid really dropped far obstacles
            one = rf.candidate_rays(x, y, h, grid, bounds)
            assert one == rf.candidate_rays(x, y, h, everything, bounds)
            n_rays_seen += len(one)
            n_empty += not one
    assert n_rays_seen > 100 and n_empty > 5  # both kinds of sensor really exercised


def test_cast_with_precomputed_rays_equals_cast_of_every_ray(world):
    rf = world.range_finder
    for name in world.names:
        rb = world._robots[name]  # noqa: SLF001 - the robot's own ray filter
        x, y = rb.body.position
        a = rb.body.angle
        rays = rf.candidate_rays(x, y, a, world._ray_circles_for(name, x, y),  # noqa: SLF001
                                 world.scenario.arena.bounds)
        full = rf.cast(world.space, x, y, a, rb.ray_filter)
        np.testing.assert_array_equal(rf.cast(world.space, x, y, a, rb.ray_filter, rays=rays),
                                      full)
        # rays=[] casts nothing: every range is max_range
        assert (rf.cast(world.space, x, y, a, rb.ray_filter, rays=[]) == rf.max_range).all()
    assert any((world.scan(n) < rf.max_range).any() for n in world.followers)
