"""Leaderboard end to end: two tiny tasks x three seeds through the CLI (references, run with
``--jobs 2``, render), determinism across ``--jobs`` and re-runs, faults, and the HTML page in a
real headless browser (Debian's ``chromium``; CI installs it, see ``.ci/run``)."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from formation_marl.cli import main

PLUGIN = '''
import numpy as np


class Nan:
    def __init__(self, agents):
        self.agents = tuple(agents)

    def reset(self, seed=None):
        pass

    def act(self, observations, infos=None):
        return {a: np.array([np.nan, 0.0], np.float32) for a in observations}


def nan(env, agents):
    return Nan(agents)
'''

TASK = """\
name: {name}
description: "tiny test task {name}"
scenario: random_clutter
overrides: {{horizon_s: 10.0, seed: {world}, n_static: 2, n_moving: 1, disturbance: 1.0}}
max_cycles: 30
eval_seeds: [900, 901, 902]
train_seeds: {{start: 0, stop: 900}}
"""

ENTRIES = ["expert", "zero", "random", "nan=lb_e2e_plugin:nan"]


def episode_files(out: Path) -> dict[str, bytes]:
    return {str(p.relative_to(out)): p.read_bytes()
            for p in sorted(out.rglob("seed_*.json"))}


@pytest.fixture(scope="module")
def lb(tmp_path_factory):
    root = tmp_path_factory.mktemp("leaderboard")
    tasks = []
    for name, world in (("tiny_a", 3), ("tiny_b", 4)):
        p = root / f"{name}.yaml"
        p.write_text(TASK.format(name=name, world=world))
        tasks.append(str(p))
    (root / "lb_e2e_plugin.py").write_text(PLUGIN)
    sys.path.insert(0, str(root))  # spawned workers inherit sys.path
    task_args = [a for t in tasks for a in ("--task", t)]
    entry_args = [a for e in ENTRIES for a in ("--entry", e)]
    assert main(["leaderboard", "references", *task_args, "--quiet"]) == 0
    out2 = root / "out_jobs2"
    site = root / "docs" / "leaderboard"
    md = root / "docs" / "leaderboard.md"
    argv = ["leaderboard", "run", *task_args, *entry_args, "--out", str(out2), "--md", str(md),
            "--site", str(site), "--n-resamples", "300", "--quiet"]
    assert main([*argv, "--jobs", "2"]) == 0
    yield {"root": root, "tasks": tasks, "task_args": task_args, "entry_args": entry_args,
           "out2": out2, "md": md, "site": site, "argv": argv}
    sys.path.remove(str(root))
    sys.modules.pop("lb_e2e_plugin", None)


def test_references_are_written_into_the_task_files(lb):
    from formation_marl.leaderboard.tasks import load_task, task_hash

    for path in lb["tasks"]:
        task = load_task(path)
        refs = task.references
        assert refs.task_hash == task_hash(task)
        assert len(refs.expert.scores) == 3 and refs.expert.mean > refs.random.mean
        assert Path(path).read_text().startswith("name: ")  # the settings above are kept


def test_tiny_run_writes_markdown_html_and_marl_eval_json(lb):
    md = lb["md"].read_text()
    assert "## Ranked table" in md and "| rank | entry | IQM [95 % CI]" in md
    ranked = [line.split("|")[2].strip() for line in md.splitlines()
              if re.match(r"^\| [1-3] \|", line)]
    assert ranked[0] == "expert" and set(ranked) == {"expert", "zero", "random"}
    assert re.search(r"^\| - \| nan \| failed", md, re.M)
    assert "contains NaN or inf" in md
    for png in ("intervals.png", "profile.png"):
        assert (lb["site"] / png).stat().st_size > 5000
        assert f"leaderboard/{png}" in md
    page = (lb["site"] / "index.html").read_text()
    assert '<table class="ranked sortable">' in page and page.count("<svg") >= 2
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:)?//""", page)  # no network
    data = json.loads((lb["site"] / "marl_eval.json").read_text())
    assert set(data) == {"formation_v0"} and set(data["formation_v0"]) == {"tiny_a", "tiny_b"}
    expert = data["formation_v0"]["tiny_a"]["expert"]
    assert set(expert) == {"run_0"} and set(expert["run_0"]) == {"step_0", "absolute_metrics"}
    step = expert["run_0"]["step_0"]
    assert step["step_count"] == 0 and len(step["normalised_score"]) == 3
    assert step["success"] == [float(v) for v in step["success"]]
    assert "nan" not in data["formation_v0"]["tiny_a"]  # failed entries are not exported


def test_scores_are_recomputed_from_the_episode_files(lb):
    from formation_marl.leaderboard.tasks import load_task

    summary = json.loads((lb["site"] / "summary.json").read_text())
    rows = {r["entry"]: r for r in summary["rows"]}
    assert rows["nan"]["status"] == "failed" and rows["nan"]["rank"] is None
    for path in lb["tasks"]:
        task = load_task(path)
        refs = task.references
        for entry in ("expert", "zero", "random"):
            files = sorted((lb["out2"] / "formation_v0" / task.name / entry / "run_0").glob(
                "seed_*.json"))
            raw = [json.loads(p.read_text())["scores"]["formation_score"] for p in files]
            norm = (np.array(raw) - refs.random.mean) / (refs.expert.mean - refs.random.mean)
            cell = rows[entry]["tasks"][task.name]
            assert cell["normalised"]["value"] == pytest.approx(norm.mean())
            assert cell["episodes"] == 3
        # the reference policies are 1 and 0 by construction: same seeds, fixed references
        assert rows["expert"]["tasks"][task.name]["normalised"]["value"] == pytest.approx(1.0)
        assert rows["random"]["tasks"][task.name]["normalised"]["value"] == pytest.approx(
            0.0, abs=1e-12)
    assert rows["expert"]["iqm"]["value"] == pytest.approx(1.0)


def test_results_are_identical_for_any_jobs_and_on_re_runs(lb):
    out1 = lb["root"] / "out_jobs1"
    argv = [a if a != str(lb["out2"]) else str(out1) for a in lb["argv"]]
    assert main([*argv, "--jobs", "1", "--no-render"]) == 0
    a, b = episode_files(lb["out2"]), episode_files(out1)
    assert len(a) == 2 * 4 * 3 and a == b
    # a forced re-run rewrites the same bytes; a plain re-run keeps the good files
    assert main([*argv, "--jobs", "1", "--no-render", "--force"]) == 0
    assert episode_files(out1) == a
    before = {p: p.stat().st_mtime_ns for p in out1.rglob("seed_*.json")}
    assert main([*argv, "--jobs", "1", "--no-render"]) == 0
    after = {p: p.stat().st_mtime_ns for p in out1.rglob("seed_*.json")}
    changed = {p.parent.parent.name for p in before if before[p] != after[p]}
    assert changed == {"nan"}  # only the failed episodes are played again
    run = json.loads((out1 / "last_run.json").read_text())
    assert run["episodes_kept"] == 2 * 3 * 3 and run["episodes_played"] == 2 * 3


def test_interrupted_run_leaves_only_whole_files(lb, tmp_path):
    from formation_marl.leaderboard.entries import parse_entry
    from formation_marl.leaderboard.runner import run_leaderboard
    from formation_marl.leaderboard.tasks import load_task

    seen = []

    def interrupt(doc):
        seen.append(doc)
        if len(seen) == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_leaderboard([load_task(p) for p in lb["tasks"]],
                        [parse_entry("zero"), parse_entry("random")], tmp_path, jobs=1,
                        quiet=True, on_document=interrupt)
    files = list(tmp_path.rglob("*"))
    episodes = [p for p in files if p.name.startswith("seed_")]
    assert len(episodes) == 3
    for p in episodes:
        json.loads(p.read_text())
    assert not [p for p in files if p.name.endswith(".tmp")]
    assert not (tmp_path / "last_run.json").exists()


@pytest.mark.parametrize("extra, message", [
    (["--task", "no_such_task"], "task 'no_such_task' is unknown; available"),
    (["--entry", "no_such_policy"], "unknown name 'no_such_policy'"),
    (["--entry", "ppo:/no/such/model.zip"], "model file '/no/such/model.zip' does not exist"),
    (["--jobs", "0"], "--jobs: 0 must be >= 1"),
])
def test_unknown_task_or_policy_is_a_clear_error(extra, message, capsys, tmp_path):
    argv = ["leaderboard", "run", "--out", str(tmp_path), "--quiet"]
    if "--task" not in extra:
        argv += ["--task", "paper_dynamic"]
    assert main(argv + extra) == 2
    err = capsys.readouterr().err
    assert err.startswith("formation-marl leaderboard: error:") and message in err
    assert not list(tmp_path.iterdir())


def test_render_needs_results_and_current_references(lb, tmp_path, capsys):
    from formation_marl.configio import ConfigError
    from formation_marl.leaderboard.results import build_leaderboard, load_results
    from formation_marl.leaderboard.tasks import load_task

    assert main(["leaderboard", "render", *lb["task_args"], "--out", str(tmp_path)]) == 2
    assert "no leaderboard results" in capsys.readouterr().err
    # a task edited after its results and references: old episodes are stale (left out, with
    # a warning) and the stored references no longer apply
    task = lb["root"] / "stale" / "tiny_a.yaml"
    task.parent.mkdir()
    task.write_text(Path(lb["tasks"][0]).read_text().replace("max_cycles: 30", "max_cycles: 31"))
    edited = load_task(task)
    cells, warnings = load_results(lb["out2"], [edited])
    assert cells == {"tiny_a": {}}
    assert any("older version of the task" in w for w in warnings)
    with pytest.raises(ConfigError, match="re-measure them with 'formation-marl leaderboard "
                                          "references --task tiny_a'"):
        build_leaderboard([edited], cells)


# --------------------------------------------------------------------------- browser
def _browser() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome", "chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


def test_html_page_in_a_headless_browser(lb, tmp_path):
    browser = _browser()
    if browser is None:
        if os.environ.get("FORMATION_MARL_REQUIRE_BROWSER") == "1":
            pytest.fail("no chromium on PATH (CI installs it: apt-get install -y chromium)")
        pytest.skip("no headless browser on PATH (apt-get install -y chromium)")
    page = (lb["site"] / "index.html").resolve()
    common = [browser, "--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
              "--no-first-run", "--disable-extensions", "--window-size=1400,2200",
              "--host-resolver-rules=MAP * ~NOTFOUND",  # any network access would fail
              f"--user-data-dir={tmp_path / 'profile'}"]
    dom = subprocess.run([*common, "--dump-dom", page.as_uri()], capture_output=True,
                         text=True, timeout=120)
    assert dom.returncode == 0, dom.stderr[-2000:]
    html = dom.stdout
    # the page's script ran and found the ranked table rows and two drawn plots
    assert 'data-ranked-rows="4"' in html, html[:500]
    assert 'data-plots-drawn="2"' in html
    assert re.search(r'<tr data-entry="expert"><td>1</td>', html)
    shot = tmp_path / "leaderboard.png"
    res = subprocess.run([*common, f"--screenshot={shot}", page.as_uri()], capture_output=True,
                         text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and shot.stat().st_size > 20000
    keep = os.environ.get("FORMATION_MARL_ARTIFACTS")
    if keep:  # CI / a developer can keep the screenshot outside pytest's tmp dir
        Path(keep).mkdir(parents=True, exist_ok=True)
        shutil.copy(shot, Path(keep) / "leaderboard.png")
    print(f"screenshot: {shot}")


def test_leaderboard_help_lists_the_subcommands(capsys):
    with pytest.raises(SystemExit):
        main(["leaderboard", "--help"])
    out = capsys.readouterr().out
    for sub in ("run", "render", "references", "tasks"):
        assert sub in out
    assert main(["leaderboard"]) == 2


def test_tasks_subcommand_lists_every_packaged_task(capsys):
    from formation_marl.leaderboard.tasks import list_tasks

    assert main(["leaderboard", "tasks"]) == 0
    out = capsys.readouterr().out
    for name in list_tasks():
        assert f"formation_v0/{name}" in out
    assert "STALE" not in out and "no references" not in out


def test_protocol_is_part_of_the_rendered_page(lb):
    text = lb["md"].read_text()
    assert "## Protocol" in text
    for phrase in ("formation_score", "stratified bootstrap", "bumps the env version",
                   "marl-eval"):
        assert phrase in text


# --------------------------------------------------------------------------- learned entries
def _untrained_ppo(path: Path, obs_dim: int, seed: int, steps: int) -> str:
    """An SB3 PPO model of the formation_v0 spaces with seeded random weights, saved like
    ``formation-marl train`` does (model.zip + run.json with the training budget)."""
    import gymnasium
    from stable_baselines3 import PPO

    class Spaces(gymnasium.Env):
        observation_space = gymnasium.spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32)
        action_space = gymnasium.spaces.Box(-1.0, 1.0, (2,), np.float32)

    model = PPO("MlpPolicy", Spaces(), seed=seed, n_steps=64, batch_size=64,
                policy_kwargs={"net_arch": [8]}, device="cpu")
    path.mkdir(parents=True)
    model.save(path / "model.zip")
    (path / "run.json").write_text(json.dumps({"seed": seed, "num_timesteps": steps,
                                               "wall_time_s": 12.5, "scenario": "toy"}))
    return str(path / "model.zip")


def test_learned_entry_over_training_seeds(lb, tmp_path):
    pytest.importorskip("stable_baselines3")
    from formation_marl.leaderboard.tasks import load_task, make_env

    task = load_task(lb["tasks"][0])
    env = make_env(task, task.eval_seeds[0])
    dim = env.observation_space(env.possible_agents[0]).shape[0]
    models = [_untrained_ppo(tmp_path / f"s{s}", dim, s, 5000 * (s + 1)) for s in (0, 1)]
    entry = "ppo_toy=" + ",".join(f"ppo:{m}" for m in models)
    out, site, md = tmp_path / "out", tmp_path / "site", tmp_path / "lb.md"
    argv = ["leaderboard", "run", "--task", lb["tasks"][0], "--entry", entry, "--entry",
            "zero", "--out", str(out), "--md", str(md), "--site", str(site),
            "--n-resamples", "200", "--quiet", "--jobs", "1"]
    assert main(argv) == 0
    first = episode_files(out)
    assert len([k for k in first if "ppo_toy" in k]) == 2 * 3
    assert main([*argv, "--force", "--no-render"]) == 0
    assert episode_files(out) == first  # deterministic actions (--jobs: see the test above)
    text = md.read_text()
    assert "2 training seed(s): seed 0: 5 k steps, 12 s; seed 1: 10 k steps, 12 s" in text
    assert "(per seed: " in text
    data = json.loads((site / "marl_eval.json").read_text())
    runs = data["formation_v0"]["tiny_a"]["ppo_toy"]
    assert sorted(runs) == ["seed_0", "seed_1"]
    assert runs["seed_1"]["step_0"]["step_count"] == 10000
    assert data["formation_v0"]["tiny_a"]["zero"]["run_0"]["step_0"]["step_count"] == 0


def test_an_entry_redefined_under_the_same_name_drops_its_old_runs(lb, tmp_path):
    from formation_marl.leaderboard.results import load_results
    from formation_marl.leaderboard.tasks import load_task

    task = lb["tasks"][1]
    base = ["leaderboard", "run", "--task", task, "--out", str(tmp_path), "--no-render",
            "--quiet"]
    assert main([*base, "--entry", "two=zero,random"]) == 0
    assert main([*base, "--entry", "two=random"]) == 0
    cells, _ = load_results(tmp_path, [load_task(task)])
    cell = cells["tiny_b"]["two"]
    assert cell.n_runs == 1 and sorted(cell.runs) == [0] and cell.complete
    assert {d["entry"]["policy"] for d in cell.docs} == {"random"}


def test_references_from_the_results_equal_the_measured_ones(lb, capsys, monkeypatch):
    """'references --results DIR' reuses the expert/random episodes of a run instead of playing
    them again: the same numbers as the measurement by play (deterministic episodes)."""
    from formation_marl.leaderboard import references as refmod
    from formation_marl.leaderboard.tasks import load_task

    def no_play(*a, **k):
        raise AssertionError("the episodes should have been reused")

    monkeypatch.setattr(refmod, "run_leaderboard", no_play)
    for path in lb["tasks"]:
        task = load_task(path)
        refs, written = refmod.measure_references(task, write=False, results=lb["out2"])
        assert written is None
        assert refs.random.scores == task.references.random.scores
        assert refs.expert.scores == task.references.expert.scores
        assert refs.task_hash == task.references.task_hash


def _rllib_run(path: Path, dim: int, steps: int) -> str:
    """An RLlib run directory as ``train --backend rllib`` leaves it: the exported actor
    (``policy.pt``, plain torch) and ``run.json``; the weights are an untrained MLP."""
    torch = pytest.importorskip("torch")
    from formation_marl.baselines.rllib_policy import EXPORT_FILE, actor_payload

    torch.manual_seed(0)
    net = torch.nn.Sequential(torch.nn.Linear(dim, 8), torch.nn.Tanh(), torch.nn.Linear(8, 2))
    payload = actor_payload(net, obs_shape=(dim,), action_low=np.full(2, -1.0, np.float32),
                            action_high=np.full(2, 1.0, np.float32),
                            log_std=torch.zeros(2), log_std_clip=20.0)
    path.mkdir(parents=True)
    torch.save(payload, path / EXPORT_FILE)
    (path / "run.json").write_text(json.dumps({"backend": "rllib", "seed": 7,
                                               "num_timesteps": steps, "wall_time_s": 75.0}))
    return str(path)


def test_shipped_and_rllib_models_enter_on_a_subset_of_tasks(lb, tmp_path):
    """ppo:clutter (the shipped model, budget from the record inside its zip) and an
    rllib:PATH run, each played on one of the two tasks only: scored there, shown, unranked."""
    pytest.importorskip("stable_baselines3")
    from formation_marl.baselines.ppo_policy import read_model_metadata, resolve_model_path
    from formation_marl.leaderboard.tasks import load_task, make_env

    task_a, task_b = lb["tasks"]
    env = make_env(load_task(task_a), 900)
    dim = env.observation_space(env.possible_agents[0]).shape[0]
    rl = _rllib_run(tmp_path / "rl", dim, 250000)
    out, site, md = tmp_path / "out", tmp_path / "site", tmp_path / "lb.md"
    common = ["--out", str(out), "--quiet", "--no-render"]
    assert main(["leaderboard", "run", "--task", task_a, "--task", task_b, "--entry", "zero",
                 *common]) == 0
    assert main(["leaderboard", "run", "--task", task_a, "--entry", "ppo:clutter",
                 "--entry", f"rl=rllib:{rl}", *common]) == 0
    assert main(["leaderboard", "render", "--task", task_a, "--task", task_b, "--out",
                 str(out), "--md", str(md), "--site", str(site), "--n-resamples", "200"]) == 0
    rows = {r["entry"]: r for r in json.loads((site / "summary.json").read_text())["rows"]}
    assert rows["zero"]["rank"] == 1 and rows["zero"]["status"] == "ok"
    for name in ("ppo-clutter", "rl"):
        row = rows[name]
        assert row["status"] == "partial" and row["rank"] is None, row
        assert row["scored_tasks"] == ["tiny_a"] and row["episodes"] == 3
        assert row["iqm"]["value"] is not None and "tiny_b" not in row["tasks"]
    shipped = read_model_metadata(resolve_model_path("clutter"))["training"]
    assert shipped["num_timesteps"] > 0
    text = md.read_text()
    assert re.search(r"^\| - \| ppo-clutter \| .*\(unranked: 1/2 tasks\)", text, re.M)
    assert f"seed {shipped['seed']}: {shipped['num_timesteps'] / 1e3:.0f} k steps" in text
    assert "seed 7: 250 k steps, 75 s" in text
    # the folder was filled by two runs: the page reports both and their total
    history = json.loads((out / "runs.json").read_text())["runs"]
    assert [r["entries"] for r in history] == [["zero"], ["ppo-clutter", "rl"]]
    assert "- all 2 runs into the results folder: 12 episodes played, " in text
    data = json.loads((site / "marl_eval.json").read_text())["formation_v0"]
    assert sorted(data["tiny_a"]["ppo-clutter"]) == [f"seed_{shipped['seed']}"]
    assert data["tiny_a"]["rl"]["seed_7"]["step_0"]["step_count"] == 250000
    assert "rl" not in data["tiny_b"]


def test_episodes_scored_by_an_older_score_definition_are_replayed(lb, tmp_path):
    """An episode file written under another SCORING_VERSION is stale: left out of the tables
    (with a warning) and played again by the next run, which then writes the current bytes."""
    from formation_marl.leaderboard.results import load_results
    from formation_marl.leaderboard.tasks import load_task

    task = lb["tasks"][0]
    argv = ["leaderboard", "run", "--task", task, "--entry", "zero", "--out", str(tmp_path),
            "--no-render", "--quiet"]
    assert main(argv) == 0
    current = episode_files(tmp_path)
    old = next(iter(sorted(tmp_path.rglob("seed_*.json"))))
    doc = json.loads(old.read_text())
    doc["scoring_version"] = 1
    old.write_text(json.dumps(doc))
    cells, warnings = load_results(tmp_path, [load_task(task)])
    assert len(cells["tiny_a"]["zero"].docs) == 2
    assert any("another version of the score definitions" in w for w in warnings)
    assert main(argv) == 0
    assert episode_files(tmp_path) == current
    assert json.loads((tmp_path / "last_run.json").read_text())["episodes_played"] == 1
