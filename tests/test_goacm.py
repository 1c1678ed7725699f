"""GOACM (Section 3): closed-form cases of eqs. (9)-(20), choices, 3.1.3, 3.1.4 and block (A)."""

import math

import numpy as np
import pytest

from formation_marl.core import goacm
from formation_marl.core.angles import body_to_world
from formation_marl.core.sensing import Intersections

R_S = 0.35
EPS = goacm.DEFAULT_EPSILON


def pts(*xy):
    """Intersections from body points given in CLOCKWISE order (A_1 first)."""
    p = np.asarray(xy, dtype=float)
    return Intersections(p, np.hypot(p[:, 0], p[:, 1]), np.arctan2(p[:, 1], p[:, 0]))


def robot_side_normal(a1, a2):
    d = np.asarray(a2) - np.asarray(a1)
    n = np.array([-d[1], d[0]]) / np.hypot(*d)
    return n if n @ (-np.asarray(a1)) > 0 else -n


# --- static, eqs. (9)-(14) --------------------------------------------------------------------


def test_static_hand_computed_case():
    # A_1 = (1, 0), A_2 = (0.8, -0.5): surface approaching on the right
    sol = goacm.static_solution(pts((1.0, 0.0), (0.8, -0.5)), "first", R_S)
    d = math.hypot(0.2, 0.5)
    assert sol.r_A1A2 == pytest.approx(d)  # (9)
    assert sol.alpha_1 == pytest.approx(math.acos(0.2 / d))  # (10): angle O-A_1-A_2
    assert sol.alpha_2 == pytest.approx(math.pi / 2 - math.acos(0.2 / d))  # (11)
    s1 = np.array([1.0 - R_S * 0.5 / d, R_S * 0.2 / d])  # A_1 + r_s n by hand
    assert sol.r_wp == pytest.approx(math.hypot(*s1))  # (12)
    assert sol.alpha_3 == pytest.approx(math.atan2(s1[1], s1[0]))  # (13)
    assert sol.sign == 1.0  # waypoint left of OA_1 -> phi_1 + alpha_3
    np.testing.assert_allclose(sol.waypoint, [s1[0], s1[1], math.atan2(s1[1], s1[0])],
                               atol=1e-12)  # (14)
    assert not sol.deadlock and not sol.single_line


def test_static_receding_surface_turns_right():
    # alpha_1 > pi/2 (surface recedes to the right) -> alpha_2 < 0 and the '-' branch
    inter = pts((1.0, 0.0), (1.2, -0.5))
    sol = goacm.static_solution(inter, "first", R_S)
    assert sol.alpha_1 > math.pi / 2 and sol.alpha_2 < 0 and sol.sign == -1.0
    expected = np.array([1.0, 0.0]) + R_S * robot_side_normal((1.0, 0.0), (1.2, -0.5))
    np.testing.assert_allclose(sol.waypoint[:2], expected, atol=1e-12)


def test_static_equals_a1_plus_rs_normal_random():
    rng = np.random.default_rng(1)
    for _ in range(200):
        ang = np.sort(rng.uniform(-2.5, 2.5, 2))[::-1]
        r = rng.uniform(0.05, 3.0, 2)
        inter = Intersections.from_polar(r, ang)
        for use in ("first", "last"):
            sol = goacm.static_solution(inter, use, R_S)
            a = inter.points[0 if use == "first" else 1]
            b = inter.points[1 if use == "first" else 0]
            if sol.deadlock:
                continue
            expected = a + R_S * robot_side_normal(a, b)
            np.testing.assert_allclose(sol.waypoint[:2], expected, atol=1e-9)
            np.testing.assert_allclose(sol.safe_point, expected, atol=1e-12)
            assert sol.waypoint[2] == pytest.approx(math.atan2(expected[1], expected[0]))


def test_static_last_uses_an_and_previous_point():
    inter = pts((1.5, 1.0), (1.0, 0.0), (1.0, -0.3), (0.9, -0.6))
    sol = goacm.static_solution(inter, "last", R_S)
    assert (sol.anchor, sol.neighbour) == (3, 2)
    expected = np.array([0.9, -0.6]) + R_S * robot_side_normal((0.9, -0.6), (1.0, -0.3))
    np.testing.assert_allclose(sol.waypoint[:2], expected, atol=1e-12)
    sol = goacm.static_solution(inter, "first", R_S)
    assert (sol.anchor, sol.neighbour) == (0, 1)


def test_alpha1_right_angle_uses_epsilon():
    # A_1A_2 perpendicular to OA_1: alpha_1 = pi/2, eq. (11) second branch
    r1 = 1.0
    sol = goacm.static_solution(pts((r1, 0.0), (r1, -0.2)), "first", R_S)
    assert sol.alpha_1 == pytest.approx(math.pi / 2)
    assert sol.deadlock and sol.alpha_2 == pytest.approx(EPS)
    r_wp = math.sqrt(r1**2 + R_S**2 - 2 * r1 * R_S * math.cos(EPS))
    assert sol.r_wp == pytest.approx(r_wp)
    a3 = math.acos((r1 - R_S * math.cos(EPS)) / r_wp)
    # turns away from A_2 (which is on the right): '+'
    np.testing.assert_allclose(sol.waypoint, [r_wp * math.cos(a3), r_wp * math.sin(a3), a3])
    assert math.hypot(*(sol.waypoint[:2] - [r1, 0.0])) == pytest.approx(R_S)


def test_deadlock_waypoint_is_not_the_robot():
    # Fig. 6: robot heading along OA_1, r_OA1 = r_s, alpha_1 = pi/2 -> S_1 would be O_i
    inter = pts((R_S, 0.0), (R_S, -0.1))
    sol = goacm.static_solution(inter, "first", R_S)
    assert sol.deadlock
    assert math.hypot(*sol.waypoint[:2]) == pytest.approx(2 * R_S * math.sin(EPS / 2))
    assert math.hypot(*sol.waypoint[:2]) > 1e-3
    assert sol.waypoint[2] > 1.0  # turns left, away from A_2
    # without epsilon the paper's first branch would put the waypoint at the robot
    tiny = goacm.static_solution(inter, "first", R_S, epsilon=1e-9)
    assert math.hypot(*tiny.waypoint[:2]) < 1e-8


def test_alpha1_zero_single_measured_line():
    # Fig. 7: one measured line -> alpha_1 = 0, alpha_2 = pi/2, safe line perpendicular to OA_1
    inter = pts((0.8, 0.0))
    first = goacm.static_solution(inter, "first", R_S)
    last = goacm.static_solution(inter, "last", R_S)
    assert first.single_line and first.alpha_1 == 0.0 and first.alpha_2 == pytest.approx(
        math.pi / 2)
    assert first.r_wp == pytest.approx(math.hypot(0.8, R_S))
    assert first.alpha_3 == pytest.approx(math.atan2(R_S, 0.8))
    np.testing.assert_allclose(first.waypoint[:2], [0.8, R_S], atol=1e-12)  # A_1 -> left
    np.testing.assert_allclose(last.waypoint[:2], [0.8, -R_S], atol=1e-12)  # A_n -> right


def test_coincident_neighbour_is_skipped_and_other_groups_ignored():
    p = np.array([[1.0, 0.0], [1.0, 0.0], [0.8, -0.5]])
    inter = Intersections(p, np.hypot(*p.T), np.arctan2(p[:, 1], p[:, 0]))
    sol = goacm.static_solution(inter, "first", R_S)
    assert sol.neighbour == 2
    # a neighbour from another obstacle is never used: Fig. 7 case instead
    inter = Intersections(p[[0, 2]], np.hypot(*p[[0, 2]].T),
                          np.arctan2(p[[0, 2], 1], p[[0, 2], 0]), groups=[0, 1])
    sol = goacm.static_solution(inter, "first", R_S)
    assert sol.single_line and sol.neighbour is None


def test_zero_range_and_collinear_points_are_finite():
    cases = [
        Intersections(np.zeros((2, 2)), np.zeros(2), np.array([0.1, -0.1])),
        Intersections(np.array([[0.0, 0.0], [0.5, -0.5]]), np.array([0.0, math.sqrt(0.5)]),
                      np.array([0.0, -math.pi / 4])),
        pts((1.0, 0.0), (2.0, 0.0)),  # A_2 on the measured line (alpha_1 = pi)
        pts((2.0, 0.0), (1.0, 0.0)),  # alpha_1 = 0
        pts((1.0, 0.0), (-1.0, 0.0)),  # robot on the line A_1A_2
    ]
    for inter in cases:
        for use in ("first", "last"):
            sol = goacm.static_solution(inter, use, R_S)
            assert np.all(np.isfinite(sol.waypoint))
            assert -math.pi <= sol.waypoint[2] < math.pi
            a = inter.points[sol.anchor]
            assert math.hypot(*(sol.waypoint[:2] - a)) == pytest.approx(R_S)


def test_mirror_symmetry_static():
    rng = np.random.default_rng(2)
    for _ in range(100):
        n = int(rng.integers(1, 6))
        ang = np.sort(rng.uniform(-2.0, 2.0, n))
        inter = Intersections.from_polar(rng.uniform(0.1, 2.5, n), ang)
        mirror = inter.reversed_mirror()
        for use, muse in (("first", "last"), ("last", "first")):
            w = goacm.static_waypoint(inter, use, R_S)
            m = goacm.static_waypoint(mirror, muse, R_S)
            np.testing.assert_allclose(m[:2], w[:2] * [1, -1], atol=1e-9)
            assert math.cos(m[2] + w[2]) == pytest.approx(1.0)


def test_bad_arguments():
    inter = pts((1.0, 0.0))
    with pytest.raises(ValueError, match="use"):
        goacm.static_waypoint(inter, "middle", R_S)
    with pytest.raises(ValueError, match="r_s"):
        goacm.static_waypoint(inter, "first", 0.0)
    with pytest.raises(ValueError, match="epsilon"):
        goacm.static_waypoint(inter, "first", R_S, epsilon=2.0)
    with pytest.raises(ValueError, match="center_B"):
        goacm.dynamic_waypoint(inter, (np.nan, 0.0), "last", R_S)


def test_choose_static():
    assert goacm.choose_static(pts((1.0, 0.3), (1.0, -0.6))) == "first"
    assert goacm.choose_static(pts((1.0, 0.6), (1.0, -0.3))) == "last"


# --- dynamic, eqs. (15)-(20) ------------------------------------------------------------------


def circle_hits(center, radius, angles):
    r, a = [], []
    for phi in angles:
        u = np.array([math.cos(phi), math.sin(phi)])
        b = float(u @ center)
        disc = b * b - (float(center @ center) - radius**2)
        if disc >= 0:
            r.append(b - math.sqrt(disc))
            a.append(phi)
    return Intersections.from_polar(r, a)


def test_dynamic_equals_an_plus_rs_radial():
    B = np.array([2.0, 0.3])
    inter = circle_hits(B, 0.5, np.linspace(-0.4, 0.6, 21))
    for use in ("first", "last"):
        sol = goacm.dynamic_solution(inter, B, use, R_S)
        a = inter.points[inter.index(use)]
        expected = a + R_S * (a - B) / np.hypot(*(a - B))
        np.testing.assert_allclose(sol.waypoint[:2], expected, atol=1e-12)
        assert sol.waypoint[2] == pytest.approx(math.atan2(expected[1], expected[0]))
        assert sol.gamma == pytest.approx(math.atan2(0.3, 2.0))  # (15)
        assert sol.r_AnB == pytest.approx(0.5)  # (16): A on the circle
        w = (a - B) / 0.5
        u = a / np.hypot(*a)
        assert sol.alpha_1 == pytest.approx(math.acos(float(w @ -u)))  # (17)
        assert sol.r_wp == pytest.approx(math.hypot(*expected))  # (18)
        assert sol.alpha_2 == pytest.approx(math.acos(float(expected @ u) / sol.r_wp))  # (19)
    assert goacm.dynamic_solution(inter, B, "first", R_S).sign == 1.0
    assert goacm.dynamic_solution(inter, B, "last", R_S).sign == -1.0


def test_dynamic_head_on_deadlock_is_broken():
    # O, A and B collinear with A between: the safe line points at the robot; r_OA = r_s
    inter = pts((R_S, 0.0))
    sol = goacm.dynamic_solution(inter, (R_S + 0.5, 0.0), "last", R_S)
    assert sol.deadlock
    assert math.hypot(*sol.waypoint[:2]) == pytest.approx(2 * R_S * math.sin(EPS / 2))
    assert sol.waypoint[1] < 0  # A_n -> right


def test_dynamic_mirror_symmetry():
    B = np.array([1.5, 0.4])
    inter = circle_hits(B, 0.6, np.linspace(-0.3, 0.9, 25))
    mirror = inter.reversed_mirror()
    w = goacm.dynamic_waypoint(inter, B, "first", R_S)
    m = goacm.dynamic_waypoint(mirror, B * [1, -1], "last", R_S)
    np.testing.assert_allclose(m, w * [1, -1, -1], atol=1e-12)


@pytest.mark.parametrize("span", [(-0.4, 0.6), (0.05, 0.12), (-0.2, 0.25)])
def test_estimate_circle_center_exact_hits(span):
    B = np.array([2.0, 0.3])
    inter = circle_hits(B, 0.5, np.linspace(*span, 9))
    assert inter.n >= 2
    np.testing.assert_allclose(goacm.estimate_circle_center(inter, 0.5), B, atol=1e-6)


def test_estimate_circle_center_two_points_far_side_and_one_point():
    B = np.array([1.0, -1.0])
    inter = circle_hits(B, 0.4, np.array([-0.85, -0.7]))
    assert inter.n == 2
    np.testing.assert_allclose(goacm.estimate_circle_center(inter, 0.4), B, atol=1e-8)
    one = Intersections.from_polar([1.0], [0.5])
    np.testing.assert_allclose(goacm.estimate_circle_center(one, 0.4),
                               1.4 * np.array([math.cos(0.5), math.sin(0.5)]))


def test_estimate_circle_center_noisy():
    rng = np.random.default_rng(3)
    B = np.array([2.0, -0.5])
    inter = circle_hits(B, 0.6, np.linspace(-0.6, 0.1, 30))
    noisy = Intersections.from_polar(inter.ranges + rng.normal(0, 0.005, inter.n), inter.angles)
    est = goacm.estimate_circle_center(noisy, 0.6)
    assert np.hypot(*(est - B)) < 0.05


def test_choose_dynamic():
    inter = pts((1.0, 0.5), (1.0, -0.5))
    assert goacm.choose_dynamic(inter, (1.0, 0.6)) == "first"
    assert goacm.choose_dynamic(inter, (1.0, -0.6)) == "last"
    # zero relative velocity -> static rule (heading)
    assert goacm.choose_dynamic(pts((1.0, 0.2), (1.0, -0.5)), (0.0, 0.0)) == "first"


def test_goacm_dynamic_step():
    B = np.array([1.5, 0.0])
    inter = circle_hits(B, 0.5, np.linspace(-0.5, 0.5, 31))
    sol = goacm.goacm_dynamic_step(inter, 0.5, rel_velocity=(1.0, -0.2), r_s=R_S)
    assert sol.use == "last"
    assert math.hypot(*(sol.waypoint[:2] - B)) == pytest.approx(0.5 + R_S, abs=1e-6)


# --- multiple obstacles (3.1.3) -------------------------------------------------------------


def test_merge_orders_all_hits_clockwise_and_keeps_groups():
    left = Intersections.from_polar([1.0, 1.1], [0.5, 0.6])
    right = Intersections.from_polar([0.9, 0.95, 1.0], [-0.6, -0.5, -0.4])
    merged = goacm.merge_intersections([right, left])
    np.testing.assert_allclose(merged.angles, [0.6, 0.5, -0.4, -0.5, -0.6])
    np.testing.assert_array_equal(merged.groups, [1, 1, 0, 0, 0])
    sol = goacm.goacm_static_step([right, left], R_S, use="first")
    assert (sol.anchor, sol.neighbour) == (0, 1)
    # extreme obstacle with a single hit: never joined to the other obstacle
    single = Intersections.from_polar([1.0], [0.7])
    sol = goacm.static_solution(goacm.merge_intersections([right, single]), "first", R_S)
    assert sol.single_line
    # limited field of view: sweep from its left edge
    merged = goacm.merge_intersections([right, left], start_angle=0.0)
    np.testing.assert_allclose(merged.angles, [-0.4, -0.5, -0.6, 0.6, 0.5])


# --- several robots (3.1.4) -------------------------------------------------------------------


def test_team_case_1_keeps_own_choice():
    tc = goacm.team_intersection_choice((0, 1), (0, 0), n_needs_avoidance=False,
                                        n_avoiding=False, own_choice_i="last", heading_n=0.0)
    assert (tc.case, tc.i, tc.n, tc.i_left_of_n) == (1, "last", None, None)


@pytest.mark.parametrize("pos_i,left", [((0.0, 1.0), True), ((0.0, -1.0), False)])
def test_team_case_2_left_right(pos_i, left):
    tc = goacm.team_intersection_choice(pos_i, (0, 0), n_needs_avoidance=True,
                                        n_avoiding=True, own_choice_i="last",
                                        obstacle_xy=(3.0, 0.0))
    assert tc.case == 2 and tc.i_left_of_n is left
    assert tc.i == ("first" if left else "last") and tc.n is None


@pytest.mark.parametrize("pos_i,expected", [((0.0, 1.0), ("first", "last")),
                                            ((0.0, -1.0), ("last", "first"))])
def test_team_case_3_pairs_and_antisymmetry(pos_i, expected):
    tc = goacm.team_intersection_choice(pos_i, (0, 0), n_needs_avoidance=True,
                                        n_avoiding=False, own_choice_i="first",
                                        obstacle_xy=(3.0, 0.2))
    assert tc.case == 3 and (tc.i, tc.n) == expected
    swapped = goacm.team_intersection_choice((0, 0), pos_i, n_needs_avoidance=True,
                                             n_avoiding=False, own_choice_i="first",
                                             obstacle_xy=(3.0, 0.2))
    assert (swapped.i, swapped.n) == expected[::-1]


def test_team_left_by_heading_and_missing_reference():
    # heading pi: "left" of R_n is negative y
    tc = goacm.team_intersection_choice((0, -1), (0, 0), n_needs_avoidance=True,
                                        n_avoiding=True, own_choice_i="last", heading_n=math.pi)
    assert tc.i == "first"
    with pytest.raises(ValueError, match="obstacle_xy or heading_n"):
        goacm.team_intersection_choice((0, 1), (0, 0), n_needs_avoidance=True,
                                       n_avoiding=True, own_choice_i="last")


# --- block (A) of Fig. 10 ---------------------------------------------------------------------

R_D, R_P = 2.0, 0.35


@pytest.mark.parametrize("r_m,phi,comms,start,free,reason", [
    (2.5, 0.0, True, False, True, "nothing_sensed"),  # line 12-13
    (2.0, 0.0, True, False, True, "nothing_sensed"),  # r_m == r_d is not < r_d
    (1.0, 0.0, True, False, True, "outside_shell"),  # lines 9-10
    (0.35, 0.0, True, False, True, "outside_shell"),  # r_m == r_p is not < r_p
    (0.2, 0.3, True, True, False, "in_shell"),  # lines 4-5
    (0.2, -1.5, True, True, False, "in_shell"),
    (0.2, math.pi / 2, True, False, False, "moving_away"),  # line 6-7 (pseudocode '<')
    (0.2, 2.5, True, False, False, "moving_away"),  # Case 1
    (0.2, -2.5, True, False, False, "moving_away"),
    (1.0, 2.5, False, True, True, "no_comms"),  # Case 2: regardless of distance and phi
    (0.2, 2.5, False, True, False, "no_comms"),
    (2.5, 0.0, False, False, True, "no_comms_nothing_sensed"),
    (math.inf, None, False, False, True, "no_comms_nothing_sensed"),
])
def test_block_a_truth_table(r_m, phi, comms, start, free, reason):
    dec = goacm.block_a(r_m, R_D, R_P, phi, comms)
    assert (dec.start, dec.obstacle_free, dec.reason) == (start, free, reason)
    assert goacm.should_start_goacm(r_m, R_D, R_P, phi, comms) is start


def test_block_a_bad_input():
    with pytest.raises(ValueError, match="phi_wd"):
        goacm.block_a(0.2, R_D, R_P, None, True)
    with pytest.raises(ValueError, match="r_m"):
        goacm.block_a(float("nan"), R_D, R_P, 0.0, True)
    with pytest.raises(ValueError, match="r_p"):
        goacm.block_a(0.2, R_D, 0.0, 0.0, True)


def test_phi_wd():
    assert goacm.phi_wd(0.0, (1.0, 1.0)) == pytest.approx(math.pi / 4)
    assert goacm.phi_wd(math.pi / 2, (1.0, 0.0)) == pytest.approx(-math.pi / 2)
    assert goacm.phi_wd(3.0, (-1.0, -0.1)) == pytest.approx(
        math.atan2(-0.1, -1.0) - 3.0 + 2 * math.pi)
    assert goacm.phi_wd(1.0, (0.0, 0.0)) == 0.0


def test_waypoint_to_world():
    pose = (1.0, 2.0, math.pi / 2)
    w = goacm.waypoint_to_world((1.0, 0.0, 0.5), pose)
    np.testing.assert_allclose(w, [1.0, 3.0, math.pi / 2 + 0.5])
    np.testing.assert_allclose(w[:2], body_to_world(np.array([1.0, 0.0]), pose))
