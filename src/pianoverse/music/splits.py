"""In-distribution / OOD splits by song, and the named, nested training subsets.

* A song's split is a pure function of its ``song_id``: ``ood`` when the first 32 bits of
  SHA-256(``"pianoverse-split-v1:" + song_id``) fall below :data:`OOD_FRACTION`, else ``in``.
  Every segment of a song has its song's split, so no song leaks across splits. robopianist's
  pieces are always ``in`` (they are the easy demo songs).
* Named subsets (version :data:`SPLITS_VERSION`; ``"train-12"`` and ``"train-12@v1"`` name the same
  set) are defined over the default catalogue (robopianist + music21) only, so importing user
  songs never changes them. ``train-N`` is the first N segments of the in-distribution order:
  robopianist's pieces first, in library order, then two-hand music21 segments sorted by
  SHA-256(``"pianoverse-order-v1:" + id``); so ``train-12`` ⊂ ``train-100`` ⊂ ``train-300`` ⊂ ``train-900``. ``ood-N``
  is the first N OOD segments in the same hash order. (RP1M / OmniPianist: training sets of 12 to
  900 songs, evaluated on the in-distribution songs and on OOD songs never trained on.)
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # pragma: no cover
    from pianoverse.music.segments import Segment

SPLITS_VERSION = "v1"
OOD_FRACTION = 0.2
IN, OOD = "in", "ood"
DEFAULT_SOURCES = ("robopianist", "music21")
ALWAYS_IN_SOURCES = ("robopianist",)

# name → (split, size)
SUBSETS: dict[str, tuple[str, int]] = {
    "train-12": (IN, 12),
    "train-100": (IN, 100),
    "train-150": (IN, 150),
    "train-300": (IN, 300),
    "train-500": (IN, 500),
    "train-700": (IN, 700),
    "train-900": (IN, 900),
    "ood-20": (OOD, 20),
    "ood-100": (OOD, 100),
}


def _u32(text: str) -> int:
    return int(hashlib.sha256(text.encode()).hexdigest()[:8], 16)


def song_split(song_id: str, source: str = "") -> str:
    """``in`` or ``ood`` for a song (deterministic, machine-independent)."""
    if source in ALWAYS_IN_SOURCES or song_id.startswith(tuple(f"{s}:" for s in ALWAYS_IN_SOURCES)):
        return IN
    return OOD if _u32(f"pianoverse-split-{SPLITS_VERSION}:{song_id}") < OOD_FRACTION * 2**32 else IN


def subset_name(name: str) -> str:
    """Strip and check a ``@v1`` version suffix."""
    base, _, ver = name.partition("@")
    if ver and ver != SPLITS_VERSION:
        raise ValueError(f"subset {name!r}: this pianoverse defines splits {SPLITS_VERSION}, not {ver}")
    return base


def subset(segments: Sequence[Segment], name: str) -> list[Segment]:
    """The named subset (see module doc), drawn from the default-catalogue segments given.

    Returns fewer than N segments only when the catalogue has fewer eligible ones.
    """
    base = subset_name(name)
    if base not in SUBSETS:
        raise KeyError(f"no subset {name!r}; subsets: {', '.join(SUBSETS)}")
    split, n = SUBSETS[base]
    builtin = [s for s in segments if s.source in ALWAYS_IN_SOURCES and s.split == split]  # library order
    rest = [s for s in segments if s.source in DEFAULT_SOURCES and s.source not in ALWAYS_IN_SOURCES]
    rest = [s for s in rest if s.split == split and s.hands_used == 2]
    rest.sort(key=lambda s: _u32(f"pianoverse-order-{SPLITS_VERSION}:{s.id}"))
    return (builtin + rest)[:n]


def subset_sizes(segments: Sequence[Segment]) -> dict[str, int]:
    return {name: len(subset(segments, name)) for name in SUBSETS}


def select(segments: Sequence[Segment], selector: str | Iterable[str]) -> list[Segment]:
    """Pick segments by a subset name, ``in`` / ``ood``, a source or collection name, ``all``, one id,
    or a list of ids (kept in the order given). Unknown names or ids raise KeyError / ValueError."""
    by_id = {s.id: s for s in segments}
    if not isinstance(selector, str):
        ids = list(selector)
        missing = [i for i in ids if i not in by_id]
        if missing:
            raise KeyError(
                f"unknown segment id(s): {', '.join(missing[:5])}{' ...' if len(missing) > 5 else ''}"
            )
        return [by_id[i] for i in ids]
    sel = selector.strip()
    if sel in ("all", "*", ""):
        return list(segments)
    if sel in (IN, OOD):
        return [s for s in segments if s.split == sel]
    if subset_name(sel) in SUBSETS:
        return subset(segments, sel)
    if sel in by_id:
        return [by_id[sel]]
    sources = {s.source for s in segments}
    if sel in sources:
        return [s for s in segments if s.source == sel]
    collections = {s.collection for s in segments}
    if sel in collections:
        return [s for s in segments if s.collection == sel]
    if sel.startswith("seg-"):
        raise KeyError(f"unknown segment id {sel!r}")
    raise ValueError(
        f"unknown selector {selector!r}: use a subset ({', '.join(SUBSETS)}), 'in', 'ood', 'all', "
        f"a source ({', '.join(sorted(sources))}), a collection, or segment ids"
    )
