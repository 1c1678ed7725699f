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


@pytest.mark.parametrize("speed, replaced", [(0.015, False), (0.03, True)])
def test_points_faster_than_2_cm_s_are_predicted_along_their_velocity(speed, replaced):
    """A standing robot, a wall 0.1 m from the hull creeping toward it: at 1.5 cm/s it counts
    as static (checked where it is: 0.1 m >= the 0.06 m margin), at 3 cm/s as moving (2 s
    along its velocity: 0.04 m left)."""
    f = _filter(margin=0.06)
    scene = _wall(HULL + 0.1, np.linspace(-0.4, 0.4, 9), vel=(-speed, 0.0))
    assert one(f, 0.0, 0.0, 0.0, scene)[2] == replaced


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


@pytest.mark.parametrize("frac", [0.4, 0.6, 0.8])
def test_reverse_speed_none_is_the_fraction_of_v_max(frac):
    """With ``reverse_speed = None`` the speed candidates start at ``-reverse_fraction
    v_max``: a wide front closing head-on at 0.5 m/s is escaped backwards by the cheapest
    clearly admissible candidate of THAT grid (each fraction gives other speeds)."""
    cfg = SafetyConfig(reverse_speed=None, reverse_fraction=frac)
    f = SafetyFilter(HULL, V_MAX, W_MAX, cfg)
    scene = _wall(0.6, np.linspace(-1.0, 1.0, 21), vel=(-0.5, 0.0))
    pts, _, vel = scene
    v, w, changed = one(f, 0.5, 0.0, 0.0, scene)
    cands = candidates(cfg, 0.5, 0.0)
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
