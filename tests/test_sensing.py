"""Range-finder model (Section 2.3): grouping, clockwise numbering, wrap-around."""

import math

import numpy as np
import pytest
from raycast import ray_cast

from formation_marl.core.sensing import (
    Intersections,
    clockwise_order,
    group_hits,
    is_full_circle,
    min_range,
)

R_D = 3.0


def cast_circles(angles, circles, max_range=R_D):
    """Rays from the origin on circles (cx, cy, radius): the shared test ray caster."""
    return ray_cast(angles, circles, (), max_range)


def test_clockwise_numbering_is_decreasing_angle():
    inter = Intersections.from_polar([1.0, 1.1, 1.2], [-0.2, 0.0, 0.3])
    np.testing.assert_allclose(inter.angles, [0.3, 0.0, -0.2])
    np.testing.assert_allclose(inter.ranges, [1.2, 1.1, 1.0])
    np.testing.assert_allclose(inter.points[0], [1.2 * math.cos(0.3), 1.2 * math.sin(0.3)])
    assert inter.index("first") == 0 and inter.index("last") == 2
    with pytest.raises(ValueError, match="use"):
        inter.index("middle")


def test_clockwise_order_through_the_back():
    deg = np.radians([-170.0, 175.0, -175.0, 170.0])
    order = clockwise_order(deg)
    np.testing.assert_allclose(np.degrees(deg[order]), [-170.0, -175.0, 175.0, 170.0])
    # with an explicit sweep start (left edge of a limited field of view)
    deg = np.radians([-80.0, 10.0, 80.0])
    np.testing.assert_allclose(np.degrees(deg[clockwise_order(deg, math.radians(90))]),
                               [80.0, 10.0, -80.0])
    np.testing.assert_allclose(np.degrees(deg[clockwise_order(deg, math.radians(0))]),
                               [-80.0, 80.0, 10.0])


def test_group_hits_two_obstacles_full_circle_with_wrap():
    ang = np.linspace(-math.pi, math.pi, 72, endpoint=False)
    # one circle straight behind (straddles +-pi), one in front-left
    ranges = cast_circles(ang, [(-1.5, 0.0, 0.4), (1.0, 1.0, 0.3)])
    assert is_full_circle(ang)
    groups = group_hits(ranges, ang, R_D)
    assert len(groups) == 2
    front = next(g for g in groups if np.all(np.abs(g.angles) < math.pi / 2))
    back = next(g for g in groups if np.all(np.abs(g.angles) > math.pi / 2))
    # back group is one obstacle across +-pi, numbered clockwise: starts at negative angles
    assert back.angles[0] < 0 < back.angles[-1]
    assert np.all(np.diff(np.unwrap(back.angles)) < 0)
    assert np.all(np.diff(front.angles) < 0)
    # ray indices point back into the scan and groups are ids of the list position
    np.testing.assert_allclose(ranges[front.ray_indices], front.ranges)
    for gid, g in enumerate(groups):
        assert np.all(g.groups == gid)
    # hits lie on the circles
    np.testing.assert_allclose(np.hypot(*(front.points - [1.0, 1.0]).T), 0.3, atol=1e-9)


def test_limited_fov_does_not_wrap():
    ang = np.linspace(-math.pi / 2, math.pi / 2, 19)
    assert not is_full_circle(ang)
    ranges = np.full(19, R_D)
    ranges[0] = ranges[-1] = 1.0  # left-most and right-most rays only
    groups = group_hits(ranges, ang, R_D)
    assert [g.n for g in groups] == [1, 1]
    # list order is clockwise: the left (+pi/2) one first
    assert groups[0].angles[0] == pytest.approx(math.pi / 2)


def test_no_hit_ray_splits_and_gap_threshold():
    ang = np.radians(np.arange(-30, 31, 5.0))
    ranges = np.full(ang.size, R_D)
    ranges[2:5] = 1.0
    ranges[6:9] = 1.0  # separated by the no-hit ray 5
    assert [g.n for g in group_hits(ranges, ang, R_D)] == [3, 3]
    # two surfaces at very different depth on adjacent rays are split by the gap rule ...
    ranges = np.full(ang.size, R_D)
    ranges[3:6] = 1.0
    ranges[6:9] = 2.5
    assert [g.n for g in group_hits(ranges, ang, R_D)] == [3, 3]
    # ... and joined with a large absolute gap
    assert [g.n for g in group_hits(ranges, ang, R_D, gap=2.0)] == [6]
    assert group_hits(np.full(ang.size, R_D), ang, R_D) == []


def test_oblique_wall_stays_one_group():
    # wall x = 1 seen from +-60 degrees: spacing grows as 1/cos^2 but stays in one group
    ang = np.radians(np.arange(-60, 61, 3.0))
    ranges = 1.0 / np.cos(ang)
    groups = group_hits(ranges, ang, 5.0)
    assert len(groups) == 1 and groups[0].n == ang.size
    np.testing.assert_allclose(groups[0].points[:, 0], 1.0)


def test_surrounded_robot_is_one_group():
    ang = np.linspace(-math.pi, math.pi, 36, endpoint=False)
    groups = group_hits(np.full(36, 1.0), ang, R_D)
    assert len(groups) == 1 and groups[0].n == 36


def test_bad_scans_raise():
    ang = np.array([0.0, 0.1])
    with pytest.raises(ValueError, match="NaN"):
        group_hits([1.0, float("nan")], ang, R_D)
    with pytest.raises(ValueError, match="negative"):
        group_hits([1.0, -0.1], ang, R_D)
    with pytest.raises(ValueError, match="ascending"):
        group_hits([1.0, 1.0], ang[::-1], R_D)
    with pytest.raises(ValueError, match="max_range"):
        group_hits([1.0, 1.0], ang, 0.0)
    with pytest.raises(ValueError, match="same"):
        group_hits([1.0], ang, R_D)
    # +inf counts as no hit
    assert group_hits([float("inf"), 1.0], ang, R_D)[0].n == 1


def test_zero_range_hits_are_kept():
    ang = np.array([-0.1, 0.0, 0.1])
    groups = group_hits([0.0, 0.0, 0.001], ang, R_D)
    assert len(groups) == 1 and groups[0].n == 3
    assert np.all(np.isfinite(groups[0].points))


def test_min_range():
    assert min_range([2.0, 0.4, 3.0]) == 0.4
    assert min_range([], max_range=3.0) == 3.0
    assert min_range([5.0], max_range=3.0) == 3.0
    with pytest.raises(ValueError):
        min_range([float("nan")])


def test_intersections_validation_mirror_and_world():
    with pytest.raises(ValueError, match="at least one"):
        Intersections.from_polar([], [])
    with pytest.raises(ValueError, match="ranges"):
        Intersections.from_polar([-1.0], [0.0])
    inter = Intersections.from_polar([1.0, 2.0], [0.5, 0.1])
    m = inter.reversed_mirror()
    np.testing.assert_allclose(m.angles, [-0.1, -0.5])
    np.testing.assert_allclose(m.points, inter.points[::-1] * [1, -1])
    world = inter.to_world((1.0, 1.0, math.pi / 2))
    np.testing.assert_allclose(world[0], [1.0 - math.sin(0.5), 1.0 + math.cos(0.5)])
    with pytest.raises(ValueError):
        inter.points[0, 0] = 3.0  # read-only


def _brute_partition(ranges, ang, max_range, full, bridge):
    """Union-find over the linked pairs (the module docstring's rule, written out)."""
    n = len(ranges)
    hit = [r < max_range for r in ranges]
    parent = list(range(n))

    def find(i):
        while parent[i] != i:
            i = parent[i]
        return i

    def link(i, j, steps):
        if not (hit[i] and hit[j]):
            return
        pi = np.array([ranges[i] * math.cos(ang[i]), ranges[i] * math.sin(ang[i])])
        pj = np.array([ranges[j] * math.cos(ang[j]), ranges[j] * math.sin(ang[j])])
        # the threshold of ONE ray spacing, also across a dropped ray
        dphi = abs(math.remainder(ang[(i + 1) % n] - ang[i], 2 * math.pi))
        thr = 3.0 * max(ranges[i], ranges[j]) * 2 * math.sin(dphi / 2) + 1e-3
        if np.hypot(*(pi - pj)) < thr:
            parent[find(i)] = find(j)

    for i in range(n):
        for steps in (1, 2) if bridge else (1,):
            j = i + steps
            if j >= n:
                if not full:
                    continue
                j -= n
            if steps == 2 and hit[(i + 1) % n]:
                continue
            link(i, j, steps)
    groups = {}
    for i in range(n):
        if hit[i]:
            groups.setdefault(find(i), set()).add(i)
    return sorted(sorted(g) for g in groups.values())


@pytest.mark.parametrize("full, bridge", [(True, 0), (True, 1), (False, 0), (False, 1)])
def test_scan_labels_match_union_find_on_random_scans(full, bridge):
    from formation_marl.core.sensing import ScanGeometry

    rng = np.random.default_rng(4)
    n = 24
    ang = (np.linspace(-math.pi, math.pi, n, endpoint=False) if full
           else np.linspace(-1.5, 1.5, n))
    geo = ScanGeometry(ang, R_D, full_circle=full, bridge=bridge)
    scans = []
    for _ in range(300):
        circles = [(rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(0.1, 0.6))
                   for _ in range(rng.integers(0, 4))]
        r = cast_circles(ang, circles)
        r[rng.random(n) < 0.1] = R_D  # dropouts
        scans.append(r)
    scans.append(np.full(n, 1.0))  # surrounded
    labels = geo.labels(np.array(scans))  # all scans at once
    for r, lab in zip(scans, labels, strict=True):
        got = sorted(sorted(np.flatnonzero(lab == k).tolist()) for k in set(lab.tolist()) - {-1})
        assert got == _brute_partition(r, ang, R_D, full, bridge)
