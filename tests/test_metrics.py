"""Metrics on synthetic records with hand-computable answers (docs/metrics.md)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from formation_marl.evaluation.metrics import (
    AgentTrace,
    EpisodeRecord,
    Thresholds,
    agent_metrics,
    avoidance_segments,
    bootstrap_ci,
    episode_metrics,
    regained_mask,
    summarize,
    tracking_error_eq24,
)

DT = 0.2  # s, the paper's control period


def make_trace(n: int, *, speed: float = 1.0, l: float = 1.2, dist_err=None, bear_err=None,
               avoiding=None, nearest=None, clearance=None, torque=None, collision=None,
               collisions=None, **kw) -> AgentTrace:
    """A follower driving straight along +x at ``speed`` m/s, sampled every DT s."""
    t = DT * np.arange(1, n + 1)
    x = speed * t
    pose = np.stack([x, np.zeros(n), np.zeros(n)], axis=-1)
    leader = pose + np.array([l, 0.0, 0.0])
    return AgentTrace(
        time=t, pose=pose, leader_pose=leader, waypoint=pose.copy(),
        distance_error=np.zeros(n) if dist_err is None else dist_err,
        bearing_error=np.zeros(n) if bear_err is None else bear_err,
        min_clearance=np.full(n, np.inf) if clearance is None else clearance,
        collision=np.zeros(n, bool) if collision is None else collision,
        torque=np.zeros((n, 2)) if torque is None else torque,
        avoiding=np.zeros(n, bool) if avoiding is None else avoiding,
        path_length=x,  # cumulative: starts at 0 at t = 0
        nearest_obstacle=np.full(n, -1) if nearest is None else nearest,
        desired_distance=l, collisions=collisions, **kw)


def assert_no_nan(obj) -> None:
    text = json.dumps(obj, allow_nan=False)  # raises on NaN / inf
    assert "NaN" not in text


# ---------------------------------------------------------------------------------------------

def test_straight_path_length_and_effort():
    tr = make_trace(50, speed=0.5, torque=np.tile([1.0, -2.0], (50, 1)))
    m = agent_metrics(tr, DT)
    assert m["path_length_m"] == pytest.approx(0.5 * 50 * DT)   # 5 m
    # sum (1^2 + 2^2) * dt over 50 steps
    assert m["control_effort_N2m2s"] == pytest.approx(5.0 * DT * 50)
    assert m["n_avoidance_segments"] == 0
    assert m["regained"] is None and m["regain_time_s"] is None
    assert m["time_in_formation_frac"] == 1.0
    assert_no_nan(m)


def test_rms_and_max_of_known_signal():
    n = 100
    k = np.arange(n)
    d = 0.3 * np.sin(2 * np.pi * k / 20)         # full periods: RMS = A / sqrt(2)
    b = np.where(k % 2 == 0, 0.2, -0.2)            # square wave: RMS = 0.2
    m = agent_metrics(make_trace(n, dist_err=d, bear_err=b), DT)
    assert m["distance_error_rms_m"] == pytest.approx(0.3 / math.sqrt(2))
    assert m["distance_error_max_m"] == pytest.approx(np.max(np.abs(d)))
    assert m["bearing_error_rms_rad"] == pytest.approx(0.2)
    assert m["bearing_error_max_rad"] == pytest.approx(0.2)


def test_bearing_error_is_wrapped():
    b = np.full(10, 2 * np.pi + 0.05)
    m = agent_metrics(make_trace(10, bear_err=b), DT)
    assert m["bearing_error_max_rad"] == pytest.approx(0.05)


def test_avoidance_segment_known_start_end_and_path():
    # steps 10..19 avoid; formation error large until sample 24, then zero -> regained at 25?
    n = 60
    l = 1.0
    avoid = np.zeros(n, bool)
    avoid[10:20] = True
    d = np.zeros(n)
    d[10:25] = 0.5            # out of formation through sample 24
    nearest = np.full(n, -1)
    nearest[8:26] = 3
    nearest[14] = 7           # closest approach of obstacle 7 at sample 14 ...
    clear = np.full(n, 2.0)
    clear[10:20] = 0.4
    clear[14] = 0.1           # ... so the segment is attributed to obstacle 7
    tr = make_trace(n, speed=1.0, l=l, dist_err=d, avoiding=avoid, nearest=nearest,
                    clearance=clear)
    segs = avoidance_segments(tr, DT, Thresholds(hold_s=1.0))
    assert len(segs) == 1
    s = segs[0]
    assert (s.start, s.last_avoid, s.end) == (10, 19, 25)
    assert s.regained
    assert s.obstacle == 7 and s.obstacles_seen == (3, 7)
    assert s.min_clearance_m == pytest.approx(0.1)
    # step 10 starts at t = 10 dt (sample 9 time); sample 25 at t = 26 dt
    assert s.start_time_s == pytest.approx(10 * DT)
    assert s.end_time_s == pytest.approx(26 * DT)
    # straight at 1 m/s: path = duration
    assert s.path_length_m == pytest.approx(16 * DT)
    # only the 10 avoiding steps 10..19
    assert s.flag_path_length_m == pytest.approx(10 * DT)
    m = agent_metrics(tr, DT)
    assert m["path_length_by_obstacle_m"] == {"7": pytest.approx(16 * DT)}
    assert m["segments_by_obstacle"] == {"7": 1}
    assert m["flag_path_length_by_obstacle_m"] == {"7": pytest.approx(10 * DT)}
    # regain time: from last avoiding sample 19 (t = 20 dt) to sample 25 (t = 26 dt)
    assert m["regained"] is True
    assert m["regain_time_s"] == pytest.approx(6 * DT)
    assert m["avoidance_time_s"] == pytest.approx(10 * DT)
    # errors during avoidance: samples 10..25; d = 0.5 on 10..24 (15 of 16 samples)
    assert m["distance_error_rms_avoiding_m"] == pytest.approx(math.sqrt(15 * 0.25 / 16))
    assert m["distance_error_max_avoiding_m"] == pytest.approx(0.5)


def test_hold_time_requires_formation_for_whole_window():
    n = 40
    avoid = np.zeros(n, bool)
    avoid[5] = True
    d = np.zeros(n)
    d[10] = 1.0  # a single bad sample: regain candidates 6..9 fail the 1 s (5 sample) hold
    tr = make_trace(n, l=1.0, dist_err=d, avoiding=avoid)
    (s,) = avoidance_segments(tr, DT, Thresholds(hold_s=1.0))
    assert s.end == 11
    (s0,) = avoidance_segments(tr, DT, Thresholds(hold_s=0.0))
    assert s0.end == 6


def test_thresholds_distance_fraction_and_bearing():
    n = 30
    avoid = np.zeros(n, bool)
    avoid[0] = True
    l = 2.0
    d = np.full(n, 0.099)     # < 5% of 2 m = 0.1 -> in formation
    b = np.full(n, 0.099)
    tr = make_trace(n, l=l, dist_err=d, bear_err=b, avoiding=avoid)
    assert avoidance_segments(tr, DT)[0].end == 1
    tr2 = make_trace(n, l=l, dist_err=np.full(n, 0.101), avoiding=avoid)
    assert not avoidance_segments(tr2, DT)[0].regained
    tr3 = make_trace(n, l=l, bear_err=np.full(n, -0.101), avoiding=avoid)
    assert not avoidance_segments(tr3, DT)[0].regained


def test_reavoiding_before_regain_extends_segment_and_two_segments_otherwise():
    n = 80
    avoid = np.zeros(n, bool)
    avoid[5:8] = True
    avoid[9:11] = True        # restarts before regain (needs 5 clean samples) -> same segment
    avoid[40:45] = True       # a second obstacle much later
    nearest = np.full(n, -1)
    nearest[5:12] = 1
    nearest[40:46] = 2
    clear = np.where(nearest >= 0, 0.3, np.inf)
    tr = make_trace(n, avoiding=avoid, nearest=nearest, clearance=clear)
    segs = avoidance_segments(tr, DT)
    assert [(s.start, s.last_avoid, s.end) for s in segs] == [(5, 10, 11), (40, 44, 45)]
    assert [s.obstacle for s in segs] == [1, 2]
    m = agent_metrics(tr, DT)
    assert m["path_length_by_obstacle_m"] == {"1": pytest.approx(7 * DT),
                                              "2": pytest.approx(6 * DT)}
    # regain time uses the LAST segment
    assert m["regain_time_s"] == pytest.approx(1 * DT)


def test_never_regained_is_none_not_nan():
    n = 20
    avoid = np.zeros(n, bool)
    avoid[3:] = True
    d = np.full(n, 0.7)
    tr = make_trace(n, avoiding=avoid, dist_err=d)
    m = agent_metrics(tr, DT)
    assert m["regained"] is False
    assert m["regain_time_s"] is None
    assert m["segments"][0]["end_step"] == n - 1
    assert m["segments"][0]["regained"] is False
    assert m["segments"][0]["obstacle"] is None
    assert m["min_clearance_m"] is None
    assert_no_nan(m)


def test_hold_not_confirmed_at_episode_end():
    n = 10
    avoid = np.zeros(n, bool)
    avoid[6] = True         # only 3 samples after: 0.6 s < 1 s hold
    tr = make_trace(n, avoiding=avoid)
    assert not regained_mask(tr, DT)[7:].any()
    assert agent_metrics(tr, DT)["regained"] is False


def test_zero_length_episode_is_json_safe():
    tr = make_trace(0)
    m = agent_metrics(tr, DT)
    assert m["path_length_m"] == 0.0 and m["n_steps"] == 0
    assert m["distance_error_rms_m"] is None and m["time_in_formation_frac"] is None
    ep = episode_metrics(EpisodeRecord(agents={"follower_0": tr}, dt=DT))
    assert ep["duration_s"] == 0.0
    assert_no_nan(ep)
    assert_no_nan(summarize([ep, ep]))


def test_collisions_env_count_and_rising_edges():
    n = 12
    flag = np.zeros(n, bool)
    flag[2:4] = True
    flag[7] = True
    m = agent_metrics(make_trace(n, collision=flag), DT)
    assert m["collisions"] == 2 and m["collision_steps"] == 3
    cum = np.cumsum(flag)   # an env counting contact steps
    m2 = agent_metrics(make_trace(n, collision=flag, collisions=cum), DT)
    assert m2["collisions"] == 3


def test_min_clearance_ignores_inf():
    clear = np.full(10, np.inf)
    clear[4] = 0.25
    clear[6] = 0.5
    assert agent_metrics(make_trace(10, clearance=clear), DT)["min_clearance_m"] == 0.25


def test_tracking_error_eq24_rotation():
    pose = np.array([[1.0, 1.0, np.pi / 2]])
    wp = np.array([[1.0, 3.0, np.pi / 2 + 0.3]])   # 2 m straight ahead of the robot
    e = tracking_error_eq24(pose, wp)
    np.testing.assert_allclose(e, [[2.0, 0.0, 0.3]], atol=1e-12)
    e2 = tracking_error_eq24(np.array([[0.0, 0.0, 0.0]]), np.array([[0.0, -1.0, 3.0 * np.pi]]))
    np.testing.assert_allclose(e2, [[0.0, -1.0, -np.pi]], atol=1e-12)


def test_avoiding_flag_shape_checked():
    with pytest.raises(ValueError, match="avoiding"):
        make_trace(5, avoiding=np.zeros(4, bool))
    with pytest.raises(ValueError, match="desired_distance"):
        make_trace(5, l=0.0)
    with pytest.raises(ValueError, match="hold_s"):
        Thresholds(hold_s=-1.0)


# ---------------------------------------------------------------------------------------------
# Bootstrap

def test_bootstrap_ci_contains_mean_and_shrinks_with_n():
    rng = np.random.default_rng(1)
    widths = []
    for n in (10, 100, 1000):
        x = rng.normal(2.0, 1.0, size=n)
        c = bootstrap_ci(x, rng=0)
        assert c.n == n
        assert c.low < c.mean < c.high
        assert c.mean == pytest.approx(np.mean(x))
        widths.append(c.high - c.low)
    assert widths[0] > widths[1] > widths[2]
    # width ~ 2 * 1.96 sigma / sqrt(n) for n = 1000
    assert widths[2] == pytest.approx(2 * 1.96 / math.sqrt(1000), rel=0.15)


def test_bootstrap_ci_coverage_of_true_mean():
    rng = np.random.default_rng(2)
    hits = 0
    trials = 200
    for _ in range(trials):
        x = rng.exponential(1.0, size=40)
        c = bootstrap_ci(x, n_resamples=500, rng=rng)
        hits += c.low <= 1.0 <= c.high
    assert 0.85 <= hits / trials <= 0.99


def test_bootstrap_edge_cases():
    assert bootstrap_ci([]) == (None, None, None, 0)
    assert bootstrap_ci([None, float("nan")]) == (None, None, None, 0)
    assert bootstrap_ci([3.0]) == (3.0, 3.0, 3.0, 1)
    assert bootstrap_ci([2.0, 2.0, None]) == (2.0, 2.0, 2.0, 2)
    a = bootstrap_ci([1.0, 2.0, 5.0], rng=7)
    assert a == bootstrap_ci([1.0, 2.0, 5.0], rng=7)
    with pytest.raises(ValueError, match="ci"):
        bootstrap_ci([1.0], ci=1.5)
    with pytest.raises(ValueError, match="n_resamples"):
        bootstrap_ci([1.0], n_resamples=0)


def test_summarize_per_obstacle_and_team():
    def ep(path_scale):
        n = 60
        avoid = np.zeros(n, bool)
        avoid[10:15] = True
        nearest = np.where(avoid, 4, -1)
        clear = np.where(avoid, 0.3, np.inf)
        tr = make_trace(n, speed=path_scale, avoiding=avoid, nearest=nearest, clearance=clear)
        return episode_metrics(EpisodeRecord(agents={"follower_0": tr}, dt=DT))

    eps = [ep(1.0), ep(2.0), ep(3.0)]
    s = summarize(eps, rng=0)
    assert s["n_episodes"] == 3
    po = s["agents"]["follower_0"]["path_length_by_obstacle_m"]["4"]
    # segment 10..15 -> 6 steps of DT at speed 1, 2, 3 -> mean 2 * 6 * DT
    assert po["mean"] == pytest.approx(2.0 * 6 * DT) and po["n"] == 3
    assert po["ci_low"] <= po["mean"] <= po["ci_high"]
    assert s["agents"]["follower_0"]["regained_frac"] == 1.0
    assert s["team"]["collisions"]["mean"] == 0.0
    assert summarize(eps, rng=0) == s
    assert_no_nan(s)


def test_avoidance_switches_count_flag_transitions_per_obstacle():
    """Hand-counted: obstacle 3 is avoided once cleanly (2 switches), obstacle 5 chatters
    (three on-periods: 6 switches), and the episode ends while avoiding obstacle 7 (1 switch)."""
    n = 40
    avoid = np.zeros(n, bool)
    nearest = np.full(n, -1)
    clear = np.full(n, 1.0)
    avoid[2:6] = True
    nearest[2:6] = 3
    for a, b in ((10, 12), (13, 15), (17, 18)):
        avoid[a:b] = True
    nearest[9:19] = 5
    nearest[12] = 3          # obstacle 3 nearest between two on-periods: not attributed
    clear[10:12] = (0.3, 0.2)
    avoid[35:] = True
    nearest[35:] = 7
    tr = make_trace(n, avoiding=avoid, nearest=nearest, clearance=clear)
    m = agent_metrics(tr, DT)
    assert m["avoidance_switches"] == 2 + 6 + 1
    assert m["avoidance_switches_by_obstacle"] == {"3": 2, "5": 6, "7": 1}
    assert m["avoidance_switches_max_per_obstacle"] == 6
    quiet = agent_metrics(make_trace(n), DT)
    assert quiet["avoidance_switches"] == 0 and quiet["avoidance_switches_max_per_obstacle"] == 0
    # the flag on from the first step counts as a switch on; no obstacle -> "none"
    early = agent_metrics(make_trace(6, avoiding=np.array([1, 1, 0, 0, 0, 0], bool)), DT)
    assert early["avoidance_switches"] == 2
    assert early["avoidance_switches_by_obstacle"] == {"none": 2}
    rec = EpisodeRecord(agents={"a": tr, "b": make_trace(6, avoiding=np.ones(6, bool))}, dt=DT)
    team = episode_metrics(rec)["team"]
    assert team["avoidance_switches"] == 9 + 1
    assert team["avoidance_switches_max_per_obstacle"] == 6
