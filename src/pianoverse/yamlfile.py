"""Reading the YAML files that drive pianoverse (recipes, build specs, eval configs) with errors that name the file."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import yaml


def read_mapping(
    path: str | Path,
    what: str,
    error: type[Exception] = ValueError,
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
