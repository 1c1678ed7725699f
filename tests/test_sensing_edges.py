"""Edges of core/sensing.py with hand-derived answers: the clockwise numbering of ray groups
through the back of a 360-degree view, the full-circle test at its 1.5-spacing boundary, the
grouping threshold at its boundary, the bridge over one dropped ray, the exact argument
errors, and the ``Intersections`` constructors."""

import math

import numpy as np
import pytest

from formation_marl.core.sensing import (
    Intersections,
    ScanGeometry,
    clockwise_order,
    group_hits,
    intersections_of,
    is_full_circle,
    min_range,
)

N = 72
ANG = -math.pi + np.arange(N) * (2 * math.pi / N)  # ray k at -180 + 5 k degrees


def test_clockwise_rays_of_a_group_through_the_back():
    """Rays 70, 71 (170, 175 deg) and 0, 1, 2 (-180 .. -170 deg) are one sector through the
    back; clockwise from its counter-clockwise end: 2, 1, 0, 71, 70."""
    geo = ScanGeometry(ANG, 3.0)
    assert geo.full_circle
    np.testing.assert_array_equal(geo.clockwise_rays(np.array([0, 1, 2, 70, 71])),
                                  [2, 1, 0, 71, 70])
    np.testing.assert_array_equal(geo.clockwise_rays(np.array([10, 11, 12])), [12, 11, 10])
    np.testing.assert_array_equal(geo.clockwise_rays(np.array([5])), [5])
    # two hits through the back (175 deg, -180 deg): counter-clockwise end first
    np.testing.assert_array_equal(geo.clockwise_rays(np.array([0, 71])), [0, 71])
    # rays 0, 20, 50 (-180, -80, 70 deg): the largest empty gap is 20 -> 50 (150 deg), so
    # the sweep starts at 20 and runs clockwise through the back
    np.testing.assert_array_equal(geo.clockwise_rays(np.array([0, 20, 50])), [20, 0, 50])
    # every ray: all of them once, each next one a ray clockwise (one index lower, mod N)
    every = geo.clockwise_rays(np.arange(N))
    assert sorted(every.tolist()) == list(range(N))
    np.testing.assert_array_equal(np.diff(every) % N, N - 1)
    # a limited field of view never wraps: descending ray order
    fov = ScanGeometry(np.radians(np.arange(-60.0, 61.0, 5.0)), 3.0)
    assert not fov.full_circle
    np.testing.assert_array_equal(fov.clockwise_rays(np.array([0, 1, 23, 24])), [24, 23, 1, 0])


def test_a_group_through_the_back_is_numbered_clockwise_and_labelled_once():
    r = np.full(N, 3.0)
    r[[70, 71, 0, 1, 2]] = 1.0
    r[[30, 31]] = 2.0
    geo = ScanGeometry(ANG, 3.0)
    lab = geo.labels(r)
    assert set(lab[[70, 71, 0, 1, 2]].tolist()) == {lab[70]}
    assert lab[30] == lab[31] != lab[70]
    assert sorted(set(lab.tolist()) - {-1}) == [0, 1]
    groups = intersections_of(r, lab, geo)
    back = next(g for g in groups if g.n == 5)
    np.testing.assert_array_equal(back.ray_indices, [2, 1, 0, 71, 70])
    np.testing.assert_allclose(np.degrees(back.angles), [-170, -175, -180, 175, 170],
                               atol=1e-9)


def test_is_full_circle_boundary_at_one_and_a_half_spacings():
    step = 2 * math.pi / 36
    for missing, full in ((0, True), (1, False)):
        ang = -math.pi + step * np.arange(36 - missing)
        assert is_full_circle(ang) is full
    # a wrap-around gap of exactly 1.5 spacings still counts, 1.6 does not
    spacing = 0.1
    for gap, full in ((1.5, True), (1.6, False)):
        n = 40
        ang = np.arange(n) * spacing
        ang = ang - ang[-1] / 2
        scale = 2 * math.pi / ((n - 1) + gap)  # total: (n - 1) spacings + the gap
        assert is_full_circle(ang / spacing * scale) is full
    assert is_full_circle([0.0, 2.0]) is False  # fewer than 3 rays


def test_gap_rule_threshold_and_floor():
    """Adjacent hits are linked while their distance is below ``gap_factor * max(r) * 2
    sin(dphi / 2) + gap_floor``: at 1 m and 10 deg spacing, 3 * 0.17431 + 0.001 m."""
    ang = np.radians([0.0, 10.0])
    chord = 2 * math.sin(math.radians(5.0))
    thr = 3.0 * 1.0 * chord + 1e-3
    for r2, joined in ((1.0, True), (1.0 - 0.95 * thr, True), (1.0 - 1.05 * thr, False)):
        # second hit straight along its ray: distance from the first grows with |1 - r2|
        d = math.hypot(r2 * math.cos(ang[1]) - 1.0, r2 * math.sin(ang[1]))
        assert (d < thr) == joined
        assert len(group_hits([1.0, r2], ang, 5.0)) == (1 if joined else 2)
    # a larger floor joins what the factor alone splits
    r2 = 1.0 - 1.05 * thr
    assert len(group_hits([1.0, r2], ang, 5.0, gap_floor=0.2)) == 1
    assert len(group_hits([1.0, r2], ang, 5.0, gap_factor=10.0)) == 1


def test_bridge_joins_across_exactly_one_dropped_ray():
    ang = np.radians(np.arange(-30.0, 31.0, 5.0))
    r = np.full(ang.size, 3.0)
    r[[3, 4, 6, 7]] = 1.0  # ray 5 dropped inside one surface
    assert [g.n for g in group_hits(r, ang, 3.0)] == [2, 2]
    assert [g.n for g in group_hits(r, ang, 3.0, bridge=1)] == [4]
    r2 = np.full(ang.size, 3.0)
    r2[[2, 3, 6, 7]] = 1.0  # two dropped rays: still split
    assert len(group_hits(r2, ang, 3.0, bridge=1)) == 2
    with pytest.raises(ValueError, match=r"^bridge: 2 is not one of \[0, 1\]$"):
        ScanGeometry(ang, 3.0, bridge=2)


def test_argument_errors_are_exact():
    ang = np.array([0.0, 0.1])
    with pytest.raises(ValueError, match=r"^gap: -1\.0 must be a finite value > 0 m$"):
        ScanGeometry(ang, 3.0, gap=-1.0)
    with pytest.raises(ValueError, match=r"^gap_factor: 0\.0 must be > 0$"):
        ScanGeometry(ang, 3.0, gap_factor=0.0)
    with pytest.raises(ValueError, match=r"^max_range: inf must be a finite value > 0 m$"):
        ScanGeometry(ang, math.inf)
    with pytest.raises(ValueError, match=r"^angles: all ray angles must be finite$"):
        group_hits([1.0, 1.0], [0.0, math.nan], 3.0)
    with pytest.raises(ValueError, match=r"^ranges \(2,\) and angles \(1,\) must match$"):
        Intersections.from_polar([1.0, 2.0], [0.0])
    with pytest.raises(ValueError, match=r"^Intersections\.points: all values must be finite$"):
        Intersections([[math.inf, 0.0]], [1.0], [0.0])
    with pytest.raises(ValueError, match=r"ray_indices and groups must have n entries"):
        Intersections([[1.0, 0.0]], [1.0], [0.0], groups=[0, 1])
    with pytest.raises(ValueError, match=r"must describe the same n points"):
        Intersections([[1.0, 0.0], [2.0, 0.0]], [1.0], [0.0, 0.0])
    with pytest.raises(ValueError, match=r"^ranges: NaN reading$"):
        min_range([1.0, math.nan])


def test_intersections_constructors():
    # order=False keeps the given order; angles are wrapped; defaults for rays and groups
    inter = Intersections.from_polar([1.0, 2.0], [0.1, 3 * math.pi], order=False)
    np.testing.assert_allclose(inter.angles, [0.1, -math.pi])
    np.testing.assert_allclose(inter.points, [[math.cos(0.1), math.sin(0.1)], [-2.0, 0.0]],
                               atol=1e-12)
    np.testing.assert_array_equal(inter.ray_indices, [-1, -1])
    np.testing.assert_array_equal(inter.groups, [0, 0])
    # order=True sorts rays and groups with the points, from the given sweep start
    o = Intersections.from_polar([1.0, 2.0, 3.0], [-0.5, 0.5, 0.0], ray_indices=[7, 9, 8],
                                 groups=[1, 2, 3], start_angle=1.0)
    np.testing.assert_array_equal(o.ray_indices, [9, 8, 7])
    np.testing.assert_array_equal(o.groups, [2, 3, 1])
    np.testing.assert_allclose(o.ranges, [2.0, 3.0, 1.0])
    assert o.n == 3 and o.index("last") == 2
    t = Intersections.trusted(o.points, o.ranges, o.angles, o.ray_indices, o.groups)
    assert t.n == 3 and t.points is o.points and t.groups is o.groups
    assert t.ranges is o.ranges and t.angles is o.angles and t.ray_indices is o.ray_indices
    m = o.reversed_mirror()
    np.testing.assert_array_equal(m.ray_indices, [7, 8, 9])
    np.testing.assert_array_equal(m.groups, [1, 3, 2])
    np.testing.assert_allclose(m.angles, [0.5, 0.0, -0.5])
    # min_range clips to the sensor range and is inf for an empty scan without one
    assert min_range([]) == math.inf
    assert min_range([0.7, 0.2]) == 0.2


def test_group_hits_passes_full_circle_on():
    r = np.full(N, 3.0)
    r[[70, 71, 0, 1]] = 1.0
    assert [g.n for g in group_hits(r, ANG, 3.0)] == [4]  # detected: 360 degrees
    assert sorted(g.n for g in group_hits(r, ANG, 3.0, full_circle=False)) == [2, 2]


def test_from_polar_sweeps_from_the_given_start_and_reads_row_vectors():
    """Hits at 2, -2 and 0 rad: from a start at 0.1 rad the sweep meets 0, -2, then 2 rad; the
    largest-gap rule (no start) would begin at 2 rad."""
    o = Intersections.from_polar([1.0, 2.0, 3.0], [2.0, -2.0, 0.0], start_angle=0.1)
    np.testing.assert_allclose(o.angles, [0.0, -2.0, 2.0])
    np.testing.assert_allclose(Intersections.from_polar([1.0, 2.0, 3.0],
                                                        [2.0, -2.0, 0.0]).angles,
                               [2.0, 0.0, -2.0])
    row = Intersections.from_polar([[1.0, 2.0]], [[0.3, -0.3]], ray_indices=[[4, 3]],
                                   groups=[[0, 0]])
    assert row.n == 2
    np.testing.assert_array_equal(row.ray_indices, [4, 3])
    np.testing.assert_allclose(row.ranges, [1.0, 2.0])


def test_intersections_constructor_errors_name_the_array_and_accept_row_vectors():
    with pytest.raises(ValueError, match=r"^Intersections: needs at least one point \(n >= 1\)$"):
        Intersections(np.zeros((0, 2)), [], [])
    with pytest.raises(ValueError, match=r"^Intersections\.ranges: all values must be finite$"):
        Intersections([[1.0, 0.0]], [math.nan], [0.0])
    with pytest.raises(ValueError, match=r"^Intersections\.angles: all values must be finite$"):
        Intersections([[1.0, 0.0]], [1.0], [math.nan])
    with pytest.raises(ValueError, match=r"^Intersections\.ranges: must be >= 0 m$"):
        Intersections([[1.0, 0.0]], [-1.0], [0.0])
    row = Intersections([[1.0, 0.0, 0.0, 2.0]], [[1.0, 2.0]], [[0.0, 4 * math.pi]])
    assert row.n == 2
    np.testing.assert_allclose(row.points, [[1.0, 0.0], [0.0, 2.0]])
    np.testing.assert_allclose(row.angles, [0.0, 0.0], atol=1e-12)


def test_scan_geometry_defaults_precomputed_points_and_small_thresholds():
    ang = np.radians(np.arange(-30.0, 31.0, 5.0))
    r = np.full(ang.size, 3.0)
    r[[3, 4, 6, 7]] = 1.0  # one dropped ray: split unless bridged (default: not)
    geo = ScanGeometry(ang, 3.0)
    lab = geo.labels(r)
    assert sorted(set(lab.tolist()) - {-1}) == [0, 1]
    np.testing.assert_array_equal(geo.labels(r, *geo.points(r)), lab)
    # absolute gaps and factors below 1 are valid; a factor of 0.5 puts the threshold
    # (0.5 * 0.0872 + 0.001 m) below the 0.0872 m between adjacent hits: every hit alone
    assert len(group_hits(r, ang, 3.0, gap=0.5, bridge=1)) == 1
    assert len(group_hits(r, ang, 3.0, gap_factor=0.5)) == 4


def test_intersections_of_checks_the_labelled_ranges_and_takes_any_label_values():
    """The constructor's checks hold for the labelled rays of a scan (done once per scan), and
    labels need not be 0..K-1: each distinct value >= 0 is one set, rays ascending by label."""
    geo = ScanGeometry(ANG, 3.0)
    r = np.full(N, 3.0)
    r[[10, 11, 12]] = 1.0
    lab = np.full(N, -1)
    lab[[10, 11, 12]] = 0
    for bad, msg in ((math.nan, r"^Intersections\.points: all values must be finite$"),
                     (-0.5, r"^Intersections\.ranges: must be >= 0 m$")):
        scan = r.copy()
        scan[11] = bad
        with pytest.raises(ValueError, match=msg):
            intersections_of(scan, lab, geo)
    r[40] = 2.0  # unlabelled rays are not checked
    r[50] = math.nan
    lab = np.full(N, -1)
    lab[[10, 12]] = 7   # one obstacle seen on rays 10 and 12 (label 7)
    lab[11] = 3
    lab[40] = 7         # and on a far ray: same label, same set
    groups = intersections_of(r, lab, geo)
    by_rays = sorted(sorted(g.ray_indices.tolist()) for g in groups)
    assert by_rays == [[10, 12, 40], [11]]
    for g in groups:
        assert not g.points.flags.writeable and not g.angles.flags.writeable
        np.testing.assert_allclose(g.points, np.stack([g.ranges * np.cos(g.angles),
                                                       g.ranges * np.sin(g.angles)], -1),
                                   atol=1e-12)
    assert [g.groups.tolist() for g in groups] == [[k] * g.n for k, g in enumerate(groups)]


def test_limited_view_across_the_back_stores_wrapped_angles_numbered_from_its_left_edge():
    """Rays at 160..200 degrees (a rear view through +-pi): the stored angles are wrapped into
    [-pi, pi), the points are where the rays hit, A_1 is on the left edge (200 degrees)."""
    ang = np.radians([160.0, 170.0, 180.0, 190.0, 200.0])
    geo = ScanGeometry(ang, 3.0, full_circle=False)
    r = np.array([3.0, 1.0, 1.0, 1.0, 3.0])
    (g,) = intersections_of(r, geo.labels(r), geo)
    np.testing.assert_array_equal(g.ray_indices, [3, 2, 1])
    np.testing.assert_allclose(np.degrees(g.angles), [-170.0, -180.0, 170.0], atol=1e-9)
    assert np.all((g.angles >= -math.pi) & (g.angles < math.pi))
    c, s = math.cos(math.radians(10.0)), math.sin(math.radians(10.0))
    np.testing.assert_allclose(g.points, [[-c, -s], [-1.0, 0.0], [-c, s]], atol=1e-12)


def test_clockwise_rays_of_an_uneven_full_circle_and_index_gap_ties():
    """Every ray of an uneven 360-degree layout (rays at -3, -2, -1, 0, 1, 2.2 rad: the
    largest empty gap, 1.2 rad, lies between 1 and 2.2 rad; the one through the back is
    2 pi - 5.2 = 1.08 rad): the sweep starts at 1 rad and runs clockwise, 4, 3, 2, 1, 0, 5.
    Then two equal index gaps of 3 (after ray 1 and after ray 5, through the back) in a
    uniform 8-ray layout: the first in ascending order wins, so the sweep starts at ray 1."""
    uneven = ScanGeometry(np.array([-3.0, -2.0, -1.0, 0.0, 1.0, 2.2]), 3.0)
    assert uneven.full_circle
    np.testing.assert_array_equal(uneven.clockwise_rays(np.arange(6)), [4, 3, 2, 1, 0, 5])
    eight = ScanGeometry(-math.pi + np.arange(8) * (math.pi / 4), 3.0)
    assert eight.full_circle
    np.testing.assert_array_equal(eight.clockwise_rays(np.array([0, 1, 4, 5])), [1, 0, 5, 4])


def test_intersections_indices_are_integers_read_from_rows_with_an_exact_length_error():
    """Ray indices and group ids index arrays: float-valued or row-vector input is stored as
    1-D integers, the default groups are integer zeros; a wrong length names both arrays."""
    pts, rng, ang = [[1.0, 0.0], [0.0, 2.0]], [1.0, 2.0], [0.0, math.pi / 2]
    inter = Intersections(pts, rng, ang, ray_indices=[3.0, 4.0], groups=[1.0, 1.0])
    assert inter.ray_indices.dtype.kind == "i" and inter.groups.dtype.kind == "i"
    np.testing.assert_array_equal(inter.ray_indices, [3, 4])
    np.testing.assert_array_equal(inter.groups, [1, 1])
    plain = Intersections(pts, rng, ang)
    assert plain.groups.dtype.kind == "i" and plain.ray_indices.dtype.kind == "i"
    np.testing.assert_array_equal(plain.groups, [0, 0])
    np.testing.assert_array_equal(plain.ray_indices, [-1, -1])
    row = Intersections(pts, rng, ang, ray_indices=[[3, 4]], groups=[[2, 2]])
    np.testing.assert_array_equal(row.ray_indices, [3, 4])
    np.testing.assert_array_equal(row.groups, [2, 2])
    msg = r"^Intersections: ray_indices and groups must have n entries$"
    with pytest.raises(ValueError, match=msg):
        Intersections(pts, rng, ang, ray_indices=[1, 2, 3])
    with pytest.raises(ValueError, match=msg):
        Intersections(pts, rng, ang, groups=[0])


def test_wide_limited_view_numbers_a_caller_group_from_its_left_edge_with_float_ranges():
    """A 300-degree limited view (rays every 30 degrees from -150 to 150; the 60-degree
    blind sector behind the robot is wider than 1.5 spacings). One caller-labelled set on the
    rays at -150, 0 and 150 degrees: numbered clockwise from the left edge (150 degrees), so
    10, 5, 0, although the largest empty gaps (150 degrees each) lie inside the set. Integer
    ranges are stored as float metres, as the constructor does."""
    geo = ScanGeometry(np.radians(np.arange(-150.0, 151.0, 30.0)), 3.0)
    assert not geo.full_circle and geo.n == 11
    r = np.full(11, 3)
    r[[0, 5, 10]] = [1, 2, 2]
    lab = np.full(11, -1)
    lab[[0, 5, 10]] = 4
    (g,) = intersections_of(r, lab, geo)
    np.testing.assert_array_equal(g.ray_indices, [10, 5, 0])
    assert g.ranges.dtype == np.float64
    np.testing.assert_array_equal(g.ranges, [2.0, 2.0, 1.0])
    np.testing.assert_allclose(np.degrees(g.angles), [150.0, 0.0, -150.0], atol=1e-9)
    c, s = math.cos(math.radians(150.0)), math.sin(math.radians(150.0))
    np.testing.assert_allclose(g.points, [[2 * c, 2 * s], [2.0, 0.0], [c, -s]], atol=1e-12)


def test_limited_view_whose_left_edge_ray_is_hit_numbers_it_first():
    """Rays at 244..284 degrees (a right-rear view given unwrapped): the left edge at 284
    degrees (-76 wrapped) is the sweep start, so when it is hit it is A_1, even though
    (284 deg - its wrapped angle) mod 2 pi rounds to just below 2 pi instead of 0."""
    ang = np.radians([244.0, 254.0, 264.0, 274.0, 284.0])
    geo = ScanGeometry(ang, 3.0, full_circle=False)
    r = np.full(5, 1.0)
    (g,) = intersections_of(r, geo.labels(r), geo)
    np.testing.assert_array_equal(g.ray_indices, [4, 3, 2, 1, 0])
    np.testing.assert_allclose(np.degrees(g.angles), [-76.0, -86.0, -96.0, -106.0, -116.0],
                               atol=1e-9)
    o = Intersections.from_polar(r, ang, ray_indices=np.arange(5), start_angle=float(ang[-1]))
    np.testing.assert_array_equal(o.ray_indices, [4, 3, 2, 1, 0])


def test_zero_gap_is_rejected():
    """The grouping distance must be positive: 0 m would split every pair of hits."""
    with pytest.raises(ValueError, match=r"^gap: 0\.0 must be a finite value > 0 m$"):
        ScanGeometry(np.array([0.0, 0.1]), 3.0, gap=0.0)


def test_a_sensor_range_below_one_metre_is_accepted():
    """r_d = 0.5 m: two hits at 0.3 m on adjacent rays are one obstacle, the rest no hit."""
    ang = np.radians(np.arange(-20.0, 21.0, 5.0))
    r = np.full(ang.size, 0.5)
    r[[4, 5]] = 0.3
    (g,) = group_hits(r, ang, 0.5)
    np.testing.assert_array_equal(g.ray_indices, [5, 4])
    np.testing.assert_allclose(g.ranges, [0.3, 0.3])
    assert ScanGeometry(ang, 0.5).max_range == 0.5


def test_bridge_reaches_the_left_edge_of_a_limited_view_and_works_with_three_rays():
    """A dropped ray next to the last one of a limited view (rays 10 and 12 of 13 hit, 11
    dropped) is bridged like one inside it; in a 3-ray view the outer rays (1 m, +-5 degrees,
    0.17 m apart) are bridged across the middle one. Without bridge they stay apart."""
    ang = np.radians(np.arange(-30.0, 31.0, 5.0))
    r = np.full(ang.size, 3.0)
    r[[9, 10, 12]] = 1.0
    assert sorted(g.n for g in group_hits(r, ang, 3.0)) == [1, 2]
    (edge,) = group_hits(r, ang, 3.0, bridge=1)
    np.testing.assert_array_equal(edge.ray_indices, [12, 10, 9])
    three = np.radians([-5.0, 0.0, 5.0])
    r3 = np.array([1.0, 3.0, 1.0])
    assert len(group_hits(r3, three, 3.0)) == 2
    (g,) = group_hits(r3, three, 3.0, bridge=1)
    np.testing.assert_array_equal(g.ray_indices, [2, 0])


def test_clockwise_order_gap_through_the_back_ties_count_last():
    """Hits at -90 and 90 degrees (two empty half circles) or at -180, -90, 0, 90 degrees
    (four equal gaps): the first largest gap in ascending order begins at the lowest angle,
    so the clockwise sweep starts there; the gap through the back (after the highest
    angle) wins only when it is strictly the largest: -3, -0.9, 1 and 2.5 rad have gaps of
    2.1, 1.9, 1.5 rad and 0.78 rad through the back, so the sweep starts at -3 rad; -1, 0, 1
    rad have 4.28 rad through the back, so it starts at 1 rad."""
    np.testing.assert_array_equal(clockwise_order([-math.pi / 2, math.pi / 2]), [0, 1])
    np.testing.assert_array_equal(clockwise_order([-math.pi, -math.pi / 2, 0.0, math.pi / 2]),
                                  [0, 3, 2, 1])
    np.testing.assert_array_equal(clockwise_order([-3.0, -0.9, 1.0, 2.5]), [0, 3, 2, 1])
    np.testing.assert_array_equal(clockwise_order([-1.0, 0.0, 1.0]), [2, 1, 0])  # back: 4.3


def test_one_and_two_ray_scans_keep_their_hits():
    """Too few rays for a neighbour (1 ray) or for a bridged pair (2 rays): a hit is still
    its own obstacle, label 0, and a missing ray stays -1."""
    one = ScanGeometry(np.array([0.0]), 3.0)
    np.testing.assert_array_equal(one.labels(np.array([1.0])), [0])
    (g,) = group_hits([1.0], [0.0], 3.0)
    assert g.n == 1 and g.ranges[0] == 1.0
    for ang in ([0.0, 0.1], [-0.5, 0.5]):
        two = ScanGeometry(np.array(ang), 3.0, bridge=1)
        np.testing.assert_array_equal(two.labels(np.array([1.0, 3.0])), [0, -1])
        np.testing.assert_array_equal(two.labels(np.array([3.0, 0.5])), [-1, 0])
