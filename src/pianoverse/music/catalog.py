"""The song catalogue: every segment from robopianist's pieces, the music21 corpus and the user's MIDI
files, with splits and licences; built once, cached, and looked up by id.

Storage (all under ``$PIANOVERSE_HOME``, default ``~/.cache/pianoverse``; every write is atomic):

* ``catalog/<source>-<key>.parquet``: one row per segment (metadata + note arrays), the build
  report in the schema metadata (:mod:`pianoverse.music.segment_io`). ``key`` hashes
  :data:`CATALOG_VERSION`, the source's version (music21 / robopianist) and the segment and reduction
  settings, so a change to any of them builds a new file and an old one is never read by mistake.
* ``user/index.json`` (or the folder given with ``--into``): the user catalogue
  (:mod:`pianoverse.music.user_catalog`) — imported songs, their segments, and a copy of each imported MIDI
  file under ``midi/``.

The package ships the default build of each built-in source (``music/prebuilt/<source>-<key>.parquet``, made
by ``scripts/prebuild_catalog.py``): a cache miss whose key matches a shipped file copies it instead of
building, so a fresh machine with the same music21 / robopianist versions and settings skips the build; any
other key (another music21, other settings) builds (:mod:`pianoverse.music.catalog_build`: minutes for the
music21 corpus, resumable). :func:`load_segment` on one of robopianist's pieces never touches music21.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import sys
import time
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pianoverse.errors import InputError
from pianoverse.music._io import atomic_write_bytes, pianoverse_home
from pianoverse.music.catalog_build import build_music21, build_robopianist
from pianoverse.music.segment_io import read_parquet, row_to_segment, segment_to_row, write_parquet
from pianoverse.music.segments import DEFAULT_CONFIG, Segment, SegmentConfig
from pianoverse.music.splits import DEFAULT_SOURCES, SPLITS_VERSION, select, subset_sizes
from pianoverse.music.user_catalog import (
    MIDI_SUFFIXES,
    USER_LICENCE,
    ImportResult,
    UserCatalog,
    UserCatalogue,
    default_user_dir,
    expand_midi_paths,
)

__all__ = [
    "CATALOG_VERSION",
    "MIDI_SUFFIXES",
    "PREBUILT_DIR",
    "SOURCES",
    "USER_LICENCE",
    "Catalog",
    "ImportResult",
    "UnknownSegmentError",
    "UserCatalog",
    "UserCatalogue",
    "build_music21",
    "build_robopianist",
    "cache_key",
    "cache_path",
    "catalog",
    "catalog_dir",
    "default_user_dir",
    "expand_midi_paths",
    "load_segment",
    "load_source",
    "read_parquet",
    "row_to_segment",
    "segment_to_row",
    "write_parquet",
]

# bump when a change alters what a build produces
CATALOG_VERSION = "3"
SOURCES = ("robopianist", "music21", "user")


class UnknownSegmentError(InputError, KeyError):
    """No catalogue holds this id. ``str()`` says where ids can be found."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else "unknown segment"


# --------------------------------------------------------------------------- cache keys


def catalog_dir() -> Path:
    return pianoverse_home() / "catalog"


def _source_version(source: str) -> str:
    if source == "music21":
        from pianoverse.music.corpus import music21_version

        return music21_version()
    if source == "robopianist":
        from pianoverse.music.builtin import robopianist_version

        return robopianist_version()
    raise ValueError(f"unknown built-in source {source!r}")


def cache_key(source: str, config: SegmentConfig, one_hand: bool = False) -> str:
    spec = {
        "catalog": CATALOG_VERSION,
        "splits": SPLITS_VERSION,
        "source": source,
        "source_version": _source_version(source),
        "segments": config.to_dict(),
        "one_hand": bool(one_hand) if source == "music21" else False,
    }
    return hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:12]


def cache_path(source: str, config: SegmentConfig = DEFAULT_CONFIG, one_hand: bool = False) -> Path:
    return catalog_dir() / f"{source}-{cache_key(source, config, one_hand)}.parquet"


PREBUILT_DIR = Path(__file__).with_name("prebuilt")  # shipped default builds, named as in the cache


def _copy_prebuilt(path: Path) -> bool:
    """Put the shipped build named like ``path`` (same source and key) into the cache; False if none ships."""
    shipped = PREBUILT_DIR / path.name
    if not shipped.is_file():
        return False
    atomic_write_bytes(path, shipped.read_bytes())
    return True


# --------------------------------------------------------------------------- loading, cached

_MEMO: dict[Path, tuple[float, list[Segment], dict[str, Any]]] = {}


def load_source(
    source: str,
    config: SegmentConfig = DEFAULT_CONFIG,
    *,
    one_hand: bool = False,
    rebuild: bool = False,
    build: bool = True,
    progress: bool | None = None,
    processes: int = 2,
) -> tuple[list[Segment], dict[str, Any]] | None:
    """A built-in source's segments and build report, from the cache or built (then cached).

    ``build=False`` returns None instead of building. ``progress`` defaults to "stderr is a tty".
    """
    path = cache_path(source, config, one_hand)
    if not rebuild and not path.exists():
        _copy_prebuilt(path)
    if not rebuild and path.exists():
        mtime = path.stat().st_mtime
        hit = _MEMO.get(path)
        if hit is None or hit[0] != mtime:
            segs, report = read_parquet(path)
            _MEMO[path] = (mtime, segs, report)
        return _MEMO[path][1], _MEMO[path][2]
    if not build:
        return None
    if progress is None:
        progress = sys.stderr.isatty()
    if source == "robopianist":
        segs, report = build_robopianist(config)
    elif source == "music21":
        partial = path.with_suffix(".partial")
        if rebuild:
            shutil.rmtree(partial, ignore_errors=True)
        segs, report = build_music21(
            config, one_hand=one_hand, processes=processes, progress=progress, resume_dir=partial
        )
    else:
        raise ValueError(f"unknown source {source!r}; built-in sources: robopianist, music21")
    report.update(key=cache_key(source, config, one_hand), catalog_version=CATALOG_VERSION,
                  config=config.to_dict(), built_at=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))  # fmt: skip
    write_parquet(path, segs, report)
    if source == "music21":
        shutil.rmtree(path.with_suffix(".partial"), ignore_errors=True)
    _MEMO[path] = (path.stat().st_mtime, segs, report)
    return segs, report


@dataclass
class Catalog:
    """Segments from one or more sources. ``select`` takes what :func:`pianoverse.music.splits.select` takes."""

    segments: list[Segment]
    reports: dict[str, dict[str, Any]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self._by_id = {s.id: s for s in self.segments}

    def __len__(self) -> int:
        return len(self.segments)

    def __iter__(self):
        return iter(self.segments)

    def __contains__(self, seg_id: object) -> bool:
        return seg_id in self._by_id

    def __getitem__(self, seg_id: str) -> Segment:
        try:
            return self._by_id[seg_id]
        except KeyError:
            raise UnknownSegmentError(f"no segment {seg_id!r} in this catalogue") from None

    def get(self, seg_id: str) -> Segment | None:
        return self._by_id.get(seg_id)

    def select(self, selector: str | Iterable[str]) -> list[Segment]:
        return select(self.segments, selector)

    def subsets(self) -> dict[str, int]:
        """Named subsets → how many segments each holds in this catalogue."""
        return subset_sizes(self.segments)

    def counts(self) -> dict[str, Counter]:
        return {
            "source": Counter(s.source for s in self.segments),
            "split": Counter(s.split for s in self.segments),
            "collection": Counter(s.collection for s in self.segments),
        }


def catalog(
    sources: Sequence[str] = DEFAULT_SOURCES,
    *,
    user: bool | str | Path = False,
    config: SegmentConfig | None = None,
    one_hand: bool = False,
    rebuild: bool = False,
    progress: bool | None = None,
    processes: int = 2,
) -> Catalog:
    """The catalogue of ``sources`` (default: robopianist + music21, built and cached on first use).

    ``user=True`` adds the default user catalogue, ``user=PATH`` the one in PATH; ``"user"`` in
    ``sources`` means the same as ``user=True``.
    """
    config = config or SegmentConfig()
    segs: list[Segment] = []
    reports: dict[str, dict[str, Any]] = {}
    srcs = list(sources)
    if "user" in srcs:
        srcs.remove("user")
        user = user or True
    for src in srcs:
        got = load_source(
            src, config, one_hand=one_hand, rebuild=rebuild, progress=progress, processes=processes
        )
        assert got is not None
        s, rep = got
        segs += s
        reports[src] = rep
    if user:
        uc = UserCatalog(None if user is True else Path(user))
        segs += uc.segments()
        reports["user"] = {"dir": str(uc.dir), "songs": len(uc.songs())}
    return Catalog(_dedupe(segs), reports)


def _dedupe(segs: list[Segment]) -> list[Segment]:
    seen: set[str] = set()
    out = []
    for s in segs:
        if s.id not in seen:
            seen.add(s.id)
            out.append(s)
    return out


def load_segment(segment_id: str, *, build: bool = True) -> Segment:
    """The segment with this id: robopianist's pieces, then the music21 catalogue, then the user catalogue.

    robopianist's pieces never need the music21 catalogue. If the id is in neither the robopianist nor
    the user catalogue and the music21 catalogue is not cached yet, it is built (minutes, once)
    unless ``build=False``.
    """
    got = load_source("robopianist")
    assert got is not None
    for s in got[0]:
        if s.id == segment_id:
            return s
    m21 = load_source("music21", build=False)
    if m21 is not None:
        for s in m21[0]:
            if s.id == segment_id:
                return s
    for s in UserCatalog().segments():
        if s.id == segment_id:
            return s
    if m21 is None and build:
        print(
            "pianoverse: building the music21 catalogue once (a few minutes) to look up " + segment_id,
            file=sys.stderr,
        )
        m21 = load_source("music21")
        assert m21 is not None
        for s in m21[0]:
            if s.id == segment_id:
                return s
    raise UnknownSegmentError(
        f"unknown segment id {segment_id!r}: list ids with `pianoverse songs list` "
        "(or pianoverse.music.catalog().segments); user songs need `pianoverse songs import` first"
    )
