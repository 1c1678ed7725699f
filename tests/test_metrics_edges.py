"""Edges of the episode metrics that mutation testing found unguarded (docs/testing.md):
exact threshold boundaries, the hold window's ends and time tolerance, segments at the first
and last sample, a non-zero starting path length, caller thresholds reaching every level,
policy tracking errors, JSON keys, and ``summarize``'s seeding and tolerance of partial
documents. Every expected value is built by hand from the synthetic trace."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from test_metrics import DT, make_trace

from formation_marl.evaluation.metrics import (
    SUMMARY_METRICS,
    AgentTrace,
    EpisodeRecord,
    Thresholds,
    agent_metrics,
    avoidance_segments,
    bootstrap_ci,
    episode_metrics,
    finite_or_none,
    in_formation,
    regained_mask,
    summarize,
    tracking_error_eq24,
)


def timed_trace(times, *, bad=(), avoid=()) -> AgentTrace:
    """A trace at explicit sample times; samples in ``bad`` are out of formation."""
    t = np.asarray(times, dtype=float)
    n = len(t)
    d = np.zeros(n)
    d[list(bad)] = 1.0
    a = np.zeros(n, bool)
    a[list(avoid)] = True
    pose = np.zeros((n, 3))
    return AgentTrace(time=t, pose=pose, leader_pose=pose + (1.0, 0.0, 0.0), waypoint=pose,
                      distance_error=d, bearing_error=np.zeros(n), min_clearance=np.full(n, 1.0),
                      collision=np.zeros(n, bool), torque=np.zeros((n, 2)), avoiding=a,
                      path_length=np.zeros(n), nearest_obstacle=np.zeros(n, int),
                      desired_distance=1.0)


# ---------------------------------------------------------------------- validation
@pytest.mark.parametrize("dt", [0.0, -0.1, math.nan, math.inf])
def test_episode_record_rejects_a_bad_control_period(dt):
    with pytest.raises(ValueError, match=r"dt: .* must be a finite number > 0"):
        EpisodeRecord(agents={}, dt=dt)


@pytest.mark.parametrize("field, value, allowed", [
    ("distance_frac", 0.0, "(0, inf)"), ("bearing_tol_rad", 0.0, "(0, inf)"),
    ("distance_frac", -0.1, "(0, inf)"), ("bearing_tol_rad", math.nan, "(0, inf)"),
    ("hold_s", -1e-3, "[0, inf)"), ("hold_s", True, "[0, inf)"), ("distance_frac", "0.1",
                                                                     "(0, inf)")])
def test_thresholds_name_the_field_and_its_range(field, value, allowed):
    with pytest.raises(ValueError, match=rf"{field}: .* outside the allowed range "
                                         rf"{re.escape(allowed)}"):
        Thresholds(**{field: value})
    Thresholds(hold_s=0.0)  # the hold may be zero


def test_finite_or_none():
    assert finite_or_none(None) is None
    assert finite_or_none(math.inf) is None and finite_or_none(math.nan) is None
    assert finite_or_none(np.float32(0.25)) == 0.25 and type(finite_or_none(2)) is float
    assert agent_metrics(make_trace(3, r_p=0.35), DT)["r_p_m"] == 0.35
    assert agent_metrics(make_trace(3), DT)["r_p_m"] is None


# ---------------------------------------------------------------------- formation test
def test_in_formation_boundaries_are_strict():
    """|e_d| < frac l and |e_b| < tol: exactly on a bound is out (exact floats)."""
    th = Thresholds(distance_frac=0.25, bearing_tol_rad=0.125, hold_s=0.0)
    d = np.array([0.5, np.nextafter(0.5, 0), -0.5, 0.0, 0.0, 0.0])
    b = np.array([0.0, 0.0, 0.0, 0.125, 0.1249, -0.125])  # wrap(0.125) == 0.125 exactly
    tr = make_trace(6, l=2.0, dist_err=d, bear_err=b)
    assert in_formation(tr, th).tolist() == [False, True, False, False, True, False]
    assert agent_metrics(tr, DT, th)["time_in_formation_frac"] == pytest.approx(2 / 6)


def test_caller_thresholds_reach_the_regain_test_and_the_episode():
    """|e_d| = 0.15 l after avoiding: out of formation at the default 5 %, in at 20 %."""
    n = 30
    avoid = np.zeros(n, bool)
    avoid[3:6] = True
    tr = make_trace(n, l=1.0, dist_err=np.full(n, 0.15), avoiding=avoid)
    loose = Thresholds(distance_frac=0.2, hold_s=1.0)
    assert not regained_mask(tr, DT).any()
    assert regained_mask(tr, DT, loose)[6:n - 5].all()
    m = agent_metrics(tr, DT, loose)
    assert m["regained"] is True and m["regain_time_s"] == pytest.approx(DT)
    assert agent_metrics(tr, DT)["regained"] is False
    team = episode_metrics(EpisodeRecord(agents={"f": tr}, dt=DT), loose)["team"]
    assert team["all_regained"] is True and team["regain_time_s"] == pytest.approx(DT)


# ---------------------------------------------------------------------- hold window
def test_regained_mask_of_empty_and_single_sample_traces():
    empty = regained_mask(make_trace(0), DT)
    assert empty.dtype == bool and empty.shape == (0,)
    one = regained_mask(make_trace(1), DT, Thresholds(hold_s=0.0))
    assert one.dtype == bool and one.tolist() == [True]


def test_a_bad_sample_right_after_the_candidate_blocks_it():
    tr = timed_trace(DT * np.arange(1, 12), bad=[1])
    assert regained_mask(tr, DT, Thresholds(hold_s=1.0)).tolist()[:3] == [False, False, True]


def test_a_bad_sample_exactly_at_the_end_of_the_hold_window_blocks_it():
    """Avoid at step 5, only sample 11 out of formation, hold 1 s = 5 samples: the window of
    candidate 6 is samples 6..11, so the first regain is at 12 (t = 13 dt)."""
    n = 30
    avoid = np.zeros(n, bool)
    avoid[5] = True
    d = np.zeros(n)
    d[11] = 1.0
    (s,) = avoidance_segments(make_trace(n, l=1.0, dist_err=d, avoiding=avoid), DT,
                              Thresholds(hold_s=1.0))
    assert s.end == 12


def test_hold_window_ends_on_the_last_sample():
    """The hold may end exactly on the episode's last sample (times carry rounding)."""
    tr = make_trace(11)  # samples at 0.2 .. 2.2 s; 0.2 + 2.0 vs 2.2 differ by rounding
    mask = regained_mask(tr, DT, Thresholds(hold_s=2.0))
    assert mask.tolist() == [True] + [False] * 10


def test_time_tolerance_of_the_hold_window():
    """Sample times are compared with a 1e-9 s tolerance (for control periods up to 1 s):
    a sample 0.5e-9 s beyond the window's end is still inside it; 1.5e-9 s beyond, outside."""
    hold = Thresholds(hold_s=0.5)
    inside = timed_trace([1.0, 1.2, (1.0 + 0.5) + 0.5e-9, 2.5], bad=[2])
    outside = timed_trace([1.0, 1.2, (1.0 + 0.5) + 1.5e-9, 2.5], bad=[2])
    assert regained_mask(inside, 0.2, hold)[0] is np.False_
    assert regained_mask(outside, 0.2, hold)[0] is np.True_
    # a sample exactly at window end + tolerance is in the window
    edge = timed_trace([1.0, (1.0 + 0.5) + 1e-9, 2.5], bad=[1])
    assert not regained_mask(edge, 0.2, hold)[0]
    # the episode must last the hold (up to the tolerance): 0.5e-9 s short is enough,
    # 1.5e-9 s short is not
    assert regained_mask(timed_trace([1.0, 1.5 - 0.5e-9], bad=[]), 0.2, hold)[0]
    assert not regained_mask(timed_trace([1.0, 1.5 - 1.5e-9], bad=[]), 0.2, hold)[0]
    assert regained_mask(timed_trace([1.0, 1.5 - 1e-9], bad=[]), 0.2, hold)[0]


# ---------------------------------------------------------------------- segments
def test_segment_from_the_first_step_with_a_starting_path_length():
    """Avoiding from step 0, 3 m already travelled before the episode: the segment's path is
    counted from 3 m, its start time is one dt before the first sample."""
    n = 20
    avoid = np.zeros(n, bool)
    avoid[:3] = True
    base = make_trace(n, speed=1.0, avoiding=avoid)
    tr = make_trace(n, speed=1.0, avoiding=avoid, path_length_start=3.0)
    tr.path_length = base.path_length + 3.0
    (s,) = avoidance_segments(tr, DT)
    assert (s.start, s.last_avoid, s.end) == (0, 2, 3)
    assert s.start_time_s == pytest.approx(0.0)  # time[0] - dt
    assert s.path_length_m == pytest.approx(4 * DT)  # samples 0..3 at 1 m/s
    m = agent_metrics(tr, DT)
    assert m["path_length_m"] == pytest.approx(n * DT)  # not counting the 3 m before
    # a segment starting at step 1 counts from sample 0's path
    avoid1 = np.zeros(n, bool)
    avoid1[1:3] = True
    (s1,) = avoidance_segments(make_trace(n, speed=1.0, avoiding=avoid1), DT)
    assert s1.path_length_m == pytest.approx(3 * DT)


def test_segment_starting_on_the_last_sample():
    n = 10
    avoid = np.zeros(n, bool)
    avoid[-1] = True
    (s,) = avoidance_segments(make_trace(n, avoiding=avoid), DT)
    assert (s.start, s.end, s.regained) == (n - 1, n - 1, False)
    assert s.start_time_s == pytest.approx((n - 1) * DT)


def test_segment_dict_keys_and_values():
    n = 30
    avoid = np.zeros(n, bool)
    avoid[4:7] = True
    clear = np.full(n, 1.0)
    clear[5] = 0.2
    tr = make_trace(n, avoiding=avoid, clearance=clear, nearest=np.full(n, 2))
    (d,) = agent_metrics(tr, DT)["segments"]
    assert d == {"start_step": 4, "last_avoid_step": 6, "end_step": 7,
                 "start_time_s": pytest.approx(4 * DT), "end_time_s": pytest.approx(8 * DT),
                 "duration_s": pytest.approx(4 * DT), "regained": True,
                 "path_length_m": pytest.approx(4 * DT),
                 "flag_path_length_m": pytest.approx(3 * DT), "obstacle": 2,
                 "obstacles_seen": [2], "min_clearance_m": 0.2}


def test_segments_per_obstacle_sum_and_an_unattributed_segment():
    """Two segments near obstacle 5 add up; a segment with nothing in range is 'none'."""
    n = 60
    avoid = np.zeros(n, bool)
    avoid[[3, 20, 40]] = True
    nearest = np.full(n, -1)
    nearest[2:6] = 5
    nearest[19:23] = 5
    clear = np.where(nearest >= 0, 0.4, np.inf)
    m = agent_metrics(make_trace(n, avoiding=avoid, nearest=nearest, clearance=clear), DT)
    assert m["segments_by_obstacle"] == {"5": 2, "none": 1}
    assert m["path_length_by_obstacle_m"] == {"5": pytest.approx(4 * DT),
                                              "none": pytest.approx(2 * DT)}
    assert m["flag_path_length_by_obstacle_m"] == {"5": pytest.approx(2 * DT),
                                                   "none": pytest.approx(DT)}


# ---------------------------------------------------------------------- agent metrics
def test_collision_counts_use_the_last_env_count_and_a_contact_at_step_0():
    flag = np.zeros(8, bool)
    flag[[0, 1, 5]] = True
    assert agent_metrics(make_trace(8, collision=flag), DT)["collisions"] == 2
    counts = np.array([1, 1, 1, 1, 1, 2, 2, 3])  # the env's count rose on the last step
    assert agent_metrics(make_trace(8, collision=flag, collisions=counts), DT)["collisions"] == 3


def test_empty_trace_effort_and_error_statistics():
    m = agent_metrics(make_trace(0), DT)
    assert m["control_effort_N2m2s"] == 0.0
    assert m["tracking_error_rms"] is None and m["tracking_error_max"] is None
    assert m["velocity_error_rms"] is None


def test_tracking_errors_from_the_policy_or_from_the_waypoint():
    n = 4
    eq = np.tile([0.3, -0.4, 0.1], (n, 1))
    eq[0] = [-0.6, 0.0, 0.0]
    m = agent_metrics(make_trace(n, tracking_error=eq,
                                 velocity_error=np.tile([1.0, -2.0], (n, 1))), DT)
    assert m["tracking_error_source"] == "policy"
    assert m["tracking_error_rms"] == pytest.approx(
        [math.sqrt((0.36 + 3 * 0.09) / 4), 0.4 * math.sqrt(3 / 4), 0.1 * math.sqrt(3 / 4)])
    assert m["tracking_error_max"] == pytest.approx([0.6, 0.4, 0.1])
    assert m["velocity_error_max"] == pytest.approx([1.0, 2.0])
    # without one: eq. (24) from pose and waypoint (1 m ahead of a robot heading +y)
    one = make_trace(1)
    one.pose[:] = (0.0, 0.0, math.pi / 2)
    one.waypoint[:] = (0.0, 1.0, math.pi / 2)
    m1 = agent_metrics(one, DT)
    assert m1["tracking_error_source"] == "formation_waypoint"
    assert m1["tracking_error_rms"] == pytest.approx([1.0, 0.0, 0.0], abs=1e-12)


# ---------------------------------------------------------------------- summarize
def spread_episodes(k: int = 12) -> list[dict]:
    """k episodes of one follower whose path lengths and regain times all differ (so every
    bootstrap interval depends on the random stream)."""
    out = []
    for i in range(k):
        n = 40
        avoid = np.zeros(n, bool)
        avoid[5:8 + i % 4] = True
        nearest = np.where(avoid, 10 if i % 2 else 2, -1)
        tr = make_trace(n, speed=1.0 + 0.13 * i, avoiding=avoid, nearest=nearest,
                        clearance=np.where(avoid, 0.1 + 0.01 * i, np.inf),
                        torque=np.tile([0.1 * i, 1.0], (n, 1)))
        out.append(episode_metrics(EpisodeRecord(agents={"f": tr}, dt=DT)))
    return out


def test_summarize_is_reproducible_and_seeded():
    eps = spread_episodes()
    s = summarize(eps)
    assert s["n_resamples"] == 2000 and s["ci"] == 0.95
    assert s == summarize(eps, rng=0) == summarize(eps, n_resamples=2000, ci=0.95)
    assert summarize(eps, rng=3) == summarize(eps, rng=np.random.default_rng(3))
    assert summarize(eps, rng=3) == summarize(eps, rng=3)
    assert summarize(eps, rng=3) != s  # the seed matters: the intervals move
    narrow = summarize(eps, ci=0.5, n_resamples=300)
    assert narrow["ci"] == 0.5 and narrow["n_resamples"] == 300
    wide, tight = s["team"]["path_length_m"], narrow["team"]["path_length_m"]
    assert wide["ci_low"] < tight["ci_low"] <= tight["ci_high"] < wide["ci_high"]
    assert s["team"]["control_effort_N2m2s"]["n"] == 12
    assert s["team"]["control_effort_N2m2s"]["ci_low"] < s["team"]["control_effort_N2m2s"][
        "ci_high"]


def test_summarize_orders_obstacles_numerically_then_named():
    eps = spread_episodes(4)  # obstacles "2" and "10"
    doc = {"agents": {"f": {"path_length_by_obstacle_m": {"none": 1.0, "-3": 2.0, "10": 3.0},
                            "flag_path_length_by_obstacle_m": {"zz": 1.0, "X2": 4.0,
                                                               "abc": 2.0}}}}
    s = summarize([*eps, doc])
    assert list(s["agents"]["f"]["path_length_by_obstacle_m"]) == ["-3", "2", "10", "none"]
    assert list(s["agents"]["f"]["flag_path_length_by_obstacle_m"]) == ["2", "10", "X2", "abc",
                                                                          "zz"]
    assert s["agents"]["f"]["flag_path_length_by_obstacle_m"]["abc"]["mean"] == 2.0


def test_summarize_takes_wrapped_and_partial_documents():
    """Per-episode JSON documents wrap the metrics in "metrics"; documents (or agent rows)
    without some block still count where they have values."""
    eps = spread_episodes(3)
    wrapped = [{"metrics": e, "seed": i} for i, e in enumerate(eps)]
    assert summarize(wrapped, rng=1) == summarize(eps, rng=1)
    bare = {"agents": {"f": {"path_length_m": 100.0}}}  # no team, no per-obstacle tables
    nothing = {}
    s = summarize([*eps, bare, nothing])
    assert s["n_episodes"] == 5
    assert s["agents"]["f"]["path_length_m"]["n"] == 4
    assert s["team"]["path_length_m"]["n"] == 3
    assert s["team"]["all_regained_frac"] == 1.0
    assert set(s["agents"]["f"]["path_length_by_obstacle_m"]) == {"2", "10"}


def test_time_tolerance_scales_with_long_control_periods():
    """Above 1 s the tolerance is 1e-9 dt: with dt = 4 s, 3e-9 s beyond the window's end
    is still inside it."""
    hold = Thresholds(hold_s=8.0)
    inside = timed_trace([4.0, 8.0, (4.0 + 8.0) + 3e-9, 16.0], bad=[2])
    assert not regained_mask(inside, 4.0, hold)[0]
    outside = timed_trace([4.0, 8.0, (4.0 + 8.0) + 5e-9, 16.0], bad=[2])
    assert regained_mask(outside, 4.0, hold)[0]


# ---------------------------------------------------------------------- trace validation
FIELDS = {"pose": (3,), "leader_pose": (3,), "waypoint": (3,), "distance_error": (),
          "bearing_error": (), "min_clearance": (), "collision": (), "torque": (2,),
          "avoiding": (), "path_length": (), "nearest_obstacle": (), "collisions": (),
          "comms": (), "wheel_velocity": (2,), "tracking_error": (3,), "velocity_error": (2,),
          "goacm_waypoint": (3,), "reward": ()}


def trace_kwargs(n: int) -> dict:
    kw = {f: np.zeros((n, *tail)) for f, tail in FIELDS.items()}
    kw.update(time=DT * np.arange(1, n + 1), desired_distance=1.0)
    return kw


@pytest.mark.parametrize("field", sorted(FIELDS))
def test_every_field_of_a_trace_is_shape_checked_by_name(field):
    kw = trace_kwargs(5)
    kw[field] = np.zeros((4, *FIELDS[field]))  # one sample short
    with pytest.raises(ValueError, match=rf"^{field}: expected shape \(5,"):
        AgentTrace(**kw)
    kw[field] = []  # empty for a non-empty trace is an error too
    with pytest.raises(ValueError, match=rf"^{field}: expected shape"):
        AgentTrace(**kw)


def test_trace_fields_are_converted_to_their_dtypes():
    kw = trace_kwargs(4)
    kw.update(time=[1, 2, 3, 4], collision=[0, 1, 1, 0], avoiding=[0, 1, 1, 0],
              nearest_obstacle=[0.0, 1.0, 2.0, -1.0], collisions=[0, 1.0, 1, 1],
              comms=[1, 1, 0, 1], initial_pose=[1, 2, 3])
    tr = AgentTrace(**kw)
    assert tr.time.dtype == float and tr.pose.dtype == float
    for f in ("collision", "avoiding", "comms"):
        assert getattr(tr, f).dtype == bool, f
    assert tr.nearest_obstacle.dtype == np.int64 and tr.collisions.dtype == np.int64
    assert tr.initial_pose.dtype == float and tr.initial_pose.shape == (3,)
    assert AgentTrace(**dict(kw, initial_pose=[[1, 2, 3]])).initial_pose.shape == (3,)
    # the same numbers as a trace built from booleans
    kw_bool = dict(kw, collision=[False, True, True, False], avoiding=[False, True, True, False])
    assert agent_metrics(tr, 1.0) == agent_metrics(AgentTrace(**kw_bool), 1.0)


def test_empty_trace_from_plain_lists_and_bad_scalars():
    kw = {f: [] for f in FIELDS}
    kw.update(time=[], desired_distance=1.0)
    tr = AgentTrace(**kw)
    assert tr.pose.shape == (0, 3) and tr.torque.shape == (0, 2) and len(tr) == 0
    kw["pose"] = [[1.0, 2.0, 3.0]]  # one sample where the trace has none
    with pytest.raises(ValueError, match=r"^pose: expected shape \(0, 3\)"):
        AgentTrace(**kw)
    with pytest.raises(ValueError, match=r"^time: expected a 1-D array, got shape \(2, 2\)"):
        AgentTrace(**dict(trace_kwargs(2), time=np.zeros((2, 2))))
    with pytest.raises(ValueError, match=r"desired_distance: nan must be a finite number > 0"):
        AgentTrace(**dict(trace_kwargs(2), desired_distance=math.nan))
    with pytest.raises(ValueError, match=r"avoidance_source: 'flag' is not one of "
                                         r"\['policy', 'clearance'\]"):
        AgentTrace(**dict(trace_kwargs(2), avoidance_source="flag"))
    assert AgentTrace(**dict(trace_kwargs(2), avoidance_source="clearance")).avoidance_source \
        == "clearance"


# ---------------------------------------------------------------------- more segment edges
def test_single_sample_trace_that_avoids():
    tr = make_trace(1, avoiding=np.array([True]), nearest=np.array([0]),
                    clearance=np.array([0.3]))
    (s,) = avoidance_segments(tr, DT)
    assert (s.start, s.end, s.regained, s.obstacle) == (0, 0, False, 0)
    assert s.start_time_s == pytest.approx(0.0)  # time[0] - dt


def test_segment_obstacle_attribution_rules():
    """Obstacle 0 is an obstacle; the least-clearance sample with no obstacle id (a wall) does
    not name the segment; with nothing in range the first named obstacle does."""
    n = 30
    avoid = np.zeros(n, bool)
    avoid[2:5] = True
    nearest = np.full(n, -1)
    nearest[2:4] = 0
    clear = np.full(n, 1.0)
    clear[3] = 0.4  # obstacle 0 at 0.4 m
    clear[4] = 0.1  # but the wall (id -1) closer
    (s,) = avoidance_segments(make_trace(n, avoiding=avoid, nearest=nearest, clearance=clear),
                              DT)
    assert s.obstacle == 0 and s.obstacles_seen == (0,) and s.min_clearance_m == 0.1
    nearest2 = np.full(n, -1)
    nearest2[3], nearest2[4] = 7, 9
    (s2,) = avoidance_segments(make_trace(n, avoiding=avoid, nearest=nearest2,
                                          clearance=np.full(n, np.inf)), DT)
    assert s2.obstacle == 7 and s2.obstacles_seen == (7, 9) and s2.min_clearance_m is None


def test_avoidance_right_after_a_regain_starts_a_new_segment():
    n = 30
    avoid = np.zeros(n, bool)
    avoid[3] = True
    avoid[5] = True  # regained at sample 4 (hold 0), avoiding again at step 5
    segs = avoidance_segments(make_trace(n, avoiding=avoid), DT, Thresholds(hold_s=0.0))
    assert [(s.start, s.end) for s in segs] == [(3, 4), (5, 6)]


def test_tracking_error_eq24_rotates_both_components():
    """Robot at (1, 2) facing +y; a waypoint 3 m along world +x is 3 m to its right."""
    pose = np.array([[1.0, 2.0, math.pi / 2]])
    e = tracking_error_eq24(pose, np.array([[4.0, 2.0, math.pi / 2]]))
    np.testing.assert_allclose(e, [[0.0, -3.0, 0.0]], atol=1e-12)
    th = 0.4
    e2 = tracking_error_eq24(np.array([[0.5, -1.0, th]]), np.array([[2.5, 2.0, th - 0.2]]))
    dx, dy = 2.0, 3.0
    np.testing.assert_allclose(e2, [[math.cos(th) * dx + math.sin(th) * dy,
                                     -math.sin(th) * dx + math.cos(th) * dy, -0.2]], atol=1e-12)


def test_agent_metrics_keys_and_avoiding_statistics():
    n = 40
    avoid = np.zeros(n, bool)
    avoid[10:13] = True
    b = np.zeros(n)
    b[10:14] = [0.3, -0.4, 0.0, 0.0]
    m = agent_metrics(make_trace(n, avoiding=avoid, bear_err=b,
                                 velocity_error=np.tile([0.3, -0.4], (n, 1))), DT)
    assert set(m) == set(SUMMARY_METRICS) | {
        "n_steps", "desired_distance_m", "r_p_m", "avoidance_source", "regained",
        "tracking_error_rms", "tracking_error_max", "tracking_error_source",
        "velocity_error_rms", "velocity_error_max", "segments", "path_length_by_obstacle_m",
        "flag_path_length_by_obstacle_m", "segments_by_obstacle",
        "avoidance_switches_by_obstacle"}
    # one on-period (samples 10..12): one switch on, one off
    assert m["avoidance_switches"] == 2
    assert m["desired_distance_m"] == 1.2 and m["avoidance_source"] == "policy"
    assert m["avoidance_path_length_m"] == pytest.approx(4 * DT)
    # samples 10..13 of the segment: bearing errors 0.3, -0.4, 0, 0
    assert m["bearing_error_rms_avoiding_rad"] == pytest.approx(math.sqrt(0.25 / 4))
    assert m["bearing_error_max_avoiding_rad"] == pytest.approx(0.4)
    assert m["velocity_error_rms"] == pytest.approx([0.3, 0.4])


# ---------------------------------------------------------------------- bootstrap
def test_bootstrap_defaults_and_argument_ranges():
    x = np.random.default_rng(5).normal(size=30)
    assert bootstrap_ci(x) == bootstrap_ci(x, n_resamples=2000, ci=0.95, rng=0)
    assert bootstrap_ci(x) == bootstrap_ci(x)  # no OS entropy anywhere
    assert bootstrap_ci(x, rng=None) == bootstrap_ci(x, rng=0)
    assert bootstrap_ci(x, rng=7) != bootstrap_ci(x, rng=0)
    assert bootstrap_ci(x, rng=7) == bootstrap_ci(x, rng=np.random.default_rng(7))
    assert bootstrap_ci(x, n_resamples=1).n == 30  # one resample is allowed
    for bad in (0.0, 1.0, -0.5, 1.5):
        with pytest.raises(ValueError, match=r"ci: .* outside the allowed range \(0, 1\)"):
            bootstrap_ci(x, ci=bad)


def test_bootstrap_collapses_only_for_one_or_identical_values():
    m = float(np.mean([0.1, 0.1, 0.1]))
    assert bootstrap_ci([0.1, 0.1, 0.1]) == (m, m, m, 3)
    two = bootstrap_ci([1.0, 3.0])
    assert two.mean == 2.0 and two.low < 2.0 < two.high


def test_bootstrap_resamples_every_value_and_uses_the_requested_level():
    """An outlier at index 0 must appear in resamples; the 95 % percentile interval of a
    normal sample's mean is 2 * 1.96 s / sqrt(n) wide."""
    assert bootstrap_ci([1000.0, 0.0, 0.5, 0.2, 0.1]).high > 100.0
    x = np.random.default_rng(11).normal(size=200)
    c = bootstrap_ci(x, n_resamples=20000)
    assert c.high - c.low == pytest.approx(2 * 1.959964 * np.std(x) / math.sqrt(200), rel=0.04)


def test_summarize_forwards_the_resample_count():
    eps = spread_episodes(6)
    assert summarize(eps, n_resamples=300)["team"] != summarize(eps)["team"]
