"""``pianoverse.music.select``: the one way a SELECTOR string becomes songs, for every command and config.

A selector is a comma-separated list of items; each item is one of

* a song named directly, kept as given: a segment id (``seg-...``), a robopianist piece
  (``robopianist/<Piece>``) or a MIDI path (``.mid`` / ``.midi`` / ``.proto``);
* ``robopianist/debug``: robopianist's built-in pieces;
* a named song set (:data:`SONG_SETS`), which stands for the selector it is defined as: ``specialists-14``, the
  14 songs of the specialist studies (``train-12`` plus robopianist's two-hand C major scale and Twinkle
  Twinkle), so every study that measures them names the same songs;
* a selection of the default catalogue (:func:`pianoverse.music.splits.select`): a named subset
  (``train-12``, ``ood-100``, ``train-300@v1``), ``in`` / ``ood``, ``all``, a source or a collection name.

Songs are named by their ``song_id`` everywhere in pianoverse (the env's ``task`` argument, the build's shards,
the eval's results). LeRobot stores a ``task`` string per episode: :func:`lerobot_task` /
:func:`song_id_of_task` are the one mapping between the two.
"""

from __future__ import annotations

from collections.abc import Iterable

from pianoverse.errors import InputError

ROBOPIANIST_PREFIX = "robopianist/"
ROBOPIANIST_DEBUG_SUITE = "robopianist/debug"
MIDI_SUFFIXES = (".mid", ".midi", ".proto")
DIRECT_GROUP = "songs"  # the group of songs named directly (not through a split)
SONG_SETS: dict[str, tuple[str, ...]] = {
    "specialists-14": ("train-12", "robopianist/CMajorScaleTwoHands", "robopianist/TwinkleTwinkleRousseau"),
}


class SelectionError(InputError):
    """A selector that names no song or an unknown one; the message names the item."""


def is_song_id(item: str) -> bool:
    """True for an item that names one song directly (segment id, robopianist piece, MIDI path)."""
    if item == ROBOPIANIST_DEBUG_SUITE:
        return False
    return item.startswith(("seg-", ROBOPIANIST_PREFIX)) or item.lower().endswith(MIDI_SUFFIXES)


def select_groups(selector: str | Iterable[str]) -> list[tuple[str, str]]:
    """``(group, song_id)`` pairs, in selector order, without repeats; the group is the item that selected the
    song (a split name) or ``"songs"`` for a song named directly."""
    items = selector.split(",") if isinstance(selector, str) else list(selector)
    items = [s.strip() for s in items if s and s.strip()]
    items = [part for item in items for part in SONG_SETS.get(item, (item,))]
    if not items:
        raise SelectionError(
            "the song selector is empty: give a split (e.g. train-12), song ids or .mid paths"
        )
    out: list[tuple[str, str]] = []
    for item in items:
        if is_song_id(item):
            out.append((DIRECT_GROUP, item))
            continue
        ids = _suite(item)
        if not ids:
            raise SelectionError(f"{item!r} selects no song in this catalogue")
        out.extend((item, s) for s in ids)
    return list(dict.fromkeys(out))


def select(selector: str | Iterable[str]) -> list[str]:
    """The song ids a selector names (see the module docstring), in order, without repeats."""
    return list(dict.fromkeys(song for _, song in select_groups(selector)))


def _suite(item: str) -> list[str]:
    if item == ROBOPIANIST_DEBUG_SUITE:
        from robopianist import music

        return [ROBOPIANIST_PREFIX + name for name in music.DEBUG_MIDIS]
    import pianoverse.music as music  # through the package, so one catalogue can stand in for another in tests

    try:
        return [s.id for s in music.catalog().select(item)]
    except KeyError as e:
        raise SelectionError(f"{item!r}: {e.args[0] if e.args else e}") from None
    except ValueError as e:
        raise SelectionError(f"{item!r}: {e}") from None


def lerobot_task(song_id: str) -> str:
    """The ``task`` string LeRobot stores for an episode of a song (the song id itself)."""
    return song_id


def song_id_of_task(task: str) -> str:
    """The song id of a LeRobot ``task`` string (inverse of :func:`lerobot_task`)."""
    return task
