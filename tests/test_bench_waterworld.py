"""``formation-marl bench --waterworld PYTHON``: the issue's reference env timed in the same run.

PettingZoo 1.28 no longer ships waterworld_v4, so these tests use a stand-in ``pettingzoo.sisl``
package on the child interpreter's path (the real one needs PettingZoo <= 1.24, pymunk 6 and
numpy < 2 in another environment: docs/benchmarks.md)."""

from __future__ import annotations

import argparse
import sys
import textwrap

import pytest

from formation_marl.cli import main
from formation_marl.commands import bench

FAKE_WATERWORLD = textwrap.dedent('''
    import time


    class _Env:
        possible_agents = ["pursuer_0", "pursuer_1"]

        def __init__(self):
            self.agents, self.t = [], 0

        def reset(self, seed=None):
            self.agents, self.t = list(self.possible_agents), 0

        def step(self, actions):
            assert set(actions) == set(self.agents)
            time.sleep(0.001)  # 1 ms per env step: at most 2,000 agent-steps/s
            self.t += 1
            if self.t == 7:  # an episode end mid-round: the timing loop resets
                self.agents = []


    def parallel_env():
        return _Env()
''')


@pytest.fixture
def fake_waterworld(tmp_path, monkeypatch):
    pkg = tmp_path / "pettingzoo" / "sisl"
    pkg.mkdir(parents=True)
    (tmp_path / "pettingzoo" / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("")
    (pkg / "waterworld_v4.py").write_text(FAKE_WATERWORLD)
    monkeypatch.setenv("PYTHONPATH", str(tmp_path))
    return sys.executable


def test_waterworld_rate_comes_from_the_child_interpreter(fake_waterworld):
    rate = bench.waterworld_agent_steps(fake_waterworld, steps=20, rounds=2)
    assert 100.0 < rate <= 2000.0  # 2 agents per >= 1 ms step


def test_bench_table_shows_the_multiple_of_waterworld(fake_waterworld, capsys):
    parser = argparse.ArgumentParser()
    bench.add_arguments(parser)
    args = parser.parse_args(["--followers", "2", "--obstacles", "0", "--rays", "4",
                              "--steps", "10", "--waterworld", fake_waterworld])
    assert bench.run(args) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert "waterworld_v4" in lines[0] and lines[1].split()[-3:] == ["agent/s", "x", "ww"]
    row = lines[3].split()
    agent_rate, ww_rate, ratio = float(row[3]), float(row[-2]), float(row[-1])
    assert ww_rate <= 2000.0 and ratio == pytest.approx(agent_rate / ww_rate, rel=0.05, abs=0.06)
    assert "x waterworld_v4 (same run) in" in lines[-1]


def test_interpreter_without_waterworld_is_a_clear_error(capsys):
    # this test environment's PettingZoo (1.28) has no sisl.waterworld_v4
    code = main(["bench", "--followers", "2", "--obstacles", "0", "--waterworld", sys.executable])
    err = capsys.readouterr().err
    assert code == 2 and "--waterworld" in err and "waterworld_v4" in err
    assert "Traceback" not in err


def test_missing_interpreter_is_a_clear_error(tmp_path, capsys):
    code = main(["bench", "--followers", "2", "--obstacles", "0",
                 "--waterworld", str(tmp_path / "no-python")])
    err = capsys.readouterr().err
    assert code == 2 and "--waterworld" in err and "cannot run" in err
