"""Closed-loop acceptance of the ``expert`` policy (issue #4) in the packaged scenarios.

Each episode is run once per module (cached) with seed 0 and reused by several tests. The
whole file takes about 2-3 minutes on one core. Criteria and the numbers they use:

* zero collisions (``infos[agent]["collisions"]``) in every paper scenario and both
  experiment-scale scenarios;
* the formation is regained -- ``|distance_error| < 5 % of l`` and ``|bearing_error| < 0.1 rad``
  for ``REGAIN_HOLD_S`` -- within ``REGAIN_TIME_S`` after the follower's last avoidance step
  (the env's leader pose is only used by the evaluation, never by the policy);
* ``paper_shared_obstacle``: the followers pick opposite intersections (Section 3.1.4) and keep
  apart (no robot-robot contact);
* leader link cut (Case 2) during the obstacle encounters of ``paper_static``: still no
  collision;
* ``paper_static``: the expert's avoidance path is shorter than APFM's for both followers and its
  mean formation distance error during avoidance is smaller (Table 1, Figs. 17-20 direction).
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pytest

from formation_marl.baselines.base import make_policy
from formation_marl.envs.formation_v0 import parallel_env

pytestmark = pytest.mark.slow

#: Seconds within which the formation must be regained after the last avoidance step.
REGAIN_TIME_S = 15.0
#: The regain condition must hold this long (s) to count.
REGAIN_HOLD_S = 0.2

PAPER = ("paper_static", "paper_dynamic", "paper_dynamic_maneuver", "paper_shared_obstacle")
EXPERIMENT = ("experiment_static", "experiment_dynamic")

#: Leader link of both followers cut from 5 s to 20 s: over the rectangles of paper_static.
COMMS_CUT = {"comms.loss_start_s": 5.0, "comms.loss_end_s": 20.0,
             "comms.loss_followers": ["follower_0", "follower_1"]}


@cache
def episode(scenario: str, policy: str = "expert", comms_cut: bool = False) -> dict:
    """Run one seeded episode; per agent arrays of the infos and policy diagnostics."""
    overrides = dict(COMMS_CUT) if comms_cut else {}
    env = parallel_env(scenario=scenario, **overrides)
    pol = make_policy(policy, env, env.possible_agents)
    obs, infos = env.reset(seed=0)
    pol.reset(0)
    keys = ("distance_error", "bearing_error", "collisions", "path_length", "time", "comms")
    rec = {a: {k: [] for k in (*keys, "pose", "avoiding", "intersection", "robot_contacts")}
           for a in env.possible_agents}
    while env.agents:
        actions = pol.act(obs, infos)
        for act in actions.values():
            assert act.shape == (2,) and np.all(np.isfinite(act)) and np.all(np.abs(act) <= 1)
        diag = pol.diagnostics()
        obs, _, _, _, infos = env.step(actions)
        for a in env.possible_agents:
            r = rec[a]
            for k in keys:
                r[k].append(infos[a][k])
            r["pose"].append(infos[a]["pose"])
            r["avoiding"].append(bool(diag[a]["avoiding"]))
            r["intersection"].append(diag[a]["intersection"])
            r["robot_contacts"].append(env.world.collision_counts(a)["robot"])
    out = {}
    for a, r in rec.items():
        spec = env.agent_spec(a)
        out[a] = {k: (np.asarray(v) if k != "intersection" else v) for k, v in r.items()}
        out[a]["l"] = spec.l
        out[a]["dt"] = spec.dt
    env.close()
    return out


def regain_time(r: dict) -> tuple[float, float | None]:
    """(time of the last avoidance step, seconds until the formation is regained or None)."""
    av = np.flatnonzero(r["avoiding"])
    last = int(av[-1]) if av.size else 0
    ok = (np.abs(r["distance_error"]) < 0.05 * r["l"]) & (np.abs(r["bearing_error"]) < 0.1)
    n = max(1, int(round(REGAIN_HOLD_S / r["dt"])))
    for k in range(last, len(ok) - n + 1):
        if ok[k:k + n].all():
            return float(r["time"][last]), float(r["time"][k] - r["time"][last])
    return float(r["time"][last]), None


def avoidance_segments(r: dict) -> list[tuple[int, int]]:
    """Index ranges ``[start, end)`` from an avoidance start to the formation regain."""
    av = r["avoiding"]
    ok = (np.abs(r["distance_error"]) < 0.05 * r["l"]) & (np.abs(r["bearing_error"]) < 0.1)
    segs, k, n = [], 0, len(av)
    while k < n:
        if not av[k]:
            k += 1
            continue
        start = k
        while k < n and (av[k] or not ok[k]):
            k += 1
        segs.append((start, k))
    return segs


def avoidance_path_and_error(r: dict) -> tuple[float, float]:
    """Total path length (m) over the avoidance segments and the mean |distance error| (m)."""
    path, errs = 0.0, []
    for s, e in avoidance_segments(r):
        p0 = r["path_length"][s - 1] if s > 0 else 0.0
        path += float(r["path_length"][e - 1] - p0)
        errs.append(np.abs(r["distance_error"][s:e]))
    return path, float(np.mean(np.concatenate(errs))) if errs else 0.0


@pytest.mark.parametrize("scenario", PAPER + EXPERIMENT)
def test_expert_has_no_collision(scenario):
    ep = episode(scenario)
    for a, r in ep.items():
        assert int(r["collisions"][-1]) == 0, f"{scenario}: {a} collided"
        assert r["avoiding"].any(), f"{scenario}: {a} never met an obstacle (placement?)"


@pytest.mark.parametrize("scenario", PAPER + EXPERIMENT)
def test_expert_regains_formation_after_the_last_obstacle(scenario):
    ep = episode(scenario)
    for a, r in ep.items():
        t_last, dt = regain_time(r)
        assert dt is not None and dt <= REGAIN_TIME_S, (
            f"{scenario}: {a} last avoided at t = {t_last:.1f} s and regained the formation "
            f"{'never' if dt is None else f'after {dt:.1f} s'} (limit {REGAIN_TIME_S} s)")


def test_shared_obstacle_opposite_intersections_and_no_contact():
    ep = episode("paper_shared_obstacle")
    a, b = "follower_0", "follower_1"
    both = [k for k in range(len(ep[a]["avoiding"]))
            if ep[a]["intersection"][k] is not None and ep[b]["intersection"][k] is not None]
    assert both, "the two followers never avoided at the same time"
    pairs = {(ep[a]["intersection"][k], ep[b]["intersection"][k]) for k in both}
    assert pairs <= {("first", "last"), ("last", "first")}, pairs
    for r in ep.values():
        assert int(r["robot_contacts"][-1]) == 0
    d = np.hypot(*(ep[a]["pose"][:, :2] - ep[b]["pose"][:, :2]).T)
    assert float(d.min()) > 0.4  # two hulls of 0.2 m never touch


def test_comms_loss_case_2_still_avoids():
    ep = episode("paper_static", comms_cut=True)
    for a, r in ep.items():
        assert not r["comms"].all() and r["comms"].any()
        assert int(r["collisions"][-1]) == 0, f"{a} collided with the leader link cut"
        lost = ~r["comms"]
        assert r["avoiding"][lost].any(), f"{a} never ran GOACM while the link was down"


def test_expert_beats_apfm_in_paper_static():
    ex, ap = episode("paper_static"), episode("paper_static", "apfm")
    for a in ex:
        p_ex, e_ex = avoidance_path_and_error(ex[a])
        p_ap, e_ap = avoidance_path_and_error(ap[a])
        assert p_ex < p_ap, f"{a}: GOACM path {p_ex:.2f} m >= APFM {p_ap:.2f} m"
        assert e_ex < e_ap, f"{a}: GOACM mean |e_d| {e_ex:.3f} m >= APFM {e_ap:.3f} m"
        assert math.isfinite(p_ex) and math.isfinite(e_ex)
