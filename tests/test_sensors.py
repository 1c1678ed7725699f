"""Range finder (Section 2.3): analytic ranges, own hull skipped, seeded noise and dropout."""

from __future__ import annotations

import math

import numpy as np
import pytest
import world_facts as wf

from formation_marl.configio import from_mapping
from formation_marl.sim.config import ScenarioConfig, SensorConfig
from formation_marl.sim.world import World

ROBOT = [10.0, 10.0, 0.7]


def make(obstacles=(), sensor=None, followers=None, **kw) -> ScenarioConfig:
    data = {"leader": {"v_max": 0.6},
            "followers": followers or [{"l": 1.2, "beta": -1.0, "initial_pose": ROBOT}],
            "obstacles": list(obstacles), "sensor": sensor or {}}
    data.update(kw)
    return from_mapping(ScenarioConfig, data)


def test_ray_angles_full_circle_and_partial_fov():
    full = SensorConfig(n_rays=8).ray_angles()
    np.testing.assert_allclose(full, -math.pi + 2 * math.pi * np.arange(8) / 8)
    part = SensorConfig(n_rays=5, fov_deg=90.0).ray_angles()
    np.testing.assert_allclose(part, np.radians([-45, -22.5, 0, 22.5, 45]))
    assert np.all(np.diff(part) > 0)
    np.testing.assert_array_equal(SensorConfig(n_rays=1, fov_deg=60.0).ray_angles(), [0.0])


def test_no_hit_reads_max_range_and_own_hull_is_skipped():
    w = World(make(), np.random.default_rng(0))
    scan = wf.scan(w, "follower_0")
    assert scan.dtype == np.float64 and scan.shape == (32,)
    np.testing.assert_array_equal(scan, 1.5)  # rays start inside the own hull: not hit


@pytest.mark.parametrize("k", [16, 3, 27])
def test_circle_at_known_distance_gives_analytic_range(k):
    """A circle of radius r centred D m away along ray k (body angle alpha_k) reads D - r on that
    ray and, for the neighbouring rays, the analytic ray-circle intersection."""
    angles = SensorConfig().ray_angles()
    alpha = angles[k]
    D, r = 1.0, 0.25
    th = ROBOT[2] + alpha
    c = (ROBOT[0] + D * math.cos(th), ROBOT[1] + D * math.sin(th))
    w = World(make(obstacles=[{"shape": "circle", "position": list(c), "radius": r}]),
              np.random.default_rng(0))
    scan = wf.scan(w, "follower_0")
    assert scan[k] == pytest.approx(D - r, abs=1e-9)
    for j in range(32):
        delta = angles[j] - alpha
        b = D * math.cos(delta)
        disc = b * b - (D * D - r * r)
        expected = b - math.sqrt(disc) if disc >= 0 and b > 0 else 1.5
        assert scan[j] == pytest.approx(min(expected, 1.5), abs=1e-9)
    assert np.sum(scan < 1.5) >= 3


def test_box_and_wall_ranges():
    sc = make(followers=[{"l": 1.2, "beta": -1.0, "initial_pose": [1.0, 0.0, 0.0]}],
              obstacles=[{"shape": "box", "position": [1.0, 1.0], "size": [0.4, 0.4]}],
              arena={"bounds": [-5.0, 2.2, -5.0, 5.0], "walls": True})
    w = World(sc, np.random.default_rng(0))
    scan = wf.scan(w, "follower_0")
    angles = w.ray_angles
    ahead = int(np.argmin(np.abs(angles)))
    left = int(np.argmin(np.abs(angles - math.pi / 2)))
    assert scan[ahead] == pytest.approx(1.2, abs=1e-9)  # wall at x = 2.2
    assert scan[left] == pytest.approx(0.8, abs=1e-9)  # box bottom face at y = 0.8


def test_other_robots_are_seen():
    sc = make(followers=[{"l": 1.2, "beta": -1.0, "initial_pose": [10.0, 10.0, 0.0]},
                         {"l": 1.2, "beta": 1.0, "initial_pose": [11.0, 10.0, 2.0]}])
    w = World(sc, np.random.default_rng(0))
    ahead = int(np.argmin(np.abs(w.ray_angles)))
    assert wf.scan(w, "follower_0")[ahead] == pytest.approx(1.0 - 0.2, abs=1e-9)
    # follower_0 lies at world angle pi from follower_1, i.e. body angle pi - 2
    toward = int(np.argmin(np.abs(np.remainder(w.ray_angles - (math.pi - 2.0) + math.pi,
                                               2 * math.pi) - math.pi)))
    assert wf.scan(w, "follower_1")[toward] == pytest.approx(0.8, abs=0.01)


def test_noise_and_dropout_are_seeded():
    obst = [{"shape": "circle", "position": [10.8, 10.6], "radius": 0.4}]
    sc = make(obstacles=obst, sensor={"noise_std": 0.05, "dropout_prob": 0.2})
    clean = wf.scan(World(make(obstacles=obst), np.random.default_rng(0)), "follower_0")
    hits = clean < 1.5
    assert hits.sum() >= 4
    s1 = wf.scan(World(sc, np.random.default_rng(3)), "follower_0")
    s2 = wf.scan(World(sc, np.random.default_rng(3)), "follower_0")
    s3 = wf.scan(World(sc, np.random.default_rng(4)), "follower_0")
    np.testing.assert_array_equal(s1, s2)
    assert not np.array_equal(s1, s3)
    assert np.all((s1 >= 0.0) & (s1 <= 1.5))
    assert np.all(s1[~hits] == 1.5)  # noise only on hits; dropped rays read max range
    assert not np.array_equal(s1[hits], clean[hits])


def test_noise_statistics_and_dropout_rate():
    sc = make(sensor={"n_rays": 256, "noise_std": 0.02, "dropout_prob": 0.25, "max_range": 5.0},
              arena={"bounds": [7.0, 13.0, 7.0, 13.0], "walls": True})
    w = World(sc, np.random.default_rng(11))
    clean = wf.scan(World(make(sensor={"n_rays": 256, "max_range": 5.0},
                               arena={"bounds": [7.0, 13.0, 7.0, 13.0], "walls": True}),
                          np.random.default_rng(0)), "follower_0")
    assert np.all(clean < 5.0)  # every ray hits a wall
    drops, errs = [], []
    for _ in range(20):
        w.step({})
        s = wf.scan(w, "follower_0")
        dropped = s == 5.0
        drops.append(dropped.mean())
        errs.append(s[~dropped] - clean[~dropped])
    assert np.mean(drops) == pytest.approx(0.25, abs=0.03)
    assert np.std(np.concatenate(errs)) == pytest.approx(0.02, rel=0.1)


def test_scan_is_cached_within_a_step():
    obst = [{"shape": "circle", "position": [10.8, 10.6], "radius": 0.4}]
    w = World(make(obstacles=obst, sensor={"noise_std": 0.05}), np.random.default_rng(0))
    a = wf.scan(w, "follower_0")
    a[:] = -1.0  # callers get a copy
    b = wf.scan(w, "follower_0")
    assert np.all(b >= 0.0)
    np.testing.assert_array_equal(b, wf.scan(w, "follower_0"))
    w.step({})
    assert not np.array_equal(b, wf.scan(w, "follower_0"))
