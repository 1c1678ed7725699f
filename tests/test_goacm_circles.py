"""``fit_known_circle(s)`` (core/goacm.py, the expert's circle fits) against independent
answers: the true centre for exact hits, the least-squares optimum of
``sum (|A_i - B| - radius)^2`` found by a brute-force shrinking grid search for perturbed
hits, the centre ``radius`` behind coincident hits along their ray, and padded batches whose
padding must not matter."""

import math

import numpy as np
import pytest

from formation_marl.core.goacm import fit_known_circle, fit_known_circles


def arc(centre, radius, a0, a1, n):
    t = np.linspace(a0, a1, n)
    return np.asarray(centre) + radius * np.stack([np.cos(t), np.sin(t)], -1)


def optimum(points, radius, start, span=0.2):
    """Brute force: the best of a 21 x 21 grid around the best point so far, shrinking the grid
    5x per round (the objective is smooth and the start is within ``span`` of the optimum).
    Returns the centre and the RMS residual there."""
    best = np.asarray(start, dtype=float)
    g = np.linspace(-1.0, 1.0, 21)
    for _ in range(30):
        cand = best + span * np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
        res = np.hypot(points[None, :, 0] - cand[:, None, 0],
                       points[None, :, 1] - cand[:, None, 1]) - radius
        best = cand[np.argmin((res ** 2).sum(1))]
        span /= 5.0
    res = np.hypot(*(points - best).T) - radius
    return best, math.sqrt(np.mean(res ** 2))


def test_exact_hits_give_the_true_centre_on_the_far_side():
    # the near half of a circle of radius 0.4 centred 2 m ahead and 0.5 m left, as the
    # robot at the origin sees it (clockwise: from its left to its right)
    c = np.array([2.0, 0.5])
    near = math.atan2(-c[1], -c[0])
    pts = arc(c, 0.4, near + 1.2, near - 1.2, 7)
    B, rms = fit_known_circle(pts, 0.4)
    np.testing.assert_allclose(B, c, atol=1e-12)
    assert rms == pytest.approx(0.0, abs=1e-12)
    # two hits fit the circle and its mirror across the chord: the far one is chosen
    B, rms = fit_known_circle(pts[[0, -1]], 0.4)
    np.testing.assert_allclose(B, c, atol=1e-12)
    # the same scene mirrored through the robot: again the centre behind the hits
    far = near + math.pi
    pts2 = arc(c, 0.4, far - 1.2, far + 1.2, 2) - 2 * c  # mirror the scene through the origin
    B2, _ = fit_known_circle(pts2, 0.4)
    np.testing.assert_allclose(B2, -c, atol=1e-12)


def test_perturbed_hits_reach_the_least_squares_optimum():
    c = np.array([1.5, -0.3])
    near = math.atan2(-c[1], -c[0])
    pts = arc(c, 0.3, near + 1.0, near - 1.0, 9)
    pts = pts + 0.01 * np.array([[math.sin(3.1 * k), math.cos(1.7 * k)] for k in range(9)])
    B_ref, rms_ref = optimum(pts, 0.3, c)
    B, rms = fit_known_circle(pts, 0.3, iterations=8)
    np.testing.assert_allclose(B, B_ref, atol=1e-9)
    assert rms == pytest.approx(rms_ref, rel=1e-6)
    assert 0.001 < rms < 0.02
    # the default 3 Gauss-Newton steps are already within 1e-6 m of it
    B3, _ = fit_known_circle(pts, 0.3)
    np.testing.assert_allclose(B3, B_ref, atol=1e-6)
    # and no step at all leaves the start (here: off the optimum)
    B0, rms0 = fit_known_circle(pts, 0.3, iterations=0)
    assert np.hypot(*(B0 - B_ref)) > 1e-4 and rms0 > rms_ref


def test_padded_batches_ignore_the_padding():
    c1, c2 = np.array([1.5, -0.3]), np.array([-0.5, 2.0])
    g1 = arc(c1, 0.3, math.atan2(0.3, -1.5) + 0.9, math.atan2(0.3, -1.5) - 0.9, 6)
    g1 = g1 + 0.005 * np.array([[math.sin(2.3 * k), math.cos(1.1 * k)] for k in range(6)])
    g2 = arc(c2, 0.3, math.atan2(-2.0, 0.5) + 0.5, math.atan2(-2.0, 0.5) - 0.5, 3)
    pts = np.full((2, 8, 2), 1e3)           # padding far away
    mask = np.zeros((2, 8), dtype=bool)
    pts[0, 1:7], mask[0, 1:7] = g1, True    # real points not at the start of the row
    pts[1, :3], mask[1, :3] = g2, True
    B, rms = fit_known_circles(pts, mask, 0.3, iterations=8)
    B1_ref, rms1_ref = optimum(g1, 0.3, c1)
    np.testing.assert_allclose(B[0], B1_ref, atol=1e-9)
    assert rms[0] == pytest.approx(rms1_ref, rel=1e-6)
    np.testing.assert_allclose(B[1], c2, atol=1e-12)
    assert rms[1] == pytest.approx(0.0, abs=1e-12)


def test_coincident_hits_put_the_centre_radius_behind_them_along_the_ray():
    pts = np.array([[0.0, 2.0], [0.0, 2.0]])
    B, rms = fit_known_circle(pts, 0.5)
    np.testing.assert_allclose(B, [0.0, 2.5], atol=1e-12)
    assert rms == pytest.approx(0.0, abs=1e-12)


def test_a_chord_longer_than_the_diameter_is_fitted_from_its_midpoint():
    """Hits 1 m apart for a 0.3 m circle: no circle passes through both; the best compromise
    is the chord's midpoint (by symmetry, both hits at 0.5 m: the brute-force optimum)."""
    pts = np.array([[2.0, 0.5], [2.0, -0.5]])
    B_ref, rms_ref = optimum(pts, 0.3, np.array([2.1, 0.0]))
    B, rms = fit_known_circle(pts, 0.3, iterations=8)
    assert B[0] >= 2.0 - 1e-12
    np.testing.assert_allclose(np.hypot(*(pts - B).T) - 0.3,
                               np.hypot(*(pts - B_ref).T) - 0.3, atol=1e-9)
    assert rms == pytest.approx(rms_ref, rel=1e-6)


def test_the_start_is_the_exact_centre_from_the_extreme_hits_of_each_row():
    """No Gauss-Newton step (``iterations=0``): the start, the point at ``radius`` from both
    extreme hits on their far side, is already the centre of exact hits, row by row (the
    padding before a row's first hit must not be taken for it). Lopsided arcs, so that the
    chord's normal is not the direction of its midpoint; the third circle is within 1 m."""
    cs = np.array([[1.5, -0.3], [-0.5, 2.0], [0.6, 0.2]])
    near = np.arctan2(-cs[:, 1], -cs[:, 0])
    pts = np.full((3, 6, 2), 1e3)
    mask = np.zeros((3, 6), dtype=bool)
    pts[0, 2:6], mask[0, 2:6] = arc(cs[0], 0.3, near[0] + 0.9, near[0] - 0.2, 4), True
    pts[1, 0:3], mask[1, 0:3] = arc(cs[1], 0.3, near[1] + 0.1, near[1] - 0.8, 3), True
    pts[2, 1:4], mask[2, 1:4] = arc(cs[2], 0.3, near[2] + 0.7, near[2] - 0.1, 3), True
    B, rms = fit_known_circles(pts, mask, 0.3, iterations=0)
    np.testing.assert_allclose(B, cs, atol=1e-12)
    np.testing.assert_allclose(rms, 0.0, atol=1e-12)
    # coincident extremes half a metre ahead: radius behind them along their ray
    B, _ = fit_known_circle([[0.5, 0.0], [0.5, 0.0]], 0.3, iterations=0)
    np.testing.assert_allclose(B, [0.8, 0.0], atol=1e-12)


def _gauss_newton_step(points, B, radius, h=1e-7):
    """Reference: one Gauss-Newton step of ``r_i(B) = |A_i - B| - radius`` with a
    central-difference Jacobian and numpy's solver."""
    def r(b):
        return np.hypot(*(points - b).T) - radius
    J = np.stack([(r(B + h * e) - r(B - h * e)) / (2 * h) for e in np.eye(2)], -1)
    return B - np.linalg.solve(J.T @ J, J.T @ r(B))


def test_one_step_is_the_gauss_newton_step_and_rows_do_not_mix():
    """Hits on one side of the circle only (strongly correlated Jacobian columns) and three
    hits on a narrow arc (a small normal matrix): one step from the start equals the reference
    step; in a batch each row gets its own step."""
    c = np.array([1.5, -0.3])
    near = math.atan2(-c[1], -c[0])
    wide = arc(c, 0.3, near + 1.3, near + 0.1, 6)
    wide = wide + 0.02 * np.array([[math.sin(2.9 * k), math.cos(1.3 * k)] for k in range(6)])
    narrow = arc(c, 0.3, near + 0.15, near - 0.15, 3) + [[0.004, 0.0], [0.0, -0.003],
                                                         [0.002, 0.002]]
    for pts in (wide, narrow):
        B0, _ = fit_known_circle(pts, 0.3, iterations=0)
        B1, _ = fit_known_circle(pts, 0.3, iterations=1)
        assert np.hypot(*(B1 - B0)) > 1e-4
        np.testing.assert_allclose(B1, _gauss_newton_step(pts, B0, 0.3), atol=1e-7)
    batch = np.full((2, 6, 2), 1e3)
    mask = np.zeros((2, 6), dtype=bool)
    batch[0], mask[0] = wide, True
    batch[1, :3], mask[1, :3] = narrow, True
    B, _ = fit_known_circles(batch, mask, 0.3, iterations=1)
    np.testing.assert_allclose(B[0], fit_known_circle(wide, 0.3, iterations=1)[0], atol=1e-12)
    np.testing.assert_allclose(B[1], fit_known_circle(narrow, 0.3, iterations=1)[0],
                               atol=1e-12)


def test_three_gauss_newton_steps_by_default():
    c = np.array([1.5, -0.3])
    near = math.atan2(-c[1], -c[0])
    pts = arc(c, 0.3, near + 1.0, near - 1.0, 9)
    pts = pts + 0.03 * np.array([[math.sin(3.1 * k), math.cos(1.7 * k)] for k in range(9)])
    steps = [fit_known_circle(pts, 0.3, iterations=k)[0] for k in (2, 3, 4)]
    assert np.hypot(*(steps[1] - steps[0])) > 0 and np.hypot(*(steps[2] - steps[1])) > 0
    B, _ = fit_known_circle(pts, 0.3)
    np.testing.assert_array_equal(B, steps[1])
    Bs, _ = fit_known_circles(pts[None], np.ones((1, 9), dtype=bool), 0.3)
    np.testing.assert_array_equal(Bs[0], steps[1])


def test_estimate_circle_center_of_coincident_hits_lies_behind_them_on_the_mean_ray():
    from formation_marl.core.goacm import estimate_circle_center
    from formation_marl.core.sensing import Intersections

    def inter(r, deg):
        return Intersections.from_polar(r, np.radians(deg), order=False)

    one = estimate_circle_center(inter([1.5], [30.0]), 0.5)
    np.testing.assert_allclose(one, 2.0 * np.array([math.cos(math.pi / 6),
                                                    math.sin(math.pi / 6)]), atol=1e-12)
    # two hits at one point on one ray (e.g. two rays of a duplicated beam)
    same = Intersections([[0.0, 2.0], [0.0, 2.0]], [2.0, 2.0], [math.pi / 2] * 2)
    np.testing.assert_allclose(estimate_circle_center(same, 0.5), [0.0, 2.5], atol=1e-12)
    # zero-range hits (a circle touching the robot) seen along rays at +-1.2 rad: the mean
    # ray is +x
    np.testing.assert_allclose(estimate_circle_center(inter([0.0, 0.0], [68.75, -68.75]), 0.5),
                               [0.5, 0.0], atol=1e-12)
    # ... and along opposite rays: no mean ray, A_1's ray is used
    np.testing.assert_allclose(estimate_circle_center(inter([0.0, 0.0], [90.0, -90.0]), 0.5),
                               [0.0, 0.5], atol=1e-12)
    with pytest.raises(ValueError, match=r"^radius: 0\.0 must be a finite value > 0$"):
        estimate_circle_center(inter([1.0], [0.0]), 0.0)


def test_one_radius_per_group_fits_each_group_with_its_own_radius():
    # three groups, three radii in one batch: a perturbed arc of radius 0.3 (the brute-force
    # optimum) and exact arcs of radii 0.15 and 0.6 (their true centres, zero residual)
    c1, c2, c3 = np.array([1.5, -0.3]), np.array([-0.5, 2.0]), np.array([0.8, 0.9])
    g1 = arc(c1, 0.3, math.atan2(0.3, -1.5) + 0.9, math.atan2(0.3, -1.5) - 0.9, 6)
    g1 = g1 + 0.005 * np.array([[math.sin(2.3 * k), math.cos(1.1 * k)] for k in range(6)])
    g2 = arc(c2, 0.6, math.atan2(-2.0, 0.5) + 0.4, math.atan2(-2.0, 0.5) - 0.4, 5)
    g3 = arc(c3, 0.15, math.atan2(-0.9, -0.8) + 0.8, math.atan2(-0.9, -0.8) - 0.8, 4)
    pts = np.full((3, 6, 2), 1e3)
    mask = np.zeros((3, 6), dtype=bool)
    pts[0], mask[0] = g1, True
    pts[1, :5], mask[1, :5] = g2, True
    pts[2, 2:], mask[2, 2:] = g3, True
    B, rms = fit_known_circles(pts, mask, np.array([0.3, 0.6, 0.15]), iterations=8)
    B1_ref, rms1_ref = optimum(g1, 0.3, c1)
    np.testing.assert_allclose(B[0], B1_ref, atol=1e-9)
    assert rms[0] == pytest.approx(rms1_ref, rel=1e-6)
    np.testing.assert_allclose(B[1:], [c2, c3], atol=1e-12)
    np.testing.assert_allclose(rms[1:], 0.0, atol=1e-12)


def test_a_singular_row_keeps_its_start_and_the_others_still_step():
    """A batch with coincident hits (0.5 m ahead: a rank-1 normal matrix, no Gauss-Newton
    step) beside a regular row: the coincident row keeps its start, radius behind the hits
    along their ray; the regular row takes the reference Gauss-Newton step as it would alone."""
    c = np.array([1.5, -0.3])
    near = math.atan2(-c[1], -c[0])
    wide = arc(c, 0.3, near + 1.3, near + 0.1, 6)
    wide = wide + 0.02 * np.array([[math.sin(2.9 * k), math.cos(1.3 * k)] for k in range(6)])
    batch = np.full((2, 6, 2), 1e3)
    mask = np.zeros((2, 6), dtype=bool)
    batch[0], mask[0] = wide, True
    batch[1, :2], mask[1, :2] = [[0.5, 0.0], [0.5, 0.0]], True
    B0, _ = fit_known_circle(wide, 0.3, iterations=0)
    for order in ((0, 1), (1, 0)):
        B, rms = fit_known_circles(batch[list(order)], mask[list(order)], 0.3, iterations=1)
        B = B[list(order)]  # back to (regular, coincident)
        np.testing.assert_allclose(B[0], _gauss_newton_step(wide, B0, 0.3), atol=1e-7)
        np.testing.assert_allclose(B[1], [0.8, 0.0], atol=1e-12)
        assert rms[list(order).index(1)] == pytest.approx(0.0, abs=1e-12)
