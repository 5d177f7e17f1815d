"""Splits by song (deterministic, no leaks), named nested subsets, and selectors."""

from __future__ import annotations

import random

import pytest

from pianoverse.music import Note, SegmentConfig, Song, cut_song
from pianoverse.music.catalog import Catalog
from pianoverse.music.notes import resolve_notes
from pianoverse.music.splits import OOD_FRACTION, SUBSETS, select, song_split, subset


def make_song(song_id: str, seed: int, seconds: float, source: str) -> Song:
    rng = random.Random(seed)
    notes, t = [], 0.0
    while t < seconds:
        notes.append(Note(rng.randint(60, 72), t, t + 0.25))
        notes.append(Note(rng.randint(40, 52), t, t + 0.5))
        t += 0.25
    return Song(notes=resolve_notes(notes), title=song_id, song_id=song_id, source=source)


@pytest.fixture(scope="module")
def segments():
    segs = []
    builtin = [make_song(f"robopianist:piece{i}", i, 8.0, "robopianist") for i in range(3)]
    corpus = [make_song(f"music21:fake/work{i}.mxl", 100 + i, 60.0, "music21") for i in range(400)]
    for song in builtin + corpus:
        cfg = SegmentConfig(min_steps=1) if song.source == "robopianist" else SegmentConfig()
        cut, _ = cut_song(song, cfg, split=song_split(song.song_id, song.source), collection=song.source)
        segs += cut
    return segs


def test_song_split_is_a_pure_function_of_the_id():
    ids = [f"music21:bach/bwv{i}.mxl" for i in range(5000)]
    a = [song_split(i) for i in ids]
    assert a == [song_split(i) for i in ids]  # deterministic
    assert abs(a.count("ood") / len(ids) - OOD_FRACTION) < 0.02
    # Golden values: a song's split must not move between versions of the code or machines.
    assert [song_split(f"music21:bach/bwv{i}.mxl") for i in range(12)] == [
        "ood", "ood", "ood", "in", "in", "in", "ood", "in", "in", "in", "ood", "in",
    ]  # fmt: skip


def test_robopianist_pieces_are_always_in_distribution():
    assert all(
        song_split(f"robopianist:{n}", "robopianist") == "in" for n in ["A", "B", "TwinkleTwinkleRousseau"]
    )


def test_no_song_leaks_across_splits(segments):
    by_song: dict[str, set[str]] = {}
    for s in segments:
        by_song.setdefault(s.song_id, set()).add(s.split)
    assert all(len(v) == 1 for v in by_song.values())
    assert {s.split for s in segments} == {"in", "ood"}
    multi = [k for k in by_song if sum(s.song_id == k for s in segments) > 1]
    assert multi  # songs with several segments exist, and each kept one split


def test_subsets_are_nested_and_deterministic(segments):
    tr = {n: [s.id for s in subset(segments, n)] for n in SUBSETS if n.startswith("train-")}
    names = sorted(tr, key=lambda n: int(n.split("-")[1]))
    for small, big in zip(names, names[1:], strict=False):
        assert tr[big][: len(tr[small])] == tr[small]  # a prefix, so nested
    shuffled = list(segments)
    random.Random(0).shuffle(shuffled)
    # Hash order, not input order (robopianist's pieces excepted: they keep library order).
    builtin = [s for s in segments if s.source == "robopianist"]
    rest = [s for s in shuffled if s.source != "robopianist"]
    assert [s.id for s in subset(builtin + rest, "train-300")] == tr["train-300"]
    assert [s.id for s in subset(segments, "train-12@v1")] == tr["train-12"]
    with pytest.raises(ValueError, match="v9"):
        subset(segments, "train-12@v9")


def test_train_12_starts_with_robopianist_and_ood_is_ood(segments):
    t12 = subset(segments, "train-12")
    assert len(t12) == 12
    assert [s.source for s in t12[:3]] == ["robopianist"] * 3
    assert all(s.split == "in" for s in subset(segments, "train-300"))
    ood = subset(segments, "ood-100")
    assert len(ood) == 100 and all(s.split == "ood" for s in ood)
    ood_songs = {s.song_id for s in ood}
    assert not ood_songs & {s.song_id for s in subset(segments, "train-900")}


def test_user_segments_never_enter_named_subsets(segments):
    user = make_song("user:abc", 7, 60.0, "user")
    cut, _ = cut_song(user, split="in", collection="user")
    assert [s.id for s in subset(segments + cut, "train-900")] == [
        s.id for s in subset(segments, "train-900")
    ]


def test_select(segments):
    cat = Catalog(segments)
    assert len(cat.select("all")) == len(segments)
    assert {s.split for s in cat.select("ood")} == {"ood"}
    assert {s.source for s in cat.select("robopianist")} == {"robopianist"}
    ids = [segments[5].id, segments[2].id]
    assert [s.id for s in cat.select(ids)] == ids
    assert cat.select(segments[3].id) == [segments[3]]
    assert cat.select("train-12") == subset(segments, "train-12")
    with pytest.raises(KeyError):
        cat.select(["seg-000000000000"])
    with pytest.raises(KeyError):
        cat.select("seg-000000000000")
    with pytest.raises(ValueError, match="unknown selector"):
        cat.select("nonsense")
    assert cat.subsets()["train-12"] == 12
    assert select(segments, "in") == [s for s in segments if s.split == "in"]
