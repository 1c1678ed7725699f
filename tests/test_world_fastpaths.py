"""World fast paths (issue #3) against brute-force references: exact values, not timings."""

from __future__ import annotations

import math

import numpy as np
import pytest

from formation_marl.commands.bench import clutter_scenario
from formation_marl.configio import from_mapping
from formation_marl.sim.config import ScenarioConfig
from formation_marl.sim.world import NO_OBSTACLE_CLEARANCE, World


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
