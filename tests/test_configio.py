"""The strict config loader: unknown keys, wrong types and ranges are errors naming the field."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import pytest

from formation_marl.configio import (
    ConfigError,
    bounds,
    dump_yaml,
    from_mapping,
    load_yaml,
    to_dict,
    validate,
)


@dataclass(frozen=True)
class Inner:
    radius: float = field(default=0.5, metadata=bounds(0.0, None, lo_open=True))
    kind: Literal["circle", "box"] = "circle"


@dataclass(frozen=True)
class Outer:
    name: str
    n: int = field(default=3, metadata=bounds(1, 10))
    pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
    items: tuple[Inner, ...] = ()
    inner: Inner = Inner()
    maybe: float | None = None


def test_round_trip_and_defaults(tmp_path):
    cfg = from_mapping(Outer, {"name": "a", "items": [{"radius": 1}], "pose": [1, 2, 3]})
    assert cfg.items == (Inner(radius=1.0),) and cfg.pose == (1.0, 2.0, 3.0) and cfg.n == 3
    path = tmp_path / "c.yaml"
    dump_yaml(cfg, path)
    assert load_yaml(Outer, path) == cfg
    assert to_dict(cfg)["items"] == [{"radius": 1.0, "kind": "circle"}]


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"name": "a", "bogus": 1}, "unknown key(s) ['bogus']"),
        ({}, "name: required key is missing"),
        ({"name": "a", "n": 0}, "n: 0 is outside the allowed range [1, 10]"),
        ({"name": "a", "n": 2.5}, "n: expected an integer"),
        ({"name": "a", "n": True}, "n: expected an integer"),
        ({"name": "a", "items": [{"radius": -1}]}, "items[0].radius: -1.0 is outside"),
        ({"name": "a", "items": [{"radius": 1, "kind": "star"}]}, "items[0].kind: 'star' is not"),
        ({"name": "a", "inner": {"colour": 1}}, "inner: unknown key(s) ['colour']"),
        ({"name": "a", "pose": [1, 2]}, "pose: expected a list of 3 items"),
        ({"name": "a", "maybe": "x"}, "maybe"),
        ({"name": "a", "items": [{"radius": float("nan")}]}, "not finite"),
    ],
)
def test_bad_input_names_the_field(data, message):
    with pytest.raises(ConfigError) as exc:
        from_mapping(Outer, data)
    assert message in str(exc.value)


def test_yaml_errors_name_the_file(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: [unclosed\n")
    with pytest.raises(ConfigError, match="bad.yaml: invalid YAML"):
        load_yaml(Outer, bad)
    with pytest.raises(ConfigError, match="cannot read config file"):
        load_yaml(Outer, tmp_path / "missing.yaml")
    wrong = tmp_path / "wrong.yaml"
    wrong.write_text("name: a\nn: 99\n")
    with pytest.raises(ConfigError, match=r"wrong.yaml: n: 99 is outside"):
        load_yaml(Outer, wrong)


def test_validate_checks_python_built_configs():
    with pytest.raises(ConfigError, match="inner.radius"):
        validate(Outer(name="a", inner=Inner(radius=-2.0)))
    validate(Outer(name="a"))
