"""Leaderboard: task files, statistics, entries and policy specs, scoring, faults, references.

The end-to-end runs (CLI, --jobs, HTML in a browser) are in ``test_leaderboard_e2e.py``.
"""

from __future__ import annotations

import json
import math
import os
import re
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from formation_marl.configio import ConfigError
from formation_marl.leaderboard import stats
from formation_marl.leaderboard.entries import BUILTIN_ENTRIES, Entry, load_entries, parse_entry
from formation_marl.leaderboard.io import atomic_write_text
from formation_marl.leaderboard.runner import Job, play_job
from formation_marl.leaderboard.tasks import (
    MIN_PROCEDURAL_SEEDS,
    list_tasks,
    load_task,
    task_hash,
    world_config,
    write_references,
)

TASK_NAMES = list_tasks()


def write_task(path: Path, body: str) -> Path:
    path.write_text(textwrap.dedent(body), encoding="utf-8")
    return path


# --------------------------------------------------------------------------- task files
def test_the_issue_s_task_suite_is_packaged():
    for name in ("paper_static", "paper_dynamic", "clutter_wedge2", "clutter_line4",
                 "clutter_column3", "crossing_movers", "noisy_sensors", "comms_loss"):
        assert name in TASK_NAMES


@pytest.mark.parametrize("name", TASK_NAMES)
def test_packaged_task_files_validate(name):
    task = load_task(name)
    assert task.id == f"formation_v0/{name}"
    assert load_task(task.id) == task
    assert task.env == "formation_v0" and task.version >= 1 and task.description
    if task.procedural:
        assert len(task.eval_seeds) >= MIN_PROCEDURAL_SEEDS
    assert not any(s in task.train_seeds for s in task.eval_seeds)
    # references are measured on exactly these seeds, on this version of the task
    refs = task.references
    assert refs is not None, f"{name}: run 'formation-marl leaderboard references'"
    assert len(refs.random.scores) == len(refs.expert.scores) == len(task.eval_seeds)
    assert refs.expert.mean > refs.random.mean
    assert refs.task_hash == task_hash(task), f"{name}: references are stale"
    assert refs.commit and refs.date and refs.random.policy == "random"
    assert refs.expert.policy == "expert"
    # the world of every listed seed can be built (the first one at least here)
    cfg = world_config(task, task.eval_seeds[0])
    assert cfg.max_cycles == task.max_cycles


def test_procedural_worlds_follow_the_seed():
    task = load_task("clutter_wedge2")
    a, b = task.eval_seeds[:2]
    assert world_config(task, a) == world_config(task, a)
    assert world_config(task, a).obstacles != world_config(task, b).obstacles
    fixed = load_task("paper_static")
    assert world_config(fixed, fixed.eval_seeds[0]) == world_config(fixed, fixed.eval_seeds[1])


def test_task_hash_tracks_the_content(tmp_path):
    base = """\
        name: t
        scenario: paper_dynamic
        max_cycles: 50
        eval_seeds: [10, 11]
        train_seeds: {start: 0, stop: 10}
        """
    h1 = task_hash(load_task(write_task(tmp_path / "t.yaml", base)))
    assert h1.startswith("sha256:") and len(h1) == 71
    # the description does not change the content; the episode length does
    d = tmp_path / "d"
    d.mkdir()
    same = task_hash(load_task(write_task(d / "t.yaml", base + 'description: "x"\n')))
    assert same == h1
    longer = task_hash(load_task(write_task(d / "t.yaml", base.replace("50", "60"))))
    assert longer != h1
    world = task_hash(load_task(write_task(
        d / "t.yaml", base + "overrides: {sensor.noise_std: 0.01}\n")))
    assert world != h1


@pytest.mark.parametrize("patch, message", [
    ("name: T", r"name: 'T' must match"),
    ("env: formation", r"env: 'formation' must be NAME_vN"),
    ("max_cycles: 0", r"max_cycles: 0 is outside the allowed range \[1, inf\]"),
    ("eval_seeds: []", r"eval_seeds: empty"),
    ("eval_seeds: [10, 10]", r"eval_seeds: \[10\] appear more than once"),
    ("eval_seeds: [-1]", r"eval_seeds\[0\]: -1 is outside the allowed range"),
    ("eval_seeds: [5, 20]", r"train_seeds: \[0, 10\) contains evaluation seeds \[5\]"),
    ("train_seeds: {start: 5, stop: 5}", r"stop: 5 must be > start 5"),
    ("procedural: true", r"procedural task \(procedural: true\) needs at >= 50 seeds"),
    ("metrics: {score: return}", r"score: 'return' is not one of \['formation_score'\]"),
    ("metrics: {distance_frac: 0}", r"distance_frac: 0.0 is outside the allowed range"),
    ("colour: red", r"unknown key\(s\) \['colour'\]"),
    ("version: 0", r"version: 0 is outside the allowed range"),
])
def test_bad_task_files_name_the_field(tmp_path, patch, message):
    lines = {"name": "name: bad", "scenario": "scenario: paper_dynamic",
             "max_cycles": "max_cycles: 50", "eval_seeds": "eval_seeds: [10, 11]",
             "train_seeds": "train_seeds: {start: 0, stop: 10}"}
    key = patch.split(":", 1)[0]
    lines[key] = patch
    name = "T" if key == "name" else "bad"
    path = write_task(tmp_path / f"{name}.yaml", "\n".join(lines.values()) + "\n")
    with pytest.raises(ConfigError, match=message) as err:
        load_task(path)
    assert str(path) in str(err.value)


def test_name_must_match_file_and_unknown_task_is_clear(tmp_path):
    path = write_task(tmp_path / "other.yaml", """\
        name: mine
        scenario: paper_dynamic
        max_cycles: 50
        eval_seeds: [10]
        train_seeds: {start: 0, stop: 10}
        """)
    with pytest.raises(ConfigError, match="name: 'mine' must equal the file name 'other'"):
        load_task(path)
    with pytest.raises(ConfigError, match=r"task 'nope' is unknown; available: \[.*clutter"):
        load_task("nope")
    with pytest.raises(ConfigError, match="for formation_v0"):
        load_task("formation_v1/paper_static")


def test_bad_scenario_or_override_is_a_clear_error(tmp_path):
    path = write_task(tmp_path / "t.yaml", """\
        name: t
        scenario: paper_dynamic
        overrides: {sensor.n_rayz: 3}
        max_cycles: 50
        eval_seeds: [10]
        train_seeds: {start: 0, stop: 10}
        """)
    with pytest.raises(ConfigError, match=r"task formation_v0/t: .*n_rayz"):
        task_hash(load_task(path))


def test_unregistered_env_version_is_a_clear_error(tmp_path):
    from formation_marl.leaderboard.tasks import env_registry_id

    assert env_registry_id("formation_v0") == "formation_marl/formation-v0"
    with pytest.raises(ConfigError, match=r"formation_v1.*not registered with PettingZoo; "
                                          r"registered: \['formation_marl/formation-v0'\]"):
        env_registry_id("formation_v1")


def test_write_references_keeps_the_file_and_replaces_the_block(tmp_path):
    from formation_marl.leaderboard.tasks import References, ReferenceScores

    path = write_task(tmp_path / "t.yaml", """\
        # my comment stays
        name: t
        scenario: paper_dynamic
        max_cycles: 50
        eval_seeds: [10, 11]
        train_seeds: {start: 0, stop: 10}
        """)
    task = load_task(path)
    refs = References(random=ReferenceScores("random", 0.15, (0.1, 0.2)),
                      expert=ReferenceScores("expert", 0.7, (0.6, 0.8)),
                      task_hash=task_hash(task), commit="abc", date="2025-01-01T00:00:00Z",
                      package_version="0.1.0")
    again = write_references(path, refs)
    assert again.references == refs
    text = path.read_text()
    assert text.startswith("# my comment stays\n")
    refs2 = References(random=refs.random, expert=ReferenceScores("expert", 0.9, (0.9, 0.9)),
                       task_hash=refs.task_hash, commit="def", date=refs.date,
                       package_version="0.1.0")
    write_references(path, refs2)
    assert load_task(path).references == refs2
    lines = path.read_text().splitlines()
    assert sum(line.startswith("references:") for line in lines) == 1
    assert sum(line.startswith("# references: written by") for line in lines) == 1
    assert again.normalise(0.15) == 0.0 and again.normalise(0.7) == pytest.approx(1.0)
    # references with the wrong number of scores are rejected
    bad = path.read_text().replace("scores: [0.9, 0.9]", "scores: [0.9]").replace(
        "mean: 0.9\n", "mean: 0.9\n", 1)
    path.write_text(bad)
    with pytest.raises(ConfigError, match=r"references.expert.scores: 1 scores for 2"):
        load_task(path)


# --------------------------------------------------------------------------- statistics
def test_constant_scores_give_zero_width_intervals():
    samples = [np.full(50, 0.7), np.full(20, 0.7), np.full(3, 0.7)]
    for statistic in ("iqm", "mean"):
        iv = stats.interval(samples, statistic, n_resamples=500)
        assert iv.value == pytest.approx(0.7)
        assert iv.high - iv.low == 0.0
        assert iv.low == pytest.approx(0.7)


def test_disjoint_scores_give_probability_of_improvement_one():
    rng = np.random.default_rng(1)
    better = [1.0 + rng.random(30), 2.0 + rng.random(10)]
    worse = [rng.random(25), 1.0 + rng.random(12)]
    p = stats.probability_of_improvement(better, worse, n_resamples=500)
    assert (p.value, p.low, p.high) == (1.0, 1.0, 1.0)
    q = stats.probability_of_improvement(worse, better, n_resamples=500)
    assert (q.value, q.low, q.high) == (0.0, 0.0, 0.0)
    # identical distributions: every pair ties -> 1/2
    same = stats.probability_of_improvement([np.ones(5)], [np.ones(7)], n_resamples=100)
    assert same.value == 0.5


def test_probability_of_improvement_is_the_mann_whitney_fraction():
    x, y = [np.array([1.0, 2.0, 3.0])], [np.array([2.0, 0.0])]
    # pairs x > y: (1,0) (2,0) (3,2) (3,0) = 4, ties (2,2) = 1 -> (4 + 0.5) / 6
    assert stats.probability_of_improvement(x, y, n_resamples=50).value == pytest.approx(
        4.5 / 6)


def test_iqm_and_mean_closed_forms_and_equal_task_weights():
    a = np.arange(8, dtype=float)  # IQM of 0..7: mean of 2..5 = 3.5
    assert stats.iqm([a]) == pytest.approx(3.5)
    from scipy.stats import trim_mean

    b = np.linspace(10, 20, 4)
    # equal counts: rliable's IQM of the flattened matrix
    assert stats.iqm([a[:4], b]) == pytest.approx(trim_mean(np.r_[a[:4], b], 0.25))
    # unequal counts: each task weighs the same (the short task repeated)
    assert stats.iqm([a, b]) == pytest.approx(trim_mean(np.r_[a, np.repeat(b, 2)], 0.25))
    assert stats.mean_of_task_means([a, b]) == pytest.approx((3.5 + 15.0) / 2)
    iv = stats.interval([a, b], "mean", n_resamples=300)
    assert iv.low < iv.value < iv.high


def test_intervals_are_seeded_and_shrink_with_more_data():
    rng = np.random.default_rng(0)
    small = [rng.normal(size=10), rng.normal(size=10)]
    big = [rng.normal(size=400), rng.normal(size=400)]
    a = stats.interval(small, n_resamples=400, seed=3)
    assert a == stats.interval(small, n_resamples=400, seed=3)
    b = stats.interval(big, n_resamples=400, seed=3)
    assert (b.high - b.low) < (a.high - a.low)
    one = stats.interval([np.array([0.4])], "mean")
    assert one.value == 0.4 and one.low is None and one.high is None


def test_performance_profile_counts_scores_above_tau():
    frac, lo, hi = stats.performance_profile([np.array([0.0, 0.5, 1.0, 1.5])],
                                             [-1.0, 0.25, 1.0, 2.0], n_resamples=200)
    assert frac.tolist() == [1.0, 0.75, 0.25, 0.0]
    assert np.all(lo <= frac) and np.all(frac <= hi)
    # tasks weigh equally
    frac2, _, _ = stats.performance_profile([np.zeros(10), np.ones(2)], [0.5],
                                            n_resamples=50)
    assert frac2.tolist() == [0.5]


@pytest.mark.parametrize("bad, message", [
    ([[]], "a task with no scores"),
    ([[np.nan, 1.0]], "must be finite"),
    ([], "no tasks"),
])
def test_statistics_reject_bad_input(bad, message):
    with pytest.raises(ValueError, match=message):
        stats.interval(bad)


# --------------------------------------------------------------------------- entries
def test_entry_specs_parse():
    assert parse_entry("expert") == Entry("expert", ("expert",))
    e = parse_entry("ppo_x=ppo:runs/a/model.zip, ppo:runs/b/model.zip")
    assert e.name == "ppo_x" and e.runs == ("ppo:runs/a/model.zip", "ppo:runs/b/model.zip")
    assert e.learned and not parse_entry("apfm").learned
    assert parse_entry("ppo:runs/a/model.zip").name == "ppo-model"
    assert parse_entry("my.pkg:make").name == "my.pkg-make"
    for bad in ("", "x=", "bad name=expert"):
        with pytest.raises(ConfigError, match="--entry"):
            parse_entry(bad)
    assert set(BUILTIN_ENTRIES) == {"expert", "apfm", "formation_only", "random", "zero"}


def test_entries_file(tmp_path):
    path = tmp_path / "e.yaml"
    path.write_text(textwrap.dedent("""\
        entries:
          - {name: mixed, policy: {default: expert, follower_1: apfm}}
          - {name: two, runs: [zero, random]}
        """))
    mixed, two = load_entries(path)
    assert mixed.runs == ((("default", "expert"), ("follower_1", "apfm")),)
    assert two.runs == ("zero", "random")
    path.write_text("- {name: x, runs: [zero], policy: zero}\n")
    with pytest.raises(ConfigError, match=r"entries\[0\]: give exactly one of 'runs'"):
        load_entries(path)


def test_training_budget_comes_from_run_json(tmp_path):
    model = tmp_path / "s3" / "model.zip"
    model.parent.mkdir()
    model.write_bytes(b"")
    (model.parent / "run.json").write_text(json.dumps(
        {"seed": 3, "num_timesteps": 200000, "wall_time_s": 61.5, "scenario": "x"}))
    e = parse_entry(f"p=ppo:{model},ppo:{tmp_path / 'missing' / 'model.zip'}")
    assert e.training() == [{"model": str(model), "seed": 3, "steps": 200000,
                             "wall_time_s": 61.5, "scenario": "x"}, None]


def test_shipped_model_names_pass_preflight_and_carry_their_budget():
    from formation_marl.baselines.ppo_policy import read_model_metadata, resolve_model_path
    from formation_marl.leaderboard.entries import preflight

    entry = parse_entry("ppo:clutter")
    preflight([entry])
    record = read_model_metadata(resolve_model_path("clutter"))["training"]
    budget, = entry.training()
    assert budget["steps"] == record["num_timesteps"] > 0
    assert budget["seed"] == record["seed"] and budget["wall_time_s"] == record["wall_time_s"]
    with pytest.raises(ConfigError, match=r"'ppo:no_such_model': .*neither a shipped model"):
        preflight([parse_entry("ppo:no_such_model")])


def test_preflight_rejects_what_can_never_run(tmp_path):
    from formation_marl.leaderboard.entries import preflight

    with pytest.raises(ConfigError, match=r"entry 'nope': policy: unknown name 'nope'; allowed"):
        preflight([parse_entry("nope")])
    with pytest.raises(ConfigError, match=r"model file .*missing.zip' does not exist"):
        preflight([parse_entry(f"ppo:{tmp_path / 'missing.zip'}")])
    with pytest.raises(ConfigError, match=r"entry 'no_such_module_xyz-make': policy "
                                          r"'no_such_module_xyz:make': cannot import module"):
        preflight([parse_entry("no_such_module_xyz:make")])
    with pytest.raises(ConfigError, match=r"module 'json' has no attribute 'nope'"):
        preflight([parse_entry("json:nope")])
    with pytest.raises(ConfigError, match=r"names \['zero'\] appear more than once"):
        preflight([parse_entry("zero"), parse_entry("zero")])
    preflight([parse_entry(e) for e in BUILTIN_ENTRIES])


# --------------------------------------------------------------------------- policy specs
PLUGIN = '''
import numpy as np


class Constant:
    def __init__(self, agents, value):
        self.agents, self.value = tuple(agents), value

    def reset(self, seed=None):
        pass

    def act(self, observations, infos=None):
        return {a: np.array([self.value, self.value], np.float32) for a in observations}


def forward(env, agents):
    return Constant(agents, 0.3)


def nan(env, agents):
    return Constant(agents, float("nan"))


class Raises(Constant):
    def act(self, observations, infos=None):
        raise RuntimeError("policy exploded")


def raises(env, agents):
    return Raises(agents, 0.0)


def not_a_policy(env, agents):
    return object()
'''


@pytest.fixture
def plugin(tmp_path, monkeypatch):
    (tmp_path / "lb_plugin_mod.py").write_text(PLUGIN)
    monkeypatch.syspath_prepend(str(tmp_path))
    yield "lb_plugin_mod"
    sys.modules.pop("lb_plugin_mod", None)


def test_make_policy_plugin_form_and_clear_errors(plugin):
    from formation_marl.baselines import make_policy
    from formation_marl.baselines.base import check_policy_spec
    from formation_marl.envs import formation_v0

    env = formation_v0.parallel_env(scenario="paper_dynamic", max_cycles=5)
    pol = make_policy(f"{plugin}:forward", env, env.possible_agents)
    assert pol.act({"follower_0": None})["follower_0"].tolist() == pytest.approx([0.3, 0.3])
    with pytest.raises(ValueError, match=r"unknown name 'nope'; allowed: \[.*'zero'\], or "
                                         r"\['ppo:PATH', 'rllib:PATH'\], or a plug-in"):
        make_policy("nope", env, env.possible_agents)
    with pytest.raises(ValueError, match=r"'ppo:' needs a model path after 'ppo:'"):
        check_policy_spec("ppo:")
    with pytest.raises(ValueError, match=r"'a b:c' is neither a loader spec"):
        check_policy_spec("a b:c")
    with pytest.raises(ValueError, match=r"cannot import module 'no_such_mod_q'"):
        make_policy("no_such_mod_q:f", env, env.possible_agents)
    with pytest.raises(ValueError, match=r"has no attribute 'missing'"):
        make_policy(f"{plugin}:missing", env, env.possible_agents)
    with pytest.raises(ValueError, match=r"returned object, which has no reset\(\)"):
        make_policy(f"{plugin}:not_a_policy", env, env.possible_agents)


def test_register_policy_loader_extends_the_spec_forms():
    from formation_marl.baselines import make_policy
    from formation_marl.baselines.base import (
        _LOADERS,
        ZeroPolicy,
        check_policy_spec,
        register_policy_loader,
    )

    register_policy_loader("fakeckpt", lambda path, env, agents: ZeroPolicy(agents))
    try:
        check_policy_spec("fakeckpt:some/dir")
        assert isinstance(make_policy("fakeckpt:x", None, ["follower_0"]), ZeroPolicy)
        assert parse_entry("fakeckpt:some/dir").learned
    finally:
        _LOADERS.pop("fakeckpt")
    with pytest.raises(ValueError, match="must be an identifier"):
        register_policy_loader("a-b", lambda *a: None)


def test_evaluate_command_accepts_plugin_specs(plugin):
    from formation_marl.commands.evaluate import check_policy_names

    check_policy_names([f"{plugin}:forward", "ppo:x.zip"], ["zero"])
    with pytest.raises(ValueError, match=r"--policy: policy: 'ppo:' needs a model path"):
        check_policy_names(["ppo:"], ["zero"])


# --------------------------------------------------------------------------- one job
def tiny_task(tmp_path, name="tiny", seeds="[900, 901]", cycles=30):
    return load_task(write_task(tmp_path / f"{name}.yaml", f"""\
        name: {name}
        scenario: random_clutter
        overrides: {{horizon_s: 10.0, seed: 3, n_static: 2, n_moving: 1}}
        max_cycles: {cycles}
        eval_seeds: {seeds}
        train_seeds: {{start: 0, stop: 900}}
        """))


def test_a_job_plays_each_entry_and_scores_it(tmp_path):
    from formation_marl.evaluation.schema import validate_episode

    task = tiny_task(tmp_path)
    job = Job(task, task_hash(task), 900, 0, (("expert", 0, "expert"), ("zero", 0, "zero")))
    (expert, _, _), (zero, _, _) = play_job(job)
    for doc in (expert, zero):
        assert doc["status"] == "ok" and doc["error"] is None
        assert doc["task"] == {"id": "formation_v0/tiny", "name": "tiny", "version": 1,
                               "env": "formation_v0", "hash": task_hash(task)}
        validate_episode(doc["episode"])  # the project's episode schema
        assert doc["episode"]["seed"] == 900 and doc["episode"]["metrics"]["n_steps"] == 30
        s = doc["scores"]
        assert 0.0 <= s["formation_score"] <= 1.0
        assert s["formation_score"] <= s["time_in_formation"]
        if s["collision_free"]:
            assert s["formation_score"] == s["time_in_formation"]
        assert s["success"] == (s["collision_free"] and s["held_at_end"])
        tif = np.mean([a["time_in_formation_frac"]
                       for a in doc["episode"]["metrics"]["agents"].values()])
        assert s["time_in_formation"] == pytest.approx(tif)
    # the expert holds the formation it starts in; zero torque lets the leader drive away
    assert expert["scores"]["time_in_formation"] > zero["scores"]["time_in_formation"]
    assert expert["entry"] == {"name": "expert", "run": 0, "policy": "expert"}


def test_failing_policies_are_recorded_not_raised(tmp_path, plugin):
    task = tiny_task(tmp_path)
    items = (("nan", 0, f"{plugin}:nan"), ("boom", 0, f"{plugin}:raises"),
             ("mixed", 0, (("default", "zero"), ("follower_9", "zero"))),
             ("ok", 0, f"{plugin}:forward"))
    docs = [d for d, _, _ in play_job(Job(task, task_hash(task), 900, 0, items))]
    nan, boom, mixed, ok = docs
    assert nan["status"] == "failed" and "contains NaN or inf" in nan["error"]
    assert boom["status"] == "failed" and boom["error"] == "RuntimeError: policy exploded"
    assert mixed["status"] == "failed" and "follower_9" in mixed["error"]
    assert ok["status"] == "ok"
    for d in (nan, boom, mixed):
        assert d["scores"] is None and d["episode"] is None


def test_a_world_that_cannot_be_built_fails_its_episodes(tmp_path):
    task = load_task(write_task(tmp_path / "w.yaml", """\
        name: w
        scenario: random_clutter
        overrides: {n_static: 64, size_range: [2.0, 3.0], horizon_s: 5.0}
        max_cycles: 10
        eval_seeds: [900]
        train_seeds: {start: 0, stop: 900}
        """))
    from formation_marl.leaderboard import runner

    job = Job(task, "sha256:x", 900, 0, (("zero", 0, "zero"),))
    (doc, _, _), = runner.play_job(job)
    assert doc["status"] == "failed" and "could not place" in doc["error"]


# --------------------------------------------------------------------------- files
def test_atomic_write_leaves_old_or_new_never_a_part(tmp_path, monkeypatch):
    path = tmp_path / "x.json"
    atomic_write_text(path, "old\n")
    mode = path.stat().st_mode & 0o777
    assert mode & 0o044  # readable by others like any file (mkstemp's 0600 is not kept)

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError, match="disk full"):
        atomic_write_text(path, "new\n")
    assert path.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["x.json"]  # no temporary left behind


# --------------------------------------------------------------------------- references
def _reference_check(name: str, label: str, k: int = 0) -> None:
    """Replay one frozen seed of a reference policy: the stored score comes back exactly."""
    task = load_task(name)
    ref = getattr(task.references, label)
    seed = task.eval_seeds[k]
    (doc, _, _), = play_job(Job(task, task_hash(task), seed, k, ((label, 0, ref.policy),)))
    assert doc["status"] == "ok", doc["error"]
    got = doc["scores"][task.metrics.score]
    assert math.isclose(got, ref.scores[k], rel_tol=0, abs_tol=1e-12), (
        f"{task.id}: {label} scores {got!r} on seed {seed}, the task file says "
        f"{ref.scores[k]!r}: re-measure with 'formation-marl leaderboard references --task "
        f"{name}'")


@pytest.mark.parametrize("name", TASK_NAMES)
def test_random_reference_reproduces_from_its_seed(name):
    _reference_check(name, "random")


@pytest.mark.parametrize("name", ["crossing_movers", "paper_dynamic"])
def test_expert_reference_reproduces_from_its_seed(name):
    """The expert is the costly reference: two tasks, one seed each (the first seed on which it
    scores above 0 when there is one, so the check is not a trivial 0 == 0)."""
    scores = load_task(name).references.expert.scores
    k = next((i for i, v in enumerate(scores) if v > 0), 0)
    _reference_check(name, "expert", k)


# --------------------------------------------------------------------------- chain scoring
def _trace(dist_err, leader, contact=None):
    from formation_marl.evaluation.metrics import AgentTrace

    n = len(dist_err)
    z3 = np.zeros((n, 3))
    collision = np.zeros(n, bool)
    if contact is not None:
        collision[contact] = True
    return AgentTrace(time=0.2 * (np.arange(n) + 1), pose=z3, leader_pose=z3, waypoint=z3,
                      distance_error=np.asarray(dist_err, float), bearing_error=np.zeros(n),
                      min_clearance=np.full(n, np.inf), collision=collision,
                      torque=np.zeros((n, 2)), avoiding=np.zeros(n, bool),
                      path_length=np.zeros(n), nearest_obstacle=np.full(n, -1),
                      desired_distance=1.0, leader=leader, reward=np.full(n, -1.0))


def test_time_in_formation_follows_the_chain_of_leaders():
    """A column (follower_1 follows follower_0): when follower_0 falls out of formation,
    follower_1 is out of formation with the team too, however well it keeps its own link."""
    from formation_marl.evaluation.metrics import EpisodeRecord, Thresholds, episode_metrics
    from formation_marl.leaderboard.scoring import chain_in_formation, episode_scores

    th = Thresholds(distance_frac=0.05, bearing_tol_rad=0.1, hold_s=0.4)
    f0 = _trace([0.5] * 6 + [0.0] * 4, "leader")     # out for 6 of 10 samples
    f1 = _trace([0.0] * 10, "follower_0")             # its own link is always exact
    rec = EpisodeRecord(agents={"follower_0": f0, "follower_1": f1}, dt=0.2)
    masks = chain_in_formation(rec, th)
    assert masks["follower_0"].tolist() == [False] * 6 + [True] * 4
    assert masks["follower_1"].tolist() == masks["follower_0"].tolist()
    scores = episode_scores(rec, episode_metrics(rec, th), th)
    assert scores["time_in_formation"] == pytest.approx(0.4)
    assert scores["formation_score"] == pytest.approx(0.4)
    assert scores["held_at_end"] and scores["success"] and scores["return"] == -10.0
    # a wedge (both link to the root leader): each follower on its own
    wedge = EpisodeRecord(agents={"follower_0": f0, "follower_1": _trace([0.0] * 10, "leader")},
                          dt=0.2)
    assert episode_scores(wedge, episode_metrics(wedge, th), th)["time_in_formation"] == \
        pytest.approx(0.7)


def test_a_contact_costs_every_sample_from_it_on():
    """formation_score counts the samples in formation before the team's first contact (of any
    follower): a team in formation throughout that grazes something at sample 7 of 10 scores
    0.7; a contact at the first sample scores 0; without contact it is time_in_formation."""
    from formation_marl.evaluation.metrics import EpisodeRecord, Thresholds, episode_metrics
    from formation_marl.leaderboard.scoring import episode_scores, first_contact

    th = Thresholds(distance_frac=0.05, bearing_tol_rad=0.1, hold_s=0.4)

    def scores(contact_0=None, contact_1=None):
        rec = EpisodeRecord(agents={"follower_0": _trace([0.0] * 10, "leader", contact_0),
                                    "follower_1": _trace([0.0] * 10, "leader", contact_1)},
                            dt=0.2)
        return first_contact(rec), episode_scores(rec, episode_metrics(rec, th), th)

    contact, s = scores()
    assert contact is None and s["formation_score"] == 1.0 and s["collision_free"]
    contact, s = scores(contact_1=7)
    assert contact == 7 and not s["collision_free"] and not s["success"]
    assert s["formation_score"] == pytest.approx(0.7) and s["time_in_formation"] == 1.0
    contact, s = scores(contact_0=9, contact_1=4)       # the team's first contact counts
    assert contact == 4 and s["formation_score"] == pytest.approx(0.4)
    assert scores(contact_0=0)[1]["formation_score"] == 0.0


def test_bench_projects_the_table_from_a_few_seeds(tmp_path, capsys):
    from formation_marl.leaderboard import bench
    from formation_marl.leaderboard.entries import parse_entry

    task = tiny_task(tmp_path, seeds="[900, 901, 902, 903]")
    cost = bench.measure([task], [parse_entry("zero"), parse_entry("random")], seeds=2)
    assert set(cost) == {("tiny", "zero"), ("tiny", "random")}
    assert all(c > 0 for c in cost.values())
    assert bench.main(["--task", str(task.source), "--entry", "random", "--seeds", "1"]) == 0
    out = capsys.readouterr().out
    assert "projected from 1 seed(s) per task, 1 tasks, 4 frozen seeds per entry" in out
    assert re.search(r"^random\s+\d+\s+\d+\.\d$", out, re.M)    # random and, added, zero
    assert re.search(r"^zero\s+\d+\s+1\.0$", out, re.M)
    assert re.search(r"table: \d+ CPU s = \d+\.\d x the zero entry; with --jobs 2", out)
