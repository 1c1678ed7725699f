"""What produced a result: installed package versions and the code's commit.

Saved with every reproduction run (``run.json``, ``reproduction.json``) and shown in the
report, so that two runs whose numbers differ can be told apart by their inputs: the same
commit with the same package versions gives the same numbers; a different numpy, pymunk, ...
can move chaotic closed-loop episodes (docs/reproduction.md's snapshot check says by how much
it tolerates).

Nothing here imports the packages it reports (``importlib.metadata`` reads the installed
distributions), so asking for torch's version costs nothing when torch is not needed.
"""

from __future__ import annotations

import importlib.metadata
import json
import platform
import subprocess
from pathlib import Path
from typing import Any

__all__ = ["RECORDED_PACKAGES", "NOT_INSTALLED", "UNKNOWN_COMMIT", "package_versions",
           "git_state", "code_commit", "provenance"]

#: distributions whose versions are recorded (the numbers depend on the first four; torch and
#: stable-baselines3 on learned policies; matplotlib draws the figures)
RECORDED_PACKAGES: tuple[str, ...] = ("formation-marl", "numpy", "pymunk", "pettingzoo",
                                      "gymnasium", "torch", "stable-baselines3", "matplotlib")
NOT_INSTALLED = "not installed"
#: the commit when neither a git checkout nor pip's install record names one
UNKNOWN_COMMIT = "unknown"

#: source folders whose uncommitted changes are listed (they change the numbers)
_SOURCE_DIRS = ("formation_marl", "baselines", "envs", "train", "configs")


def package_versions(names: tuple[str, ...] = RECORDED_PACKAGES) -> dict[str, str]:
    """``distribution -> installed version`` (:data:`NOT_INSTALLED` when absent), plus
    ``python``."""
    out = {}
    for name in names:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = NOT_INSTALLED
    out["python"] = platform.python_version()
    return out


def git_state(root: str | Path | None = None) -> dict[str, Any] | None:
    """``{"commit": short hash, "dirty": [changed source files]}`` of the checkout holding this
    package, or None when it is not a git checkout (e.g. an installed wheel) or git is missing.
    """
    root = Path(root) if root is not None else Path(__file__).resolve().parents[2]
    if not (root / ".git").exists():
        return None
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root,
                                capture_output=True, text=True, timeout=10, check=True)
        status = subprocess.run(["git", "status", "--porcelain", "--", *_SOURCE_DIRS],
                                cwd=root, capture_output=True, text=True, timeout=10,
                                check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    dirty = sorted(line[3:].strip() for line in status.stdout.splitlines()
                   if line.strip() and line[3:].strip().endswith((".py", ".yaml", ".json")))
    return {"commit": commit.stdout.strip(), "dirty": dirty}


def _installed_commit() -> str | None:
    """The commit pip recorded when it installed formation-marl from a VCS URL
    (``direct_url.json``, PEP 610), else None (e.g. ``pip install .`` records no commit)."""
    try:
        text = importlib.metadata.distribution("formation-marl").read_text("direct_url.json")
    except importlib.metadata.PackageNotFoundError:
        return None
    if not text:
        return None
    try:
        commit = json.loads(text).get("vcs_info", {}).get("commit_id")
    except (ValueError, AttributeError):
        return None
    return str(commit)[:12] if commit else None


def code_commit(git: dict[str, Any] | None = None) -> str:
    """The commit of the code that runs: the checkout's (``git_state``; ``+dirty`` when source
    files have uncommitted changes), else the one pip recorded at install time, else
    :data:`UNKNOWN_COMMIT`."""
    git = git_state() if git is None else git
    if git:
        return git["commit"] + ("+dirty" if git.get("dirty") else "")
    return _installed_commit() or UNKNOWN_COMMIT


def provenance() -> dict[str, Any]:
    """``{"commit", "git", "versions", "platform"}`` for a run record."""
    git = git_state()
    return {"commit": code_commit(git or {}), "git": git,
            "versions": package_versions(), "platform": platform.platform()}
