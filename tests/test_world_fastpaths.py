"""World fast paths (issue #3) against brute-force references: exact values, not timings."""

from __future__ import annotations

import math

import numpy as np
import pytest

from formation_marl.commands.bench import clutter_scenario
from formation_marl.configio import from_mapping
from formation_marl.sim.config import ScenarioConfig
from formation_marl.sim.world import (
    NO_OBSTACLE_CLEARANCE,
    World,
)


@pytest.fixture(scope="module")
def clutter_world() -> World:
    """4 followers, 60 obstacles (some moving), walls; stepped so moving shapes moved."""
    w = World(clutter_scenario(4, 60, 16, seed=3), np.random.default_rng(1))
    for _ in range(40):
        w.step({n: np.array([0.3, 0.25]) for n in w.followers})
    return w


def brute_nearest(w: World, x: float, y: float) -> tuple[float, int]:
    """The original loop over every obstacle shape (first index wins a tie)."""
    best, best_i = math.inf, -1
    for i, shape in enumerate(w._obstacle_shapes):  # noqa: SLF001 - reference needs shapes
        d = shape.point_query((x, y)).distance
        if d < best:
            best, best_i = d, i
    return best, best_i


def test_nearest_obstacle_query_matches_brute_force(clutter_world):
    w = clutter_world
    xmin, xmax, ymin, ymax = w.scenario.arena.bounds
    rng = np.random.default_rng(0)
    # inside the arena, far outside it (beyond the first search radius: fallback query) and
    # at obstacle centres (inside a shape: negative distance)
    pts = [tuple(p) for p in rng.uniform((xmin, ymin), (xmax, ymax), size=(300, 2))]
    pts += [(xmax + 50.0, ymax + 30.0), (xmin - 200.0, 0.0), (0.0, ymin - 1e4)]
    pts += [tuple(map(float, st.position)) for st in w.obstacles]
    n_far = n_inside = 0
    for x, y in pts:
        d, i = w._nearest_obstacle_at(float(x), float(y))  # noqa: SLF001
        ref_d, ref_i = brute_nearest(w, float(x), float(y))
        assert d == ref_d  # bit-identical distance
        assert i == ref_i
        n_far += d >= w._near_radius  # noqa: SLF001
        n_inside += d < 0.0
    assert n_far >= 3 and n_inside >= len(w.obstacles)  # both branches really exercised


def test_min_clearance_matches_brute_force_over_an_episode():
    w = World(clutter_scenario(3, 80, 16, seed=5), np.random.default_rng(2))
    xmin, xmax, ymin, ymax = w.scenario.arena.bounds
    rng = np.random.default_rng(4)
    for _ in range(60):
        w.step({n: rng.uniform(-0.5, 0.5, 2) for n in w.followers})
        for n in w.followers:
            x, y = w.pose(n)[:2]
            best, best_i = brute_nearest(w, x, y)
            wall = min(x - xmin, xmax - x, y - ymin, ymax - y)
            assert w.min_clearance(n) == min(best, wall) - w.scenario.robot.body_radius
            assert w.nearest_obstacle(n) == best_i


def test_no_obstacles_no_walls_gives_sentinel():
    sc = from_mapping(ScenarioConfig, {
        "leader": {"v_max": 0.6},
        "followers": [{"l": 1.2, "beta": -1.0, "initial_pose": [3.0, 3.0, 0.0]}],
        "arena": {"walls": False}, "obstacles": []})
    w = World(sc, np.random.default_rng(0))
    w.step({})
    assert w.min_clearance("follower_0") == NO_OBSTACLE_CLEARANCE
    assert w.nearest_obstacle("follower_0") == -1


def ray_test_world() -> World:
    """Walls, static circles / boxes / an off-centre triangle, a moving box, 3 followers."""
    sc = from_mapping(ScenarioConfig, {
        "leader": {"v_max": 0.6},
        "followers": [{"l": 0.6, "beta": -1.0, "initial_pose": [1.0, 0.5, 0.3]},
                      {"l": 0.6, "beta": 1.0, "initial_pose": [1.2, 0.9, 2.0], "leader":
                       "follower_0"},
                      {"l": 0.6, "beta": 2.0, "initial_pose": [0.7, 1.3, -1.0]}],
        "arena": {"bounds": [-2.0, 4.0, -2.0, 3.0], "walls": True},
        "sensor": {"n_rays": 64, "max_range": 1.5},
        "obstacles": [
            {"shape": "circle", "position": [2.0, 1.0], "radius": 0.2},
            {"shape": "box", "position": [0.0, -1.0], "size": [0.8, 0.2], "angle": 0.6},
            {"shape": "polygon", "position": [2.5, -1.0],
             "vertices": [[0.3, 0.1], [0.9, 0.2], [0.5, 0.7]]},
            {"shape": "box", "size": [0.3, 0.5], "angle": 0.2,
             "motion": {"kind": "linear", "x0": -1.0, "y0": 1.5, "vx": 0.2, "vy": -0.1}},
        ]})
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
    # the world's own scans (snapshot poses) agree with casting every ray as well
    for name in w.followers:
        body = w._robots[name].body  # noqa: SLF001 - rays use the raw (unwrapped) heading
        x, y = body.position
        np.testing.assert_array_equal(
            w.scan(name), rf.cast(w.space, x, y, body.angle, w._robots[name].ray_filter))  # noqa: SLF001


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
