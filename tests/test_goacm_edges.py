"""Edges of core/goacm.py found by mutation testing, each with a geometric answer: the team
rule's "left" line (3.1.4) for obstacles above, below and at the robots' midpoint, poses with
a heading entry, the exact errors; the one-call GOACM steps with a limited field of view,
a forced choice and a non-default epsilon (the deadlock waypoints built as vectors: ``A`` plus
``r_s`` along ``A -> O`` turned by epsilon)."""

import math

import numpy as np
import pytest

from formation_marl.core import goacm
from formation_marl.core.sensing import Intersections

TEAM = dict(n_needs_avoidance=True, n_avoiding=False, own_choice_i="first")


def test_team_left_line_runs_from_the_midpoint_to_the_obstacle():
    """R_i at (0, 10), R_n at (2, 10), midpoint (1, 10). An obstacle above the pair makes the
    line through R_n point up: R_i (west of it) is on its left; below, on its right."""
    i, n = (0.0, 10.0), (2.0, 10.0)
    for obstacle, left in (((1.0, 12.0), True), ((1.0, 8.0), False), ((1.0, 10.5), True),
                           ((5.0, 10.0 + 1e-3), True)):
        tc = goacm.team_intersection_choice(i, n, obstacle_xy=obstacle, **TEAM)
        assert tc.i_left_of_n is left, obstacle
        assert (tc.i, tc.n) == (("first", "last") if left else ("last", "first"))
    # poses (x, y, theta) and a 3-entry obstacle: the extra entries are ignored
    tc = goacm.team_intersection_choice((0.0, 10.0, 2.0), (2.0, 10.0, -1.0),
                                        obstacle_xy=(1.0, 8.0, 0.0), **TEAM)
    assert tc.i_left_of_n is False
    assert goacm.is_left_of((0.0, 1.0, 3.0), (0.0, 0.0, -3.0), (1.0, 0.0)) is True
    assert goacm.is_left_of((0.0, -1.0, 3.0), (0.0, 0.0, 1.0), (1.0, 0.0)) is False
    assert goacm.is_left_of((5.0, 0.0), (0.0, 0.0), (1.0, 0.0)) is False  # on the line


def test_team_case_2_reports_the_side_it_used():
    for pos_i, left in (((0.0, 1.0), True), ((0.0, -1.0), False)):
        tc = goacm.team_intersection_choice(pos_i, (0.0, 0.0), n_needs_avoidance=False,
                                            n_avoiding=True, own_choice_i="last",
                                            heading_n=0.0)
        assert (tc.case, tc.i_left_of_n, tc.n) == (2, left, None)


def test_team_obstacle_at_the_midpoint_falls_back_to_the_heading_of_R_n():
    i, n, mid = (0.0, 10.0), (2.0, 10.0), (1.0, 10.0)
    up = goacm.team_intersection_choice(i, n, obstacle_xy=mid, heading_n=math.pi / 2, **TEAM)
    down = goacm.team_intersection_choice(i, n, obstacle_xy=mid, heading_n=-math.pi / 2,
                                          **TEAM)
    assert (up.i_left_of_n, down.i_left_of_n) == (True, False)
    with pytest.raises(ValueError, match=r"^obstacle_xy coincides with the robots' midpoint; "
                                         r"give heading_n as well$"):
        goacm.team_intersection_choice(i, n, obstacle_xy=mid, **TEAM)
    with pytest.raises(ValueError, match=r"^team_intersection_choice: give obstacle_xy or "
                                         r"heading_n to define the left side$"):
        goacm.team_intersection_choice(i, n, **TEAM)


def _polar(*deg_r):
    ang = np.radians([a for a, _ in deg_r])
    r = np.array([r for _, r in deg_r])
    return Intersections(np.stack([r * np.cos(ang), r * np.sin(ang)], -1), r, ang)


def test_static_step_with_a_wide_limited_field_of_view_starts_at_its_left_edge():
    """A 270-degree view (-135 .. 135 deg) with hits at 130, 120 and -130 deg: from the view's
    left edge A_1 is the 130-degree hit (a tie of |angle| with A_n: "first" is used); the
    360-degree rule would start after the largest empty gap (-130 -> 120 deg) instead."""
    left = _polar((130.0, 1.0), (120.0, 1.1))
    right = _polar((-130.0, 1.2))
    sol = goacm.goacm_static_step([left, right], 0.3, start_angle=math.radians(135.0))
    assert sol.phi_1 == pytest.approx(math.radians(130.0))
    assert sol.r_OA1 == pytest.approx(1.0)
    full = goacm.goacm_static_step([left, right], 0.3)
    assert full.phi_1 == pytest.approx(math.radians(120.0))  # A_n of that numbering


def test_static_step_uses_the_given_choice_r_s_and_epsilon():
    """A wall x = 1 straight ahead: A_1 = (1, 0), A_2 = (1, -0.1); alpha_1 = pi/2 is the
    deadlock of (11). The waypoint is S = A_1 + r_s (-cos eps, sin eps) (turned away from
    A_2), at distance |S| from the robot."""
    wall = Intersections.from_polar([1.0, math.hypot(1.0, 0.1)], [0.0, math.atan2(-0.1, 1.0)])
    for r_s, eps in ((0.3, 0.3), (0.4, 0.1)):
        sol = goacm.goacm_static_step([wall], r_s, epsilon=eps)
        assert sol.deadlock and sol.use == "first"
        S = np.array([1.0, 0.0]) + r_s * np.array([-math.cos(eps), math.sin(eps)])
        np.testing.assert_allclose(sol.waypoint[:2], S, atol=1e-12)
        assert sol.waypoint[2] == pytest.approx(math.atan2(S[1], S[0]))
    # forcing "last" (A_n = the lower hit, not the heading-closest one)
    forced = goacm.goacm_static_step([wall], 0.3, use="last")
    assert forced.use == "last" and forced.phi_1 == pytest.approx(math.atan2(-0.1, 1.0))


def test_dynamic_step_head_on_uses_the_given_epsilon():
    """One hit 1.5 m straight ahead of a 0.5 m circle: B = (2, 0) behind it, O, A, B collinear
    (alpha_1 = 0): the safe line towards the robot turned by epsilon, to the left for A_1."""
    inter = Intersections.from_polar([1.5], [0.0])
    for r_s, eps in ((0.3, 0.3), (0.35, 0.1)):
        sol = goacm.goacm_dynamic_step(inter, 0.5, (-1.0, 0.0), r_s, epsilon=eps)
        np.testing.assert_allclose(sol.center, [2.0, 0.0], atol=1e-12)
        assert sol.deadlock
        S = np.array([1.5, 0.0]) + r_s * np.array([-math.cos(eps), math.sin(eps)])
        np.testing.assert_allclose(sol.waypoint[:2], S, atol=1e-12)


def test_waypoint_to_world_takes_integer_and_3_entry_waypoints():
    w = goacm.waypoint_to_world([1, 0, 0], (1.0, 2.0, math.pi / 2))
    np.testing.assert_allclose(w, [1.0, 3.0, math.pi / 2], atol=1e-12)


def test_choose_dynamic_reads_any_2_vector_and_names_bad_ones():
    inter = Intersections.from_polar([1.0, 1.0], [0.5, -0.5])  # A_1 left, A_n right
    assert goacm.choose_dynamic(inter, [[0.0, 1.0]]) == "first"  # a (1, 2) array
    assert goacm.choose_dynamic(inter, (0.0, -1.0)) == "last"
    for bad in ((1.0, 0.0, 0.0), (math.nan, 0.0), (None, 1.0)):
        with pytest.raises(ValueError, match=r"^rel_velocity: expected a finite \(vx, vy\) in "
                                             r"m/s, got "):
            goacm.choose_dynamic(inter, bad)


def test_phi_wd_reads_x_y_only_and_names_bad_input():
    assert goacm.phi_wd(0.0, [[1.0, 1.0]]) == pytest.approx(math.pi / 4)
    assert goacm.phi_wd(0.0, (1.0, 1.0, math.inf)) == pytest.approx(math.pi / 4)  # heading
    message = r"^phi_wd: anchor_angle and formation_waypoint_body must be finite$"
    for anchor, wp in ((math.nan, (1.0, 1.0)), (0.0, (math.inf, 1.0)), (0.0, (None, 1.0))):
        with pytest.raises(ValueError, match=message):
            goacm.phi_wd(anchor, wp)


def test_block_a_accepts_contact_and_names_its_arguments():
    dec = goacm.block_a(0.0, 2.0, 0.35, 0.0, True)  # touching, heading for it: start
    assert (dec.start, dec.reason) == (True, "in_shell")
    for r_d, r_p, name in ((0.0, 0.35, "r_d"), (2.0, math.inf, "r_p")):
        with pytest.raises(ValueError, match=rf"^{name}: .* must be a finite value > 0$"):
            goacm.block_a(0.2, r_d, r_p, 0.0, True)
    with pytest.raises(ValueError, match=r"^r_m: -0\.1 must be >= 0 m \(inf allowed\)$"):
        goacm.block_a(-0.1, 2.0, 0.35, 0.0, True)
    with pytest.raises(ValueError, match=r"^phi_wd: a finite angle \(rad\) is needed when the "
                                         r"obstacle is inside the protected shell and the "
                                         r"leader link is up$"):
        goacm.block_a(0.2, 2.0, 0.35, math.nan, True)


def test_dynamic_waypoint_is_the_safe_point_and_passes_its_tolerances_on():
    """``S = A + r_s (A - B) / |A - B|`` outside the deadlock; in it (O, A, B collinear, or
    within ``alpha_tol`` of it) the safe line toward the robot turned by epsilon."""
    inter = Intersections.from_polar([1.0], [0.0])
    wp = goacm.dynamic_waypoint(inter, (1.3, 0.4), "first", 0.3, epsilon=0.2)
    np.testing.assert_allclose(wp[:2], [1.0 - 0.3 * 0.6, -0.3 * 0.8], atol=1e-12)
    head_on = Intersections.from_polar([1.5], [0.0])
    wp = goacm.dynamic_waypoint(head_on, (2.0, 0.0), "first", 0.3, epsilon=0.25)
    np.testing.assert_allclose(wp[:2], [1.5 - 0.3 * math.cos(0.25), 0.3 * math.sin(0.25)],
                               atol=1e-12)
    # BA 0.01 rad off the line A-O (alpha_1 = 0.01 rad): a deadlock only with alpha_tol 0.05
    B = (1.5 + 0.5 * math.cos(0.01), 0.5 * math.sin(0.01))
    loose = goacm.dynamic_waypoint(head_on, B, "first", 0.3, 0.25, alpha_tol=0.05)
    strict = goacm.dynamic_waypoint(head_on, B, "first", 0.3, 0.25)
    assert goacm.dynamic_solution(head_on, B, "first", 0.3, 0.25, alpha_tol=0.05).deadlock
    assert goacm.dynamic_solution(head_on, B, "first", 0.3, 0.25).deadlock is False
    assert np.hypot(*(loose[:2] - strict[:2])) > 0.05


def test_static_waypoint_passes_alpha_tol_on_and_ties_choose_first():
    """A wall 0.01 rad from perpendicular to the measured line: alpha_1 = pi/2 - 0.01 is a
    deadlock of (11) only with a tolerance above 0.01 rad."""
    a1 = np.array([1.0, 0.0])
    a2 = a1 + 0.1 * np.array([-math.sin(0.01), -math.cos(0.01)])
    wall = Intersections.from_polar(np.hypot(*np.stack([a1, a2]).T),
                                    np.arctan2(*np.stack([a1, a2])[:, ::-1].T))
    assert goacm.static_solution(wall, "first", 0.3, alpha_tol=0.05).deadlock
    assert not goacm.static_solution(wall, "first", 0.3).deadlock
    loose = goacm.static_waypoint(wall, "first", 0.3, alpha_tol=0.05)
    strict = goacm.static_waypoint(wall, "first", 0.3)
    S = a1 + 0.3 * np.array([-math.cos(goacm.DEFAULT_EPSILON + 0.01),
                             math.sin(goacm.DEFAULT_EPSILON + 0.01)])
    np.testing.assert_allclose(loose[:2], S, atol=1e-9)
    assert np.hypot(*(loose[:2] - strict[:2])) > 0.01
    # |angle| tie between A_1 and A_n: "first"
    assert goacm.choose_static(Intersections.from_polar([1.0, 2.0], [0.5, -0.5])) == "first"
    with pytest.raises(ValueError, match=r"^inters: needs at least one Intersections set$"):
        goacm.merge_intersections([])


def test_dynamic_solution_safe_point_centre_forms_and_exact_errors():
    inter = Intersections.from_polar([1.0], [0.0])
    sol = goacm.dynamic_solution(inter, [[1.3, 0.4]], "first", 0.3)  # a (1, 2) centre
    np.testing.assert_allclose(sol.safe_point, [1.0 - 0.3 * 0.6, -0.3 * 0.8], atol=1e-12)
    np.testing.assert_allclose(sol.waypoint[:2], sol.safe_point, atol=1e-12)
    assert sol.r_AnB == pytest.approx(0.5) and sol.r_OB == pytest.approx(math.hypot(1.3, 0.4))
    assert sol.gamma == pytest.approx(math.atan2(0.4, 1.3))
    at_robot = goacm.dynamic_solution(inter, (0.0, 0.0), "first", 0.3)
    assert at_robot.gamma == 0.0 and at_robot.r_AnB == pytest.approx(1.0)
    for kw, name in ((dict(r_s=0.0), "r_s"), (dict(r_s=0.3, epsilon=-0.1), "epsilon")):
        with pytest.raises(ValueError, match=rf"^{name}: .* must be a finite value > 0$"):
            goacm.dynamic_solution(inter, (1.3, 0.4), "first", **kw)
    for bad in ((None, 0.0), (1.0, 2.0, 3.0), (math.inf, 0.0)):
        with pytest.raises(ValueError, match=r"^center_B: expected a finite body-frame point"):
            goacm.dynamic_solution(inter, bad, "first", 0.3)


def test_static_solution_argument_bounds_and_single_line_fields():
    wall = Intersections.from_polar([1.0, 1.1], [0.1, -0.1])
    for kw, message in ((dict(r_s=0.0), r"^r_s: 0\.0 must be a finite value > 0$"),
                        (dict(epsilon=0.0), r"^epsilon: 0\.0 must be a finite value > 0$"),
                        (dict(epsilon=math.pi / 2), r"^epsilon: .* must be in \(0, pi/2\) rad$"),
                        (dict(alpha_tol=math.inf), r"^alpha_tol: inf must be >= 0 rad$"),
                        (dict(alpha_tol=-0.1), r"^alpha_tol: -0\.1 must be >= 0 rad$")):
        args = dict(r_s=0.3) | kw
        with pytest.raises(ValueError, match=message):
            goacm.static_solution(wall, "first", **args)
    ok = goacm.static_solution(wall, "first", 0.3, epsilon=1.2, alpha_tol=0.0)  # in range
    assert ok.deadlock is False and ok.single_line is False
    single = goacm.static_solution(Intersections.from_polar([1.0], [0.2]), "first", 0.3)
    assert single.single_line and (single.r_OA2, single.r_A1A2) == (0.0, 0.0)
    assert single.neighbour is None and single.deadlock is False


def test_static_alpha1_of_a_robot_on_the_surface_is_the_vector_angle():
    """r_OA1 = 0 (the robot touches A_1, ray along +x) and A_2 = (0.1, -0.1): the angle at A_1
    between the ray back to the robot (-x) and A_1A_2 is 135 degrees."""
    inter = Intersections([[0.0, 0.0], [0.1, -0.1]], [0.0, math.hypot(0.1, 0.1)],
                          [0.0, -math.pi / 4])
    sol = goacm.static_solution(inter, "first", 0.3)
    assert sol.alpha_1 == pytest.approx(3 * math.pi / 4)


def test_static_neighbour_on_the_measured_line_uses_the_fig7_normal():
    """A_2 straight behind A_1 on the same ray (0.5 rad): the surface line is the measured line
    itself, so the safe line is perpendicular to it at A_1, to the left for A_1 ("first"):
    ``S = A_1 + r_s (-sin, cos)(0.5)``, at ``sqrt(r_OA1^2 + r_s^2)`` from the robot."""
    u = np.array([math.cos(0.5), math.sin(0.5)])
    inter = Intersections(np.stack([1.0 * u, 1.5 * u]), [1.0, 1.5], [0.5, 0.5])
    sol = goacm.static_solution(inter, "first", 0.3)
    S = u + 0.3 * np.array([-math.sin(0.5), math.cos(0.5)])
    np.testing.assert_allclose(sol.safe_point, S, atol=1e-12)
    np.testing.assert_allclose(sol.waypoint[:2], S, atol=1e-12)
    assert sol.r_wp == pytest.approx(math.hypot(1.0, 0.3))
    # the fields of the solution: the choice and both ranges
    assert (sol.use, sol.anchor, sol.neighbour) == ("first", 0, 1)
    assert (sol.r_OA1, sol.r_OA2, sol.r_A1A2) == pytest.approx((1.0, 1.5, 0.5))


def test_choose_dynamic_follows_the_relative_velocity_not_the_heading():
    """A_1 at 0.2 rad, A_n at -1 rad: the heading rule picks A_1; a relative velocity of
    0.5 m/s backwards (psi = pi) is closer to A_n (2.14 rad against 2.94 rad)."""
    inter = Intersections.from_polar([1.0, 1.0], [0.2, -1.0])
    assert goacm.choose_static(inter) == "first"
    assert goacm.choose_dynamic(inter, (-0.5, 0.0)) == "last"
    assert goacm.choose_dynamic(inter, (0.0, 0.0)) == "first"  # at rest: the heading rule
    tie = Intersections.from_polar([1.0, 2.0], [0.5, -0.5])
    assert goacm.choose_dynamic(tie, (1.0, 0.0)) == "first"


def test_merge_keeps_the_ray_indices():
    a = Intersections.from_polar([1.0, 1.0], [0.3, 0.2], ray_indices=[12, 11])
    b = Intersections.from_polar([2.0], [-0.4], ray_indices=[3])
    merged = goacm.merge_intersections([b, a], start_angle=1.0)
    np.testing.assert_array_equal(merged.ray_indices, [12, 11, 3])
    np.testing.assert_array_equal(merged.groups, [1, 1, 0])


def test_dynamic_centre_on_the_hit_and_deadlock_fields():
    """B on the hit itself: the safe line points at the robot; that is a deadlock, turned by
    epsilon to the left for A_1. A head-on B with alpha_tol = 0 is still a deadlock."""
    inter = Intersections.from_polar([1.0], [0.5])
    u = np.array([math.cos(0.5), math.sin(0.5)])
    sol = goacm.dynamic_solution(inter, u, "first", 0.3, epsilon=0.2)
    np.testing.assert_allclose(sol.safe_point, u - 0.3 * u, atol=1e-12)
    assert sol.deadlock is True and sol.alpha_1 == pytest.approx(0.2)
    turned = np.array([-math.cos(0.5 - 0.2), -math.sin(0.5 - 0.2)])  # -u turned by +0.2 rad
    np.testing.assert_allclose(sol.waypoint[:2], u + 0.3 * turned, atol=1e-12)
    assert (sol.phi_n, sol.r_OAn) == pytest.approx((0.5, 1.0))
    head_on = Intersections.from_polar([1.5], [0.0])
    tight = goacm.dynamic_solution(head_on, (2.0, 0.0), "first", 0.3, 0.25, alpha_tol=0.0)
    assert tight.deadlock is True and tight.alpha_1 == pytest.approx(0.25)
    free = goacm.dynamic_solution(inter, (1.3, 0.9), "first", 0.3)
    assert free.deadlock is False


def test_merge_wraps_the_angles_of_a_trusted_set_and_makes_a_read_only_set():
    """A set built with Intersections.trusted may carry unwrapped ray angles: the merged set
    stores them wrapped into [-pi, pi), like the constructor, with its arrays read-only."""
    a = Intersections.trusted(np.array([[math.cos(0.5), math.sin(0.5)]]), np.array([1.0]),
                              np.array([0.5 + 2 * math.pi]), np.array([4]), np.array([0]))
    b = Intersections.from_polar([2.0], [-0.4], ray_indices=[3])
    merged = goacm.merge_intersections([b, a], start_angle=1.0)
    np.testing.assert_allclose(merged.angles, [0.5, -0.4], atol=1e-12)
    np.testing.assert_array_equal(merged.ray_indices, [4, 3])
    np.testing.assert_array_equal(merged.groups, [1, 0])
    assert not any(arr.flags.writeable for arr in (merged.points, merged.ranges, merged.angles,
                                                   merged.ray_indices, merged.groups))
