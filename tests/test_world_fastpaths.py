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
    rf = w.range_finder
    bounds = w.scenario.arena.bounds
    xmin, xmax, ymin, ymax = bounds
    rng = np.random.default_rng(7)
    n_hit = n_skipped = n_all = 0
    for name in w.names:
        rb = w._robots[name]  # noqa: SLF001 - own hull excluded through the robot's filter
        for x, y, a in rng.uniform((xmin - 0.5, ymin - 0.5, -9.0), (xmax + 0.5, ymax + 0.5, 9.0),
                                   size=(150, 3)):
            x, y, a = float(x), float(y), float(a)
            # the world's own circles for this robot (grid cell, moving shapes, other robots)
            circles = w._ray_circles_for(name, x, y)  # noqa: SLF001
            full = rf.cast(w.space, x, y, a, rb.ray_filter)
            fast = rf.cast(w.space, x, y, a, rb.ray_filter, circles=circles, bounds=bounds)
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


def test_batched_accessors_equal_the_per_robot_ones():
    w = ray_test_world()
    w2 = ray_test_world()  # same seed and steps: identical state and random stream
    scans = w.scans()
    assert scans.shape == (len(w.followers), w.range_finder.n_rays)
    for i, n in enumerate(w.followers):
        np.testing.assert_array_equal(scans[i], w2.scan(n))
    np.testing.assert_array_equal(w.poses(), np.array([w.pose(n) for n in w.names]))
    np.testing.assert_array_equal(w.body_velocities(),
                                  np.array([w.body_velocity(n) for n in w.names]))
    np.testing.assert_array_equal(w.min_clearances(), [w.min_clearance(n) for n in w.followers])
    poses, velocities = w.robot_states()
    assert np.array(poses).tobytes() == w.poses().tobytes()
    assert np.array(velocities).tobytes() == w.body_velocities().tobytes()
    ro = w.follower_readout()
    assert ro.comms == [w.comms_up(n) for n in w.followers]
    assert [list(t) for t in ro.torque] == [w.applied_torque(n).tolist() for n in w.followers]
    assert ro.clearance == [w.min_clearance(n) for n in w.followers]
    assert ro.nearest == [w.nearest_obstacle(n) for n in w.followers]
    assert ro.collided == [w.collisions_this_step(n) for n in w.followers]
    assert ro.collisions == [w.collision_count(n) for n in w.followers]
    assert any(ro.collided) and not all(ro.collided)  # both kinds of follower present
    assert w.poses(["follower_1"]).shape == (1, 3)
    with pytest.raises(KeyError, match="unknown robot"):
        w.poses(["nobody"])
