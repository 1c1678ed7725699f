"""World fast paths (issue #3) against brute-force references: exact values, not timings."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_world_geometry import mixed_world

from formation_marl.sim.world import (
    World,
)


def ray_test_world() -> World:
    """test_world_geometry's mixed world (walls, static and moving circles, boxes and
    triangles) with 3 followers close together, stepped 30 times."""
    sc = mixed_world(walls=True, followers=[
        {"l": 0.6, "beta": -1.0, "initial_pose": [1.0, 0.5, 0.3]},
        {"l": 0.6, "beta": 1.0, "initial_pose": [1.2, 0.9, 2.0], "leader": "follower_0"},
        {"l": 0.6, "beta": 2.0, "initial_pose": [0.7, 1.3, -1.0]}])
    w = World(sc, np.random.default_rng(0))
    for _ in range(30):
        w.step({n: np.array([0.2, 0.3]) for n in w.followers})
    return w


def test_ray_prefilter_gives_the_same_ranges_as_casting_every_ray():
    w = ray_test_world()
    rf = w.sensing.range_finder
    space = w.physics.space
    bounds = w.scenario.arena.bounds
    xmin, xmax, ymin, ymax = bounds
    rng = np.random.default_rng(7)
    n_hit = n_skipped = n_all = 0
    for k, ray_filter in enumerate(w.sensing.ray_filters):  # own hull excluded by its filter
        for x, y, a in rng.uniform((xmin - 0.5, ymin - 0.5, -9.0), (xmax + 0.5, ymax + 0.5, 9.0),
                                   size=(150, 3)):
            x, y, a = float(x), float(y), float(a)
            # the world's own circles for this robot (grid cell, moving shapes, other robots)
            circles = w.sensing.ray_circles(k, x, y)
            full = rf.cast(space, x, y, a, ray_filter)
            fast = rf.cast(space, x, y, a, ray_filter, circles=circles, bounds=bounds)
            np.testing.assert_array_equal(fast, full)
            n_hit += int((full < rf.max_range).sum())
            rays = rf.candidate_rays(x, y, a, circles, bounds)
            assert rays == sorted(set(rays))
            # every ray that hits is a candidate (the prefilter is conservative)
            assert set(np.flatnonzero(full < rf.max_range).tolist()) <= set(rays)
            n_skipped += len(full) - len(rays)
            n_all += len(rays) == len(full)
    assert n_hit > 1000 and n_skipped > 1000 and n_all > 10  # all three cases happened
    # (the World's own scans against an independent closed-form caster:
    # tests/test_world_geometry.py)


def test_ray_sectors_cover_grazing_rays_and_wraparound():
    """Sector edges: a circle straddling the +-pi seam of the body angles and a ray grazing
    a circle at exactly the circle's tangent angle are both kept."""
    from formation_marl.sim.config import SensorConfig
    from formation_marl.sim.sensors import RangeFinder

    rf = RangeFinder(SensorConfig(n_rays=8, max_range=2.0))  # angles -pi + k pi / 4
    # circle straight behind (bearing pi): rays 0 (-pi) and, for a wide circle, 1 and 7
    assert rf.candidate_rays(0.0, 0.0, 0.0, [(-1.0, 0.0, 0.1)], None) == [0]
    assert rf.candidate_rays(0.0, 0.0, 0.0, [(-1.0, 0.0, 0.9)], None) == [0, 1, 7]
    # tangent: circle of radius sin(pi/4) at distance 1, bearing pi/2 -> rays at pi/4 and
    # 3 pi/4 graze it (indices 5 and 7) and ray 6 (pi/2) goes through it
    assert rf.candidate_rays(0.0, 0.0, 0.0, [(0.0, 1.0, math.sin(math.pi / 4))], None) \
        == [5, 6, 7]
    # beyond reach, inside the shape, and walls
    assert rf.candidate_rays(0.0, 0.0, 0.0, [(3.0, 0.0, 0.5)], None) == []
    assert rf.candidate_rays(0.0, 0.0, 0.0, [(0.1, 0.0, 0.5)], None) == list(range(8))
    assert rf.candidate_rays(0.0, 0.0, 0.0, [], (-1.0, 5.0, -5.0, 5.0)) == [0, 1, 7]
    assert rf.candidate_rays(-2.0, 0.0, 0.0, [], (-1.0, 5.0, -5.0, 5.0)) == list(range(8))
    # the heading rotates the sectors: facing +pi/2, the wall at x = -1 is on the left (+pi/2)
    assert rf.candidate_rays(0.0, 0.0, math.pi / 2, [], (-1.0, 5.0, -5.0, 5.0)) == [5, 6, 7]


def test_world_facts_are_batched_once_per_step_and_read_only():
    """World.states / scans / readout: one row per robot (scans: per follower), computed once
    per step (the noisy scans are not redrawn within a step), read-only."""
    w = ray_test_world()
    R, F = len(w.names), len(w.followers)
    states, scans, readout = w.states(), w.scans(), w.readout()
    assert states.poses.shape == (R, 3) and states.velocities.shape == (R, 2)
    assert scans.shape == (F, w.sensing.range_finder.n_rays)
    assert all(len(field) == R for field in readout)
    assert w.states() is states and w.scans() is scans and w.readout() is readout
    for arr in (states.poses, states.velocities, scans):
        with pytest.raises(ValueError, match="read-only"):
            arr[0, 0] = 0.0
    collided = readout.collided[1:]
    assert any(collided) and not all(collided)  # both kinds of follower present
    w.step({})
    assert w.states() is not states and w.scans() is not scans and w.readout() is not readout
    with pytest.raises(KeyError, match="unknown robot"):
        w.physics.robot_index("nobody")
