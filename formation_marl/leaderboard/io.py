"""Files of the leaderboard: atomic writes, deterministic JSON, run provenance."""

from __future__ import annotations

import datetime as _dt
import json
import os
import tempfile
from pathlib import Path
from typing import Any

__all__ = ["atomic_write_bytes", "atomic_write_text", "dump_json", "json_text", "provenance",
           "versions"]


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` so that readers see the old file or the new one, never a part:
    a temporary file in the same folder, flushed to disk, then ``os.replace``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual file mode
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_text(path: str | Path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def json_text(doc: Any, compact: bool = False) -> str:
    """Deterministic JSON (insertion order, 2-space indent -- or one line with ``compact`` --,
    no NaN) ending in a newline."""
    if compact:
        return json.dumps(doc, separators=(",", ":"), allow_nan=False, ensure_ascii=False) + "\n"
    return json.dumps(doc, indent=2, allow_nan=False, ensure_ascii=False) + "\n"


def dump_json(doc: Any, path: str | Path, compact: bool = False) -> Path:
    return atomic_write_text(path, json_text(doc, compact))


#: the distributions that decide an episode
_EPISODE_PACKAGES = ("formation-marl", "pettingzoo", "gymnasium", "pymunk", "numpy")


def versions() -> dict[str, str]:
    """Versions of the packages that decide an episode (and of Python), keyed by import name
    (``formation_marl``, ...): :func:`formation_marl.evaluation.provenance.package_versions`."""
    from formation_marl.evaluation.provenance import package_versions

    return {name.replace("-", "_"): version
            for name, version in package_versions(_EPISODE_PACKAGES).items()}


def provenance() -> dict[str, Any]:
    """Commit (with uncommitted source changes), UTC date and package versions."""
    from formation_marl.evaluation.reproduction import git_state

    git = git_state()
    return {"commit": git["commit"] if git else "unknown",
            "dirty": git["dirty"] if git else [],
            "date": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "versions": versions()}
