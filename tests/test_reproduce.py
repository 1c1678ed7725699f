"""Tests of ``formation-marl reproduce`` (formation_marl/evaluation/reproduction.py and
formation_marl/commands/reproduce.py): Table 1 bookkeeping on synthetic records with closed-form
answers, the obstacle attribution of paper_static, argument checking, a short real run into
tmp_path, and (slow) the full default run."""

from __future__ import annotations

import argparse
import dataclasses
import importlib.metadata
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
    compare_reports,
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
ROOT = Path(__file__).resolve().parents[1]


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
    # issue #14 item 2: package versions and the commit in run.json, the report and the data
    import numpy
    import pymunk

    assert run["versions"]["numpy"] == numpy.__version__
    assert run["versions"]["pymunk"] == pymunk.version
    assert set(run["versions"]) >= {"pettingzoo", "gymnasium", "torch", "stable-baselines3",
                                    "matplotlib"}
    assert run["commit"] and data["commit"] == run["commit"]
    assert data["versions"] == run["versions"]
    assert f"numpy {numpy.__version__}" in text and "- code: commit" in text


@pytest.mark.slow
def test_full_default_run(default_reproduction):
    res = default_reproduction  # conftest.py: shared with the expert acceptance tests
    text = _check_report(res.report, PAPER_SCENARIOS)
    figs = res.report.parent / "figures"
    for scen in PAPER_SCENARIOS:
        assert (figs / f"{scen}_expert_trajectories.png").is_file()
        assert (figs / f"{scen}_apfm_trajectories.png").is_file()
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


@pytest.mark.slow
def test_full_default_run_matches_the_committed_snapshot(default_reproduction):
    """docs/reproduction.md is what ``formation-marl reproduce`` gives now, within the stated
    tolerances (issue #14 item 2): drift from a code change or from package versions is caught
    here instead of discovered by a user."""
    snapshot = ROOT / "docs" / "reproduction.md"
    check = compare_reports(default_reproduction.report.read_text(encoding="utf-8"),
                            snapshot.read_text(encoding="utf-8"))
    assert check.n_numbers > 300
    assert check.ok, ("docs/reproduction.md is stale: rerun `formation-marl reproduce` from the "
                      "repository root\n" + check.summary())


_PROGRESS_LINE = re.compile(r"^reproduce: \d+% \(([\d,]+)/([\d,]+) steps\)")


def _progress_steps(lines):
    return [int(m.group(1).replace(",", "")) for ln in lines if (m := _PROGRESS_LINE.match(ln))]


def test_worker_processes_give_the_same_numbers_and_check_passes(tmp_path, capsys):
    """jobs=1 and jobs=2 give the same report (30 steps show it as well as 120 did), the
    jobs=2 run passes ``--check`` against the jobs=1 report, and without a terminal both
    report progress as plain lines (issue #14 item 3: per step in-process)."""
    lines: list[str] = []
    one = reproduce(["paper_shared_obstacle"], episodes=1, table_episodes=1, max_cycles=30,
                    save_timeseries=False, out_dir=tmp_path / "o1", report_dir=tmp_path / "d1",
                    jobs=1, log=lines.append, progress_interval=0.0)
    steps = _progress_steps(lines)
    assert steps == sorted(steps) and steps[-1] == 60
    assert any(0 < k < 30 for k in steps)  # within the first run, not only when it ends
    assert sum("done paper_shared_obstacle/" in ln for ln in lines) == 2
    snapshot = tmp_path / "d1" / "reproduction.md"
    before = snapshot.read_text()
    code = cmd.run(_parse(["--scenarios", "paper_shared_obstacle", "--max-cycles", "30",
                           "--table-episodes", "1", "--no-timeseries", "--jobs", "2",
                           "--out", str(tmp_path / "o2"), "--check", str(snapshot)]))
    out, err = capsys.readouterr()
    assert code == 0, out
    assert "snapshot check: matches" in out
    assert snapshot.read_text() == before  # --check leaves the snapshot alone
    assert _progress_steps(err.splitlines())[-1] == 60  # workers: plain lines on stderr
    two = json.loads((tmp_path / "o2" / "reproduction.json").read_text())
    assert one.data["summaries"] == two["summaries"]

    def body(path):  # without the commit line (others may commit between the two runs)
        return [ln for ln in path.read_text().splitlines() if not ln.startswith("- code: commit")
                and not ln.startswith("Generated by")]

    d2 = tmp_path / "o2" / "report"
    assert body(snapshot) == body(d2 / "reproduction.md")
    assert sorted(p.name for p in (d2 / "figures").iterdir()) == \
        sorted(p.name for p in (tmp_path / "d1" / "figures").iterdir())
    assert not list((tmp_path / "o2" / "runs").rglob("*.npz"))


def test_worker_step_counter_counts_every_step():
    import multiprocessing

    from formation_marl.evaluation import reproduction as rp

    counter = multiprocessing.get_context("spawn").Value("q", 0)
    rp._init_worker(counter)  # noqa: SLF001 - what a worker process runs at start-up
    try:
        job = rp.Job("paper_shared_obstacle", "zero", 2, 0, "", 37, False, 74)
        job = dataclasses.replace(job, out_dir=None)
        _, res, _, _, steps = rp._run_job(job)  # noqa: SLF001
    finally:
        rp._init_worker(None)  # noqa: SLF001
    assert steps == 74 == counter.value == sum(r.n_steps for r in res.records)


def test_progress_lines_without_a_terminal():
    from formation_marl.evaluation import reproduction as rp

    lines: list[str] = []
    p = rp._Progress(200, lines.append, tty=False, interval=0.0)  # noqa: SLF001
    for _ in range(3):
        p.update(50)
    p.run_done("s/expert", 2, 3.2)
    p.set(500)  # clipped to the total
    assert _progress_steps(lines) == [50, 100, 150, 200]
    assert "about" in lines[0] and "left" in lines[0] and "left" not in lines[-1]
    assert "  done s/expert (2 episodes, 3 s)" in lines
    quiet: list[str] = []
    p = rp._Progress(200, quiet.append, tty=False, interval=3600.0)  # noqa: SLF001
    p.update(100)
    assert quiet == []  # at most one line per interval


def test_check_exits_1_and_lists_the_differences(tmp_path, monkeypatch, capsys):
    from formation_marl.evaluation import reproduction as rp

    snap_text = (ROOT / "docs" / "reproduction.md").read_text(encoding="utf-8")
    snapshot = tmp_path / "snap.md"
    snapshot.write_text(snap_text)

    def fake_reproduce(*args, report_dir, **kw):
        report_dir.mkdir(parents=True)
        report = report_dir / "reproduction.md"
        report.write_text(_bump_first_table1_cell(snap_text, 1.10))
        return rp.ReproductionResult(report=report, figures={}, data={}, out_dir=tmp_path,
                                     wall_time_s=1.0, job_times_s={})

    monkeypatch.setattr(rp, "reproduce", fake_reproduce)
    code = cmd.run(_parse(["--out", str(tmp_path / "o"), "--check", str(snapshot), "--quiet"]))
    out = capsys.readouterr().out
    assert code == 1
    assert "1 difference(s)" in out and "rectangle" in out and "GOACM (expert) ours" in out
    with pytest.raises(FileNotFoundError, match="--check"):
        cmd.run(_parse(["--check", str(tmp_path / "none.md")]))


def _bump_first_table1_cell(text: str, factor: float) -> str:
    """The report with the expert's first Table 1 mean (follower_0 / rectangle) times
    ``factor``."""
    row = next(ln for ln in text.splitlines() if ln.startswith("| follower_0 (")
               and "| rectangle (" in ln)
    cells = row.split("|")
    mean = cells[4].split()[0]
    cells[4] = cells[4].replace(mean, f"{float(mean) * factor:.4f}", 1)
    return text.replace(row, "|".join(cells))


def test_compare_reports_tolerances_and_verdicts():
    snap = (ROOT / "docs" / "reproduction.md").read_text(encoding="utf-8")
    same = compare_reports(snap, snap)
    assert same.ok and same.n_numbers > 300
    assert compare_reports(_bump_first_table1_cell(snap, 1.03), snap).ok  # 3 %: version drift
    far = compare_reports(_bump_first_table1_cell(snap, 1.08), snap)
    assert not far.ok and len(far.differences) == 1 and "rectangle" in far.differences[0]
    # a claim's verdict is text: it must match exactly
    flipped = snap.replace("| yes |", "| **no** |", 1)
    assert len(compare_reports(flipped, snap).differences) == 1
    # other settings: not comparable
    other = snap.replace("- episodes per run: 1 (", "- episodes per run: 2 (", 1)
    assert any("settings" in d for d in compare_reports(other, snap).differences)
    cut = snap.split("## All scenarios")[0]
    assert any("All scenarios" in d for d in compare_reports(cut, snap).differences)
    # versions: listed when they differ, as the likely cause of drift
    # (the snapshot's own packages line, written by reproduce since provenance, is dropped)
    base = "\n".join(ln for ln in snap.splitlines() if not ln.startswith("- packages: "))
    v = "- packages: numpy 2.0.0, pymunk 7.0.0"
    a = compare_reports(base + "\n" + v, base + "\n" + v.replace("2.0.0", "1.26.4"))
    assert a.version_changes == ["numpy 1.26.4 -> 2.0.0"]


def test_provenance_is_recorded_and_unknown_outside_a_checkout(tmp_path, monkeypatch):
    from formation_marl.evaluation import provenance as pv
    from formation_marl.evaluation.reproduction import _provenance_lines

    versions = pv.package_versions()
    for name in ("numpy", "pymunk", "pettingzoo", "gymnasium", "torch", "stable-baselines3",
                 "matplotlib"):
        assert versions[name] == importlib.metadata.version(name)
    assert pv.package_versions(("no-such-dist-xyz",))["no-such-dist-xyz"] == pv.NOT_INSTALLED
    monkeypatch.setattr(pv, "_installed_commit", lambda: None)
    assert pv.code_commit({}) == pv.UNKNOWN_COMMIT == "unknown"
    assert pv.code_commit({"commit": "abc1234", "dirty": ["x.py"]}) == "abc1234+dirty"
    lines = _provenance_lines({"commit": "unknown", "git": None, "versions": versions})
    assert lines[0].startswith("- code: commit unknown")
    assert lines[1].startswith("- packages: ") and f"numpy {versions['numpy']}" in lines[1]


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
