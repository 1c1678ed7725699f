"""Property tests: GOACM on sensor-producible geometry (own ray caster) never yields NaN/inf,
keeps the waypoint at least r_s from the sensed surface points it uses, and wraps angles."""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from raycast import ray_cast

from formation_marl.core import goacm
from formation_marl.core.sensing import group_hits

R_D = 3.0
TOL = 1e-7


coord = st.floats(-2.5, 2.5, allow_nan=False)
circle = st.tuples(coord, coord, st.floats(0.05, 1.0)).filter(
    lambda c: math.hypot(c[0], c[1]) > c[2] + 1e-3)  # robot outside the obstacle
segment = st.tuples(st.tuples(coord, coord), st.tuples(coord, coord)).filter(
    lambda s: math.hypot(s[0][0] - s[1][0], s[0][1] - s[1][1]) > 1e-3)
fov = st.sampled_from(["full", "front"])


def scan_angles(n, kind):
    if kind == "full":
        return np.linspace(-math.pi, math.pi, n, endpoint=False)
    return np.linspace(-math.pi / 2, math.pi / 2, n)


def _wrapped(a):
    return -math.pi <= a < math.pi


@settings(max_examples=150, deadline=None)
@given(circles=st.lists(circle, max_size=3), segments=st.lists(segment, max_size=3),
       n=st.integers(4, 90), kind=fov, r_s=st.floats(0.05, 1.0),
       eps=st.floats(1e-3, 0.5))
def test_static_goacm_on_ray_cast_scenes(circles, segments, n, kind, r_s, eps):
    ang = scan_angles(n, kind)
    ranges = ray_cast(ang, circles, segments, R_D)
    groups = group_hits(ranges, ang, R_D)
    start = None if kind == "full" else float(ang[-1])
    sets = list(groups)
    if groups:
        sets.append(goacm.merge_intersections(groups, start_angle=start))
    for inter in sets:
        assert np.all(np.isfinite(inter.points))
        assert np.all((inter.angles >= -math.pi) & (inter.angles < math.pi))
        for use in ("first", "last"):
            sol = goacm.static_solution(inter, use, r_s, epsilon=eps)
            vals = [sol.r_A1A2, sol.alpha_1, sol.alpha_2, sol.alpha_3, sol.r_wp]
            assert np.all(np.isfinite(sol.waypoint)) and np.all(np.isfinite(vals))
            assert _wrapped(sol.waypoint[2])
            a1 = inter.points[sol.anchor]
            wp = sol.waypoint[:2]
            assert math.hypot(*(wp - a1)) >= r_s - TOL
            if sol.neighbour is not None:
                a2 = inter.points[sol.neighbour]
                assert math.hypot(*(wp - a2)) >= r_s - TOL
            if not sol.deadlock:
                np.testing.assert_allclose(wp, sol.safe_point, atol=1e-7)
            # the heading of (14) points along O -> S_1
            if sol.r_wp > 1e-9:
                assert abs(math.atan2(wp[1], wp[0]) - sol.waypoint[2]) < 1e-9 or abs(
                    abs(math.atan2(wp[1], wp[0]) - sol.waypoint[2]) - 2 * math.pi) < 1e-9


@settings(max_examples=150, deadline=None)
@given(c=circle, n=st.integers(8, 120), kind=fov, r_s=st.floats(0.05, 1.0),
       vel=st.tuples(st.floats(-2, 2), st.floats(-2, 2)))
def test_dynamic_goacm_on_ray_cast_circles(c, n, kind, r_s, vel):
    ang = scan_angles(n, kind)
    ranges = ray_cast(ang, [c], [], R_D)
    B_true = np.array(c[:2])
    for inter in group_hits(ranges, ang, R_D):
        B = goacm.estimate_circle_center(inter, c[2])
        assert np.all(np.isfinite(B))
        if inter.n >= 2 and np.ptp(inter.ranges) + np.ptp(inter.angles) > 1e-6:
            # noiseless hits: the least-squares centre is the true one (far side)
            assert math.hypot(*(B - B_true)) < 1e-4
        for use in ("first", "last", goacm.choose_dynamic(inter, vel)):
            for center in (B, B_true):
                sol = goacm.dynamic_solution(inter, center, use, r_s)
                assert np.all(np.isfinite(sol.waypoint))
                assert _wrapped(sol.waypoint[2])
                a = inter.points[sol.anchor]
                assert math.hypot(*(sol.waypoint[:2] - a)) >= r_s - TOL
            # true centre: the waypoint is r_s outside the obstacle circle (the deadlock
            # extension turns the safe line by epsilon: law of cosines with pi - epsilon)
            sol = goacm.dynamic_solution(inter, B_true, use, r_s)
            bound = c[2] + r_s
            if sol.deadlock:
                eps = goacm.DEFAULT_EPSILON
                bound = math.sqrt(c[2] ** 2 + r_s**2 + 2 * c[2] * r_s * math.cos(eps))
            assert math.hypot(*(sol.waypoint[:2] - B_true)) >= bound - 1e-6


@settings(max_examples=100, deadline=None)
@given(ranges=st.lists(st.floats(0.0, R_D), min_size=2, max_size=40),
       r_s=st.floats(0.05, 1.0))
def test_arbitrary_scans_never_produce_nan(ranges, r_s):
    """Any reading pattern (including zeros, equal ranges, single hits) is safe."""
    ang = np.linspace(-math.pi, math.pi, len(ranges), endpoint=False)
    for inter in group_hits(np.asarray(ranges), ang, R_D):
        for use in ("first", "last"):
            wp = goacm.static_waypoint(inter, use, r_s)
            assert np.all(np.isfinite(wp)) and _wrapped(wp[2])
            B = goacm.estimate_circle_center(inter, 0.3)
            wd = goacm.dynamic_waypoint(inter, B, use, r_s)
            assert np.all(np.isfinite(wd)) and _wrapped(wd[2])
