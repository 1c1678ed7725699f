"""The expert's last-resort safety layer (baselines/safety.py) and the block (A) closing-in rule
(ExpertConfig.closing_horizon_s): unit scenes for the filter, closed-loop scenes for the rule."""

from __future__ import annotations

import math

import numpy as np
import pytest
from world_facts import contacts

from formation_marl.baselines.base import make_policy
from formation_marl.baselines.expert import ExpertConfig, ExpertPolicy
from formation_marl.baselines.safety import SafetyConfig, SafetyFilter
from formation_marl.configio import ConfigError, from_mapping
from formation_marl.envs import formation_v0
from formation_marl.sim.config import ScenarioConfig

HULL, V_MAX, W_MAX = 0.2, 1.0, math.pi / 2


def _filter(**kw) -> SafetyFilter:
    return SafetyFilter(HULL, V_MAX, W_MAX, SafetyConfig(**kw))


def _wall(x, ys, vel=(0.0, 0.0)):
    """Points of a wall at body-frame ``x`` (one robot), with one velocity for all."""
    pts = np.array([[[x, y] for y in ys]], dtype=float)
    return pts, np.ones(pts.shape[:2], dtype=bool), np.broadcast_to(
        np.asarray(vel, dtype=float), pts.shape).copy()


def _closest_approach(v, w, v0, pts, vel, horizon, accel=3.0, dt=0.005):
    """Our own fine integration of the unicycle with the speed ramp: smallest hull clearance
    to the (moving) points over ``horizon``."""
    x = y = th = 0.0
    speed = v0
    best = np.inf
    for k in range(int(horizon / dt)):
        t = (k + 1) * dt
        speed += float(np.clip(v - speed, -accel * dt, accel * dt))
        th += w * dt
        x += speed * math.cos(th) * dt
        y += speed * math.sin(th) * dt
        d = np.hypot(pts[:, 0] + vel[:, 0] * t - x, pts[:, 1] + vel[:, 1] * t - y) - HULL
        best = min(best, float(d.min()))
    return best


def test_clear_command_passes_unchanged():
    f = _filter()
    pts, hit, vel = _wall(1.4, np.linspace(-0.5, 0.5, 5))
    v, w, changed = f.filter(np.array([0.3]), np.array([0.2]), np.array([0.3]), pts, hit, vel)
    assert not changed[0] and v[0] == 0.3 and w[0] == 0.2
    # nothing sensed at all
    v, w, changed = f.filter(np.array([1.0]), np.array([0.0]), np.array([1.0]), pts,
                             np.zeros_like(hit), vel)
    assert not changed[0] and v[0] == 1.0


def test_command_into_a_wall_is_replaced_by_one_that_keeps_the_margin():
    f = _filter(margin=0.06)
    ys = np.linspace(-0.6, 0.6, 13)
    pts, hit, vel = _wall(0.45, ys)          # 0.25 m of free space ahead
    v, w, changed = f.filter(np.array([1.0]), np.array([0.0]), np.array([0.5]), pts, hit, vel)
    assert changed[0]
    # the nominal one would close to contact within the horizon; the replacement does not
    assert _closest_approach(1.0, 0.0, 0.5, pts[0], vel[0], 0.8) < 0.0
    assert _closest_approach(v[0], w[0], 0.5, pts[0], vel[0], 0.8) >= 0.06 - 0.01


def test_obstacle_coming_from_behind_makes_a_standing_robot_move():
    f = _filter(margin=0.06)
    pts, hit, vel = _wall(-0.5, np.linspace(-0.3, 0.3, 7), vel=(0.6, 0.0))
    v, w, changed = f.filter(np.array([0.0]), np.array([0.0]), np.array([0.0]), pts, hit, vel)
    assert changed[0]
    assert _closest_approach(0.0, 0.0, 0.0, pts[0], vel[0], 2.0) < 0.0
    assert _closest_approach(v[0], w[0], 0.0, pts[0], vel[0], 2.0) > \
        _closest_approach(0.0, 0.0, 0.0, pts[0], vel[0], 2.0) + 0.1


def _sided_scene(nearer_left: bool):
    """A slanted wall ahead, nearer on one flank: the memoryless filter turns away from the
    nearer flank."""
    ys = np.linspace(-0.3, 0.3, 7)
    x = 0.6 - 0.3 * (ys if nearer_left else -ys)
    pts = np.stack([x, ys], -1)[None]
    return pts, np.ones(pts.shape[:2], dtype=bool), np.zeros_like(pts)


@pytest.mark.parametrize("hold", [0.0, 1.0])
def test_replacement_keeps_its_side_while_the_scan_flickers(hold):
    f = _filter(hold_weight=hold)
    args = (np.array([1.0]), np.array([0.0]), np.array([0.5]))
    first = f.filter(*args, *_sided_scene(True))
    second = f.filter(*args, *_sided_scene(False))
    assert first[2][0] and second[2][0]
    if hold == 0.0:  # memoryless: the side follows the flicker
        assert np.sign(first[1][0]) == -np.sign(second[1][0]) != 0
    else:            # the side of the previous choice is kept
        assert np.sign(second[1][0]) == np.sign(first[1][0]) != 0
    f.reset()        # an episode start forgets it
    fresh = f.filter(*args, *_sided_scene(False))
    memoryless = _filter(hold_weight=0.0).filter(*args, *_sided_scene(False))
    assert (fresh[0][0], fresh[1][0]) == (memoryless[0][0], memoryless[1][0])


def test_filter_rejects_non_finite_obstacle_velocities_at_the_hits():
    pts, hit, vel = _wall(0.5, np.linspace(-0.5, 0.5, 11))
    f = _filter()
    vel[0, 3] = (np.nan, 0.0)
    with pytest.raises(ValueError, match="velocities"):
        f.filter(np.array([0.5]), np.array([0.0]), np.array([0.5]), pts, hit, vel)
    hit[0, 3] = False  # a ray without a hit: its velocity is not used
    v, w, _ = f.filter(np.array([0.5]), np.array([0.0]), np.array([0.5]), pts, hit, vel)
    assert np.isfinite(v[0]) and np.isfinite(w[0])


def test_safety_config_rejects_bad_values_naming_the_field():
    with pytest.raises(ConfigError, match="hold_weight"):
        SafetyConfig(hold_weight=-1.0)
    with pytest.raises(ConfigError, match="closing_horizon_s"):
        ExpertConfig(closing_horizon_s=-0.5)


# ----------------------------------------------------------------- block (A): closing in
def _overtaken(vx, vy, x0, y0):
    """A column follower behind a leader at 0.3 m/s; a circle overtakes it from behind at an
    angle (the formation waypoint ahead: the paper's Case 1 sees |phi_wd| > pi/2)."""
    return from_mapping(ScenarioConfig, {
        "robot": {"preset": "paper_sim", "tau_max": 10.0, "body_radius": 0.2},
        "sensor": {"n_rays": 32, "fov_deg": 360.0, "max_range": 1.5},
        "leader": {"trajectory": {"kind": "linear", "x0": 0.0, "y0": 0.0, "vx": 0.3},
                   "v_max": 0.6},
        "followers": [{"l": 1.2, "beta": 0.0, "initial_pose": [-1.2, 0.0, 0.0], "v_max": 1.1,
                       "r_p": 0.35, "r_s": 0.35}],
        "obstacles": [{"shape": "circle", "radius": 0.2,
                       "motion": {"kind": "linear", "x0": x0, "y0": y0, "vx": vx, "vy": vy}}],
        "arena": {"bounds": None, "walls": False}, "max_cycles": 500})


def _play(scenario, config):
    env = formation_v0.parallel_env(scenario=scenario)
    pol = ExpertPolicy.from_env(env, env.possible_agents, config)
    obs, infos = env.reset(seed=0)
    pol.reset(0)
    reasons = set()
    while env.agents:
        actions = pol.act(obs, infos)
        reasons.add(pol.diagnostics()["follower_0"]["reason"])
        obs, _, _, _, infos = env.step(actions)
    return sum(contacts(env.world, "follower_0").values()), reasons


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_obstacle_closing_in_from_behind_starts_dynamic_goacm(side):
    scene = _overtaken(0.5, 0.3 * side, -2.2, -1.5 * side)
    # the paper's Case 1 alone (no safety layer): never starts, hit from behind
    hits, reasons = _play(scene, ExpertConfig(safety=None, closing_horizon_s=0.0))
    assert hits > 0 and "closing_in" not in reasons
    hits, reasons = _play(scene, ExpertConfig(safety=None))
    assert hits == 0 and "closing_in" in reasons


def test_goacm_is_the_expert_without_the_safety_layer():
    env = formation_v0.parallel_env(scenario="paper_static")
    assert make_policy("goacm", env, env.possible_agents).safety is None
    assert make_policy("expert", env, env.possible_agents).safety is not None


def test_reverse_up_to_v_max_escapes_a_mover_faster_than_the_old_cap():
    """A wide front of points 0.4 m ahead closing at 0.5 m/s (a mover coming head-on, wider
    than the robot can turn out of in time): with reverse capped at 0.3 m/s (the default)
    no command keeps the margin and the best one still loses clearance; with the default
    (reverse up to ``reverse_fraction * v_max`` = 0.5 m/s here, as fast as the
    mover) the replacement keeps the margin over the whole horizon (our own
    integration of the arc)."""
    pts, hit, vel = _wall(0.6, np.linspace(-1.0, 1.0, 21), vel=(-0.5, 0.0))
    args = (np.array([0.5]), np.array([0.0]), np.array([0.0]), pts, hit, vel)
    capped = _filter(reverse_speed=0.3).filter(*args)
    free = _filter(reverse_speed=None).filter(*args)
    assert capped[2][0] and free[2][0]
    c_now = 0.6 - HULL
    assert _closest_approach(capped[0][0], capped[1][0], 0.0, pts[0], vel[0], 2.0) < c_now - 0.1
    assert _closest_approach(free[0][0], free[1][0], 0.0, pts[0], vel[0], 2.0) >= \
        SafetyConfig().resolved_margin - 0.01
    assert free[0][0] < -0.3


def test_release_band_latches_the_replacement_against_a_flickering_clearance():
    """A robot driving at a wall is replaced; the next scan reads the wall a little farther
    (standing still would keep ``margin + band / 2``): with the band the replacement stays on
    (the nominal command does not get the wheels back for one lucky scan); without it the
    nominal passes; with the wall clearly clear (``margin + 2 band``) it passes either way."""
    cfg = SafetyConfig(release_band=None)
    assert SafetyConfig().resolved_release_band == 0.0  # off by default
    m, band = cfg.resolved_margin, cfg.resolved_release_band
    assert (m, band) == (2 * cfg.range_noise, cfg.range_noise)
    ys = np.linspace(-0.6, 0.6, 13)
    stop = (np.array([0.0]), np.array([0.0]), np.array([0.0]))
    for release_band, latched in ((None, True), (0.0, False)):
        f = _filter(release_band=release_band)
        assert f.filter(np.array([1.0]), np.array([0.0]), np.array([0.5]),
                        *_wall(HULL + m + 0.02, ys))[2][0]
        assert f.filter(*stop, *_wall(HULL + m + 0.5 * band, ys))[2][0] == latched
        assert not f.filter(*stop, *_wall(HULL + m + 2.0 * band, ys))[2][0]


def test_safety_margin_defaults_to_noise_sigmas_times_the_range_noise():
    assert SafetyConfig(range_noise=0.01, noise_sigmas=3.0).resolved_margin == pytest.approx(0.03)
    assert SafetyConfig(margin=0.1).resolved_margin == 0.1
    assert SafetyConfig().resolved_margin == pytest.approx(0.06)
    with pytest.raises(ConfigError, match="range_noise"):
        SafetyConfig(range_noise=-0.01)
