"""The pianoverse home folder, and the atomic writes the music modules use (from :mod:`pianoverse.atomic`)."""

from __future__ import annotations

import os
from pathlib import Path

from pianoverse.atomic import atomic_write_bytes, atomic_write_json

__all__ = ["atomic_write_bytes", "atomic_write_json", "pianoverse_home"]


def pianoverse_home() -> Path:
    """``$PIANOVERSE_HOME``, else ``~/.cache/pianoverse``."""
    env = os.environ.get("PIANOVERSE_HOME")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "pianoverse"
