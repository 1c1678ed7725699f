"""JSON schema of the per-episode evaluation document (``episode_schema.json``).

:func:`validate_episode` uses ``jsonschema`` (dev extra) when installed, else a small built-in
validator that implements exactly the keywords the schema uses (``type``, ``const``, ``enum``,
``required``, ``properties``, ``additionalProperties``, ``items``, ``minItems``, ``maxItems``,
``minimum``, ``maximum``, ``exclusiveMinimum``, local ``$ref``). Both also reject NaN / inf
anywhere in the document.
"""

from __future__ import annotations

import json
import math
from functools import lru_cache
from importlib import resources
from typing import Any

__all__ = ["EpisodeSchemaError", "load_schema", "validate_episode", "builtin_validate"]


class EpisodeSchemaError(ValueError):
    """The document does not match ``episode_schema.json``; the message names the JSON path."""


@lru_cache(maxsize=1)
def _schema_text() -> str:
    return resources.files("formation_marl.evaluation").joinpath(
        "episode_schema.json").read_text(encoding="utf-8")


def load_schema() -> dict[str, Any]:
    """The episode schema as a dict (a fresh copy)."""
    return json.loads(_schema_text())


def _check_finite(obj: Any, where: str = "$") -> None:
    if isinstance(obj, float) and not math.isfinite(obj):
        raise EpisodeSchemaError(f"{where}: {obj!r} is not finite (use null for missing values)")
    if isinstance(obj, dict):
        for k, v in obj.items():
            if not isinstance(k, str):
                raise EpisodeSchemaError(f"{where}: key {k!r} is not a string")
            _check_finite(v, f"{where}.{k}")
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            _check_finite(v, f"{where}[{i}]")


def validate_episode(doc: Any, use_jsonschema: bool | None = None) -> None:
    """Raise :class:`EpisodeSchemaError` if ``doc`` is not a valid episode document.

    Args:
        doc: the parsed per-episode JSON (a dict).
        use_jsonschema: force (True) or forbid (False) the ``jsonschema`` package; None uses it
            when importable.
    """
    _check_finite(doc)
    if use_jsonschema is None or use_jsonschema:
        try:
            import jsonschema
        except ImportError:
            if use_jsonschema:
                raise
            jsonschema = None
        if jsonschema is not None:
            validator = _jsonschema_validator()
            errors = sorted(validator.iter_errors(doc), key=lambda e: list(e.absolute_path))
            if errors:
                e = errors[0]
                path = "$" + "".join(f"[{p}]" if isinstance(p, int) else f".{p}"
                                     for p in e.absolute_path)
                raise EpisodeSchemaError(f"{path}: {e.message}")
            return
    builtin_validate(doc, load_schema())


@lru_cache(maxsize=1)
def _jsonschema_validator():
    """One ``jsonschema`` validator of the schema per process (it only reads the schema, and
    building it costs more than validating a document)."""
    import jsonschema

    return jsonschema.Draft202012Validator(load_schema())


# ----------------------------------------------------------------------------------------------
# Built-in validator (subset of JSON Schema 2020-12 used by episode_schema.json)

_TYPES = {
    "object": lambda v: isinstance(v, dict),
    "array": lambda v: isinstance(v, list),
    "string": lambda v: isinstance(v, str),
    "boolean": lambda v: isinstance(v, bool),
    "null": lambda v: v is None,
    "integer": lambda v: isinstance(v, int) and not isinstance(v, bool),
    "number": lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
}


def builtin_validate(doc: Any, schema: dict[str, Any] | None = None) -> None:
    """Validate without ``jsonschema`` (raises :class:`EpisodeSchemaError`)."""
    root = load_schema() if schema is None else schema
    _validate(doc, root, root, "$")


def _resolve(ref: str, root: dict[str, Any]) -> dict[str, Any]:
    if not ref.startswith("#/"):
        raise EpisodeSchemaError(f"unsupported $ref {ref!r}")
    node: Any = root
    for part in ref[2:].split("/"):
        node = node[part]
    return node


def _validate(v: Any, s: dict[str, Any], root: dict[str, Any], where: str) -> None:
    if "$ref" in s:
        _validate(v, _resolve(s["$ref"], root), root, where)
    if "const" in s and v != s["const"]:
        raise EpisodeSchemaError(f"{where}: {v!r} was expected to be {s['const']!r}")
    if "enum" in s and v not in s["enum"]:
        raise EpisodeSchemaError(f"{where}: {v!r} is not one of {s['enum']}")
    if "type" in s:
        types = s["type"] if isinstance(s["type"], list) else [s["type"]]
        if not any(_TYPES[t](v) for t in types):
            raise EpisodeSchemaError(f"{where}: {v!r} is not of type {' or '.join(types)}")
    if _TYPES["number"](v):
        if "minimum" in s and v < s["minimum"]:
            raise EpisodeSchemaError(f"{where}: {v!r} is less than the minimum {s['minimum']}")
        if "maximum" in s and v > s["maximum"]:
            raise EpisodeSchemaError(f"{where}: {v!r} is greater than the maximum {s['maximum']}")
        if "exclusiveMinimum" in s and v <= s["exclusiveMinimum"]:
            raise EpisodeSchemaError(f"{where}: {v!r} must be > {s['exclusiveMinimum']}")
    if isinstance(v, dict):
        for k in s.get("required", []):
            if k not in v:
                raise EpisodeSchemaError(f"{where}: {k!r} is a required property")
        props = s.get("properties", {})
        extra = s.get("additionalProperties", True)
        for k, val in v.items():
            if k in props:
                _validate(val, props[k], root, f"{where}.{k}")
            elif extra is False:
                raise EpisodeSchemaError(f"{where}: additional property {k!r} is not allowed")
            elif isinstance(extra, dict):
                _validate(val, extra, root, f"{where}.{k}")
    if isinstance(v, list):
        if "minItems" in s and len(v) < s["minItems"]:
            raise EpisodeSchemaError(f"{where}: expected at least {s['minItems']} items")
        if "maxItems" in s and len(v) > s["maxItems"]:
            raise EpisodeSchemaError(f"{where}: expected at most {s['maxItems']} items")
        if "items" in s:
            for i, item in enumerate(v):
                _validate(item, s["items"], root, f"{where}[{i}]")
