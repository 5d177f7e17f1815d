"""The chorale data on a handful of real chorales: stable content ids, the split by tune, the cache written once
and read back, the augmentation, and the baselines fitted on it."""

from __future__ import annotations

import numpy as np
import pytest

from pianoverse.harmony import corpus as hc

NAMES = ["bach/bwv101.7", "bach/bwv102.7", "bach/bwv104.6"]  # the first two share a tune


@pytest.fixture(scope="module")
def pieces():
    return hc.build_chorales(NAMES, progress=False)


def test_pieces_hold_the_soprano_and_a_chord_on_almost_every_beat(pieces):
    assert [p.source_id for p in pieces] == [f"music21:{n}.mxl" for n in NAMES]
    for p in pieces:
        assert p.id.startswith("hp-") and len(p.id) == 15
        assert (p.chord_full >= 0).mean() > 0.9 and len(p.chord_full) == p.melody.n_beats
        assert p.melody.notes[:, 0].min() >= 60  # a soprano line
        assert "music21 corpus" in p.licence and p.split in (hc.TRAIN, hc.VAL, hc.TEST)


def test_ids_are_content_derived_and_harmonisations_of_a_tune_share_its_split(pieces):
    again = hc.build_chorales(NAMES[:1], progress=False)
    assert again[0].id == pieces[0].id
    a, b, c = pieces
    assert a.tune == b.tune != c.tune and a.split == b.split and a.id != b.id
    assert hc.split_of(a.tune) == a.split
    splits = {hc.split_of(f"tune-{i}") for i in range(200)}
    assert splits == {hc.TRAIN, hc.VAL, hc.TEST}


def test_the_cache_is_built_once_and_read_back(pieces, tmp_path, monkeypatch):
    monkeypatch.setenv("PIANOVERSE_HOME", str(tmp_path))
    monkeypatch.setattr(hc, "chorale_names", lambda: NAMES)
    monkeypatch.setattr(hc, "_MEMO", {})
    built = hc.load_chorales(progress=False)
    path = hc.cache_path()
    assert (
        path.is_file()
        and path.parent == tmp_path / "harmony"
        and not path.with_name(path.name + ".partial").exists()
    )

    def no_parsing(name):
        raise AssertionError("the cache should have been read")

    monkeypatch.setattr(hc, "build_one", no_parsing)
    monkeypatch.setattr(hc, "_MEMO", {})
    read = hc.load_chorales(progress=False)
    assert [p.id for p in read] == [p.id for p in built] == [p.id for p in pieces]
    assert np.array_equal(read[0].melody.notes, pieces[0].melody.notes)
    assert read[0].figures == pieces[0].figures


def test_augmentation_gives_twelve_keys(pieces):
    aug = hc.augment(pieces[:1])
    assert len(aug) == 12 and sorted({p.melody.tonic for p in aug}) == list(range(12))
    assert all(np.array_equal(p.chord_degree, pieces[0].chord_degree) for p in aug)
    s = hc.summary(pieces)
    assert s["pieces"] == 3 and s["tunes"] == 2


def test_the_baselines_follow_the_key(pieces):
    from pianoverse.harmony.baselines import MostFrequent, TriadRule
    from pianoverse.harmony.evaluate import score
    from pianoverse.harmony.features import GIVEN_MELODY
    from pianoverse.harmony.labels import chord_name

    mf = MostFrequent(GIVEN_MELODY).fit(pieces)
    p = pieces[2]  # A major
    assert chord_name(int(mf.predict(p.melody).full[0])) == "Amaj"
    res = score(TriadRule(GIVEN_MELODY), pieces)
    assert 0.3 < res["acc7"] <= 1.0 and res["n"] == sum(int((q.chord_full >= 0).sum()) for q in pieces)
