"""Strict loading of frozen-dataclass configs from YAML / mappings.

One typed config source: every config in the project is a frozen dataclass. This
module turns plain mappings (parsed YAML) into those dataclasses and back, and
rejects bad input with a :class:`ConfigError` that names the offending field and
the allowed range or type. Unknown keys are errors.

Range checks are declared on the dataclass fields::

    @dataclass(frozen=True)
    class Sensor:
        n_rays: int = field(default=32, metadata=bounds(1, 4096))

Nested dataclasses, ``tuple[...]`` (from YAML lists), ``Optional`` and
``Literal`` are supported.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal, TypeVar, Union, get_args, get_origin, get_type_hints

T = TypeVar("T")


class ConfigError(ValueError):
    """A config value is missing, unknown, of the wrong type or out of range."""


def bounds(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
           hi_open: bool = False) -> dict[str, Any]:
    """Field metadata declaring the allowed numeric range ``[lo, hi]`` (or open ends)."""
    return {"bounds": (lo, hi, lo_open, hi_open)}


def _range_text(b: tuple) -> str:
    lo, hi, lo_open, hi_open = b
    left = "(" if lo_open else "["
    right = ")" if hi_open else "]"
    return f"{left}{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}{right}"


def check_bounds(value: float, b: tuple, where: str) -> None:
    """Raise ConfigError if ``value`` is not finite or lies outside bounds ``b``."""
    lo, hi, lo_open, hi_open = b
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(f"{where}: {value!r} is not finite; allowed range {_range_text(b)}")
    bad = (
        (lo is not None and (value <= lo if lo_open else value < lo))
        or (hi is not None and (value >= hi if hi_open else value > hi))
    )
    if bad:
        raise ConfigError(f"{where}: {value!r} is outside the allowed range {_range_text(b)}")


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


def _convert(tp: Any, value: Any, where: str) -> Any:
    origin = get_origin(tp)
    if tp is Any:
        return value
    if origin in (Union, types.UnionType):
        args = get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _convert(arg, value, where)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(errors[0] if len(errors) == 1 else
                          f"{where}: {value!r} matches none of {_type_name(tp)}")
    if origin is Literal:
        allowed = get_args(tp)
        if value not in allowed:
            raise ConfigError(f"{where}: {value!r} is not one of {list(allowed)}")
        return value
    if origin is tuple:
        args = get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {type(value).__name__} {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{where}[{i}]") for i, v in enumerate(value))
        if len(args) != len(value):
            raise ConfigError(f"{where}: expected a list of {len(args)} items, got {len(value)}")
        pairs = enumerate(zip(args, value, strict=True))
        return tuple(_convert(a, v, f"{where}[{i}]") for i, (a, v) in pairs)
    if origin in (dict, Mapping, typing.Mapping):
        kt, vt = get_args(tp) or (Any, Any)
        if not isinstance(value, Mapping):
            raise ConfigError(f"{where}: expected a mapping, got {type(value).__name__}")
        return {_convert(kt, k, f"{where}.{k}"): _convert(vt, v, f"{where}.{k}")
                for k, v in value.items()}
    if dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        return from_mapping(tp, value, where)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true/false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"{where}: {value!r} is not finite")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    if isinstance(tp, type) and isinstance(value, tp):
        return value
    raise ConfigError(f"{where}: cannot read {value!r} as {_type_name(tp)}")


def from_mapping(cls: type[T], data: Any, where: str = "") -> T:
    """Build dataclass ``cls`` from ``data`` strictly.

    Unknown keys, wrong types and out-of-range values raise :class:`ConfigError`
    naming the dotted field path (``where`` is the prefix). Missing keys take the
    field default; a missing key with no default is an error. After construction
    the dataclass's own ``__post_init__`` may add cross-field checks.
    """
    label = where or cls.__name__
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{label}: expected a mapping, got {type(data).__name__} {data!r}")
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(map(str, data)) - set(fields))
    if unknown:
        raise ConfigError(f"{label}: unknown key(s) {unknown}; allowed keys: {sorted(fields)}")
    kwargs: dict[str, Any] = {}
    for name, f in fields.items():
        path = f"{where}.{name}" if where else name
        if name not in data:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise ConfigError(f"{path}: required key is missing")
            continue
        value = _convert(hints[name], data[name], path)
        b = f.metadata.get("bounds")
        if b is not None:
            if isinstance(value, tuple):
                for i, v in enumerate(value):
                    check_bounds(v, b, f"{path}[{i}]")
            elif value is not None:
                check_bounds(value, b, path)
        kwargs[name] = value
    try:
        return cls(**kwargs)
    except ConfigError as exc:
        if where and not str(exc).startswith(where):
            raise ConfigError(f"{where}: {exc}") from None
        raise


def validate(obj: Any, where: str = "") -> None:
    """Check the declared bounds of an already-built dataclass (e.g. built in Python)."""
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        path = f"{where}.{f.name}" if where else f.name
        b = f.metadata.get("bounds")
        if b is not None and value is not None:
            for i, v in enumerate(value if isinstance(value, tuple) else (value,)):
                check_bounds(v, b, f"{path}[{i}]" if isinstance(value, tuple) else path)
        if dataclasses.is_dataclass(value):
            validate(value, path)


def to_dict(obj: Any) -> Any:
    """Plain YAML/JSON-ready form of a (nested) dataclass config (tuples become lists)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    if isinstance(obj, Mapping):
        return {str(k): to_dict(v) for k, v in obj.items()}
    if isinstance(obj, float) and obj.is_integer() and abs(obj) < 1e15:
        return obj
    return obj


def read_yaml(path: str | Path) -> Any:
    """Parse a YAML file; errors name the file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read config file ({exc.strerror})") from None
    import yaml  # here, not at module top: the pure-numpy core imports this module

    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: invalid YAML: {exc}") from None


def load_yaml(cls: type[T], path: str | Path) -> T:
    """Read YAML file ``path`` into dataclass ``cls`` strictly; errors name file and field."""
    data = read_yaml(path)
    try:
        return from_mapping(cls, data)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def dump_yaml(obj: Any, path: str | Path) -> None:
    """Save a resolved config next to a run's results."""
    import yaml

    Path(path).write_text(yaml.safe_dump(to_dict(obj), sort_keys=False), encoding="utf-8")
