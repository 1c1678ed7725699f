"""Team aggregates of the episode metrics (``episode_metrics(...)["team"]``, ``summarize``) on
synthetic traces whose answers are known by construction (docs/metrics.md).

Three followers of one episode, each built so its own numbers are plain:

* ``f_a`` avoids during steps 10..14, regains at sample 15 (formation held from there):
  regain time ``time[15] - time[14] = dt``; least clearance 0.30 m; 2 collisions.
* ``f_b`` never avoids, nothing in range (clearance ``inf``), no collisions.
* ``f_c`` avoids during steps 20..24 and is out of formation until sample 29, regains at
  sample 30: regain time ``time[30] - time[24] = 6 dt``; least clearance 0.12 m; 1 collision.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from formation_marl.evaluation.metrics import (
    AgentTrace,
    EpisodeRecord,
    Thresholds,
    agent_metrics,
    episode_metrics,
    summarize,
)

DT = 0.1
N = 60
HOLD = Thresholds(hold_s=0.5)  # 5 samples


def trace(*, speed=1.0, avoid=(), out_of_formation=(), clearance=None, collision_steps=(),
          torque=(0.0, 0.0), n=N, t0=0.0, nearest=3) -> AgentTrace:
    t = t0 + DT * np.arange(1, n + 1)
    x = speed * (t - t0)
    pose = np.stack([x, np.zeros(n), np.zeros(n)], axis=-1)
    avoiding = np.zeros(n, bool)
    avoiding[list(avoid)] = True
    dist = np.zeros(n)
    dist[list(out_of_formation)] = 0.5  # > 5 % of l = 1
    clear = np.full(n, np.inf) if clearance is None else np.asarray(clearance, float)
    coll = np.zeros(n, bool)
    coll[list(collision_steps)] = True
    return AgentTrace(
        time=t, pose=pose, leader_pose=pose + (1.0, 0.0, 0.0), waypoint=pose.copy(),
        distance_error=dist, bearing_error=np.zeros(n), min_clearance=clear, collision=coll,
        torque=np.tile(torque, (n, 1)), avoiding=avoiding, path_length=x,
        nearest_obstacle=np.where(np.isfinite(clear), nearest, -1), desired_distance=1.0)


def clearance_dip(low: float, at: int, n=N) -> np.ndarray:
    c = np.full(n, 2.0)
    c[at] = low
    c[at + 1] = (low + 2.0) / 2
    return c


def team_record(c_regains=True) -> EpisodeRecord:
    f_a = trace(speed=1.0, avoid=range(10, 15), clearance=clearance_dip(0.30, 12),
                collision_steps=(11, 12, 30), torque=(1.0, 2.0))
    f_b = trace(speed=0.5, torque=(0.0, 3.0))
    out_c = range(20, 30) if c_regains else range(20, N)
    f_c = trace(speed=2.0, avoid=range(20, 25), out_of_formation=out_c,
                clearance=clearance_dip(0.12, 22), collision_steps=(22,), torque=(2.0, 0.0))
    return EpisodeRecord(agents={"f_a": f_a, "f_b": f_b, "f_c": f_c}, dt=DT)


def test_each_follower_has_its_designed_numbers():
    rec = team_record()
    a, b, c = (agent_metrics(rec.agents[k], DT, HOLD) for k in ("f_a", "f_b", "f_c"))
    assert a["regained"] is True and a["regain_time_s"] == pytest.approx(DT)
    assert b["regained"] is None and b["regain_time_s"] is None
    assert c["regained"] is True and c["regain_time_s"] == pytest.approx(6 * DT)
    assert (a["min_clearance_m"], b["min_clearance_m"], c["min_clearance_m"]) == (0.30, None,
                                                                                   0.12)
    assert (a["collisions"], b["collisions"], c["collisions"]) == (2, 0, 1)


def test_team_aggregates_have_known_answers():
    m = episode_metrics(team_record(), HOLD)
    team = m["team"]
    assert team["collisions"] == 3  # 2 + 0 + 1 (contacts, not contact steps)
    assert team["min_clearance_m"] == 0.12  # least over followers, inf ignored
    # straight lines at 1, 0.5 and 2 m/s for N dt seconds
    assert team["path_length_m"] == pytest.approx((1.0 + 0.5 + 2.0) * N * DT)
    # sum over followers of sum tau^2 dt: (1 + 4) + 9 + 4 N m^2 per step
    assert team["control_effort_N2m2s"] == pytest.approx((5.0 + 9.0 + 4.0) * N * DT)
    assert team["all_regained"] is True  # f_b never avoided: it does not count
    assert team["regain_time_s"] == pytest.approx(6 * DT)  # the slowest follower's
    assert m["n_steps"] == N and m["duration_s"] == pytest.approx(N * DT)
    json.dumps(m, allow_nan=False)


def test_one_follower_never_regaining_voids_the_team_regain_time():
    team = episode_metrics(team_record(c_regains=False), HOLD)["team"]
    assert team["all_regained"] is False
    assert team["regain_time_s"] is None  # not the other follower's 0.1 s


def test_nobody_avoiding_gives_none_not_zero():
    rec = EpisodeRecord(agents={"x": trace(), "y": trace(speed=2.0)}, dt=DT)
    team = episode_metrics(rec, HOLD)["team"]
    assert team["all_regained"] is None and team["regain_time_s"] is None
    assert team["min_clearance_m"] is None  # nothing ever in range
    assert team["collisions"] == 0


def test_negative_clearance_and_unequal_trace_lengths():
    """An overlap (negative clearance) is the team's least clearance; the episode lasts as
    long as its longest trace."""
    deep = clearance_dip(-0.02, 5, n=40)
    rec = EpisodeRecord(agents={"long": trace(clearance=clearance_dip(0.5, 3)),
                                "short": trace(n=40, clearance=deep)}, dt=DT)
    m = episode_metrics(rec, HOLD)
    assert m["team"]["min_clearance_m"] == -0.02
    assert m["n_steps"] == N and m["duration_s"] == pytest.approx(N * DT)
    late = EpisodeRecord(agents={"a": trace(n=10, t0=3.0)}, dt=DT)
    assert episode_metrics(late)["duration_s"] == pytest.approx(3.0 + 10 * DT)


def test_summary_of_team_metrics_across_episodes():
    """Three episodes with team regain times 6 dt, None (not regained) and 6 dt, collision
    totals 3, 3, 0: means over the episodes that have a value."""
    quiet = EpisodeRecord(agents={"f_b": trace()}, dt=DT)
    eps = [episode_metrics(r, HOLD) for r in (team_record(), team_record(False), quiet)]
    s = summarize(eps, n_resamples=200, rng=0)
    team = s["team"]
    assert team["regain_time_s"]["n"] == 1
    assert team["regain_time_s"]["mean"] == pytest.approx(6 * DT)
    assert team["collisions"]["mean"] == pytest.approx(2.0) and team["collisions"]["n"] == 3
    assert team["min_clearance_m"]["mean"] == pytest.approx(0.12) \
        and team["min_clearance_m"]["n"] == 2
    assert team["all_regained_frac"] == pytest.approx(0.5)  # True, False; quiet: None
    for k in ("collisions", "min_clearance_m", "path_length_m", "regain_time_s"):
        ci = team[k]
        assert ci["ci_low"] <= ci["mean"] <= ci["ci_high"]
    # per agent: f_b is in all three, f_a / f_c in two; regained fraction per follower
    assert s["agents"]["f_b"]["path_length_m"]["n"] == 3
    assert s["agents"]["f_c"]["regained_frac"] == pytest.approx(0.5)
    assert s["agents"]["f_a"]["regained_frac"] == 1.0
    assert s["agents"]["f_b"]["regained_frac"] is None
    assert s["agents"]["f_a"]["regain_time_s"]["mean"] == pytest.approx(DT)
