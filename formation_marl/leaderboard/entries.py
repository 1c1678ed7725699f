"""Leaderboard entries: a name and one policy spec per run (training seed).

An entry is any policy spec :func:`formation_marl.baselines.make_policy` accepts -- ``expert``,
``apfm``, ``formation_only``, ``random``, ``zero``, ``ppo:PATH`` (and other registered loaders),
or a plug-in ``package.module:factory`` -- or a mixed team ``{"default": spec, agent: spec}``.
A learned entry lists one model per training seed; every run is evaluated on the same frozen
seeds with deterministic actions and its episodes are pooled per task.

Command-line form (:func:`parse_entry`)::

    expert                                    # name "expert", one run
    ppo_clutter=ppo:runs/s0/model.zip,ppo:runs/s1/model.zip,ppo:runs/s2/model.zip

A YAML file (:func:`load_entries`) lists ``{name, runs: [spec, ...]}`` or ``{name, policy}``
items; a spec there may also be a mapping (mixed team).
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from formation_marl.configio import ConfigError, read_yaml

__all__ = ["BUILTIN_ENTRIES", "Entry", "load_entries", "model_path", "parse_entry", "preflight"]

#: the built-in table (``formation-marl leaderboard run`` without ``--entry``)
BUILTIN_ENTRIES = ("expert", "apfm", "formation_only", "random", "zero")

_ENTRY_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")

PolicySpec = str | tuple[tuple[str, str], ...]


def _spec_key(spec: str | Mapping[str, str]) -> PolicySpec:
    if isinstance(spec, str):
        return spec
    if isinstance(spec, Mapping):
        return tuple((str(k), str(v)) for k, v in spec.items())
    raise ConfigError(f"policy: expected a spec string or a mapping agent -> spec, got "
                      f"{type(spec).__name__}")


def spec_mapping(spec: PolicySpec) -> str | dict[str, str]:
    """The form ``formation_marl.evaluation.runner.resolve_policy_spec`` takes."""
    return spec if isinstance(spec, str) else dict(spec)


def spec_text(spec: PolicySpec) -> str:
    if isinstance(spec, str):
        return spec
    return ",".join(f"{a}={s}" for a, s in spec)


def _spec_strings(spec: PolicySpec) -> list[str]:
    return [spec] if isinstance(spec, str) else [s for _, s in spec]


@dataclass(frozen=True)
class Entry:
    """One leaderboard row: ``name`` and the policy spec of each run (training seed)."""

    name: str
    runs: tuple[PolicySpec, ...]

    def __post_init__(self) -> None:
        if not _ENTRY_NAME.match(self.name):
            raise ConfigError(f"entry name {self.name!r} must match [A-Za-z0-9][A-Za-z0-9_.+-]*")
        if not self.runs:
            raise ConfigError(f"entry {self.name!r}: no policy spec")

    @property
    def learned(self) -> bool:
        """True when a run loads a trained model (a ``PREFIX:PATH`` loader spec)."""
        from formation_marl.baselines.base import _LOADERS

        return any(s.split(":", 1)[0] in _LOADERS
                   for spec in self.runs for s in _spec_strings(spec) if ":" in s)

    def training(self) -> list[dict[str, Any] | None]:
        """Training budget of each run (seed, agent steps, wall time, training scenario; None
        when unknown): from the ``run.json`` that ``formation-marl train`` writes beside the
        model (SB3) or in the run directory (RLlib), else from the training record inside an
        SB3 model zip (the shipped ``ppo:clutter`` carries one)."""
        out: list[dict[str, Any] | None] = []
        for spec in self.runs:
            info = None
            for s in _spec_strings(spec):
                prefix, _, rest = s.partition(":")
                if not rest or "." in prefix:
                    continue
                try:
                    path = model_path(prefix, rest)
                except (OSError, ValueError):
                    continue
                run = _training_record(prefix, path)
                if run is not None:
                    info = {"model": rest, "seed": run.get("seed"),
                            "steps": run.get("num_timesteps"),
                            "wall_time_s": run.get("wall_time_s"),
                            "scenario": run.get("scenario")}
                    break
            out.append(info)
        return out

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "runs": [spec_mapping(s) for s in self.runs],
                "learned": self.learned}


def model_path(prefix: str, rest: str) -> Path:
    """The file or folder a loader spec ``prefix:rest`` reads: a shipped model name
    (``ppo:clutter``) resolves to the packaged zip, anything else is a path
    (FileNotFoundError / ValueError if a ``ppo`` name is neither)."""
    if prefix == "ppo":
        from formation_marl.baselines.ppo_policy import resolve_model_path

        return Path(resolve_model_path(rest))
    return Path(rest)


def _training_record(prefix: str, path: Path) -> dict[str, Any] | None:
    folders = [path] if path.is_dir() else []
    folders += list(path.parents)[:2]
    for folder in folders:
        try:
            run = json.loads((folder / "run.json").read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
        if isinstance(run, dict):
            return run
    if prefix == "ppo" and path.is_file():
        from formation_marl.baselines.ppo_policy import read_model_metadata

        try:
            meta = read_model_metadata(path)
        except (OSError, ValueError, KeyError):
            return None
        record = (meta or {}).get("training")
        return record if isinstance(record, dict) and record else None
    return None


def parse_entry(text: str) -> Entry:
    """``SPEC`` or ``NAME=SPEC[,SPEC...]`` (one spec per training seed)."""
    text = text.strip()
    if not text:
        raise ConfigError("--entry: empty; expected SPEC or NAME=SPEC[,SPEC...]")
    name, sep, rest = text.partition("=")
    if not sep:
        name, rest = _default_name(text), text
    specs = tuple(s.strip() for s in rest.split(",") if s.strip())
    if not specs:
        raise ConfigError(f"--entry {text!r}: no policy spec after '='")
    try:
        return Entry(name.strip(), specs)
    except ConfigError as exc:
        raise ConfigError(f"--entry {text!r}: {exc}") from None


def _default_name(spec: str) -> str:
    if ":" not in spec:
        return spec
    prefix, rest = spec.split(":", 1)
    stem = Path(rest).stem if "/" in rest or rest.endswith(".zip") else rest
    return re.sub(r"[^A-Za-z0-9_.+-]", "-", f"{prefix}-{stem}").strip("-") or "entry"


def load_entries(path: str | Path) -> list[Entry]:
    """Entries from a YAML list of ``{name, runs: [spec, ...]}`` or ``{name, policy: spec}``."""
    data = read_yaml(path)
    items = data.get("entries") if isinstance(data, Mapping) else data
    if not isinstance(items, list) or not items:
        raise ConfigError(f"{path}: expected a list of entries (or 'entries: [...]')")
    out = []
    for i, item in enumerate(items):
        where = f"{path}: entries[{i}]"
        if not isinstance(item, Mapping):
            raise ConfigError(f"{where}: expected a mapping with 'name' and 'runs' or 'policy'")
        unknown = sorted(set(item) - {"name", "runs", "policy"})
        if unknown:
            raise ConfigError(f"{where}: unknown key(s) {unknown}; allowed: name, runs, policy")
        if ("runs" in item) == ("policy" in item):
            raise ConfigError(f"{where}: give exactly one of 'runs' (a list) or 'policy'")
        runs = item["runs"] if "runs" in item else [item["policy"]]
        if not isinstance(runs, list) or not runs:
            raise ConfigError(f"{where}.runs: expected a non-empty list of policy specs")
        try:
            out.append(Entry(str(item.get("name") or _default_name(str(runs[0]))),
                             tuple(_spec_key(r) for r in runs)))
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from None
    return out


def preflight(entries: Sequence[Entry]) -> None:
    """Reject, before anything runs, what can never work: unknown policy names, malformed
    specs, missing model files, plug-in modules or factories that do not import, duplicate
    entry names. (A policy that fails while acting is recorded as a failed entry instead.)"""
    from formation_marl.baselines.base import _LOADERS, check_policy_spec, plugin_factory

    names = [e.name for e in entries]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ConfigError(f"entries: names {dup} appear more than once")
    for e in entries:
        for spec in e.runs:
            for s in _spec_strings(spec):
                try:
                    check_policy_spec(s)
                except ValueError as exc:
                    raise ConfigError(f"entry {e.name!r}: {exc}") from None
                if ":" not in s:
                    continue
                prefix, rest = s.split(":", 1)
                if prefix in _LOADERS:
                    try:
                        found = model_path(prefix, rest).exists()
                    except (OSError, ValueError) as exc:
                        raise ConfigError(f"entry {e.name!r}: {s!r}: {exc}") from None
                    if not found:
                        raise ConfigError(f"entry {e.name!r}: {s!r}: model file {rest!r} does "
                                          "not exist")
                    continue
                try:
                    plugin_factory(s)
                except ValueError as exc:
                    raise ConfigError(f"entry {e.name!r}: {exc}") from None
