"""README.md's "A short example" runs and prints the same value every run (issue #14 item 11:
it sampled actions from unseeded spaces)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _example() -> str:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    section = readme.split("## A short example", 1)[1]
    match = re.search(r"```python\n(.+?)\n```", section, re.S)
    assert match, "README.md's 'A short example' has no python block"
    return match.group(1)


def test_readme_example_prints_the_same_value_every_run(tmp_path):
    code = _example()
    # run outside the checkout (from its root the local formation_marl/ folder would shadow
    # the installed package's mapped subpackages)
    outs = [subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                           text=True, timeout=300, check=True).stdout for _ in range(2)]
    assert outs[0] == outs[1]
    value = float(outs[0].strip())
    assert value == value and value >= 0.0  # a distance error, not NaN
