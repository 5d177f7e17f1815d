"""Atomic file writes and the pianoverse home folder."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from pianoverse.atomic import atomic_write_bytes

__all__ = ["atomic_write_bytes", "atomic_write_json", "pianoverse_home"]


def pianoverse_home() -> Path:
    """``$PIANOVERSE_HOME``, else ``~/.cache/pianoverse``."""
    env = os.environ.get("PIANOVERSE_HOME")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "pianoverse"


def atomic_write_json(path: str | os.PathLike, obj: Any) -> None:
    atomic_write_bytes(path, json.dumps(obj, indent=1, sort_keys=True).encode())
