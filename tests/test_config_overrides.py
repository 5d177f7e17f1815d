"""The one config reader's command-line overrides: ``--key.sub=value`` flags into a recipe's mapping."""

from __future__ import annotations

import dataclasses

import pytest

from pianoverse.config import ConfigError, apply_overrides, from_dict, override_value, parse_overrides


@dataclasses.dataclass
class _Inner:
    rate: float = 0.1
    dims: list[int] = dataclasses.field(default_factory=lambda: [8])


@dataclasses.dataclass
class _Outer:
    steps: int = 10
    inner: _Inner | None = None
    options: dict = dataclasses.field(default_factory=dict)


def test_flags_parse_like_lerobots() -> None:
    assert parse_overrides(["--steps=10", "inner.rate=3e-4", "--name="]) == {
        "steps": "10", "inner.rate": "3e-4", "name": ""}  # fmt: skip
    for bad in ("--steps", "--=1", "--inner..rate=1", "--inner.=1"):
        with pytest.raises(ConfigError, match="must look like --key=value"):
            parse_overrides([bad])


@pytest.mark.parametrize(
    ("text", "value"),
    [("10", 10), ("0.03", 0.03), ("3e-4", 3e-4), ("-1E3", -1000.0), ("true", True), ("null", None),
     ("[256, 256]", [256, 256]), ("{a: 1}", {"a": 1}), ("gelu", "gelu"), ("a: b: c", "a: b: c"), ("", None)],
)  # fmt: skip
def test_values_read_as_yaml(text: str, value) -> None:
    assert override_value(text) == value and type(override_value(text)) is type(value)


def test_overrides_set_nested_fields_and_leave_the_input_alone() -> None:
    data = {"steps": 5, "inner": None, "options": {"keep": 1}}
    out = apply_overrides(
        data, parse_overrides(["--inner.rate=0.5", "--options.new=2", "--steps=7"]), "r.yaml"
    )
    assert out == {"steps": 7, "inner": {"rate": 0.5}, "options": {"keep": 1, "new": 2}}
    assert data == {"steps": 5, "inner": None, "options": {"keep": 1}}
    cfg = from_dict(_Outer, out, "r.yaml")
    assert cfg == _Outer(steps=7, inner=_Inner(rate=0.5), options={"keep": 1, "new": 2})
    assert from_dict(_Outer, apply_overrides(out, {"inner": "null"}), "r.yaml").inner is None


def test_a_bad_override_names_the_source_and_the_flag() -> None:
    with pytest.raises(ConfigError, match=r"r.yaml: --steps.x: steps is 5, not a mapping"):
        apply_overrides({"steps": 5}, {"steps.x": "1"}, "r.yaml")
    with pytest.raises(ConfigError, match=r"r.yaml: inner.rate: expected a number, got 'fast'"):
        from_dict(_Outer, apply_overrides({}, {"inner.rate": "fast"}, "r.yaml"), "r.yaml")
