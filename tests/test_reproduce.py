"""Tests of ``formation-marl reproduce`` (formation_marl/evaluation/reproduction.py and
formation_marl/commands/reproduce.py): Table 1 bookkeeping on synthetic records with closed-form
answers, the obstacle attribution of paper_static, argument checking, a short real run into
tmp_path, and (slow) the full default run."""

from __future__ import annotations

import argparse
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from formation_marl.commands import reproduce as cmd
from formation_marl.evaluation.metrics import AgentTrace, EpisodeRecord
from formation_marl.evaluation.reproduction import (
    PAPER_SCENARIOS,
    PAPER_TABLE1,
    TABLE1_EPISODES,
    _side_at_closest,
    git_state,
    group_episode_metrics,
    obstacle_groups,
    reproduce,
    scenario_assumptions,
    table1,
    table1_markdown,
)
from formation_marl.evaluation.schema import validate_episode
from formation_marl.sim.scenarios import load_scenario

DT = 0.1


def _trace(n=50, avoid=(10, 20), obstacle=2, collide=(), step_m=0.1, y=0.0) -> AgentTrace:
    """A follower driving along +x at ``step_m`` per step, in formation except while avoiding
    samples ``avoid[0] .. avoid[1]-1`` (distance error 0.3 m there)."""
    t = DT * (np.arange(n) + 1)
    x = step_m * (np.arange(n) + 1)
    pose = np.column_stack([x, np.full(n, y), np.zeros(n)])
    avoiding = np.zeros(n, dtype=bool)
    avoiding[avoid[0]:avoid[1]] = True
    dist = np.where(avoiding, 0.3, 0.0)
    near = np.where(avoiding, obstacle, -1)
    coll = np.zeros(n, dtype=bool)
    for k in collide:
        coll[k] = True
    return AgentTrace(
        time=t, pose=pose, leader_pose=pose + [0.0, 1.0, 0.0], waypoint=pose,
        distance_error=dist, bearing_error=np.zeros(n),
        min_clearance=np.where(avoiding, 0.2, np.inf), collision=coll,
        torque=np.ones((n, 2)), avoiding=avoiding, path_length=x.copy(),
        nearest_obstacle=near, desired_distance=1.2, r_p=0.35, initial_pose=np.zeros(3))


def _record(**kw) -> EpisodeRecord:
    return EpisodeRecord(agents={"follower_0": _trace(**kw)}, dt=DT, seed=0,
                         scenario="synthetic", policies={"follower_0": "x"})


def test_group_metrics_closed_form():
    rec = _record(collide=(14, 15, 30))
    m = group_episode_metrics(rec, "follower_0", [1, 2])
    # segment: steps 10..19 avoiding, regained at sample 20 (hold 1 s within the 5 s episode);
    # path from the state before step 10 (x = 1.0) to sample 20 (x = 2.1)
    assert m["n_segments"] == 1
    assert m["path_length_m"] == pytest.approx(1.1)
    assert m["regained"] is True
    assert m["regain_time_s"] == pytest.approx(DT)
    # 11 samples (10..20), 10 of them with distance error 0.3 m
    assert m["distance_error_rms_m"] == pytest.approx(0.3 * math.sqrt(10 / 11))
    assert m["bearing_error_rms_rad"] == pytest.approx(0.0)
    assert m["min_clearance_m"] == pytest.approx(0.2)
    assert m["control_effort_N2m2s"] == pytest.approx(11 * 2 * DT)
    # one contact begins (14-15) while obstacle 2 is nearest; the one at 30 has no obstacle
    assert m["collisions"] == 1
    other = group_episode_metrics(rec, "follower_0", [0])
    assert other["n_segments"] == 0 and other["path_length_m"] is None
    assert other["collisions"] == 0


def test_table1_rows_put_paper_numbers_beside_ours():
    recs = {"expert": [_record(), _record(step_m=0.2)], "apfm": [_record(avoid=(10, 30))]}
    groups = {"follower_0": {"rectangle": (0,), "circles": (1, 2)}}
    rows = table1(recs, groups)
    assert [(r["follower"], r["column"]) for r in rows] == list(PAPER_TABLE1)
    circ = next(r for r in rows if r["follower"] == "follower_0" and r["column"] == "circles")
    assert circ["paper"] == {"expert": 1.0695, "apfm": 2.19}
    # expert: 1.1 m and 2.2 m -> mean 1.65; apfm: steps 10..29, regained at 30 -> 2.1 m
    assert circ["ours"]["expert"]["path_length_m"]["mean"] == pytest.approx(1.65)
    assert circ["ours"]["expert"]["path_length_m"]["n"] == 2
    assert circ["ours"]["apfm"]["path_length_m"]["mean"] == pytest.approx(2.1)
    rect = next(r for r in rows if r["follower"] == "follower_0" and r["column"] == "rectangle")
    assert rect["ours"]["expert"]["path_length_m"]["mean"] is None
    assert rect["avoided_frac"]["expert"] == 0.0
    # follower_1 is not in the records / groups: no ids, nothing computed
    f1 = [r for r in rows if r["follower"] == "follower_1"]
    assert all(r["obstacle_ids"] == [] for r in f1)
    md = table1_markdown(rows)
    line = next(ln for ln in md.splitlines() if "circles (1,2)" in ln)
    cells = [c.strip() for c in line.strip("|").split("|")]
    assert cells[2:4] == ["1.0695", "1.6500 [1.1000, 2.2000]"]
    assert cells[4:6] == ["2.1900", "2.1000"]
    assert cells[6] == "1.1205"          # paper's APFM - GOACM
    assert cells[7] == "0.4500"          # ours
    assert "3.9344" in md and "2.3481" in md and "2.6354" in md


def test_obstacle_groups_of_paper_static_match_the_text():
    # Section 5.1: follower 1 meets a rectangle and a two-circle cluster, follower 2 a
    # rectangle and a circle (ids = order in paper_static.yaml)
    groups = obstacle_groups(load_scenario("paper_static"))
    assert groups == {"follower_0": {"rectangle": (0,), "circles": (1, 2)},
                      "follower_1": {"rectangle": (3,), "circles": (4,)}}


def test_pass_side_geometry():
    rec = _record(n=100, avoid=(0, 0))
    for y_ob, side in ((-1.0, "left"), (1.0, "right")):
        rec.obstacles = [{"id": 0, "shape": "circle", "radius": 0.2, "static": True,
                          "poses": np.array([[5.0, y_ob, 0.0]])}]
        assert _side_at_closest(rec, "follower_0", 0) == side
    assert _side_at_closest(rec, "follower_0", 7) is None


def test_assumptions_come_from_the_yaml_header():
    text = scenario_assumptions("paper_static")
    assert text is not None and text.startswith("Assumed")
    assert "rectangle" in text
    assert scenario_assumptions("no_such_scenario") is None


@pytest.mark.parametrize("kwargs, field", [
    ({"scenarios": ["nope"]}, "scenarios"),
    ({"scenarios": []}, "scenarios"),
    ({"scenarios": ["paper_static", "paper_static"]}, "scenarios"),
    ({"episodes": 0}, "episodes"),
    ({"table_episodes": 0}, "table_episodes"),
    ({"seed": -1}, "seed"),
    ({"max_cycles": 0}, "max_cycles"),
    ({"jobs": 0}, "jobs"),
    ({"policies": ["nope"]}, "policies"),
])
def test_bad_arguments_name_the_field(tmp_path, kwargs, field):
    scen = kwargs.pop("scenarios", ["paper_static"])
    with pytest.raises(ValueError, match=field):
        reproduce(scen, out_dir=tmp_path / "o", report_dir=tmp_path / "d", quiet=True, **kwargs)
    assert not (tmp_path / "d" / "reproduction.md").exists()


def _parse(argv):
    p = argparse.ArgumentParser()
    cmd.add_arguments(p)
    return p.parse_args(argv)


def test_command_defaults_and_command_line():
    a = _parse([])
    assert a.scenarios is None and a.episodes == 1 and a.seed == 0
    assert a.table_episodes == cmd.TABLE1_EPISODES == TABLE1_EPISODES == 10
    assert a.out == Path("out/reproduce") and a.report_dir == Path("docs")
    assert cmd.command_line(a) == "formation-marl reproduce"
    a = _parse(["--scenarios", "paper_static", "--seed", "4", "--jobs", "2"])
    assert cmd.command_line(a) == "formation-marl reproduce --scenarios paper_static --seed 4"
    assert tuple(cmd._DEFAULT_SCENARIOS) == PAPER_SCENARIOS
    with pytest.raises(ValueError, match="--episodes"):
        cmd.run(_parse(["--episodes", "0"]))


def _check_report(report: Path, scenarios):
    text = report.read_text(encoding="utf-8")
    assert "nan" not in text.lower().replace("nance", "")
    # every image link resolves to a written PNG
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert links
    for link in links:
        p = report.parent / link
        assert p.is_file() and p.stat().st_size > 1000, link
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    for scen in scenarios:
        assert f"### {scen}" in text
    assert "## Differences from the paper" in text
    return text


def test_short_run_writes_report_figures_and_table(tmp_path):
    out, docs = tmp_path / "out", tmp_path / "docs"
    args = _parse(["--scenarios", "paper_static", "--max-cycles", "450", "--table-episodes",
                   "1", "--out", str(out), "--report-dir", str(docs), "--jobs", "1",
                   "--quiet"])
    assert cmd.run(args) == 0
    text = _check_report(docs / "reproduction.md", ["paper_static"])
    # Table 1: each paper number sits in the row of its follower / obstacle, beside our cell
    table = text.split("## Table 1")[1].split("\n\n")[2]
    for (agent, column), paper in PAPER_TABLE1.items():
        row = next(ln for ln in table.splitlines() if ln.startswith(f"| {agent}")
                   and f"| {column} (" in ln)
        cells = [c.strip() for c in row.strip("|").split("|")]
        assert cells[2] == f"{paper['expert']:.4f}" and cells[4] == f"{paper['apfm']:.4f}"
    # in 9 s both followers have met their rectangle (t ~ 9 s / 14 s nominal: at least one)
    data = json.loads((out / "reproduction.json").read_text())
    rect0 = next(r for r in data["table1"] if r["follower"] == "follower_0"
                 and r["column"] == "rectangle")
    assert rect0["ours"]["expert"]["path_length_m"]["mean"] > 0.3
    assert "--max-cycles 450" in text and "Shortened episodes" in text
    # raw outputs: schema-valid episode JSON per policy, the resolved config, run.json
    for pol in ("expert", "apfm"):
        doc = json.loads((out / "runs" / "paper_static" / pol / "episode_0000.json").read_text())
        validate_episode(doc)
        assert doc["policies"] == {"follower_0": pol, "follower_1": pol}
    cfg = load_scenario(out / "configs" / "paper_static.yaml")
    assert cfg.max_cycles == 450
    run = json.loads((out / "run.json").read_text())
    assert run["wall_time_s"] > 0 and set(run["job_wall_time_s"]) == {
        "paper_static/expert", "paper_static/apfm"}


@pytest.mark.slow
def test_full_default_run(tmp_path):
    res = reproduce(out_dir=tmp_path / "out", report_dir=tmp_path / "docs", quiet=True)
    text = _check_report(res.report, PAPER_SCENARIOS)
    for scen in PAPER_SCENARIOS:
        assert (tmp_path / "docs" / "figures" / f"{scen}_expert_trajectories.png").is_file()
        assert (tmp_path / "docs" / "figures" / f"{scen}_apfm_trajectories.png").is_file()
    rows = res.data["table1"]
    # every Table 1 cell of the expert has a value (the group was avoided in at least one of
    # the TABLE1_EPISODES episodes; with the disturbance a follower can be off its path and
    # miss one)
    for r in rows:
        ci = r["ours"]["expert"]["path_length_m"]
        assert 1 <= ci["n"] <= TABLE1_EPISODES and ci["mean"] > 0, (r["follower"], r["column"])
        assert len(r["episodes"]["expert"]) == TABLE1_EPISODES
    assert "Shortened episodes" not in text
    json.dumps(res.data, allow_nan=False, default=str)


def test_worker_processes_give_the_same_numbers(tmp_path):
    kw = {"episodes": 1, "table_episodes": 1, "max_cycles": 120, "quiet": True,
          "save_timeseries": False}
    one = reproduce(["paper_shared_obstacle"], out_dir=tmp_path / "o1",
                    report_dir=tmp_path / "d1", jobs=1, **kw)
    two = reproduce(["paper_shared_obstacle"], out_dir=tmp_path / "o2",
                    report_dir=tmp_path / "d2", jobs=2, **kw)
    assert one.data["summaries"] == two.data["summaries"]
    def body(d):  # without the commit line (others may commit between the two runs)
        text = (tmp_path / d / "reproduction.md").read_text()
        return [ln for ln in text.splitlines() if not ln.startswith("- code: commit")]

    assert body("d1") == body("d2")
    assert sorted(p.name for p in (tmp_path / "d2" / "figures").iterdir()) == \
        sorted(p.name for p in (tmp_path / "d1" / "figures").iterdir())
    assert not list((tmp_path / "o2" / "runs").rglob("*.npz"))


def test_git_state_outside_a_checkout_is_none(tmp_path):
    assert git_state(tmp_path) is None


def test_randomness_sources_follow_the_config():
    from formation_marl.evaluation.reproduction import _randomness_sources

    assert _randomness_sources(load_scenario("experiment_static")) == []
    src = _randomness_sources(load_scenario("paper_static"))
    assert src == ["uniform input disturbance |tau_d| <= 3 N m"]
    noisy = load_scenario("experiment_static", **{"sensor.noise_std": 0.01})
    assert _randomness_sources(noisy) == ["range noise 0.01 m"]


def test_merged_segments_flag_one_segment_over_two_columns():
    from formation_marl.evaluation.reproduction import merged_segments

    groups = {"follower_0": {"rectangle": (0,), "circles": (1,)}}
    # avoiding 10..29 without regaining: nearest obstacle 0 (clearance 0.2 < r_p) then 1
    tr = _trace(n=60, avoid=(10, 30), obstacle=0)
    tr.nearest_obstacle[20:30] = 1
    merged = EpisodeRecord(agents={"follower_0": tr}, dt=DT)
    single = _record(n=60)
    out = merged_segments({"expert": [merged, single], "apfm": [single]}, groups)
    assert out == {("expert", "follower_0"): (1, 2, ["circles", "rectangle"])}
