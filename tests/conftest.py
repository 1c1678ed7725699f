"""Shared fixtures.

``default_reproduction``: ONE full ``formation-marl reproduce`` on its embedded defaults per test
session (about a minute on 2 cores), shared by the slow tests that need its episodes: the full
reproduction test (tests/test_reproduce.py) and the expert's closed-loop acceptance
(tests/test_expert_acceptance.py), which used to play the same Table 1 episodes a second time.
"""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def default_reproduction(tmp_path_factory):
    """:class:`~formation_marl.evaluation.reproduction.ReproductionResult` of ``reproduce()``
    with every default (all paper scenarios, expert and APFM, TABLE1_EPISODES Table 1
    episodes), written under a temporary directory; ``.records`` holds every episode."""
    from formation_marl.evaluation.reproduction import reproduce

    root = tmp_path_factory.mktemp("reproduce")
    return reproduce(out_dir=root / "out", report_dir=root / "docs", quiet=True)
