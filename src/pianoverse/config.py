"""The one config reader: YAML files and mappings into typed dataclasses, with errors that name file and field.

Every config of pianoverse (training recipes, eval, demo, compare, specialist recipes, dataset build specs) is
read through :func:`read_mapping` and built with :func:`from_dict`, so a mistake always reads
``<file>: <field>: <what is wrong>``::

    cfg = from_dict(EvalConfig, read_mapping(path, "eval recipe"), str(path))

Each caller may pass its own ``error`` class (a subclass of :class:`ConfigError` or ``ValueError``) so its
command can tell a config error from a failed run.

Command lines override a file's fields the way LeRobot's do, ``--key.sub=value`` (:func:`parse_overrides`);
:func:`apply_overrides` sets them in the mapping before :func:`from_dict` checks it, so a bad override reads like
a bad file::

    data = apply_overrides(read_mapping(path, "recipe"), parse_overrides(["--residual.scale=0.03"]))
"""

from __future__ import annotations

import copy
import dataclasses
import re
import types
import typing
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

from pianoverse.errors import InputError


class ConfigError(InputError):
    """A config file or mapping that does not match its dataclass; the message names the file and the field."""


def read_mapping(
    path: str | Path,
    what: str,
    error: type[Exception] = ConfigError,
    *,
    missing: type[Exception] | None = None,
    allowed: Iterable[str] | None = None,
) -> dict[str, Any]:
    """The top-level mapping of a YAML (or JSON) file; an empty file is ``{}``.

    A missing file raises ``missing`` (default ``error``); bad YAML, a non-mapping or a key outside ``allowed``
    raise ``error``. Every message starts with the path, so the user knows which file to fix.
    """
    path = Path(path)
    if not path.is_file():
        raise (missing or error)(f"{path}: {what} not found")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        raise error(f"{path}: not valid YAML ({e})") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise error(f"{path}: a {what} is a mapping at the top level, got {type(data).__name__}")
    if allowed is not None:
        unknown = set(data) - set(allowed)
        if unknown:
            raise error(f"{path}: unknown keys {sorted(unknown)}; allowed: {sorted(allowed)}")
    return data


def parse_overrides(args: Sequence[str], error: type[Exception] = ConfigError) -> dict[str, str]:
    """``--steps=10 --policy.dim=64`` (the dashes are optional) -> ``{"steps": "10", "policy.dim": "64"}``.

    Values stay strings: LeRobot's parser types its own flags, :func:`apply_overrides` types ours.
    """
    out: dict[str, str] = {}
    for a in args:
        key, sep, value = a.lstrip("-").partition("=")
        if not sep or not key or any(not part for part in key.split(".")):
            raise error(f"override {a!r} must look like --key=value or --key.sub=value (e.g. --steps=100)")
        out[key] = value
    return out


_NUMBER = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?")


def override_value(text: str) -> Any:
    """A flag's value as YAML reads it (``0.03``, ``true``, ``null``, ``[256, 256]``, ``{a: 1}``); ``3e-4``, which
    YAML 1.1 leaves a string, is a number too. Text that is not valid YAML stays the string it is."""
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        return text
    if isinstance(value, str) and _NUMBER.fullmatch(value.strip()):
        return float(value)
    return value


def apply_overrides(
    data: Mapping[str, Any], overrides: Mapping[str, str], src: str = "", error: type[Exception] = ConfigError
) -> dict[str, Any]:
    """A deep copy of ``data`` with each dotted key of ``overrides`` set to its :func:`override_value`.

    Missing or null mappings on the way are created (``--residual.scale=0.03`` on a recipe without a residual
    block adds one); a key through a value that is not a mapping raises ``error`` naming ``src`` and the flag.
    Whether the result is a valid config is :func:`from_dict`'s job.
    """
    out = copy.deepcopy(dict(data))
    for key, text in overrides.items():
        *parents, leaf = key.split(".")
        node = out
        for i, part in enumerate(parents):
            child = node.get(part)
            if child is None:
                child = node[part] = {}
            if not isinstance(child, dict):
                where = ".".join(parents[: i + 1])
                raise error(f"{src}: --{key}: {where} is {child!r}, not a mapping of fields")
            node = child
        node[leaf] = override_value(text)
    return out


def from_dict[T](
    cls: type[T], data: Any, src: str, *, error: type[Exception] = ConfigError, prefix: str = ""
) -> T:
    """``cls(**data)`` with every field checked against its type hint (nested dataclasses, lists, optionals).

    Unknown fields, wrong types and the dataclass's own ``ValueError`` / ``TypeError`` raise ``error`` with
    ``src: field: problem``.
    """
    if data is None:
        data = {}
    where = prefix.rstrip(".") or "(top level)"
    if not isinstance(data, dict):
        raise error(f"{src}: {where}: expected a mapping, got {data!r}")
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]  # type: ignore[arg-type]
    unknown = sorted(set(data) - set(names))
    if unknown:
        raise error(f"{src}: {where}: unknown field(s) {unknown}; known: {names}")
    values = {k: _convert(v, hints[k], src, f"{prefix}{k}", error) for k, v in data.items()}
    try:
        return cls(**values)
    except (TypeError, ValueError) as e:
        if isinstance(e, error):
            raise
        raise error(f"{src}: {where}: {e}") from None


def _convert(value: Any, tp: Any, src: str, name: str, error: type[Exception]) -> Any:
    where = f"{src}: {name}"
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        if value is None:
            return None
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) > 1:  # e.g. str | list[str]: the first one the value fits
            for a in args:
                try:
                    return _convert(value, a, src, name, error)
                except error:
                    continue
            raise error(f"{where}: expected {tp}, got {value!r}")
        return _convert(value, args[0], src, name, error)
    if dataclasses.is_dataclass(tp):
        return from_dict(tp, value, src, error=error, prefix=f"{name}.")  # type: ignore[arg-type]
    if origin is list:
        if not isinstance(value, list):
            raise error(f"{where}: expected a list, got {type(value).__name__} {value!r}")
        (item,) = typing.get_args(tp)
        return [_convert(v, item, src, f"{name}[{i}]", error) for i, v in enumerate(value)]
    if origin is dict or tp is dict:
        if not isinstance(value, dict):
            raise error(f"{where}: expected a mapping, got {type(value).__name__}")
        return dict(value)
    if tp is bool:
        if not isinstance(value, bool):
            raise error(f"{where}: expected true/false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise error(f"{where}: expected an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise error(f"{where}: expected a number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise error(f"{where}: expected a string, got {type(value).__name__} {value!r}")
        return value
    return value


def known_options[T](cls: type[T], data: Mapping[str, Any] | None, what: str) -> T:
    """``cls(**data)`` for a flat options dataclass (``IKConfig``, ``PlanConfig``), with one line naming any field
    ``cls`` does not have: ``unknown {what} option(s) ...; known options: ...``."""
    known = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data or {}) - known)
    if unknown:
        raise InputError(f"unknown {what} option(s) {unknown}; known options: {sorted(known)}")
    return cls(**(data or {}))


def json_options(text: str, what: str, cls_name: str) -> dict[str, Any]:
    """The JSON object a ``--<x>-options`` flag gives, or one line saying why it is not one."""
    import json

    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise InputError(f"{what} options {text!r} are not JSON: {e}") from None
    if not isinstance(data, dict):
        raise InputError(f"{what} options must be a JSON object of {cls_name} fields, got {text!r}")
    return data
