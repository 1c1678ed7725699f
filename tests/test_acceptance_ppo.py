"""scripts/acceptance_ppo.py: chunked evaluation merges to the same numbers as one pass, every
team plays the same worlds, and bad arguments are refused with the field named."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from formation_marl.baselines.ppo_policy import PPOPolicy

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "acceptance_ppo.py"


@pytest.fixture(scope="module")
def acceptance():
    spec = importlib.util.spec_from_file_location("acceptance_ppo", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _run(acceptance, tmp_path, name, *extra):
    out = tmp_path / f"{name}.json"
    assert acceptance.main(["clutter", "--episodes", "2", "--max-cycles", "15",
                            "--json", str(out), *extra]) == 0
    return json.loads(out.read_text())


def test_chunks_merge_to_the_numbers_of_one_pass(acceptance, tmp_path):
    whole = _run(acceptance, tmp_path, "whole", "--chunk", "2", "--baselines", "expert,apfm",
                 "--mixed")
    split = _run(acceptance, tmp_path, "split", "--chunk", "1", "--baselines", "expert,apfm",
                 "--mixed")
    keys = ("entry", "episodes", "collision_free", "distance_rms", "collisions_total")
    assert ([{k: e[k] for k in keys} for e in whole["entries"]]
            == [{k: e[k] for k in keys} for e in split["entries"]])
    labels = [e["entry"] for e in whole["entries"]]
    assert labels == ["expert", "apfm", "clutter (learned)",
                      "clutter (mixed follower_0=expert)", "clutter (mixed follower_1=expert)"]
    assert all(e["episodes"] == 2 for e in whole["entries"])
    assert whole["seeds"] == [0, 1]
    shipped_seed = PPOPolicy.load("clutter").metadata["training"]["seed"]
    expert = whole["entries"][0]
    for e in whole["entries"][1:]:
        assert e["rms_vs_expert"] == pytest.approx(e["distance_rms"] / expert["distance_rms"])
        # the bar is judged for learned entries only, from the two numbers it is made of
        assert ("passes" in e) == (e["entry"] != "apfm")
        if "passes" in e:
            assert e["passes"] == (e["collision_free"] >= 0.95 and e["rms_vs_expert"] <= 1.5)
            assert e["training"]["seed"] == shipped_seed
    # different teams on the same worlds do differ (a shared result would hide a wiring bug)
    assert len({e["distance_rms"] for e in whole["entries"]}) > 1

    # a later run takes the baselines from this one (same worlds) and gets the same numbers
    later = _run(acceptance, tmp_path, "later", "--baselines", "none", "--reference",
                 str(tmp_path / "whole.json"), "--mixed", "--mixed-episodes", "1")
    assert [e["entry"] for e in later["entries"]] == labels
    assert [e.get("from") for e in later["entries"]][:2] == [str(tmp_path / "whole.json")] * 2
    assert later["entries"][2] == {**whole["entries"][2], "eval_cpu_s":
                                   later["entries"][2]["eval_cpu_s"]}
    assert [e["episodes"] for e in later["entries"]] == [2, 2, 2, 1, 1]
    # mixed teams on the first world only are compared with the expert on that world
    first_world = whole["entries"][0]["episode_rms"][0]
    for e in later["entries"][3:]:
        assert e["expert_rms_same_worlds"] == first_world
        assert e["rms_vs_expert"] == pytest.approx(e["distance_rms"] / first_world)
    # ... and refuses a reference measured on other worlds
    with pytest.raises(SystemExit, match="--reference.*seeds"):
        acceptance.main(["clutter", "--episodes", "3", "--max-cycles", "15", "--baselines",
                         "none", "--reference", str(tmp_path / "whole.json")])


def test_a_fixed_scenario_is_reported_as_not_the_acceptance_task(acceptance, tmp_path):
    res = _run(acceptance, tmp_path, "dyn", "--baselines", "expert", "--scenario",
               "paper_dynamic", "--scenario-episodes", "1")
    tasks = [(e["task"]["scenario"], e["task"]["acceptance_task"], e["episodes"])
             for e in res["entries"]]
    assert tasks == [("random_clutter", True, 2)] * 2 + [("paper_dynamic", False, 1)] * 2


@pytest.mark.parametrize("args, field", [
    (["--episodes", "0"], "--episodes"),
    (["--jobs", "0"], "--jobs"),
    (["--seed", "1000"], "--seed"),
])
def test_bad_arguments_name_the_field(acceptance, args, field, capsys):
    with pytest.raises(SystemExit):
        acceptance.main(["clutter", *args])
    assert field in capsys.readouterr().err


def test_baselines_must_include_the_expert(acceptance):
    with pytest.raises(SystemExit, match="--baselines"):
        acceptance.main(["clutter", "--baselines", "apfm"])


def test_no_baselines_only_with_a_reference(acceptance, capsys):
    with pytest.raises(SystemExit):
        acceptance.main(["clutter", "--baselines", "none"])
    assert "--reference" in capsys.readouterr().err


def test_a_reference_that_never_appears_is_an_error_naming_it(acceptance, tmp_path):
    missing = tmp_path / "not_yet.json"
    with pytest.raises(SystemExit, match="--reference.*not_yet.json"):
        acceptance.main(["clutter", "--episodes", "1", "--max-cycles", "5", "--baselines",
                         "none", "--reference", str(missing)])
