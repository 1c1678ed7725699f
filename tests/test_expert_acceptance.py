"""Closed-loop acceptance of the ``expert`` policy (issue #4) in the packaged scenarios.

Every number here comes from the SAME code as the reproduction report (``formation-marl
reproduce``, ``docs/reproduction.md``): episodes are played with
:func:`formation_marl.evaluation.runner.run_episode`, per-follower numbers come from
:func:`formation_marl.evaluation.metrics.agent_metrics` with ``DEFAULT_THRESHOLDS`` (in formation:
``|distance error| < 5 % of l`` and ``|bearing error| < 0.1 rad``, held 1 s, not avoiding) and
the Table 1 cells from :func:`formation_marl.evaluation.reproduction.table1` over
:func:`~formation_marl.evaluation.reproduction.obstacle_groups` -- with the seeds ``reproduce``
uses (``paper_static``: seeds 0-9, ``TABLE1_EPISODES``; every other scenario: seed 0). No
metric is re-implemented here.

Criteria:

* zero collisions in every paper scenario and both experiment-scale scenarios;
* trajectory and velocity tracking errors (eqs. 24, 34) converge after the obstacles
  (``FINAL_S``, thresholds below; Figs. 12-15);
* formation regained within ``REGAIN_TIME_S`` after the follower's last avoidance step
  (``regain_time_s`` of ``agent_metrics``);
* Table 1 (``paper_static``), in each of the four cells (follower_0 / follower_1 x rectangle /
  circles): the expert's mean avoidance path is shorter than APFM's, and its RMS distance and
  RMS bearing errors during those avoidance segments are smaller;
* ``paper_shared_obstacle``: the followers choose opposite intersections (Section 3.1.4) and do
  not touch each other;
* leader link cut (Case 2) over the rectangles of ``paper_static``: no collision, and GOACM ran
  while the link was down.

The Table 1 episodes and the first episode of every other scenario come from the session's one
full default reproduction (``default_reproduction`` in conftest.py, shared with
tests/test_reproduce.py); only the runs the report does not play (the leader link cut, and
paper_shared_obstacle again with the expert's intersection choices recorded) run here, on up
to 2 worker processes.
"""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from formation_marl.evaluation.metrics import DEFAULT_THRESHOLDS, agent_metrics
from formation_marl.evaluation.reproduction import TABLE1_EPISODES, obstacle_groups, table1
from formation_marl.sim.scenarios import load_scenario

pytestmark = pytest.mark.slow

#: Seconds within which the formation must be regained after the last avoidance step.
REGAIN_TIME_S = 10.0

PAPER = ("paper_static", "paper_dynamic", "paper_dynamic_maneuver", "paper_shared_obstacle")
EXPERIMENT = ("experiment_static", "experiment_dynamic")
#: ``formation-marl reproduce`` defaults: TABLE1_EPISODES Table 1 episodes (seeds 0-9), 1 elsewhere.
TABLE1_SEEDS = tuple(range(TABLE1_EPISODES))

#: Leader link of both followers cut from 5 s to 20 s: over the rectangles of paper_static.
COMMS_CUT = (("comms.loss_start_s", 5.0), ("comms.loss_end_s", 20.0),
             ("comms.loss_followers", ("follower_0", "follower_1")))


class _RecordingTeam:
    """Wraps a team; keeps each step's ``diagnostics()[agent]["intersection"]``."""

    def __init__(self, team) -> None:
        self.team = team
        self.intersections: dict[str, list] = {}

    def reset(self, seed=None) -> None:
        self.team.reset(seed)
        self.intersections = {}

    def act(self, observations, infos=None):
        return self.team.act(observations, infos)

    def diagnostics(self):
        d = self.team.diagnostics()
        for a, v in d.items():
            self.intersections.setdefault(a, []).append(v.get("intersection"))
        return d


def _run(job):
    """Worker: one episode -> (job, EpisodeRecord, per-agent intersection choices)."""
    from formation_marl.envs.formation_v0 import parallel_env
    from formation_marl.evaluation.runner import build_team, run_episode

    scenario, policy, seed, overrides = job
    env = parallel_env(scenario=scenario,
                       **{k: list(v) if isinstance(v, tuple) else v for k, v in overrides})
    try:
        team = _RecordingTeam(build_team(env, {a: policy for a in env.possible_agents}))
        rec = run_episode(env, team, seed, policy_names={a: policy for a in env.possible_agents},
                          scenario_name=scenario)
    finally:
        env.close()
    return job, rec, team.intersections


JOBS = ([("paper_static", p, s, ()) for p in ("expert", "apfm") for s in TABLE1_SEEDS]
        + [(s, "expert", 0, ()) for s in PAPER[1:] + EXPERIMENT]
        + [("paper_static", "expert", 0, COMMS_CUT)])
#: the jobs played here; every other job's episode comes from the default reproduction
OWN_JOBS = (("paper_shared_obstacle", "expert", 0, ()), ("paper_static", "expert", 0, COMMS_CUT))


@pytest.fixture(scope="module")
def runs(default_reproduction):
    """``(scenario, policy, seed, overrides) -> (EpisodeRecord, intersections)`` (intersections
    recorded for :data:`OWN_JOBS` only)."""
    shared = {(scen, pol, rec.seed, ()): (rec, {})
              for scen, by_pol in default_reproduction.records.items()
              for pol, recs in by_pol.items() for rec in recs}
    workers = min(2, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 1)
    if workers > 1 and "fork" in multiprocessing.get_all_start_methods():
        with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("fork")) as ex:
            own = list(ex.map(_run, OWN_JOBS))
    else:
        own = [_run(j) for j in OWN_JOBS]
    for job, rec, inter in own:
        if job in shared:  # the same episode played outside reproduce is the same episode
            for a, tr in rec.agents.items():
                np.testing.assert_array_equal(tr.pose, shared[job][0].agents[a].pose)
        shared[job] = (rec, inter)
    missing = [j for j in JOBS if j not in shared]
    assert not missing, f"the default reproduction did not play {missing}"
    return shared


def _expert_records(runs, scenario):
    seeds = TABLE1_SEEDS if scenario == "paper_static" else (0,)
    return [runs[(scenario, "expert", s, ())][0] for s in seeds]


@pytest.mark.parametrize("scenario", PAPER + EXPERIMENT)
def test_expert_has_no_collision(runs, scenario):
    for rec in _expert_records(runs, scenario):
        for a, tr in rec.agents.items():
            m = agent_metrics(tr, rec.dt, DEFAULT_THRESHOLDS)
            assert m["n_avoidance_segments"] > 0, (
                f"{scenario} seed {rec.seed}: {a} never avoided (placement?)")
            assert m["collisions"] == 0, (
                f"{scenario} seed {rec.seed}: {a} collided {m['collisions']} times "
                f"(min clearance {m['min_clearance_m']:.3f} m)")


@pytest.mark.parametrize("scenario", PAPER + EXPERIMENT)
def test_expert_regains_formation_after_the_last_obstacle(runs, scenario):
    for rec in _expert_records(runs, scenario):
        for a, tr in rec.agents.items():
            m = agent_metrics(tr, rec.dt, DEFAULT_THRESHOLDS)
            t = m["regain_time_s"]
            assert m["regained"] and t is not None and t <= REGAIN_TIME_S, (
                f"{scenario} seed {rec.seed}: {a} regained the formation "
                f"{'never' if t is None else f'after {t:.2f} s'} after its last avoidance "
                f"step (limit {REGAIN_TIME_S} s)")


TABLE1_CELLS = [(a, c) for a in ("follower_0", "follower_1") for c in ("rectangle", "circles")]


@pytest.fixture(scope="module")
def table1_rows(runs):
    recs = {p: [runs[("paper_static", p, s, ())][0] for s in TABLE1_SEEDS]
            for p in ("expert", "apfm")}
    rows = table1(recs, obstacle_groups(load_scenario("paper_static")))
    return {(r["follower"], r["column"]): r for r in rows}


def _cell(row, policy, metric):
    return row["ours"][policy][metric]["mean"]


@pytest.mark.parametrize("metric", ["path_length_m", "distance_error_rms_m",
                                    "bearing_error_rms_rad"])
@pytest.mark.parametrize("cell", TABLE1_CELLS, ids=lambda c: f"{c[0]}-{c[1]}")
def test_table1_expert_beats_apfm(table1_rows, cell, metric):
    row = table1_rows[cell]
    ex, ap = _cell(row, "expert", metric), _cell(row, "apfm", metric)
    assert ex is not None, (f"{cell}: the expert has no avoidance segment attributed to this "
                            f"obstacle group (avoided fraction {row['avoided_frac']['expert']})")
    assert ap is not None, (f"{cell}: APFM has no avoidance segment attributed to this "
                            f"obstacle group (avoided fraction {row['avoided_frac']['apfm']})")
    assert ex < ap, f"{cell} {metric}: expert {ex:.3f} >= APFM {ap:.3f}"


def test_shared_obstacle_opposite_intersections_and_no_contact(runs):
    rec, inter = runs[("paper_shared_obstacle", "expert", 0, ())]
    a, b = "follower_0", "follower_1"
    both = [k for k, (x, y) in enumerate(zip(inter[a], inter[b], strict=True))
            if x is not None and y is not None]
    assert both, "the two followers never avoided at the same time"
    pairs = {(inter[a][k], inter[b][k]) for k in both}
    assert pairs <= {("first", "last"), ("last", "first")}, pairs
    for name, tr in rec.agents.items():
        assert agent_metrics(tr, rec.dt)["collisions"] == 0, f"{name} had a contact"
    body = 2 * 0.2  # two 0.2 m hulls (paper_shared_obstacle robot.body_radius)
    gap = np.hypot(*(rec.agents[a].pose[:, :2] - rec.agents[b].pose[:, :2]).T)
    assert float(gap.min()) > body, f"followers came {gap.min():.3f} m close"


def test_comms_loss_case_2_still_avoids(runs):
    rec, _ = runs[("paper_static", "expert", 0, COMMS_CUT)]
    for a, tr in rec.agents.items():
        assert tr.comms is not None and not tr.comms.all() and tr.comms.any()
        m = agent_metrics(tr, rec.dt)
        assert m["collisions"] == 0, f"{a} collided with the leader link cut"
        assert tr.avoiding[~tr.comms].any(), f"{a} never ran GOACM while the link was down"


#: Tracking-error convergence (Figs. 12-15, 22-25, 32-35, 37-40) over the last FINAL_S seconds.
FINAL_S = 5.0
#: |(x_E, y_E)| of eq. (24) after convergence, m (the 5 % of l formation tolerance is stricter
#: for the paper robot: 0.06 m) and as a fraction of its peak during the episode.
POS_FINAL_RMS_M, POS_FINAL_FRAC = 0.1, 0.1
#: |theta_E| after convergence, rad (paper-scale scenarios; see the test docstring).
HEADING_FINAL_MAX_RAD = 0.15
#: |E_c| (34) after convergence, rad/s: without disturbance it vanishes; with the paper's
#: |tau_d| <= 3 N m (about 30x the nominal torque, drawn every control period) it stays at the
#: noise floor (~1.7 rad/s, docs/controllers.md) and must not grow.
VEL_FINAL_RMS_CLEAN, VEL_FINAL_RMS_NOISY, VEL_NOT_GROWING = 0.05, 2.5, 1.1


@pytest.mark.parametrize("scenario", PAPER + EXPERIMENT)
def test_expert_tracking_and_velocity_errors_converge(runs, scenario):
    """The expert's own E_q (24) and E_c (34) settle after the obstacles, as in Figs. 12-15.

    theta_E is checked in the paper-scale scenarios only: eq. (8) sets the waypoint heading to
    the leader's, which a follower holding its position cannot also match while the leader
    turns with |l w| comparable to v (the Section 6 leader crawls at 0.02 m/s, so there the
    follower's heading follows the waypoint's direction of travel instead; its position error
    still converges, asserted below)."""
    noisy = load_scenario(scenario).disturbance.max_torque > 0
    for rec in _expert_records(runs, scenario):
        for a, tr in rec.agents.items():
            t = np.asarray(tr.time)
            E = np.asarray(tr.tracking_error, dtype=float)
            C = np.asarray(tr.velocity_error, dtype=float)
            assert E.shape == (len(t), 3) and C.shape == (len(t), 2)
            final = t >= t[-1] - FINAL_S
            pos = np.hypot(E[:, 0], E[:, 1])
            pos_rms = float(np.sqrt(np.mean(pos[final] ** 2)))
            where = f"{scenario} seed {rec.seed} {a}"
            assert pos_rms < POS_FINAL_RMS_M and pos_rms < POS_FINAL_FRAC * pos.max(), (
                f"{where}: final |E_q| RMS {pos_rms:.3f} m (peak {pos.max():.3f} m)")
            if scenario in PAPER:
                th = float(np.max(np.abs(E[final, 2])))
                assert th < HEADING_FINAL_MAX_RAD, f"{where}: final |theta_E| up to {th:.3f}"
            vel = np.sum(C ** 2, axis=1)
            v_final = float(np.sqrt(np.mean(vel[final])))
            v_all = float(np.sqrt(np.mean(vel)))
            if noisy:
                assert v_final < VEL_FINAL_RMS_NOISY and v_final <= VEL_NOT_GROWING * v_all, (
                    f"{where}: final |E_c| RMS {v_final:.3f} rad/s (episode {v_all:.3f})")
            else:
                assert v_final < VEL_FINAL_RMS_CLEAN and v_final < 0.25 * v_all, (
                    f"{where}: final |E_c| RMS {v_final:.4f} rad/s (episode {v_all:.4f})")
