"""Evaluation runner, schema, reports, plots and the ``evaluate`` command.

Most tests use a tiny deterministic stand-in env that follows the formation_v0 contract
(``docs/architecture.md``); the integration tests at the end run the real ``formation_v0`` and
are skipped until it can be built.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from formation_marl.evaluation import plots, report, schema
from formation_marl.evaluation.metrics import episode_metrics
from formation_marl.evaluation.runner import (
    AgentTeam,
    evaluate,
    load_record_npz,
    resolve_policy_spec,
    run_episode,
    save_record_npz,
)

DT = 0.2


class FakeEnv:
    """Point followers with velocity actions (m/s = 0.5 * action) behind a leader driving +x at
    0.5 m/s; one static circular obstacle of radius 0.5 m at (3, 1.2); r_p = 0.6 m."""

    possible_agents = ["follower_0", "follower_1"]
    OBST = np.array([3.0, 1.2])
    R_OBST = 0.5

    def __init__(self, max_cycles: int = 40, scenario=None):
        self.max_cycles = max_cycles
        self.agents: list[str] = []
        self.links = {"follower_0": (1.2, -math.pi / 3), "follower_1": (1.2, math.pi / 3)}
        self.world = None
        self.closed = False

    def agent_spec(self, agent):
        l, beta = self.links[agent]
        return SimpleNamespace(agent=agent, dt=DT, l=l, beta=beta, leader="leader", r_p=0.6)

    def _waypoint(self, agent):
        l, beta = self.links[agent]
        x, y, th = self.leader
        return np.array([x - l * math.cos(beta + th), y - l * math.sin(beta + th), th])

    def _infos(self, collided):
        out = {}
        for a in self.possible_agents:
            p = self.pose[a]
            l, beta = self.links[a]
            d = self.leader[:2] - p[:2]
            dist = float(np.hypot(*d))
            meas = math.atan2(d[1], d[0]) - self.leader[2]
            be = (meas - beta + math.pi) % (2 * math.pi) - math.pi
            clear = float(np.hypot(*(p[:2] - self.OBST)) - self.R_OBST)
            out[a] = {
                "distance_error": dist - l, "bearing_error": be, "min_clearance": clear,
                "collision": bool(collided[a]), "collisions": self.ncoll[a],
                "path_length": self.path[a], "comms": True, "reward_terms": {"formation": 0.0},
                "pose": p.copy(), "waypoint": self._waypoint(a),
                "wheel_velocity": np.zeros(2), "torque": self.torque[a].copy(),
                "time": self.t, "nearest_obstacle": 0, "leader_pose": self.leader.copy(),
            }
        return out

    def reset(self, seed=None):
        rng = np.random.default_rng(seed)
        self.t = 0.0
        self.cycle = 0
        self.leader = np.array([1.2, 0.0, 0.0])
        self.pose = {}
        for a in self.possible_agents:
            self.pose[a] = np.zeros(3)
            self.pose[a] = self._waypoint(a) + np.r_[rng.uniform(-0.05, 0.05, 2), 0.0]
        self.path = dict.fromkeys(self.possible_agents, 0.0)
        self.ncoll = dict.fromkeys(self.possible_agents, 0)
        self.torque = {a: np.zeros(2) for a in self.possible_agents}
        self.agents = list(self.possible_agents)
        self.world = SimpleNamespace(obstacles=(SimpleNamespace(
            index=0, shape="circle", label="disc", moving=False, position=self.OBST.copy(),
            angle=0.0, radius=self.R_OBST, local_vertices=None),))
        obs = {a: self._obs(a) for a in self.agents}
        return obs, self._infos(dict.fromkeys(self.possible_agents, False))

    def _obs(self, a):
        return np.concatenate([self._waypoint(a) - self.pose[a], [self.t]]).astype(np.float32)

    def step(self, actions):
        assert set(actions) == set(self.agents), actions
        self.t = round(self.t + DT, 10)
        self.cycle += 1
        self.leader = self.leader + np.array([0.5 * DT, 0.0, 0.0])
        collided = {}
        for a in self.possible_agents:
            act = np.clip(np.asarray(actions[a], dtype=float), -1, 1)
            self.torque[a] = act * 2.0
            v = 0.5 * act
            old = self.pose[a].copy()
            self.pose[a] = old + np.array([v[0] * DT, v[1] * DT, 0.0])
            self.path[a] += float(np.hypot(*(self.pose[a][:2] - old[:2])))
            collided[a] = bool(np.hypot(*(self.pose[a][:2] - self.OBST)) < self.R_OBST)
            self.ncoll[a] += int(collided[a])
        done = self.cycle >= self.max_cycles
        if done:
            self.agents = []
        names = self.possible_agents
        return ({a: self._obs(a) for a in names}, dict.fromkeys(names, -1.0),
                dict.fromkeys(names, False), dict.fromkeys(names, done),
                self._infos(collided))

    def close(self):
        self.closed = True


class Zero:
    def __init__(self, agents):
        self.agents = tuple(agents)
        self.seen: list[set] = []
        self.resets: list = []

    def reset(self, seed=None):
        self.resets.append(seed)

    def act(self, observations, infos=None):
        self.seen.append(set(observations))
        return {a: np.zeros(2) for a in observations}


class Random(Zero):
    def reset(self, seed=None):
        super().reset(seed)
        self.rng = np.random.default_rng(seed)

    def act(self, observations, infos=None):
        return {a: self.rng.uniform(-1, 1, 2) for a in observations}


class Tracker(Zero):
    """Drives toward the waypoint (obs[:2]) at most 0.5 m/s, 'avoids' during steps 5..9 and
    reports diagnostics like the GOACM expert."""

    def reset(self, seed=None):
        super().reset(seed)
        self.k = 0

    def act(self, observations, infos=None):
        self.k += 1
        out = {}
        for a, o in observations.items():
            gain = np.clip(2.0 * o[:2], -1, 1)
            out[a] = gain if not (5 <= self.k < 10) else np.array([1.0, 1.0])
        return out

    def diagnostics(self):
        return {a: {"avoiding": 5 <= self.k < 10, "tracking_error": [0.1, 0.0, 0.0]}
                for a in self.agents}


def factory(name, env, agents):
    return {"zero": Zero, "random": Random, "tracker": Tracker}[name](agents)


def fake_env_factory(cfg, max_cycles):
    return FakeEnv(max_cycles=max_cycles or 40)


# ---------------------------------------------------------------------------------------------
# run_episode

def test_run_episode_zero_policy_records_every_step():
    env = FakeEnv(max_cycles=30)
    pol = Zero(env.possible_agents)
    rec = run_episode(env, {a: pol for a in env.possible_agents}, seed=3)
    assert pol.resets == [3]
    assert list(rec.agents) == env.possible_agents
    tr = rec.agents["follower_0"]
    assert len(tr) == 30
    np.testing.assert_allclose(tr.time, DT * np.arange(1, 31))
    # zero action: the follower stays, the leader drives 0.5 m/s -> distance error grows
    assert np.all(tr.path_length == 0.0)
    np.testing.assert_allclose(tr.pose, np.repeat(tr.initial_pose[None], 30, 0))
    assert tr.distance_error[-1] > tr.distance_error[0] > -0.1
    # no diagnostics: avoidance derived from clearance < r_p
    assert tr.avoidance_source == "clearance"
    np.testing.assert_array_equal(tr.avoiding, tr.min_clearance < 0.6)
    np.testing.assert_allclose(rec.leader_trajectory[:, 0], 1.2 + 0.5 * DT * np.arange(1, 31))
    assert rec.obstacles[0]["shape"] == "circle" and rec.obstacles[0]["static"]
    assert rec.dt == DT and rec.seed == 3


def test_run_episode_max_cycles_and_progress():
    env = FakeEnv(max_cycles=50)
    steps = []
    rec = run_episode(env, AgentTeam({a: Zero([a]) for a in env.possible_agents}), seed=0,
                      max_cycles=7, progress=steps.append)
    assert rec.n_steps == 7 and steps == list(range(1, 8))


def test_each_policy_sees_only_its_agents_and_diagnostics_are_used():
    env = FakeEnv(max_cycles=20)
    p0, p1 = Tracker(["follower_0"]), Zero(["follower_1"])
    rec = run_episode(env, {"follower_0": p0, "follower_1": p1}, seed=1)
    assert all(s == {"follower_0"} for s in p0.seen)
    assert all(s == {"follower_1"} for s in p1.seen)
    tr0, tr1 = rec.agents["follower_0"], rec.agents["follower_1"]
    assert tr0.avoidance_source == "policy"
    np.testing.assert_array_equal(np.flatnonzero(tr0.avoiding), np.arange(4, 9))
    np.testing.assert_allclose(tr0.tracking_error, np.tile([0.1, 0.0, 0.0], (20, 1)))
    assert tr1.avoidance_source == "clearance" and tr1.tracking_error is None
    # the env's cumulative path length is what the record stores
    m = episode_metrics(rec)["agents"]["follower_0"]
    assert m["path_length_m"] == pytest.approx(tr0.path_length[-1])
    assert m["n_avoidance_segments"] == 1 and m["segments"][0]["start_step"] == 4


def test_team_rejects_non_policies():
    with pytest.raises(TypeError, match="reset"):
        AgentTeam({"follower_0": object()})


def test_missing_info_key_is_a_clear_error():
    class Broken(FakeEnv):
        def _infos(self, collided):
            out = super()._infos(collided)
            for v in out.values():
                del v["waypoint"]
            return out

    env = Broken(5)
    with pytest.raises(KeyError, match="waypoint"):
        run_episode(env, {a: Zero([a]) for a in env.possible_agents}, seed=0)


def test_npz_roundtrip_preserves_metrics(tmp_path):
    env = FakeEnv(max_cycles=25)
    rec = run_episode(env, {a: Tracker([a]) for a in env.possible_agents}, seed=5,
                      policy_names={a: "tracker" for a in env.possible_agents})
    p = save_record_npz(rec, tmp_path / "ep.npz")
    back = load_record_npz(p)
    assert back.policies == rec.policies and back.seed == 5
    assert json.dumps(episode_metrics(back)) == json.dumps(episode_metrics(rec))
    np.testing.assert_array_equal(back.obstacles[0]["poses"], rec.obstacles[0]["poses"])


# ---------------------------------------------------------------------------------------------
# policy specs

def test_resolve_policy_spec():
    agents = ["follower_0", "follower_1"]
    assert resolve_policy_spec("expert", agents) == dict.fromkeys(agents, "expert")
    assert resolve_policy_spec({"default": "expert", "follower_1": "apfm"}, agents) == {
        "follower_0": "expert", "follower_1": "apfm"}
    with pytest.raises(ValueError, match=r"unknown agent.*follower_9.*allowed agents"):
        resolve_policy_spec({"default": "x", "follower_9": "apfm"}, agents)
    with pytest.raises(ValueError, match="follower_1.*default"):
        resolve_policy_spec({"follower_0": "x"}, agents)


# ---------------------------------------------------------------------------------------------
# evaluate

def _evaluate(tmp_path, name="run", **kw):
    args = dict(episodes=3, seed=10, out_dir=tmp_path / name, policy_factory=factory,
                env_factory=fake_env_factory, quiet=True, n_resamples=200)
    args.update(kw)
    return evaluate({"name": "fake"}, {"default": "tracker", "follower_1": "random"}, **args)


def test_evaluate_writes_valid_documents(tmp_path):
    res = _evaluate(tmp_path, max_cycles=30)
    out = res.out_dir
    for k in range(3):
        doc = json.loads((out / f"episode_{k:04d}.json").read_text())
        assert doc["seed"] == 10 + k and doc["episode"] == k
        assert doc["policies"] == {"follower_0": "tracker", "follower_1": "random"}
        assert doc["timeseries"] == f"episode_{k:04d}.npz" and (out / doc["timeseries"]).exists()
        assert doc["metrics"]["n_steps"] == 30
        assert doc["package"]["version"]
        assert doc["obstacles"] == [{"id": 0, "label": "disc", "shape": "circle",
                                     "static": True}]
        schema.validate_episode(doc)
        schema.validate_episode(doc, use_jsonschema=False)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["seeds"] == [10, 11, 12]
    assert summary["summary"]["agents"]["follower_0"]["path_length_m"]["n"] == 3
    md = (out / "summary.md").read_text()
    assert "| metric | follower_0 | follower_1 |" in md
    assert "obstacle 0: disc (m)" in md  # Table 1 layout: the tracker avoided obstacle 0
    pngs = sorted(p.name for p in (out / "plots").glob("*.png"))
    assert "episode_0000_trajectories.png" in pngs
    assert "episode_0000_follower_0_tracking.png" in pngs
    assert all((out / "plots" / p).stat().st_size > 1000 for p in pngs)


def test_evaluate_same_seed_is_bit_identical_and_seeds_matter(tmp_path):
    a = _evaluate(tmp_path, "a", make_plots=False)
    b = _evaluate(tmp_path, "b", make_plots=False)
    for k in range(3):
        ja = (a.out_dir / f"episode_{k:04d}.json").read_text()
        jb = (b.out_dir / f"episode_{k:04d}.json").read_text()
        assert ja == jb
    assert (a.out_dir / "summary.json").read_text() == (b.out_dir / "summary.json").read_text()
    ma = [d["metrics"]["agents"]["follower_1"]["path_length_m"] for d in a.documents]
    assert len(set(ma)) == 3  # the random policy is seeded per episode (seed + k)


def test_evaluate_without_out_dir_and_bad_arguments(tmp_path):
    res = _evaluate(tmp_path, out_dir=None, episodes=1)
    assert res.out_dir is None and res.files == {} and len(res.records) == 1
    with pytest.raises(ValueError, match="episodes"):
        _evaluate(tmp_path, episodes=0)
    with pytest.raises(ValueError, match="seed"):
        _evaluate(tmp_path, seed=-1)
    with pytest.raises(ValueError, match="max_cycles"):
        _evaluate(tmp_path, max_cycles=0)


# ---------------------------------------------------------------------------------------------
# schema

def _doc(tmp_path):
    return _evaluate(tmp_path, out_dir=None, episodes=1).documents[0]


@pytest.mark.parametrize("use_js", [True, False])
def test_schema_rejects_bad_documents(tmp_path, use_js):
    doc = json.loads(json.dumps(_doc(tmp_path)))
    schema.validate_episode(doc, use_jsonschema=use_js)
    bad = copy.deepcopy(doc)
    del bad["seed"]
    with pytest.raises(schema.EpisodeSchemaError, match="seed"):
        schema.validate_episode(bad, use_jsonschema=use_js)
    bad = copy.deepcopy(doc)
    bad["metrics"]["agents"]["follower_0"]["path_length_m"] = -1.0
    with pytest.raises(schema.EpisodeSchemaError):
        schema.validate_episode(bad, use_jsonschema=use_js)
    bad = copy.deepcopy(doc)
    bad["metrics"]["agents"]["follower_0"]["regain_time_s"] = float("nan")
    with pytest.raises(schema.EpisodeSchemaError, match="not finite"):
        schema.validate_episode(bad, use_jsonschema=use_js)
    bad = copy.deepcopy(doc)
    bad["metrics"]["agents"]["follower_0"]["surprise"] = 1
    with pytest.raises(schema.EpisodeSchemaError, match="surprise"):
        schema.validate_episode(bad, use_jsonschema=use_js)
    bad = copy.deepcopy(doc)
    bad["metrics"]["agents"]["follower_0"]["avoidance_source"] = "guess"
    with pytest.raises(schema.EpisodeSchemaError):
        schema.validate_episode(bad, use_jsonschema=use_js)


def test_schema_lists_every_agent_metric(tmp_path):
    agent_props = schema.load_schema()["$defs"]["agent"]["properties"]
    doc = _doc(tmp_path)
    assert set(doc["metrics"]["agents"]["follower_0"]) == set(agent_props)


def test_mixed_team_obstacle_rows_name_each_followers_own_policy(tmp_path):
    # issue #14 item 6: both rows used to say "random,tracker"
    res = _evaluate(tmp_path, episodes=1, max_cycles=30, make_plots=False,
                    save_timeseries=False)
    md = (res.out_dir / "summary.md").read_text()
    section = md.split("## Path length while avoiding each obstacle (Table 1)")[1]
    rows = [ln for ln in section.splitlines() if ln.startswith("| follower_")]
    assert len(rows) == 4  # two tables (until regained / flag only) x two followers
    for ln in rows:
        follower, policy = [c.strip() for c in ln.strip("|").split("|")][:2]
        assert policy == {"follower_0": "tracker", "follower_1": "random"}[follower], ln


def test_obstacle_labels_name_followers_by_agent_name():
    # issue #14 item 6: labels said "follower 1/2" beside the agent names follower_0/1
    import re

    from formation_marl.sim.scenarios import list_scenarios, load_scenario

    for name in list_scenarios():
        cfg = load_scenario(name)
        agents = set(cfg.follower_names)
        for ob in cfg.obstacles:
            for word in re.findall(r"follower\S*", ob.label or ""):
                assert word.rstrip(",)") in agents, (name, ob.label)


# ---------------------------------------------------------------------------------------------
# report and plots

def test_markdown_table_and_ci_format():
    t = report.markdown_table(["a", "b"], [["x", 1.23456], ["y", None]])
    assert t.splitlines() == ["| a | b |", "| :--- | ---: |", "| x | 1.235 |", "| y | – |"]
    assert report.format_ci({"mean": 1.0, "ci_low": 0.5, "ci_high": 1.5, "n": 4}) == \
        "1.000 [0.500, 1.500]"
    assert report.format_ci({"mean": None, "ci_low": None, "ci_high": None, "n": 0}) == "–"
    with pytest.raises(ValueError, match="cells"):
        report.markdown_table(["a", "b"], [["x"]])


def test_overlay_and_trajectory_plots(tmp_path):
    env = FakeEnv(max_cycles=25)
    r1 = run_episode(env, {a: Tracker([a]) for a in env.possible_agents}, seed=0)
    r2 = run_episode(env, {a: Zero([a]) for a in env.possible_agents}, seed=0)
    fig = plots.plot_overlay({"tracker": r1, "zero": r2}, "follower_0", "bearing_error",
                             path=tmp_path / "o.png")
    ax = fig.axes[0]
    assert [ln.get_label() for ln in ax.get_lines()][:2] == ["tracker", "zero"]
    np.testing.assert_allclose(ax.get_lines()[1].get_ydata(),
                               r2.agents["follower_0"].bearing_error)
    assert (tmp_path / "o.png").stat().st_size > 1000
    with pytest.raises(ValueError, match="quantity"):
        plots.plot_overlay({"t": r1}, "follower_0", "speed")
    assert plots.plot_velocity_errors(r1, "follower_0") is None
    files = plots.plot_episode(r1, tmp_path / "p", prefix="x")
    assert set(files) == {"trajectories", "follower_0_tracking", "follower_0_formation",
                          "follower_1_tracking", "follower_1_formation"}
    # the shaded avoidance interval of the tracker covers steps 4..8
    assert plots.avoidance_runs(r1.agents["follower_0"]) == [(4, 8)]


# ---------------------------------------------------------------------------------------------
# CLI helpers

def _parse(argv):
    from formation_marl.commands import evaluate as cmd

    p = argparse.ArgumentParser()
    cmd.add_arguments(p)
    return cmd, p.parse_args(argv)


def test_cli_policy_for_syntax_and_unknown_policy():
    cmd, args = _parse(["--scenario", "x", "--policy-for", "follower_1"])
    with pytest.raises(ValueError, match="AGENT=POLICY"):
        cmd.run(args)
    cmd, args = _parse(["--scenario", "x", "--policy", "nope"])
    with pytest.raises(ValueError, match=r"--policy: unknown policy 'nope'; allowed: .*zero"):
        cmd.run(args)
    cmd, args = _parse(["--scenario", "x", "--policy", "zero", "--policy-for", "follower_0=bad"])
    with pytest.raises(ValueError, match=r"--policy-for: unknown policy 'bad'"):
        cmd.run(args)
    assert cmd.parse_policy_for(["follower_1=apfm", " follower_0 = zero "]) == {
        "follower_1": "apfm", "follower_0": "zero"}
    with pytest.raises(ValueError, match="twice"):
        cmd.parse_policy_for(["a=x", "a=y"])


# ---------------------------------------------------------------------------------------------
# Integration with the real formation_v0 (skipped until it can be built)

def _real_env_or_skip():
    """The real env (name kept for history: it no longer skips; a broken import fails)."""
    from formation_marl.envs import formation_v0
    from formation_marl.sim.scenarios import list_scenarios

    assert "paper_static" in list_scenarios()
    return formation_v0.parallel_env(scenario="paper_static", max_cycles=100), "paper_static"


def test_real_env_zero_policy_100_steps():
    from formation_marl.baselines import ZeroPolicy

    env, _ = _real_env_or_skip()
    pol = ZeroPolicy(env.possible_agents)
    rec = run_episode(env, {a: pol for a in env.possible_agents}, seed=0, max_cycles=100)
    assert rec.n_steps == 100
    for tr in rec.agents.values():
        assert np.all(np.diff(tr.time) > 0)
        assert np.all(np.diff(tr.path_length) >= 0)
        assert tr.avoidance_source == "clearance"
    json.dumps(episode_metrics(rec), allow_nan=False)


def test_real_env_evaluate_validates_and_is_deterministic(tmp_path):
    env, name = _real_env_or_skip()
    env.close()
    kw = dict(episodes=2, seed=4, max_cycles=60, quiet=True, n_resamples=100)
    a = evaluate(name, {"default": "random"}, out_dir=tmp_path / "a", **kw)
    b = evaluate(name, {"default": "random"}, out_dir=tmp_path / "b", make_plots=False, **kw)
    for k in range(2):
        doc = json.loads((a.out_dir / f"episode_{k:04d}.json").read_text())
        schema.validate_episode(doc)
        assert doc["scenario"]["config"] is not None
        assert (a.out_dir / f"episode_{k:04d}.json").read_text() == \
            (b.out_dir / f"episode_{k:04d}.json").read_text()
    assert (a.out_dir / "plots" / "episode_0000_trajectories.png").exists()


def test_real_env_mixed_team_uses_policy_diagnostics(tmp_path):
    env, name = _real_env_or_skip()
    env.close()
    res = evaluate(name, {"default": "expert", "follower_1": "apfm"}, episodes=1, seed=0,
                   out_dir=None, max_cycles=40, quiet=True, n_resamples=50)
    doc = res.documents[0]
    assert doc["policies"] == {"follower_0": "expert", "follower_1": "apfm"}
    schema.validate_episode(json.loads(json.dumps(doc)))
    for agent in ("follower_0", "follower_1"):
        m = doc["metrics"]["agents"][agent]
        assert m["avoidance_source"] == "policy"
        assert m["tracking_error_source"] == "policy"
        assert m["velocity_error_rms"] is not None
        assert m["n_steps"] == 40


def test_real_env_cli_unknown_agent_lists_agents(tmp_path):
    _real_env_or_skip()[0].close()
    cmd, args = _parse(["--scenario", "paper_static", "--policy-for", "follower_9=apfm",
                        "--quiet", "--out", str(tmp_path / "x")])
    with pytest.raises(ValueError, match=r"--policy-for: .*follower_9.*follower_0"):
        cmd.run(args)
    assert not (tmp_path / "x").exists()


def test_zero_step_episode_document_is_valid():
    env = FakeEnv(max_cycles=10)
    rec = run_episode(env, {a: Zero([a]) for a in env.possible_agents}, seed=0, max_cycles=0)
    assert rec.n_steps == 0
    from formation_marl.evaluation.runner import episode_document

    doc = json.loads(json.dumps(episode_document(rec, episode=0), allow_nan=False))
    schema.validate_episode(doc)
    schema.validate_episode(doc, use_jsonschema=False)
    assert doc["metrics"]["agents"]["follower_0"]["path_length_m"] == 0.0


def test_episode_json_records_the_resolved_episode_length(tmp_path):
    from formation_marl.evaluation.runner import evaluate

    res = evaluate("paper_static", "zero", episodes=1, seed=0, out_dir=tmp_path, max_cycles=30,
                   make_plots=False, save_timeseries=False, quiet=True, n_resamples=50)
    doc = res.documents[0]
    assert doc["scenario"]["config"]["max_cycles"] == 30
    assert doc["max_cycles"] == 30 and res.summary["max_cycles"] == 30
