"""The music21 reducer on named works, its exclusions and licences, and (one slow test) the full
default catalogue: >= 2,000 distinct two-hand segments, splits and licences."""

from __future__ import annotations

import pytest

# music21 is a hard dependency: a broken install must fail here, not skip (no importorskip)
from music21 import converter, meter, stream, tempo
from music21 import note as m21note

from pianoverse.music import SegmentConfig, cut_song
from pianoverse.music import corpus as m21
from pianoverse.music.catalog import build_music21


def parse(rel: str):
    songs, why = m21.parse_work(m21.Work(rel, rel.split("/")[0]))
    assert why is None, why
    return songs


def test_work_list_exclusions():
    works, left_out = m21.list_works()
    paths = [w.rel_path for w in works]
    assert len(works) > 600
    assert not any(p.startswith("palestrina/") for p in paths)  # rights to derivative formats reserved
    assert not any(p.startswith(("essenFolksong/", "ryansMammoth/", "oneills1850/")) for p in paths)
    assert not any(p.endswith(".rntxt") or p.startswith(("demos/", "theoryExercises/")) for p in paths)
    assert "beethoven/opus18no1/movement1.mxl" in paths and "beethoven/opus18no1/movement1.krn" not in paths
    assert left_out["copyright: rights to all derivative electronic formats reserved"] > 1000
    assert left_out["one-hand material (folk melodies)"] > 1000
    with_folk, _ = m21.list_works(one_hand=True)
    assert any(w.one_hand and w.collection == "essenFolksong" for w in with_folk)


def test_chorale_four_voices_one_piano_part():
    [(song, composer, rights)] = parse("bach/bwv66.6.mxl")
    assert song.song_id == "music21:bach/bwv66.6.mxl" and composer == "J. S. Bach"
    assert all(21 <= n.pitch <= 108 and n.offset_s > n.onset_s for n in song.notes)
    # 36 quarter notes at the file's "playback" mark of 96 bpm (0.625 s a quarter).
    assert song.duration_s == pytest.approx(36 * 0.625)
    score = converter.parse(str(m21.corpus_root() / "bach/bwv66.6.mxl"), forceSource=True)
    assert len(score.parts) == 4
    tied_joined = sum(len(m21._part_notes(p)) for p in score.parts)
    assert len(song.notes) <= tied_joined  # unisons merged into one key, nothing invented
    segs, _ = cut_song(song)
    assert len(segs) == 1 and segs[0].hands_used == 2


def test_transposing_parts_sound_where_they_should():
    score = converter.parse(
        str(m21.corpus_root() / "trecento/PMFC_01-Rex quem metrorum.xml"), forceSource=True
    )
    part = score.parts[0]
    assert part.getInstrument().transposition.semitones == -12
    written = sorted({n.pitch.midi for n in part.flatten().notes if not n.isChord})
    sounding = sorted({p for p, _, _ in m21._part_notes(part)})
    assert sounding == [w - 12 for w in written]


def test_song_with_piano_uses_only_the_keyboard_staves():
    score = converter.parse(str(m21.corpus_root() / "schubert/Lindenbaum.xml"), forceSource=True)
    flags = [m21._is_keyboard(p) for p in score.parts]
    assert flags == [False, True, True]  # voice, piano right, piano left
    song, _ = m21.score_to_song(score, m21.Work("schubert/Lindenbaum.xml", "schubert"))
    only_piano = {(p, round(a, 6)) for part in score.parts[1:] for p, a, _ in m21._part_notes(part)}
    assert len(song.notes) <= len(only_piano)
    voice = {(p, round(a, 6)) for p, a, _ in m21._part_notes(score.parts[0])}
    assert voice - only_piano  # the sung line is not played


def test_tempo_marks_become_seconds():
    s = stream.Score()
    p = stream.Part()
    p.append(meter.TimeSignature("4/4"))
    p.insert(0, tempo.MetronomeMark(number=60))
    p.insert(4, tempo.MetronomeMark(number=120))
    for i in range(8):
        p.insert(i, m21note.Note(60 + i, quarterLength=1))
    s.insert(0, p)
    song, _ = m21.score_to_song(s, m21.Work("x/y.xml", "x"))
    assert [round(n.onset_s, 6) for n in song.notes] == [0, 1, 2, 3, 4, 4.5, 5, 5.5]
    s2 = stream.Score()
    p2 = stream.Part()
    for i in range(4):
        p2.insert(i, m21note.Note(60, quarterLength=1))
    s2.insert(0, p2)
    song2, _ = m21.score_to_song(s2, m21.Work("x/z.xml", "x"))
    assert [n.onset_s for n in song2.notes] == [0, 0.5, 1.0, 1.5]  # no mark: 120 bpm


def test_reserved_humdrum_file_is_excluded():
    songs, why = m21.parse_work(m21.Work("bach/bwv366.krn", "bach"))
    assert songs == [] and "derivative electronic formats reserved" in why


def test_licences():
    assert "non-commercial" in m21.licence_for(
        m21.Work("essenFolksong/altdeu10.abc", "essenFolksong", True), ""
    )
    lic = m21.licence_for(m21.Work("corelli/opus3no1/1grave.xml", "corelli"), "CC-BY")
    assert lic.startswith(m21.MUSIC21_LICENCE) and lic.endswith("File notice: CC-BY")
    assert "commercial" in m21.MUSIC21_LICENCE


def test_bad_and_slow_works_are_skipped_and_counted():
    works = [m21.Work("bach/bwv66.6.mxl", "bach"), m21.Work("bach/no-such-work.mxl", "bach")]
    segs, report = build_music21(SegmentConfig(), works=works, processes=1, progress=False)
    assert report["works"] == 2 and sum(report["works_skipped"].values()) == 1
    assert next(iter(report["works_skipped"])).startswith("parse error")
    assert segs and {s.song_id for s in segs} == {"music21:bach/bwv66.6.mxl"}
    assert all(s.licence.startswith(m21.MUSIC21_LICENCE) and s.split in ("in", "ood") for s in segs)
    songs, why = m21.parse_work(m21.Work("beethoven/opus74.mxl", "beethoven"), timeout_s=1)
    assert songs == [] and why == "parse timeout (> 1 s)"


def test_build_resumes_from_finished_works(tmp_path):
    works = [m21.Work("bach/bwv66.6.mxl", "bach"), m21.Work("bach/bwv1.6.mxl", "bach")]
    first, rep1 = build_music21(
        SegmentConfig(), works=works[:1], processes=1, progress=False, resume_dir=tmp_path
    )
    assert rep1["resumed_works"] == 0 and len(list(tmp_path.glob("*.json"))) == 1
    both, rep2 = build_music21(SegmentConfig(), works=works, processes=1, progress=False, resume_dir=tmp_path)
    assert rep2["resumed_works"] == 1 and len(list(tmp_path.glob("*.json"))) == 2
    assert [s.id for s in both][: len(first)] == [s.id for s in first]


@pytest.mark.slow
def test_full_default_catalogue():
    """Loads (or, cold, builds: ~6 min on 2 idle cores) the cached default catalogue."""
    from pianoverse.music import catalog

    cat = catalog(progress=False)
    segs = cat.segments
    two = [s for s in segs if s.hands_used == 2]
    assert len(two) >= 2000
    assert len({s.id for s in segs}) == len(segs)
    by_song: dict[str, set[str]] = {}
    for s in segs:
        by_song.setdefault(s.song_id, set()).add(s.split)
        assert s.licence and s.split in ("in", "ood")
        # every segment fits one env episode after the 1.25 stretch: the rollout scores all its notes
        assert 0 < s.duration_s <= SegmentConfig().length_s + 1e-9 and s.n_steps <= 550 and s.n_notes >= 8
        assert not s.path.startswith("palestrina/")
        if s.source == "music21":
            assert s.licence.startswith(m21.MUSIC21_LICENCE) and s.duration_s >= 10.0
    assert all(len(v) == 1 for v in by_song.values())
    sizes = cat.subsets()
    assert sizes["train-900"] == 900 and sizes["ood-100"] == 100 and sizes["train-12"] == 12
    assert [s.source for s in cat.select("train-12")[:8]] == ["robopianist"] * 8
    counts = cat.counts()
    assert (
        counts["split"]["ood"] >= 100 and counts["source"]["robopianist"] == 9
    )  # 8 pieces; NocturneRousseau (26 s) is two
    report = cat.reports["music21"]
    assert report["n_two_hand"] == sum(s.hands_used == 2 for s in segs if s.source == "music21")
    # Spot-check a music21 segment end to end.
    seg = next(s for s in segs if s.source == "music21")
    assert seg.goal_roll().shape == (int(seg.duration_s * 20 + 1), 89)  # the unstretched score
