"""robopianist's pieces as segments: goal rolls equal robopianist's NoteTrajectory, fingering kept,
demo segments load without music21, and our mido reader agrees with robopianist's loader."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from note_seq import sequences_lib
from robopianist.music import library, midi_file  # hard dependencies: a broken install fails, never skips

from pianoverse.music import DEMO_PIECES, DEMO_SEGMENTS, SegmentConfig, load_midi, load_segment, segment_id
from pianoverse.music.builtin import note_sequence_to_song
from pianoverse.music.catalog import cache_path, load_source

ROUSSEAU_DIR = Path(library.__file__).parent / "data" / "rousseau"


@pytest.fixture(scope="module")
def home(tmp_path_factory):
    h = tmp_path_factory.mktemp("pvhome")
    old = os.environ.get("PIANOVERSE_HOME")
    os.environ["PIANOVERSE_HOME"] = str(h)
    yield h
    if old is None:
        os.environ.pop("PIANOVERSE_HOME")
    else:
        os.environ["PIANOVERSE_HOME"] = old


@pytest.fixture(scope="module")
def pieces(home):
    segs, report = load_source("robopianist")
    first: dict = {}
    for s in segs:  # a piece longer than one window (NocturneRousseau, 26 s) gives more: keep its first
        first.setdefault(s.path, s)
    return first


def robopianist_roll(midi, dt=0.05) -> np.ndarray:
    """What robopianist's task puts in its goal observation, stacked: (T, 88 keys + sustain)."""
    traj = midi_file.NoteTrajectory.from_midi(midi, dt)
    roll = np.zeros((len(traj.notes), 89), np.float32)
    for t, notes in enumerate(traj.notes):
        for n in notes:
            roll[t, n.key] = 1.0
    roll[:, 88] = traj.sustains
    return roll


def test_every_library_piece_is_one_in_distribution_segment(pieces):
    assert list(pieces) == list(library.MIDI_NAME_TO_CALLABLE)
    for name, seg in pieces.items():
        assert seg.n_steps <= 550 and seg.stretch == 1.25
        assert seg.source == "robopianist" and seg.split == "in"
        assert seg.song_id == f"robopianist:{name}"
        assert "robopianist" in seg.licence
        assert ("Rousseau" in seg.licence) == name.endswith("Rousseau")
        assert seg.id == segment_id(seg.notes, seg.sustain)


@pytest.mark.parametrize("name", list(library.MIDI_NAME_TO_CALLABLE))
def test_goal_roll_equals_note_trajectory(pieces, name):
    midi = library.MIDI_NAME_TO_CALLABLE[name]()
    # The whole piece, untrimmed, converted note by note.
    song = note_sequence_to_song(midi.seq, song_id=name, title=name)
    np.testing.assert_array_equal(song.goal_roll(fps=20), robopianist_roll(midi))
    # The segment is the piece from its first onset to its last offset (note_seq's cutter), or to the end of
    # the first window for a piece longer than one (21.96 s of score = 550 steps after the 1.25 stretch).
    start = min(n.start_time for n in midi.seq.notes)
    end = min(max(n.end_time for n in midi.seq.notes), start + SegmentConfig().length_s)
    trimmed = midi_file.MidiFile(seq=sequences_lib.extract_subsequence(midi.seq, start, end))
    seg = pieces[name]
    roll = seg.goal_roll(fps=20)
    assert roll.dtype == np.float32 and roll.shape == (int(seg.duration_s * 20 + 1), 89)  # unstretched
    np.testing.assert_array_equal(roll, robopianist_roll(trimmed))
    # And what we hand robopianist gives the same roll again.
    np.testing.assert_array_equal(roll, robopianist_roll(seg.to_midi_file()))
    assert roll[:, :88].any() and set(np.unique(roll)) <= {0.0, 1.0}


def test_sustain_reaches_the_goal(pieces):
    roll = pieces["NocturneRousseau"].goal_roll()
    assert 0 < roll[:, 88].sum() < len(roll)  # the pedal goes down and up


def test_fingering_is_kept_the_way_robopianist_reads_it(pieces):
    for name, seg in pieces.items():
        mf = seg.to_midi_file()
        assert isinstance(mf, midi_file.MidiFile)
        assert mf.has_fingering()
        ours = sorted((n.start_time, n.pitch, n.part) for n in mf.seq.notes)
        piece = library.MIDI_NAME_TO_CALLABLE[name]().seq.notes
        t0 = min(m.start_time for m in piece)
        theirs = sorted((round(n.start_time - t0, 9), n.pitch, n.part) for n in piece
                        if n.start_time - t0 < SegmentConfig().length_s)  # fmt: skip
        assert [(p, f) for _, p, f in ours] == [(p, f) for _, p, f in theirs]
        # Hands follow the fingering: parts 0-4 right, 5-9 left.
        assert [h == "left" for h in seg.hands] == [n.fingering >= 5 for n in seg.notes]


def test_unfingered_notes_give_no_fingering_to_robopianist(tmp_path):
    from pianoverse.music import Note, Song

    song = Song(notes=[Note(60, 0, 1), Note(64, 0.5, 1.5)], hands=["right", "left"])
    seq = song.to_note_sequence()
    assert {n.part for n in seq.notes} == {0} and not midi_file.MidiFile(seq=seq).has_fingering()
    assert [n.instrument for n in seq.notes] == [0, 1]


def test_demo_segments_are_the_named_pieces(pieces):
    assert len(DEMO_SEGMENTS) == len(DEMO_PIECES) >= 2
    for sid, name in zip(DEMO_SEGMENTS, DEMO_PIECES, strict=True):
        assert pieces[name].id == sid
        seg = load_segment(sid)
        assert seg.id == sid and seg.hands_used == 2 and seg.duration_s < 30


def test_demo_segment_loads_without_music21(tmp_path):
    # A fresh home, a fresh interpreter: loading a demo segment must not import music21 nor build
    # its catalogue.
    code = (
        "import sys, json; from pianoverse.music import load_segment, DEMO_SEGMENTS;"
        "s = load_segment(DEMO_SEGMENTS[0]); s.to_midi_file(); s.goal_roll();"
        "print(json.dumps({'m21': 'music21' in sys.modules, 'id': s.id}))"
    )
    env = dict(os.environ, PIANOVERSE_HOME=str(tmp_path))
    for _ in range(2):  # cold (builds robopianist's cache), then cached
        out = subprocess.run(
            [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
        )
        res = json.loads(out.stdout.strip().splitlines()[-1])
        assert res == {"m21": False, "id": DEMO_SEGMENTS[0]}
    assert not list(tmp_path.glob("catalog/music21-*"))
    assert list(tmp_path.glob("catalog/robopianist-*.parquet"))


@pytest.mark.parametrize("fname", ["twinkle-twinkle-trimmed.mid", "nocturne-trimmed.mid"])
def test_mido_reader_agrees_with_robopianist_loader(fname):
    path = ROUSSEAU_DIR / fname
    ours = load_midi(path)
    theirs = midi_file.MidiFile.from_file(path).seq
    ref = note_sequence_to_song(theirs, song_id="ref", title="ref")  # same note rules on their notes
    assert [(n.pitch, n.velocity) for n in ours.notes] == [(n.pitch, n.velocity) for n in ref.notes]
    for a, b in zip(ours.notes, ref.notes, strict=True):
        assert abs(a.onset_s - b.onset_s) < 1e-6 and abs(a.offset_s - b.offset_s) < 1e-6
    assert len(ours.sustain) == len(ref.sustain)
    np.testing.assert_array_equal(ours.goal_roll(), ref.goal_roll())


def test_export_and_reimport_keeps_the_id(pieces, tmp_path):
    for seg in pieces.values():
        out = tmp_path / f"{seg.id}.mid"
        seg.write_midi(str(out))
        back = load_midi(out)
        assert segment_id(back.notes, back.sustain) == seg.id
        assert midi_file.MidiFile.from_file(out).n_notes == seg.n_notes  # robopianist reads it too


def test_cache_file_is_keyed(home, pieces):
    p = cache_path("robopianist")
    assert p.exists() and p.parent == home / "catalog" and p.name.startswith("robopianist-")
