"""Catalogue storage: parquet round trip, cache keys, atomic writes, the user catalogue index."""

from __future__ import annotations

import importlib
import json

import mido
import numpy as np
import pytest

from pianoverse.music import Note, SegmentConfig, Song, cut_song
from pianoverse.music._io import atomic_write_bytes
from pianoverse.music.catalog import (
    UserCatalogue,
    cache_key,
    read_parquet,
    row_to_segment,
    segment_to_row,
    write_parquet,
)
from pianoverse.music.notes import resolve_notes

# ``pianoverse.music.catalog`` the attribute is the catalog() function; the module is here.
cat_mod = importlib.import_module("pianoverse.music.catalog")


def segments_fixture():
    notes = [Note(60 + (i % 5), i * 0.3, i * 0.3 + 0.25, 60 + i % 30, i % 10) for i in range(80)]
    notes += [Note(40 + (i % 3), i * 0.6, i * 0.6 + 0.5) for i in range(40)]
    song = Song(
        notes=resolve_notes(notes), sustain=[(1.0, 3.0), (5.0, 9.5)], song_id="t:x", source="test", title="x"
    )
    a, _ = cut_song(song, SegmentConfig(n_steps=200, min_steps=40), split="in", licence="L", collection="c")
    bare = Song(notes=resolve_notes(notes), song_id="t:y", source="test", title="y")  # no pedal at all
    b, _ = cut_song(bare, SegmentConfig(n_steps=200, min_steps=40), split="ood", licence="L", collection="c")
    return a + b


def same(a, b):
    assert a.meta() == b.meta()
    for k in ("pitch", "onset", "offset", "velocity", "fingering", "left", "sustain_arr"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k))
        assert getattr(a, k).dtype == getattr(b, k).dtype
    assert a.notes == b.notes and a.hands == b.hands and a.sustain == b.sustain


def test_parquet_round_trip(tmp_path):
    segs = segments_fixture()
    assert any(len(s.sustain) for s in segs) and any(not s.sustain for s in segs)
    p = tmp_path / "c.parquet"
    write_parquet(p, segs, {"hello": 1})
    back, report = read_parquet(p)
    assert report == {"hello": 1} and len(back) == len(segs)
    for a, b in zip(segs, back, strict=True):
        same(a, b)
    # No pedal anywhere in a file (the music21 catalogue) reads back too.
    bare = [s for s in segs if not s.sustain]
    write_parquet(p, bare, {})
    assert [s.sustain for s in read_parquet(p)[0]] == [[] for _ in bare]
    assert [f.name for f in tmp_path.iterdir()] == ["c.parquet"]  # no temp files left behind


def test_row_round_trip_is_json_safe():
    for s in segments_fixture():
        same(s, row_to_segment(json.loads(json.dumps(segment_to_row(s)))))


def test_cache_key_follows_settings(monkeypatch):
    k = cache_key("robopianist", SegmentConfig())
    assert k == cache_key("robopianist", SegmentConfig())
    assert k != cache_key("robopianist", SegmentConfig(n_steps=400))
    assert cache_key("music21", SegmentConfig()) != cache_key("music21", SegmentConfig(), one_hand=True)
    monkeypatch.setattr(cat_mod, "CATALOG_VERSION", "test")
    assert k != cache_key("robopianist", SegmentConfig())


def test_atomic_write_keeps_the_old_file_on_failure(tmp_path, monkeypatch):
    p = tmp_path / "f.bin"
    atomic_write_bytes(p, b"old")

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr("os.replace", boom)
    with pytest.raises(OSError):
        atomic_write_bytes(p, b"new")
    assert p.read_bytes() == b"old" and [f.name for f in tmp_path.iterdir()] == ["f.bin"]


def _midi(path, base):
    mf = mido.MidiFile(type=0)
    tr = mido.MidiTrack()
    mf.tracks.append(tr)
    for i in range(160):
        tr += [
            mido.Message("note_on", note=base + i % 7, velocity=64, time=0),
            mido.Message("note_off", note=base + i % 7, time=120),
        ]
    mf.save(str(path))
    return path


def test_user_catalogue_survives_a_failed_write(tmp_path, monkeypatch):
    uc = UserCatalogue(tmp_path / "cat")
    res = uc.import_paths([_midi(tmp_path / "a.mid", 60)])
    assert [r.ok for r in res] == [True]
    before = uc.index_path.read_bytes()

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr("pianoverse.music.user_catalog.atomic_write_json", boom)
    with pytest.raises(OSError):
        uc.import_paths([_midi(tmp_path / "b.mid", 64)])
    assert uc.index_path.read_bytes() == before  # what was imported before is intact
    monkeypatch.undo()
    res = uc.import_paths([tmp_path / "b.mid", tmp_path / "missing.mid"])
    assert [r.ok for r in res] == [True, False] and "no such file" in res[1].reason
    assert len(uc.songs()) == 2
    assert {s.source for s in uc.segments()} == {"user"}


def _shipped_versions() -> dict[str, str]:
    return json.loads((cat_mod.PREBUILT_DIR / "versions.json").read_text())


@pytest.mark.parametrize("source", ["robopianist", "music21"])
def test_the_package_ships_the_default_build_of_each_source(source):
    """A settings or version change without `scripts/prebuild_catalog.py` fails here (the shipped file would
    silently stop being used and every fresh machine would build the catalogue again)."""
    shipped = _shipped_versions()[source]
    if shipped != cat_mod._source_version(source):
        pytest.skip(
            f"{source} {cat_mod._source_version(source)} is installed, the shipped build is for {shipped}"
        )
    assert (cat_mod.PREBUILT_DIR / cat_mod.cache_path(source).name).is_file()
    assert sorted(p.name for p in cat_mod.PREBUILT_DIR.glob(f"{source}-*.parquet")) == [
        cat_mod.cache_path(source).name
    ], "stale shipped builds: run scripts/prebuild_catalog.py"


def test_a_cache_miss_copies_the_shipped_build_instead_of_building(tmp_path, monkeypatch):
    monkeypatch.setenv("PIANOVERSE_HOME", str(tmp_path))
    monkeypatch.setattr(cat_mod, "_MEMO", {})

    def no_build(*a, **k):
        raise AssertionError("built although the package ships this catalogue")

    monkeypatch.setattr(cat_mod, "build_robopianist", no_build)
    segs, report = cat_mod.load_source("robopianist")
    shipped, shipped_report = read_parquet(cat_mod.PREBUILT_DIR / cat_mod.cache_path("robopianist").name)
    assert cat_mod.cache_path("robopianist").parent == tmp_path / "catalog"
    assert cat_mod.cache_path("robopianist").is_file() and report == shipped_report
    assert [s.id for s in segs] == [s.id for s in shipped] and len(segs) == 9
    # another key (other settings) is not shipped: it builds
    monkeypatch.setattr(cat_mod, "CATALOG_VERSION", "test-other")
    with pytest.raises(AssertionError, match="built although"):
        cat_mod.load_source("robopianist")
