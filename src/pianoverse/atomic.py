"""All-or-nothing writes, shared by every module that writes caches, checkpoints, datasets, media or reports.

A write goes to a temp name beside the target and is renamed over it only when it is complete: a crash or a
kill leaves either the old target or the new one, never half of one. :func:`atomic_file` and
:func:`atomic_dir` are the two context managers every writer uses (a library that writes to a path of its
own, a folder of several files); the ``atomic_write_*`` helpers are the common cases on top of them.

Temp names are hidden and derived from the target's name: ``.<name>.<random>.tmp<suffix>`` for a file (the
target's suffix last, so a writer that picks its format from the extension, or appends one, writes the right
thing) and ``.<name>.<random>.tmp`` / ``.old`` for a folder. A kill can leave one behind; :func:`leftovers`
finds those of a target and :func:`is_temp` tells any of them by name.
"""

from __future__ import annotations

import glob
import json
import os
import re
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

_TEMP = re.compile(r"^\.(?P<name>.+)\.[a-z0-9_]+\.(tmp|old)(?P<suffix>\.[^.]*)?$")


def _readable(path: str | os.PathLike, mode: int) -> None:
    """mkstemp / mkdtemp make 0600 / 0700: outputs should read like any other file under the umask."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(path, mode & ~umask)


@contextmanager
def atomic_file(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temp path beside ``path`` (same suffix, parents created); on a clean exit it replaces ``path``.

    The temp file exists (empty) when the block starts, so a writer may open it or overwrite it. On an
    exception it is removed and ``path`` is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=f".tmp{path.suffix}", dir=path.parent)
    os.close(fd)
    tmp = Path(name)
    try:
        _readable(tmp, 0o666)
        yield tmp
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


@contextmanager
def atomic_dir(path: str | os.PathLike, replace: bool = True, create: bool = True) -> Iterator[Path]:
    """Yield an empty temp folder beside ``path``; on a clean exit it becomes ``path``.

    An existing ``path`` is swapped out only once the new folder is complete (``replace``), or the new one is
    dropped if another process made ``path`` first (``replace=False``: the first writer wins, as for a cache
    entry). ``create=False`` yields the temp name without the folder, for a writer that makes the folder itself
    and refuses an existing one (LeRobot's dataset writers). On an exception the temp folder is removed and
    ``path`` is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
    try:
        if create:
            _readable(tmp, 0o777)
        else:
            tmp.rmdir()  # the name stays unique: mkdtemp's random part
        yield tmp
        if not path.exists():
            try:
                os.rename(tmp, path)
                return
            except OSError:  # made by another process meanwhile
                if not replace:
                    return
        if not replace:
            return
        old = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".old", dir=path.parent))
        os.rename(path, old / "x")
        os.rename(tmp, path)
        shutil.rmtree(old, ignore_errors=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def is_temp(path: str | os.PathLike) -> bool:
    """True for a name that :func:`atomic_file` / :func:`atomic_dir` give their temp files and folders."""
    m = _TEMP.match(Path(path).name)
    return m is not None and (m["suffix"] or "") in ("", Path(m["name"]).suffix)


def leftovers(path: str | os.PathLike) -> list[Path]:
    """The temp files and folders that writes of ``path`` left beside it (a writer killed before its rename)."""
    path = Path(path)
    if not path.parent.is_dir():
        return []
    found = []
    for p in path.parent.glob(f".{glob.escape(path.name)}.*"):
        m = _TEMP.match(p.name)
        if m is not None and m["name"] == path.name and is_temp(p):
            found.append(p)
    return sorted(found)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (parents created); returns the path."""
    with atomic_file(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    return atomic_write_bytes(path, text.encode())


def atomic_write_json(path: str | os.PathLike, obj: Any, indent: int = 2, sort_keys: bool = False) -> Path:
    """JSON with a trailing newline, written atomically."""
    return atomic_write_text(path, json.dumps(obj, indent=indent, sort_keys=sort_keys) + "\n")
