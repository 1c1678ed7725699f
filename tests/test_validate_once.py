"""Seeds, episode lengths, counts and scenarios are checked by one rule each
(formation_marl.sim.config / sim.scenarios.resolve_scenario), whichever entry point takes them
(issue #9 item 3)."""

from __future__ import annotations

import numpy as np
import pytest

from formation_marl.cli import main
from formation_marl.evaluation import runner
from formation_marl.evaluation.reproduction import reproduce
from formation_marl.sim.config import check_count, check_max_cycles, check_seed


def test_the_rules():
    assert check_count(np.int64(3), "n") == 3 and type(check_count(np.int64(3), "n")) is int
    assert check_count(0, "n", minimum=0) == 0
    assert check_count(None, "n", allow_none=True) is None
    assert check_seed(None) is None and check_seed(0) == 0
    assert check_max_cycles(None) is None and check_max_cycles(1) == 1
    for bad in (0, -1, 1.0, True, "2", None):
        with pytest.raises(ValueError, match=r"^n: .* must be an integer >= 1$"):
            check_count(bad, "n")
    with pytest.raises(ValueError, match=r"^jobs: 0 must be an integer >= 1 or None$"):
        check_count(0, "jobs", allow_none=True)
    for bad in (-1, 0.5, False, "0"):
        with pytest.raises(ValueError, match=r"^where: .* expected None or an integer >= 0$"):
            check_seed(bad, "where")
    with pytest.raises(ValueError, match=r"^seed: None is not allowed; expected an integer >= 0$"):
        check_seed(None, allow_none=False)
    for bad in (0, -3, 2.0, True):
        with pytest.raises(ValueError, match=r"^max_cycles: .* must be an integer >= 1 or None$"):
            check_max_cycles(bad)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"seed": -1}, "seed: -1 is not allowed; expected an integer >= 0"),
    ({"seed": None}, "seed: None is not allowed; expected an integer >= 0"),
    ({"episodes": 0}, "episodes: 0 must be an integer >= 1"),
    ({"max_cycles": 0}, "max_cycles: 0 must be an integer >= 1 or None"),
])
def test_evaluate_and_reproduce_share_the_rules(kwargs, message, tmp_path):
    with pytest.raises(ValueError) as ev:
        runner.evaluate("paper_static", "zero", out_dir=None, quiet=True, **kwargs)
    with pytest.raises(ValueError) as rep:
        reproduce(["paper_static"], policies=("expert",), out_dir=tmp_path / "o",
                  report_dir=tmp_path / "r", quiet=True, **kwargs)
    assert str(ev.value) == str(rep.value) == message
    assert not (tmp_path / "o").exists()


EVALUATE = ["evaluate", "--scenario", "paper_static", "--policy", "zero"]


@pytest.mark.parametrize(("argv", "message"), [
    ([*EVALUATE, "--seed", "-1"], "--seed: -1 is not allowed"),
    ([*EVALUATE, "--max-cycles", "0"], "--max-cycles: 0 must be an integer >= 1 or None"),
    ([*EVALUATE, "--episodes", "0"], "--episodes: 0 must be an integer >= 1"),
    (["reproduce", "--jobs", "0"], "--jobs: 0 must be an integer >= 1 or None"),
    (["reproduce", "--seed", "-2"], "--seed: -2 is not allowed"),
    (["render", "--every", "0", "--steps", "1"], "--every: 0 must be an integer >= 1"),
])
def test_cli_flags_use_the_same_rules(argv, message, capsys, tmp_path):
    assert main([*argv, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()


def test_the_episode_length_is_applied_once_to_the_resolved_config():
    cfg, name, source = runner.resolve_scenario("paper_static", 7)
    assert (cfg.max_cycles, name, source) == (7, "paper_static", "paper_static")
    assert runner.resolve_scenario(cfg)[0] is cfg  # a resolved config is trusted as is
    res = runner.evaluate("paper_static", "zero", max_cycles=3, out_dir=None, quiet=True)
    assert res.records[0].n_steps == 3
    assert res.documents[0]["max_cycles"] == 3
    assert res.documents[0]["scenario"]["config"]["max_cycles"] == 3
