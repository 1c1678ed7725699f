"""Each ``ExpertConfig`` switch on a constructed observation, showing the behaviour it exists for.

Every test builds the scene by hand (exact ray casting, ``expert_obs``), runs the expert with the
default and with the switch turned off / changed, and checks the difference the switch's
docstring promises -- with answers derived from the scene's geometry, not from the expert's own
code. The perception tests move AND turn the robot (wheel speeds of an exact arc) and compare the
estimated obstacle velocity with the true one rotated into the robot's body frame.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from expert_obs import (
    DT,
    arc_pose,
    cast,
    make_obs,
    make_spec,
    to_body,
    wheel_speeds,
)

from formation_marl.baselines.expert import ExpertConfig, ExpertPolicy

AGENT = "follower_0"
AHEAD = (2.0, 0.0, 0.0)  # formation waypoint 2 m straight ahead


def run(config, observations, spec=None):
    """Feed ``observations`` to a fresh expert; the diagnostics after each step."""
    spec = spec if spec is not None else make_spec()
    pol = ExpertPolicy({AGENT: spec}, config)
    out = []
    for o in observations:
        pol.act({AGENT: o})
        out.append(pol.diagnostics()[AGENT])
    return out


def sides(diags) -> str:
    """Intersection choice per step: F (A_1), L (A_n), . (not avoiding)."""
    return "".join({"first": "F", "last": "L", None: "."}[d["intersection"]] for d in diags)


def surface_gap(point, circle) -> float:
    return math.hypot(point[0] - circle[0], point[1] - circle[1]) - circle[2]


# --------------------------------------------------------------------------- perception
@pytest.mark.parametrize("v, w, side", [(0.4, 0.5, +1.0), (0.5, -0.6, -1.0), (0.0, 0.8, +1.0)])
def test_moving_circle_velocity_from_a_moving_turning_robot(v, w, side):
    """The robot drives an arc (or turns in place) while a circle of the known radius moves
    past it; once the circle is inside the shell the expert's estimate (body frame) equals the
    circle's world velocity rotated by the robot's CURRENT heading. A missing or inverted
    rotation into the body frame, or uncompensated own motion, misses by > 0.1 m/s."""
    radius = 0.2
    spec = make_spec(obstacle_radius=radius)
    u = np.array([-0.25, -0.1 * side])
    end_pose = arc_pose(v, w, 1.0)
    bearing = end_pose[2] + 0.2 * side
    c_end = np.array(end_pose[:2]) + 0.65 * np.array([math.cos(bearing), math.sin(bearing)])
    obs, poses = [], []
    for k in range(61):  # 1.2 s: the tracker confirms a circle after a few scans of 3 hits
        t = k * DT
        pose = arc_pose(v, w, t)
        c = c_end + u * (t - 1.0)
        poses.append(pose)
        obs.append(make_obs(spec, ranges=cast([(c[0], c[1], radius)], pose=pose), E_q=AHEAD,
                            wheel=wheel_speeds(v, w)))
    diags = run(ExpertConfig(), obs, spec)
    checked = 0
    for d, pose in zip(diags, poses, strict=True):
        if d["mode"] != "goacm_dynamic":
            continue
        truth = to_body(u, pose[2])
        np.testing.assert_allclose(d["obstacle_velocity"], truth, atol=0.02)
        # the wrong answers this catches are far away
        assert np.hypot(*(truth - u)) > 0.1 or abs(w) * 1.0 < 0.3
        checked += 1
    assert checked >= 3, sides(diags)


def _circle_run(config, centre_at, steps, spec):
    """Robot at rest; a circle of the known radius at ``centre_at(k)`` (None = hidden) in
    period ``k``. Returns the expert and its diagnostics per period."""
    pol = ExpertPolicy({AGENT: spec}, config)
    out = []
    for k in range(steps):
        c = centre_at(k)
        ranges = None if c is None else cast([(c[0], c[1], spec.obstacle_radius)])
        pol.act({AGENT: make_obs(spec, ranges=ranges, E_q=AHEAD)})
        out.append(pol.diagnostics()[AGENT])
    return pol, out


def test_track_gate_window_and_timeout():
    """``track_gate``: hits that move farther than the gate between scans start a new track
    (no velocity ever); ``velocity_window_s``: after a velocity step the estimate equals the
    new velocity once a window has passed (a longer window still mixes the two);
    ``track_timeout_s``: a track survives a gap in the scans shorter than the timeout."""
    spec = make_spec(obstacle_radius=0.2)
    fast = lambda k: (0.7, -0.36 + 0.06 * k)  # noqa: E731 - 0.06 m per scan (3 m/s)
    _, wide = _circle_run(ExpertConfig(track_gate=0.15), fast, 12, spec)
    _, narrow = _circle_run(ExpertConfig(track_gate=0.005), fast, 12, spec)
    np.testing.assert_allclose(wide[-1]["nearest_velocity"], [0.0, 3.0], atol=1e-6)
    assert all(not np.any(d["nearest_velocity"]) for d in narrow)

    v1, v2 = np.array([-0.25, 0.0]), np.array([-0.1, 0.2])
    def turn(k):  # noqa: E306 - v1 for 30 periods, then v2
        p = np.array([0.85, -0.3]) + v1 * DT * min(k, 30) + v2 * DT * max(k - 30, 0)
        return tuple(p)
    _, short = _circle_run(ExpertConfig(velocity_window_s=0.3), turn, 47, spec)
    _, long = _circle_run(ExpertConfig(velocity_window_s=1.2), turn, 47, spec)
    np.testing.assert_allclose(short[-1]["nearest_velocity"], v2, atol=1e-6)
    assert np.hypot(*(long[-1]["nearest_velocity"] - v2)) > 0.05

    for timeout, kept in ((0.5, True), (0.1, False)):
        def blink(k):  # visible, hidden for 0.2 s, visible again (it moved 2 cm)
            return None if 20 <= k < 30 else (0.9 - 0.1 * DT * k, 0.3)
        pol, _ = _circle_run(ExpertConfig(track_timeout_s=timeout), blink, 40, spec)
        assert (0 in pol.motion.tracks[0]) == kept  # the first track still exists


# --------------------------------------------------------------------------- block (A)
def test_ignore_leader_masks_the_formation_leader_beside_an_obstacle():
    """The formation leader (where eq. (8) puts it: ``P_L = P_w + l (cos, sin)(beta +
    theta_L)``) stands 0.26 m beside an obstacle: with ``ignore_leader`` the GOACM waypoint is
    the one of the obstacle alone; without, the leader joins the 3.1.3 cluster and the
    waypoint goes around the leader."""
    spec = make_spec()
    leader = (0.75, 0.45)
    a = spec.beta + 0.0  # theta_E = 0
    E_q = (leader[0] - spec.l * math.cos(a), leader[1] - spec.l * math.sin(a), 0.0)
    obstacle = (0.45, -0.12, 0.12)
    with_leader = make_obs(spec, ranges=cast([obstacle, (*leader, 0.2)]), E_q=E_q,
                           wheel=(5.0, 5.0))
    alone = make_obs(spec, ranges=cast([obstacle]), E_q=E_q, wheel=(5.0, 5.0))
    ref = run(ExpertConfig(), [alone])[0]["goacm_waypoint"]
    masked = run(ExpertConfig(), [with_leader])[0]
    unmasked = run(ExpertConfig(ignore_leader=False), [with_leader])[0]
    assert masked["avoiding"] and unmasked["avoiding"]
    np.testing.assert_allclose(masked["goacm_waypoint"], ref, atol=1e-9)
    assert np.hypot(*(unmasked["goacm_waypoint"][:2] - ref[:2])) > 0.3
    # without comms the leader position is unknown: nothing is masked
    no_link = make_obs(spec, ranges=cast([obstacle, (*leader, 0.2)]), E_q=E_q,
                       wheel=(5.0, 5.0), comms=False)
    blind = run(ExpertConfig(), [no_link])[0]
    np.testing.assert_allclose(blind["goacm_waypoint"], unmasked["goacm_waypoint"], atol=1e-9)


def test_phi_hysteresis_keeps_a_started_avoidance_and_blocks_a_marginal_start():
    """An obstacle beside the robot whose intersection makes ``|phi_wd|`` = 1.35 rad (between
    ``pi/2 - phi_hysteresis`` and ``pi/2``): a robot that is not avoiding does not start (with
    the paper's rule, ``phi_hysteresis = 0``, it does); one that already avoids continues."""
    spec = make_spec()
    beside = make_obs(spec, ranges=cast([(0.45 * math.cos(-1.6), 0.45 * math.sin(-1.6), 0.12)]),
                      E_q=AHEAD)
    ahead = make_obs(spec, ranges=cast([(0.45, -0.2, 0.12)]), E_q=AHEAD)
    fresh = run(ExpertConfig(), [beside])[0]
    assert not fresh["avoiding"] and fresh["reason"] == "moving_away"
    assert run(ExpertConfig(phi_hysteresis=0.0), [beside])[0]["avoiding"]
    assert sides(run(ExpertConfig(), [ahead, beside])) == "FF"


def test_lookahead_starts_goacm_for_a_robot_sitting_on_its_waypoint():
    """The formation waypoint is 5 cm BEHIND the robot but moving forward at 0.4 m/s toward an
    obstacle in the shell: with the 1 s look-ahead ``phi_wd`` points ahead and GOACM starts;
    with the paper's current waypoint (``lookahead_s = 0``) the obstacle counts as left
    behind."""
    spec = make_spec()
    o = make_obs(spec, ranges=cast([(0.5, -0.1, 0.12)]), E_q=(-0.05, 0.0, 0.0), v_w=0.4)
    assert run(ExpertConfig(), [o])[0]["avoiding"]
    d = run(ExpertConfig(lookahead_s=0.0), [o])[0]
    assert not d["avoiding"] and d["reason"] == "moving_away"


@pytest.mark.parametrize("config, start", [(ExpertConfig(), True),
                                           (ExpertConfig(shell_margin=0.0), False)])
def test_shell_margin_measures_the_shell_from_the_hull(config, start):
    """Obstacle surface 0.45 m from the centre: inside ``r_p + 0.75 body_radius`` (0.5 m, the
    static shell from the hull) but outside the paper's ``r_p`` = 0.35 m from the centre."""
    d = run(config, [make_obs(make_spec(), ranges=cast([(0.6, 0.0, 0.15)]), E_q=AHEAD)])[0]
    assert math.isclose(d["r_m"], 0.45, abs_tol=1e-6)
    assert d["avoiding"] == start


def test_static_safe_factor_tightens_only_the_static_shells():
    """Surface 0.52 m away: outside the static shell 0.35 + 0.75 * 0.2 = 0.5 m, inside the full
    one 0.55 m (``static_safe_factor = 1``)."""
    o = make_obs(make_spec(), ranges=cast([(0.67, 0.0, 0.15)]), E_q=AHEAD)
    assert not run(ExpertConfig(), [o])[0]["avoiding"]
    assert run(ExpertConfig(static_safe_factor=1.0), [o])[0]["avoiding"]


def test_hold_keeps_the_last_waypoint_after_the_obstacle_left_the_shell():
    spec = make_spec()
    seq = [make_obs(spec, ranges=cast([(0.55, -0.15, 0.12)]), E_q=AHEAD)]
    seq += [make_obs(spec, E_q=AHEAD)] * 40
    flags = [d["avoiding"] for d in run(ExpertConfig(), seq)]
    assert flags[0] and not any(flags[1:])  # default: released in the next period
    flags = [d["avoiding"] for d in run(ExpertConfig(hold_max_s=0.5), seq)]
    held = int(np.sum(flags[1:]))
    assert flags[0] and held == pytest.approx(0.5 / DT, abs=1) and not flags[-1]


# --------------------------------------------------------------------------- GOACM problem
def test_cluster_gap_merges_obstacles_the_robot_cannot_pass_between():
    """Two circles with a 0.39 m gap (narrower than the 0.4 m hull; wider than a dropped ray,
    so the scan has two groups): merged (3.1.3, default ``cluster_gap = 2 r_s``) the waypoint
    keeps ``r_s`` from both; split (``cluster_gap = 0.1``) it lies between them, closer than
    ``r_s`` to the far circle."""
    c1, c2 = (0.7, 0.5, 0.12), (0.6, -0.15, 0.15)
    o = make_obs(make_spec(), ranges=cast([c1, c2]), E_q=AHEAD)
    r_s = 0.35 + 0.75 * 0.2
    merged = run(ExpertConfig(), [o])[0]["goacm_waypoint"]
    split = run(ExpertConfig(cluster_gap=0.1), [o])[0]["goacm_waypoint"]
    assert min(surface_gap(merged, c1), surface_gap(merged, c2)) > r_s - 0.05
    assert surface_gap(split, c1) < r_s - 0.2


def test_side_tie_follows_the_turning_formation():
    """A circle dead ahead (3.1.1 has no preference) while the formation waypoint turns right:
    the tie-break passes on the right (A_n); the paper's rule alone (``side_tie = 0``) takes A_1."""
    o = make_obs(make_spec(), ranges=cast([(0.45, 0.0, 0.12)]), E_q=(2.0, -1.0, -0.5))
    d = run(ExpertConfig(), [o])[0]
    assert d["intersection"] == "last" and d["goacm_waypoint"][1] < 0
    d = run(ExpertConfig(side_tie=0.0), [o])[0]
    assert d["intersection"] == "first" and d["goacm_waypoint"][1] > 0


def test_smoothing_filters_successive_waypoints_in_the_odometry_frame():
    """Two scans 0.1 m apart (robot at rest): the second waypoint is the exponential average
    ``(1 - a) S_1 + a S_2`` with ``a = dt / smooth_s``; unsmoothed it is ``S_2``."""
    spec = make_spec()
    o1 = make_obs(spec, ranges=cast([(0.5, -0.15, 0.12)]), E_q=AHEAD)
    o2 = make_obs(spec, ranges=cast([(0.5, -0.05, 0.12)]), E_q=AHEAD)
    raw = run(ExpertConfig(smooth_s=0.0), [o1, o2])
    s1, s2 = raw[0]["goacm_waypoint"][:2], raw[1]["goacm_waypoint"][:2]
    assert np.hypot(*(s2 - s1)) > 0.05
    a = DT / 0.15
    smooth = run(ExpertConfig(), [o1, o2])[1]["goacm_waypoint"][:2]
    np.testing.assert_allclose(smooth, (1 - a) * s1 + a * s2, atol=1e-9)


@pytest.mark.parametrize("min_step", [None, 0.8])
def test_min_step_moves_a_waypoint_at_the_robot_along_the_surface(min_step):
    """The robot starts GOACM 0.45 m from the surface, inside ``r_s`` = 0.5 m: (14) puts ``S``
    next to the robot; it is moved along the surface to ``|S| = min_step`` (default ``r_s``)."""
    o = make_obs(make_spec(), ranges=cast([(0.6, -0.05, 0.15)]), E_q=AHEAD)
    wp = run(ExpertConfig(min_step=min_step), [o])[0]["goacm_waypoint"]
    assert math.hypot(wp[0], wp[1]) == pytest.approx(0.5 if min_step is None else min_step,
                                                    abs=2e-3)


def test_dynamic_speed_threshold_separates_static_and_moving_circles():
    spec = make_spec(obstacle_radius=0.2)
    seq = [make_obs(spec, ranges=cast([(0.65 - 0.03 * k * DT, -0.05, 0.2)]), E_q=AHEAD)
           for k in range(25)]  # 0.03 m/s
    assert run(ExpertConfig(), seq, spec)[-1]["mode"] == "goacm_static"
    d = run(ExpertConfig(dynamic_speed=0.01), seq, spec)[-1]
    assert d["mode"] == "goacm_dynamic"
    np.testing.assert_allclose(d["obstacle_velocity"], [-0.03, 0.0], atol=1e-3)


def test_circle_fit_tolerance_admits_the_known_circle_through_sensor_noise():
    """A circle of the known radius drives at the robot, ranges with 1 cm noise: within the
    default 3 cm tolerance its hits fit the known circle, the tracker follows the centre and
    dynamic GOACM (15)-(20) starts with the circle's velocity; a 2 mm tolerance rejects the
    noisy fits, so the circle stays a static obstacle without a velocity."""
    spec = make_spec(obstacle_radius=0.2)
    rng = np.random.default_rng(5)
    seq = []
    for k in range(47):
        r = cast([(0.95 - 0.25 * k * DT, -0.05, 0.2)])
        r = np.where(r < 1.5, r + 0.01 * rng.standard_normal(r.size), r)
        seq.append(make_obs(spec, ranges=r, E_q=AHEAD))
    d = run(ExpertConfig(), seq, spec)[-1]
    assert d["mode"] == "goacm_dynamic"
    np.testing.assert_allclose(d["obstacle_velocity"], [-0.25, 0.0], atol=0.06)
    d = run(ExpertConfig(circle_fit_tol=0.002), seq, spec)[-1]
    assert d["mode"] != "goacm_dynamic" and not np.any(d["nearest_velocity"])


def test_switch_hysteresis_stops_head_on_flip_flopping():
    """A circle coming head-on with a 1 mm sideways wobble: A_1 and A_n are nearly equally
    good by the 3.1.2 rule and, without hysteresis, the choice follows the wobble from side to
    side; with it the first choice stays."""
    spec = make_spec(obstacle_radius=0.2)
    seq = [make_obs(spec, ranges=cast([(0.72 - 0.1 * k * DT,
                                        0.001 * math.sin(2 * math.pi * k * DT / 0.6), 0.2)]),
                    E_q=AHEAD) for k in range(60)]
    kept = sides(run(ExpertConfig(), seq, spec)).strip(".")
    flipping = sides(run(ExpertConfig(switch_hysteresis=0.0), seq, spec)).strip(".")
    assert len(set(kept)) == 1
    assert sum(a != b for a, b in zip(flipping[:-1], flipping[1:], strict=True)) >= 2


def test_same_obstacle_tolerance_decides_the_team_rule():
    """Two followers start avoiding one obstacle (the scene of the 3.1.4 case 3 test): with the
    default tolerance they take opposite intersections; with a tolerance below any distance
    between their sensed points they are not avoiding the same obstacle and both keep A_n."""
    cfg = dict(shell_margin=0.2, static_safe_factor=1.0)
    specs = {"a": make_spec("a", neighbours=("b",)), "b": make_spec("b", neighbours=("a",))}
    obstacle = (1.0, 0.3, 0.15)
    obs = {
        "a": make_obs(specs["a"], ranges=cast([obstacle], pose=(0.6, 0.25, 0.0)),
                      E_q=AHEAD, neighbours=[(0.0, -0.5, 0.0, 1.0)]),
        "b": make_obs(specs["b"], ranges=cast([obstacle], pose=(0.6, -0.25, 0.0)),
                      E_q=AHEAD, neighbours=[(0.0, 0.5, 0.0, 1.0)]),
    }
    for tol, expected in ((0.3, ("first", "last")), (1e-4, ("last", "last"))):
        team = ExpertPolicy(specs, ExpertConfig(same_obstacle_tol=tol, **cfg))
        team.act(obs)
        d = team.diagnostics()
        assert (d["a"]["intersection"], d["b"]["intersection"]) == expected


# --------------------------------------------------------------------------- speed, comms
def test_clearance_speed_caps_the_static_cruise_speed():
    """Static GOACM cruise speed: ``min(v_max, clearance_speed w_max (r_a - body_radius))``
    (``r_a`` the shortest range within 60 degrees of the heading; default ``clearance_speed
    = 1``: a turn at ``w_max`` has a radius no larger than the gap ahead)
    when the formation asks for more; off (None) it is the robot's ``v_max``;
    ``cruise_speed_max`` caps it further."""
    spec = make_spec()
    for centre in ((0.45, -0.25, 0.12), (0.4, -0.25, 0.12)):
        ranges = cast([centre])
        o = make_obs(spec, ranges=ranges, E_q=AHEAD, wheel=(10.0, 10.0))
        r_m = float(np.min(ranges))  # the shortest measured range
        cap = 1.0 * (math.pi / 2) * (r_m - 0.2)
        assert run(ExpertConfig(), [o])[0]["cruise_speed"] == pytest.approx(cap, abs=1e-6)
        assert run(ExpertConfig(clearance_speed=None), [o])[0]["cruise_speed"] == 1.1
        assert run(ExpertConfig(cruise_speed_max=0.3), [o])[0]["cruise_speed"] == pytest.approx(
            min(0.3, cap), abs=1e-6)


def test_cruise_speed_min_is_the_floor_of_a_slow_formation():
    """The formation waypoint crawls at 0.05 m/s and points away: the cruise speed is the
    formation's pace clipped up to ``cruise_speed_min``."""
    o = make_obs(make_spec(), ranges=cast([(0.45, -0.25, 0.12)]), E_q=(1.0, 0.0, math.pi),
                 v_w=0.05)
    assert run(ExpertConfig(), [o])[0]["cruise_speed"] == pytest.approx(0.15)
    assert run(ExpertConfig(cruise_speed_min=0.5), [o])[0]["cruise_speed"] == pytest.approx(0.5)


def test_predict_on_comms_loss_moves_the_held_waypoint_along_21_23():
    """Leader link down for 10 periods with the held waypoint 1 m ahead moving at 0.4 m/s: the
    tracked waypoint moves 10 * 0.02 * 0.4 = 0.08 m ahead; without prediction it stays."""
    seq = [make_obs(make_spec(), E_q=(1.0, 0.0, 0.0), v_w=0.4, comms=False)] * 10
    np.testing.assert_allclose(run(ExpertConfig(), seq)[-1]["tracking_error"][:2],
                               [1.08, 0.0], atol=1e-6)
    np.testing.assert_allclose(
        run(ExpertConfig(predict_on_comms_loss=False), seq)[-1]["tracking_error"][:2],
        [1.0, 0.0], atol=1e-6)


def test_release_confirm_debounces_a_release_read_from_flickering_scans():
    """An obstacle in the shell, then scans that alternate between "beyond the release band"
    and "in the shell" (a robot on the boundary under range noise), then the obstacle beyond
    the band for good: with ``release_confirm_s = 0`` the avoidance flag switches with every
    scan (the default); with 0.5 s it stays on through the flicker and ends once the obstacle
    has been beyond the band for 0.5 s."""
    spec = make_spec()
    inside = make_obs(spec, ranges=cast([(0.55, -0.15, 0.12)]), E_q=AHEAD)   # surface ~0.45 m
    beyond = make_obs(spec, ranges=cast([(0.95, -0.15, 0.12)]), E_q=AHEAD)   # surface ~0.84 m
    seq = [inside] + [beyond, inside] * 6 + [beyond] * 40

    def switches(flags):
        return int(np.count_nonzero(np.diff(np.concatenate([[0], flags]))))

    flags = np.array([d["avoiding"] for d in run(ExpertConfig(release_confirm_s=0.0), seq)])
    assert switches(flags[:13]) == 13
    assert ExpertConfig().release_confirm_s == 0.0
    diags = run(ExpertConfig(release_confirm_s=0.5), seq)
    flags = np.array([d["avoiding"] for d in diags])
    assert flags[:13].all() and switches(flags) == 2
    off = int(np.flatnonzero(~flags)[0])
    assert off - 13 == pytest.approx(0.5 / DT, abs=1)
    assert {d["reason"] for d in diags[14:off]} == {"release_pending"}
