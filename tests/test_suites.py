"""The seeded suites behind ``formation-marl suite`` (issue #10): worlds, conditions, scoring,
aggregation, the soak and the cost probe, and the command's input checks."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from formation_marl.cli import main
from formation_marl.evaluation import suites
from formation_marl.evaluation.suites import (
    CONDITIONS,
    SETTINGS,
    EpisodeScore,
    play,
    scenario_for,
    summarise,
    wilson,
)


def test_wilson_interval_matches_scipy():
    stats = pytest.importorskip("scipy.stats")
    for k, n in [(0, 20), (1, 20), (19, 20), (20, 20), (198, 200), (50, 97)]:
        ref = stats.binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
        lo, hi = wilson(k, n)
        assert lo == pytest.approx(ref.low, abs=1e-3) and hi == pytest.approx(ref.high, abs=1e-3)
        assert lo <= k / n <= hi
    assert wilson(0, 0) == (0.0, 1.0)


def test_scenario_for_applies_setting_and_condition():
    sc = scenario_for("line4", "combined", 123, max_cycles=40)
    assert len(sc.followers) == SETTINGS["line4"]["n_followers"]
    assert sc.max_cycles == 40
    assert sc.sensor.noise_std == pytest.approx(0.03)
    assert sc.sensor.dropout_prob == pytest.approx(0.035)
    assert sc.disturbance.max_torque == pytest.approx(3.0)
    # the comms window covers every follower of the world, whatever its count
    assert list(sc.comms.loss_followers) == list(sc.follower_names)
    clean = scenario_for("line4", "clean", 123)
    assert clean.sensor.noise_std == 0.0 and clean.disturbance.max_torque == 0.0
    # same world (obstacles) under every condition: only the faults differ
    def centres(s):
        return np.array([o.centre() for o in s.obstacles], dtype=float)

    np.testing.assert_array_equal(centres(clean), centres(sc))
    other = centres(scenario_for("line4", "clean", 124))
    assert other.shape != centres(clean).shape or not np.array_equal(other, centres(clean))


@pytest.mark.parametrize(("setting", "condition", "field"), [
    ("nope", "clean", "setting"), ("defaults", "nope", "condition")])
def test_scenario_for_rejects_unknown_names(setting, condition, field):
    with pytest.raises(ValueError, match=f"{field}: 'nope'"):
        scenario_for(setting, condition, 0)


def test_play_scores_one_episode_reproducibly():
    a = play("defaults", "noise", "apfm", 7, max_cycles=60)
    b = play("defaults", "noise", "apfm", 7, max_cycles=60)
    assert a.steps == 60 and a.followers == 2
    assert a.policy_s > 0 and a.env_s > 0
    strip = {"policy_s": 0.0, "env_s": 0.0}
    assert dataclasses.replace(a, **strip) == dataclasses.replace(b, **strip)
    assert math.isfinite(a.distance_error_rms_m) and a.distance_error_rms_m >= 0


def _score(policy, seed, collisions, switches=1, rms=0.1):
    return EpisodeScore(setting="defaults", condition="clean", policy=policy, seed=seed,
                        collisions=collisions, min_clearance_m=0.05 - 0.01 * collisions,
                        distance_error_rms_m=rms, bearing_error_rms_rad=2 * rms,
                        switches_max_per_obstacle=switches, switches=2 * switches,
                        policy_s=0.2, env_s=0.1, steps=100, followers=2)


def test_summarise_counts_rates_and_costs():
    scores = [_score("expert", s, collisions=int(s == 3), switches=1 + 2 * (s == 1),
                     rms=0.1 * (s + 1)) for s in range(4)]
    scores += [_score("apfm", s, collisions=1) for s in range(2)]
    rows = {r["policy"]: r for r in summarise(scores)}
    e = rows["expert"]
    assert (e["episodes"], e["collision_free"]) == (4, 3)
    assert e["collision_free_rate"] == pytest.approx(0.75)
    assert e["collision_free_ci95"] == pytest.approx(wilson(3, 4))
    assert e["seeds"] == (0, 3)
    assert e["distance_error_rms_m"] == pytest.approx(0.25)
    assert e["switches_max_per_obstacle"] == 3 and e["episodes_switches_le_2"] == 3
    assert e["switches_per_episode"] == pytest.approx((2 + 6 + 2 + 2) / 4)
    assert e["min_clearance_m"] == pytest.approx(0.04)
    # 0.2 s over 4 episodes x 100 steps x 2 followers; 0.1 s over 4 x 100 env steps
    assert e["policy_us_per_follower_step"] == pytest.approx(1e6 * 0.8 / 800)
    assert e["env_us_per_step"] == pytest.approx(1e6 * 0.4 / 400)
    assert rows["apfm"]["collision_free"] == 0


def test_soak_short_run_is_clean():
    counts = suites.soak(steps=300, seed=3, max_cycles=100)
    assert counts["steps"] == 300 and counts["episodes"] >= 3
    assert counts["nan"] == counts["tunnelling"] == counts["blow_up"] == 0
    assert counts["min_clearance_m"] > -0.5 and 0.0 <= counts["max_speed_ratio"] <= 1.5


def test_cost_reports_policy_and_env_per_step():
    r = suites.cost("paper_static", steps=10, rounds=1)
    assert r["followers"] == 2
    assert r["policy_us_per_follower_step"] > 0 and r["env_us_per_step"] > 0
    assert r["ratio"] == pytest.approx(r["policy_us_per_follower_step"] / r["env_us_per_step"])


@pytest.mark.parametrize(("argv", "message"), [
    (["suite", "acceptance", "--worlds", "0"], "--worlds"),
    (["suite", "acceptance", "--seed", "-1"], "--seed"),
    (["suite", "faults", "--jobs", "0"], "--jobs"),
    (["suite", "acceptance", "--settings", "defaults,nope"], "'nope'"),
    (["suite", "faults", "--conditions", "rain"], "'rain'"),
    (["suite", "acceptance", "--policies", ","], "--policies"),
    (["suite", "acceptance", "--max-cycles", "0"], "--max-cycles"),
    (["suite", "soak", "--steps", "0"], "--steps"),
    (["suite", "cost", "--steps", "3"], "--steps"),
])
def test_suite_bad_flags_exit_2_naming_the_flag(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_suite_acceptance_cli_prints_and_writes_rows(tmp_path, capsys):
    out = tmp_path / "rows.json"
    code = main(["suite", "acceptance", "--worlds", "2", "--seed", "40", "--settings",
                 "defaults", "--conditions", "clean", "--policies", "apfm,formation_only",
                 "--max-cycles", "30", "--quiet", "--json", str(out)])
    text = capsys.readouterr().out
    assert code == 0 and "worlds 40-41, 4 episodes" in text and "formation_only" in text
    data = json.loads(out.read_text())
    assert len(data["rows"]) == 2 and len(data["episodes"]) == 4
    assert sorted({e["seed"] for e in data["episodes"]}) == [40, 41]
    assert np.all([e["steps"] == 30 for e in data["episodes"]])
    assert set(CONDITIONS) >= {"clean", "noise+disturbance", "combined"}


def test_run_suite_is_world_major_and_log_round_trips(tmp_path, capsys):
    log = tmp_path / "acc.jsonl"
    code = main(["suite", "acceptance", "--worlds", "2", "--seed", "50", "--settings",
                 "defaults", "--conditions", "clean", "--policies", "zero,formation_only",
                 "--max-cycles", "15", "--quiet", "--log", str(log)])
    assert code == 0
    lines = log.read_text().splitlines()
    # world 50 for every policy before world 51: a run stopped early stays comparable
    assert [json.loads(x)["seed"] for x in lines] == [50, 50, 51, 51]
    assert [json.loads(x)["policy"] for x in lines] == ["zero", "formation_only"] * 2
    printed = capsys.readouterr().out
    with log.open("a") as f:
        f.write('{"setting": "def')  # the torn last line of a stopped run
    assert main(["suite", "table", "--log", str(log)]) == 0
    table = capsys.readouterr().out
    assert "4 episodes, worlds 50-51 (2 worlds)" in table
    # the same rows as the run printed
    assert table.splitlines()[1:] == printed.splitlines()[1:]
    assert len(suites.read_log(log)) == 4


def test_suite_table_rejects_a_missing_or_foreign_log(tmp_path, capsys):
    assert main(["suite", "table"]) == 2
    assert "--log" in capsys.readouterr().err
    assert main(["suite", "table", "--log", str(tmp_path / "none.jsonl")]) == 2
    assert "does not exist" in capsys.readouterr().err
    other = tmp_path / "other.jsonl"
    other.write_text('{"a": 1}\n')
    assert main(["suite", "table", "--log", str(other)]) == 2
    err = capsys.readouterr().err
    assert "line 1" in err and "Traceback" not in err
