"""The safety layer's contract (baselines/safety.py, module docstring) against our own model.

Every expected value comes from a fine integration of the unicycle with the speed ramp
(``_closest_approach`` of ``test_safety.py``: 5 ms steps, continuous heading) and from the
documented candidate set (the ``n_v x n_w`` grid over ``[-reverse_speed, v_max] x [-w_max,
w_max]`` plus the nominal ``v`` and ``w`` lines), never from the filter's own arrays: the
filter samples its arcs every ``dt_pred``, so comparisons keep a centimetre away from every
threshold. Only the public ``SafetyFilter`` / ``SafetyConfig`` API is used (found by mutation
testing, docs/testing.md, ``safety`` target).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_safety import HULL, V_MAX, W_MAX, _closest_approach, _filter, _wall

from formation_marl.baselines.safety import SafetyConfig, SafetyFilter

TOL = 0.01  # the filter's 0.1 s samples against our 5 ms integration


def candidates(cfg: SafetyConfig, v_nom, w_nom, v_max=V_MAX, w_max=W_MAX):
    rev = cfg.reverse_fraction * v_max if cfg.reverse_speed is None else cfg.reverse_speed
    v = np.linspace(-rev, v_max, cfg.n_v)
    w = np.linspace(-w_max, w_max, cfg.n_w)
    grid = [(a, b) for a in v for b in w]
    return grid + [(v_nom, b) for b in w] + [(a, w_nom) for a in v]


def clearance(cmd, v0, pts, vel, moving_horizon=2.0, static_horizon=0.8, hull=HULL,
              accel=3.0):
    """Smallest clearance over the horizons: every point where it is now over the static
    horizon, the moving ones (faster than 2 cm/s) also along their velocity over the longer
    one (our integration)."""
    still = np.zeros_like(vel)
    c = _closest_approach(cmd[0], cmd[1], v0, pts, still, static_horizon, accel) + HULL - hull
    fast = np.hypot(vel[:, 0], vel[:, 1]) > 0.02
    if np.any(fast):
        c = min(c, _closest_approach(cmd[0], cmd[1], v0, pts[fast], vel[fast],
                                     moving_horizon, accel) + HULL - hull)
    return c


def one(f, v, w, v0, scene):
    pts, hit, vel = scene
    out = f.filter(np.array([v]), np.array([w]), np.array([v0]), pts, hit, vel)
    return float(out[0][0]), float(out[1][0]), bool(out[2][0])


@pytest.mark.parametrize("w_weight", [0.05, 2.0])
def test_replacement_is_the_cheapest_clearly_admissible_candidate(w_weight):
    """Driving at 1 m/s at a wall 0.25 m ahead of the hull, slightly turning: the nominal
    command fails; the replacement keeps the margin (our integration) and no candidate that
    clearly keeps it is cheaper by ``(v - v_n)^2 + w_weight (w - w_n)^2``."""
    cfg = SafetyConfig(margin=0.06, w_weight=w_weight)
    f = SafetyFilter(HULL, V_MAX, W_MAX, cfg)
    scene = _wall(0.45, np.linspace(-0.6, 0.6, 13))
    pts, _, vel = scene
    v_n, w_n, v0 = 1.0, 0.3, 0.5
    v, w, changed = one(f, v_n, w_n, v0, scene)
    assert changed
    assert clearance((v_n, w_n), v0, pts[0], vel[0]) < 0.06 - TOL
    assert clearance((v, w), v0, pts[0], vel[0]) >= 0.06 - TOL

    def cost(c):
        return (c[0] - v_n) ** 2 + w_weight * (c[1] - w_n) ** 2

    best = min(cost(c) for c in candidates(cfg, v_n, w_n)
               if clearance(c, v0, pts[0], vel[0]) >= 0.06 + TOL)
    assert cost((v, w)) <= best + 1e-12
    assert any(math.isclose(v, a, abs_tol=1e-12) and math.isclose(w, b, abs_tol=1e-12)
               for a, b in candidates(cfg, v_n, w_n))


def test_without_an_admissible_candidate_the_clearest_one_is_taken():
    """A wide front closing head-on at 0.5 m/s, reverse capped at 0.3 m/s: nothing keeps the
    margin; the command taken has the largest clearance of the candidates (ours, to 1 cm)."""
    cfg = SafetyConfig(reverse_speed=0.3)
    f = SafetyFilter(HULL, V_MAX, W_MAX, cfg)
    scene = _wall(0.6, np.linspace(-1.0, 1.0, 21), vel=(-0.5, 0.0))
    pts, _, vel = scene
    v, w, changed = one(f, 0.5, 0.0, 0.0, scene)
    assert changed
    clears = [clearance(c, 0.0, pts[0], vel[0]) for c in candidates(cfg, 0.5, 0.0)]
    assert max(clears) < cfg.resolved_margin - TOL
    assert clearance((v, w), 0.0, pts[0], vel[0]) >= max(clears) - TOL
    assert v == pytest.approx(-0.3)  # the fastest reverse the grid has


@pytest.mark.parametrize("axis", [0, 1])
@pytest.mark.parametrize("speed, replaced", [(0.015, False), (0.03, True)])
def test_points_faster_than_2_cm_s_are_predicted_along_their_velocity(speed, replaced, axis):
    """A standing robot, a wall 0.08 m from the hull (ahead, or on the left) creeping toward
    it: at 1.5 cm/s it counts as static (checked where it is: 0.08 m >= the 0.06 m margin,
    though 2 s along its velocity would leave 0.05 m), at 3 cm/s as moving (0.02 m left)."""
    f = _filter(margin=0.06)
    pts, hit, vel = _wall(HULL + 0.08, np.linspace(-0.4, 0.4, 9), vel=(-speed, 0.0))
    if axis == 1:  # the same wall turned by 90 deg: on the left, moving in -y
        pts, vel = pts[..., ::-1].copy(), vel[..., ::-1].copy()
    assert one(f, 0.0, 0.0, 0.0, (pts, hit, vel))[2] == replaced


@pytest.mark.parametrize("vy, replaced", [(-0.3, True), (0.3, False), (-0.1, False)])
def test_a_mover_from_the_side_is_predicted_along_its_velocity(vy, replaced):
    """A short wall 0.5 m to the left of a standing robot moving sideways: toward the robot
    at 0.3 m/s it arrives within the 2 s horizon (replaced), away from it never, toward it at
    0.1 m/s it is still 0.1 m from the hull after 2 s (passes)."""
    f = _filter(margin=0.06)
    pts = np.stack([np.linspace(-0.3, 0.3, 7), np.full(7, 0.5)], -1)[None]
    vel = np.broadcast_to(np.array([0.0, vy]), pts.shape).copy()
    scene = (pts, np.ones(pts.shape[:2], dtype=bool), vel)
    assert clearance((0.0, 0.0), 0.0, pts[0], vel[0]) < (0.0 if replaced else 1.0)
    assert one(f, 0.0, 0.0, 0.0, scene)[2] == replaced


def test_a_turning_arc_is_checked_on_its_own_side():
    """A single point on the front-left: the arc turning left into it is replaced, the
    mirror arc turning right passes (our integration: 0.6 m clear of it)."""
    f = _filter(margin=0.06)
    pts = np.array([[[0.35, 0.3]]])
    scene = (pts, np.ones((1, 1), dtype=bool), np.zeros_like(pts))
    assert clearance((0.6, 1.2), 0.6, pts[0], scene[2][0]) < 0.0
    assert clearance((0.6, -1.2), 0.6, pts[0], scene[2][0]) > 0.06 + TOL
    assert one(f, 0.6, 1.2, 0.6, scene)[2]
    assert one(f, 0.6, -1.2, 0.6, scene) == (0.6, -1.2, False)


@pytest.mark.parametrize("static_horizon, replaced", [(0.8, False), (1.2, True)])
def test_static_points_are_checked_over_the_static_horizon_only(static_horizon, replaced):
    """0.5 m/s at a static wall 0.5 m from the hull: 0.8 s ahead 0.1 m are left (admissible);
    over 1.2 s the hull would reach it; the 2 s moving horizon does not apply to it."""
    f = _filter(margin=0.06, horizon_static=static_horizon)
    scene = _wall(HULL + 0.5, np.linspace(-0.6, 0.6, 13))
    v, w, changed = one(f, 0.5, 0.0, 0.5, scene)
    assert changed == replaced
    if not replaced:
        assert (v, w) == (0.5, 0.0)


@pytest.mark.parametrize("v_nom, replaced", [(0.0, False), (-0.2, False), (0.01, False),
                                             (0.02, True)])
def test_a_robot_inside_the_margin_may_keep_its_distance_but_not_close_in(v_nom, replaced):
    """The hull 0.03 m from a wall (inside the 0.06 m margin): the bound is ``c_now - slack``
    = 0.02 m. Standing, backing off, or creeping at 1 cm/s (0.008 m in 0.8 s) keeps it;
    2 cm/s (0.016 m) does not."""
    f = _filter(margin=0.06, slack=0.01)
    scene = _wall(HULL + 0.03, np.linspace(-0.4, 0.4, 9))
    v, w, changed = one(f, v_nom, 0.0, v_nom, scene)
    assert changed == replaced
    if replaced:
        pts, _, vel = scene
        assert clearance((v, w), v_nom, pts[0], vel[0]) >= 0.02 - TOL


def test_each_robot_uses_its_own_hull_margin_and_limits():
    """Three robots in one call: one senses nothing (its command passes, whatever it is), one
    with a 0.3 m hull and one with a 0.1 m hull, both 0.45 m from a wall and driving at it at
    0.3 m/s (0.24 m in 0.8 s): only the big hull (0.15 m of free space) is stopped; with a
    per-robot margin of 0.15 m the small one (0.35 - 0.24 = 0.11 m left) is stopped too."""
    ys = np.linspace(-0.5, 0.5, 11)
    pts = np.zeros((3, ys.size, 2))
    pts[:, :, 0], pts[:, :, 1] = 0.45, ys
    hit = np.ones((3, ys.size), dtype=bool)
    hit[0] = False
    vel = np.zeros_like(pts)
    v_nom, w_nom, v0 = np.array([5.0, 0.3, 0.3]), np.array([9.0, 0.0, 0.0]), np.full(3, 0.3)
    f = SafetyFilter([0.2, 0.3, 0.1], [1.0, 1.0, 0.5], [1.5, 1.5, 1.0], SafetyConfig())
    v, w, changed = f.filter(v_nom, w_nom, v0, pts, hit, vel)
    assert changed.tolist() == [False, True, False]
    assert (v[0], w[0]) == (5.0, 9.0) and (v[2], w[2]) == (0.3, 0.0)
    assert clearance((v[1], w[1]), 0.3, pts[1], vel[1], hull=0.3) >= 0.06 - TOL
    f = SafetyFilter([0.2, 0.3, 0.1], [1.0, 1.0, 0.5], [1.5, 1.5, 1.0], SafetyConfig(),
                     margin=[0.06, 0.06, 0.15])
    v, w, changed = f.filter(v_nom, w_nom, v0, pts, hit, vel)
    assert changed.tolist() == [False, True, True]
    # the small robot's replacement respects its own limits (v_max 0.5, w_max 1.0)
    assert -0.3 - 1e-12 <= v[2] <= 0.5 + 1e-12 and abs(w[2]) <= 1.0 + 1e-12
    assert clearance((v[2], w[2]), 0.3, pts[2], vel[2], hull=0.1) >= 0.15 - TOL


@pytest.mark.parametrize("frac", [0.7, 0.8, 1.0])
def test_reverse_speed_none_is_the_fraction_of_v_max(frac):
    """With ``reverse_speed = None`` the speed candidates start at ``-reverse_fraction
    v_max`` (``v_max`` = 0.8 m/s here): a wide front closing head-on at 0.5 m/s is escaped
    backwards by the cheapest clearly admissible candidate of THAT grid (each fraction gives
    other speeds)."""
    cfg = SafetyConfig(reverse_speed=None, reverse_fraction=frac)
    v_max = 0.8
    f = SafetyFilter(HULL, v_max, W_MAX, cfg)
    scene = _wall(0.6, np.linspace(-1.0, 1.0, 21), vel=(-0.5, 0.0))
    pts, _, vel = scene
    v, w, changed = one(f, 0.5, 0.0, 0.0, scene)
    cands = candidates(cfg, 0.5, 0.0, v_max=v_max)
    assert changed and v < 0.0
    assert any(math.isclose(v, a, abs_tol=1e-12) and math.isclose(w, b, abs_tol=1e-12)
               for a, b in cands)
    assert clearance((v, w), 0.0, pts[0], vel[0]) >= cfg.resolved_margin - TOL

    def cost(c):
        return (c[0] - 0.5) ** 2 + cfg.w_weight * c[1] ** 2

    best = min(cost(c) for c in cands
               if clearance(c, 0.0, pts[0], vel[0]) >= cfg.resolved_margin + TOL)
    assert cost((v, w)) <= best + 1e-12


def test_the_prediction_ramps_the_speed_from_the_measured_one():
    """0.5 m/s at a wall 0.44 m from the hull: from standstill the speed ramps up at
    3 m/s^2 (0.36 m in 0.8 s, our integration: admissible), from 0.5 m/s it is there at once
    (0.4 m: not). Stopping from 0.5 m/s takes 0.04 m at 3 m/s^2 (admissible) but almost the
    whole 0.4 m at 0.02 m/s^2 (not)."""
    scene = _wall(HULL + 0.44, np.linspace(-0.6, 0.6, 13))
    pts, _, vel = scene
    assert clearance((0.5, 0.0), 0.0, pts[0], vel[0]) > 0.06 + TOL
    assert clearance((0.5, 0.0), 0.5, pts[0], vel[0]) < 0.06 - TOL
    assert not one(_filter(margin=0.06), 0.5, 0.0, 0.0, scene)[2]
    assert one(_filter(margin=0.06), 0.5, 0.0, 0.5, scene)[2]
    assert clearance((0.0, 0.0), 0.5, pts[0], vel[0]) > 0.06 + TOL
    assert clearance((0.0, 0.0), 0.5, pts[0], vel[0], accel=0.02) < 0.06 - TOL
    assert not one(_filter(margin=0.06), 0.0, 0.0, 0.5, scene)[2]
    assert one(_filter(margin=0.06, accel=0.02), 0.0, 0.0, 0.5, scene)[2]


def test_turning_in_place_never_changes_the_clearance():
    """The hull is a disc centred on the sensor: turning in place at any rate keeps the
    clearance of a robot 0.05 m from a wall (inside the margin, bound 0.04 m), so it passes;
    a slow arc forward does not."""
    f = _filter(margin=0.06)
    scene = _wall(HULL + 0.05, np.linspace(-0.4, 0.4, 9))
    for w in (-W_MAX, 0.7, W_MAX):
        assert one(f, 0.0, w, 0.0, scene) == (0.0, w, False)
    assert one(f, 0.3, 0.7, 0.3, scene)[2]


def test_resolved_margin_and_release_band():
    assert SafetyConfig(range_noise=0.02, noise_sigmas=2.5).resolved_margin == pytest.approx(
        0.05)
    assert SafetyConfig(margin=0.0).resolved_margin == 0.0
    assert SafetyConfig(release_band=None, range_noise=0.04).resolved_release_band == 0.04
    assert SafetyConfig(release_band=0.01).resolved_release_band == 0.01
    # the filter's margin is the resolved one: 0.05 m here. 0.0225 m/s at a wall 0.07 m
    # from the hull leaves 0.052 m after 0.8 s: kept with 0.05, not with the default 0.06
    scene = _wall(HULL + 0.07, np.linspace(-0.4, 0.4, 9))
    f = SafetyFilter(0.2, 1.0, 1.0, SafetyConfig(range_noise=0.02, noise_sigmas=2.5))
    assert not one(f, 0.0225, 0.0, 0.0225, scene)[2]
    assert one(SafetyFilter(0.2, 1.0, 1.0, SafetyConfig()), 0.0225, 0.0, 0.0225, scene)[2]


def test_each_robot_is_bounded_by_its_own_clearance_now():
    """Two robots: one already 0.03 m from its wall (bound ``c_now - slack`` = 0.02 m, it
    stands still: passes), the other 0.3 m from its wall driving at it at 0.34 m/s (0.03 m
    left after 0.8 s): replaced, its bound is the full margin, not the other's."""
    ys = np.linspace(-0.4, 0.4, 9)
    pts = np.zeros((2, ys.size, 2))
    pts[0, :, 0], pts[1, :, 0] = HULL + 0.03, HULL + 0.3
    pts[:, :, 1] = ys
    hit = np.ones((2, ys.size), dtype=bool)
    f = SafetyFilter([HULL, HULL], V_MAX, W_MAX, SafetyConfig(margin=0.06, slack=0.01))
    v, w, changed = f.filter(np.array([0.0, 0.34]), np.zeros(2), np.array([0.0, 0.34]), pts,
                             hit, np.zeros_like(pts))
    assert changed.tolist() == [False, True]
    assert changed.dtype == bool  # a mask (the expert negates it)


def test_integer_commands_and_the_default_config():
    """Commands given as integers are commands in m/s and rad/s like floats (the replacement
    is not rounded); ``config=None`` is ``SafetyConfig()``."""
    scene = _wall(0.45, np.linspace(-0.6, 0.6, 13))
    pts, hit, vel = scene
    ref = SafetyFilter(HULL, V_MAX, W_MAX, SafetyConfig()).filter(
        np.array([1.0]), np.array([0.0]), np.array([1.0]), pts, hit, vel)
    got = SafetyFilter(HULL, V_MAX, W_MAX).filter(
        np.array([1]), np.array([0]), np.array([1]), pts, hit, vel)
    assert got[2][0] and ref[2][0]
    assert (float(got[0][0]), float(got[1][0])) == (float(ref[0][0]), float(ref[1][0]))
    assert ref[0][0] != round(float(ref[0][0])) or ref[1][0] != round(float(ref[1][0]))


def test_the_replacement_with_memory_is_the_cheapest_including_the_hold_term():
    """Period 1 replaces the command at a wall; period 2 (a slanted wall, the same nominal
    command) replaces it again: the command taken is, among the clearly admissible candidates
    (our integration), the cheapest by ``(v - v_n)^2 + w_weight (w - w_n)^2 + hold_weight
    ((v - v_1)^2 + w_weight (w - w_1)^2)`` with ``(v_1, w_1)`` the first replacement."""
    cfg = SafetyConfig(margin=0.06, hold_weight=10.0, w_weight=0.3)
    f = SafetyFilter(HULL, V_MAX, W_MAX, cfg)
    v_n, w_n, v0 = 0.8, 0.4, 0.5
    ys = np.linspace(-0.5, 0.5, 11)
    v1, w1, ch1 = one(f, v_n, w_n, v0, _wall(0.5, ys))
    pts = np.stack([0.55 - 0.4 * ys, ys], -1)[None]
    scene = (pts, np.ones(pts.shape[:2], dtype=bool), np.zeros_like(pts))
    v2, w2, ch2 = one(f, v_n, w_n, v0, scene)
    assert ch1 and ch2

    def cost(c):
        return ((c[0] - v_n) ** 2 + cfg.w_weight * (c[1] - w_n) ** 2
                + cfg.hold_weight * ((c[0] - v1) ** 2 + cfg.w_weight * (c[1] - w1) ** 2))

    best = min(cost(c) for c in candidates(cfg, v_n, w_n)
               if clearance(c, v0, pts[0], scene[2][0]) >= 0.06 + TOL)
    assert clearance((v2, w2), v0, pts[0], scene[2][0]) >= 0.06 - TOL
    assert cost((v2, w2)) <= best + 1e-12


def test_an_arc_passing_a_point_on_its_outside_is_admissible():
    """0.5 m/s turning left at 1.5 rad/s (radius 1/3 m) past a point 0.085 m outside the
    hull's path (placed on the outward normal of the arc at 0.6 s, our own closed-form arc):
    the command passes unchanged; the same point 0.03 m outside it does not."""
    v, w = 0.5, 1.5
    R, th = v / w, w * 0.6
    on_arc = np.array([R * math.sin(th), R * (1.0 - math.cos(th))])
    outward = on_arc - np.array([0.0, R])
    outward /= np.hypot(*outward)
    for gap, replaced in ((0.085, False), (0.03, True)):
        p = on_arc + (HULL + gap) * outward
        pts = p[None, None, :]
        scene = (pts, np.ones((1, 1), dtype=bool), np.zeros_like(pts))
        assert clearance((v, w), v, pts[0], scene[2][0]) == pytest.approx(gap, abs=2e-3)
        assert one(_filter(margin=0.06), v, w, v, scene)[2] == replaced


@pytest.mark.parametrize("start, replaced", [(0.675, False), (0.645, True)])
def test_movers_are_checked_over_exactly_the_moving_horizon(start, replaced):
    """A standing robot, a wall closing at 0.3 m/s from ``start`` m beyond the hull: after
    the 2 s horizon it is 0.075 m (0.045 m) away; one more or one fewer 0.1 s sample would
    see 0.045 m (0.075 m) instead."""
    f = _filter(margin=0.06)
    scene = _wall(HULL + start, np.linspace(-0.4, 0.4, 9), vel=(-0.3, 0.0))
    pts, _, vel = scene
    assert clearance((0.0, 0.0), 0.0, pts[0], vel[0]) == pytest.approx(start - 0.6, abs=1e-3)
    assert one(f, 0.0, 0.0, 0.0, scene)[2] == replaced


def test_config_errors_name_the_class_and_the_field():
    from formation_marl.configio import ConfigError

    for field in ("margin", "slack", "n_v", "reverse_fraction"):
        with pytest.raises(ConfigError, match=f"SafetyConfig.{field}"):
            SafetyConfig(**{field: -1})


def test_a_robot_turning_away_from_a_mover_on_its_other_side_passes():
    """A wall 0.35 m to the right moving along x at 5 cm/s (a mover), the robot arcing to
    the left at 0.5 m/s and 1 rad/s: it only gains distance (our integration), so the
    command passes; the mirror arc, turning right into it, does not."""
    f = _filter(margin=0.06)
    pts = np.stack([np.linspace(-0.3, 0.6, 10), np.full(10, -0.35)], -1)[None]
    vel = np.broadcast_to(np.array([0.05, 0.0]), pts.shape).copy()
    scene = (pts, np.ones(pts.shape[:2], dtype=bool), vel)
    assert clearance((0.5, 1.0), 0.5, pts[0], vel[0]) > 0.06 + TOL
    assert clearance((0.5, -1.0), 0.5, pts[0], vel[0]) < 0.06 - TOL
    assert one(f, 0.5, 1.0, 0.5, scene) == (0.5, 1.0, False)
    assert one(f, 0.5, -1.0, 0.5, scene)[2]
