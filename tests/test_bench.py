"""``formation-marl bench``: a floor ratio measured while the machine's load changed is withheld
and said so, instead of printing a number like env/pymunk 0.60 (issue #14 item 9). Timing is
replaced by synthetic rounds here, so the verdicts have known answers."""

from __future__ import annotations

import argparse

import pytest

from formation_marl.commands import bench


def test_round_spread_is_median_over_fastest():
    assert bench.round_spread([1.0, 1.0, 1.0]) == 1.0
    assert bench.round_spread([2.0, 1.0, 3.0, 9.0]) == pytest.approx(2.5)  # (2+3)/2 / 1


@pytest.mark.parametrize("spreads, env_over_min, verdict", [
    ({"env": 1.05, "pymunk": 1.1, "min": 1.02, "world": 3.0}, 20.0, None),  # world: not a floor
    ({"env": 2.1, "pymunk": 1.05, "min": 1.05}, 24.0, "env"),
    ({"env": 1.1, "pymunk": 1.6, "min": 1.05}, 20.0, "pymunk"),
    ({"env": 1.0, "pymunk": 1.0, "min": 1.0}, 0.8, "env/min 0.80 < 1"),
])
def test_floor_verdict(spreads, env_over_min, verdict):
    out = bench.floor_verdict({"round_spread": spreads, "env_over_min": env_over_min})
    if verdict is None:
        assert out is None
    else:
        assert out is not None and verdict in out


def _run_with_rounds(monkeypatch, capsys, rounds):
    """``bench`` on one small cell with the timer replaced by ``rounds`` (name -> seconds)."""
    monkeypatch.setattr(bench, "_time_rounds", lambda fns, steps, **kw: {
        name: list(rounds[name]) for name in fns})
    parser = argparse.ArgumentParser()
    bench.add_arguments(parser)
    assert bench.run(parser.parse_args(["--followers", "2", "--obstacles", "0", "--rays", "4",
                                        "--steps", "1"])) == 0
    return capsys.readouterr().out.strip().splitlines()


STEADY = {"env": [1e-4] * 10, "world+queries": [8e-5] * 10, "world": [7e-5] * 10,
          "pymunk": [8e-5] * 10, "min": [5e-6] * 10}


def test_steady_rounds_print_the_ratios(monkeypatch, capsys):
    lines = _run_with_rounds(monkeypatch, capsys, STEADY)
    row = lines[3].split()
    assert row[9] == "1.25" and row[-1] == "20.00"  # env/pymunk, env/min
    assert bench.UNTRUSTED not in "\n".join(lines)
    assert lines[-1].endswith("env/pymunk <= 1.5 in 1/1 cells with a trustworthy floor")


def test_busy_machine_withholds_the_floor_ratio_and_says_why(monkeypatch, capsys):
    # the env's fastest round came in a quiet moment, the floor's rounds were all slowed down
    busy = dict(STEADY, env=[6e-5] + [1.5e-4] * 9)
    lines = _run_with_rounds(monkeypatch, capsys, busy)
    row = lines[3].split()
    assert row[9] == bench.UNTRUSTED and row[-1] == bench.UNTRUSTED  # not 0.75 / 12.00
    note = next(ln for ln in lines if ln.startswith(bench.UNTRUSTED + " 2 followers"))
    assert "not trustworthy" in note and "env" in note and "2.50x" in note
    assert "env/pymunk 0.75" in note  # the withheld number is still shown, marked
    assert lines[-1].endswith("in 0/0 cells with a trustworthy floor (1 of 1 not trustworthy)")
