"""``pianoverse.music.select``: the one selector for every command and config."""

from __future__ import annotations

import pytest

import pianoverse.music as pv_music
from pianoverse.music import SelectionError, select, select_groups


class FakeCatalogue:
    def select(self, name):
        if name == "train-12":
            return [type("S", (), {"id": f"seg-{i:012d}"})() for i in range(3)]
        raise ValueError(f"unknown selector {name!r}")


def test_direct_songs_pass_through_in_order() -> None:
    assert select("a.mid, b.MIDI") == ["a.mid", "b.MIDI"]
    assert select("robopianist/TwinkleTwinkleRousseau") == ["robopianist/TwinkleTwinkleRousseau"]
    assert select(["seg-abc", "seg-abc", "x.proto"]) == ["seg-abc", "x.proto"]  # no repeats


def test_robopianist_debug_suite() -> None:
    from robopianist import music

    assert select("robopianist/debug") == [f"robopianist/{n}" for n in music.DEBUG_MIDIS]


def test_split_names_expand_through_the_catalogue_with_their_group(monkeypatch) -> None:
    monkeypatch.setattr(pv_music, "catalog", lambda: FakeCatalogue())
    ids = [f"seg-{i:012d}" for i in range(3)]
    assert select("train-12") == ids
    assert select_groups("train-12,robopianist/X") == [("train-12", i) for i in ids] + [
        ("songs", "robopianist/X")
    ]


def test_a_named_song_set_stands_for_its_selector(monkeypatch) -> None:
    monkeypatch.setattr(pv_music, "catalog", lambda: FakeCatalogue())
    ids = [f"seg-{i:012d}" for i in range(3)]
    robopianist = ["robopianist/CMajorScaleTwoHands", "robopianist/TwinkleTwinkleRousseau"]
    assert select_groups("specialists-14") == [("train-12", i) for i in ids] + [
        ("songs", r) for r in robopianist
    ]
    assert select("robopianist/TwinkleTwinkleRousseau,specialists-14") == [
        robopianist[1],
        *ids,
        robopianist[0],
    ]


def test_bad_selectors_name_the_item(monkeypatch) -> None:
    monkeypatch.setattr(pv_music, "catalog", lambda: FakeCatalogue())
    with pytest.raises(SelectionError, match="empty"):
        select(" , ")
    with pytest.raises(SelectionError, match="'sideways'"):
        select("train-12,sideways")
