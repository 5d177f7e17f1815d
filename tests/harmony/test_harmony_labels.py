"""Chord labels of constructed chorale bars: four voices written by hand with music21, whose chords are known."""

from __future__ import annotations

import numpy as np

from pianoverse.harmony.corpus import piece_from_score
from pianoverse.harmony.labels import N_QUALITIES, chord_name, diatonic_triads, full_id, split_full_id


def _part(notes: list[tuple[str, float]], ts: str = "4/4", sharps: int = 0, pickup: float = 0.0):
    """One voice; ``pickup`` > 0 puts that many quarters in an anacrusis bar first."""
    from music21 import key, meter, note, stream

    part = stream.Part()
    bars, current, filled, number = [], stream.Measure(number=0 if pickup else 1), 0.0, 0
    current.append(meter.TimeSignature(ts))
    current.append(key.KeySignature(sharps))
    bar_q = meter.TimeSignature(ts).barDuration.quarterLength
    limit = pickup or bar_q
    for name, q in notes:
        current.append(note.Note(name, quarterLength=q))
        filled += q
        if filled >= limit - 1e-9:
            bars.append(current)
            number += 1
            current, filled, limit = stream.Measure(number=number + (0 if pickup else 1)), 0.0, bar_q
    if len(current.notes):
        bars.append(current)
    offset = 0.0
    for m in bars:
        part.insert(offset, m)
        offset += m.duration.quarterLength
    return part


def _score(voices: list[list[tuple[str, float]]], **kw):
    from music21 import stream

    s = stream.Score()
    for v in voices:
        s.insert(0, _part(v, **kw))
    return s


def test_a_cadence_in_c_major_is_labelled_beat_by_beat():
    q = 1.0
    s = _score([[("E5", q), ("F5", q), ("D5", q), ("C5", q)], [("C5", q), ("C5", q), ("B4", q), ("G4", q)],
                [("G4", q), ("A4", q), ("F4", q), ("E4", q)], [("C3", q), ("F3", q), ("G3", q), ("C3", q)]])  # fmt: skip
    p = piece_from_score(s, "test:cadence")
    assert (p.melody.tonic, p.melody.mode) == (0, "major")
    assert [chord_name(c) for c in p.chord_full] == ["Cmaj", "Fmaj", "G7", "Cmaj"]
    assert p.chord_degree.tolist() == [0, 3, 4, 0]  # I IV V(7) I: the seventh keeps its triad's class
    assert p.figures == ["I", "IV", "V7", "I"]
    assert p.melody.notes[:, 0].tolist() == [76, 77, 74, 72]  # the soprano is the melody
    assert p.melody.beat_pos.tolist() == [0, 1, 2, 3]


def test_a_minor_bar_with_a_suspension_takes_its_resolution():
    h, e = 1.0, 0.5
    # a minor: i, iv6, (4-3 suspension over V: A over E resolving to G#), i
    s = _score([[("E5", h), ("F5", h), ("E5", h), ("E5", h)], [("C5", h), ("D5", h), ("A4", e), ("G#4", e), ("C5", h)],
                [("A4", h), ("A4", h), ("B4", h), ("A4", h)], [("A2", h), ("D3", h), ("E3", h), ("A2", h)]])  # fmt: skip
    p = piece_from_score(s, "test:minor")
    assert (p.melody.tonic, p.melody.mode) == (9, "minor")
    names = [chord_name(c) for c in p.chord_full]
    assert names == ["Amin", "Dmin", "Emaj", "Amin"], names
    assert p.chord_degree.tolist() == [0, 3, 4, 0]


def test_a_pickup_bar_counts_its_beats_from_the_end():
    q = 1.0
    s = _score([[("G4", q), ("C5", q), ("D5", q), ("E5", q), ("C5", q)], [("E4", q)] * 5, [("C4", q)] * 5,
                [("C3", q)] * 5], ts="4/4", pickup=1.0)  # fmt: skip
    p = piece_from_score(s, "test:pickup")
    assert p.melody.beat_bar.tolist() == [0, 1, 1, 1, 1]
    assert p.melody.beat_pos.tolist() == [3, 0, 1, 2, 3]


def test_full_ids_and_the_diatonic_triads():
    for root in range(12):
        for qi in range(N_QUALITIES):
            cls = root * N_QUALITIES + qi
            assert full_id(*split_full_id(cls)) == cls
    major = diatonic_triads(7, "major")  # G major: G Am Bm C D Em F#dim
    assert [(r, q) for r, q, _ in major] == [(7, "maj"), (9, "min"), (11, "min"), (0, "maj"), (2, "maj"),
                                             (4, "min"), (6, "dim")]  # fmt: skip
    minor = diatonic_triads(9, "minor")  # a minor, harmonic: V = E major, vii = G# dim
    assert [(r, q) for r, q, _ in minor][4] == (4, "maj") and minor[6][:2] == (8, "dim")


def test_transposing_a_piece_moves_roots_and_key_but_not_degrees():
    q = 1.0
    s = _score([[("E5", q), ("F5", q), ("D5", q), ("C5", q)], [("C5", q), ("C5", q), ("B4", q), ("G4", q)],
                [("G4", q), ("A4", q), ("F4", q), ("E4", q)], [("C3", q), ("F3", q), ("G3", q), ("C3", q)]])  # fmt: skip
    p = piece_from_score(s, "test:cadence")
    t = p.transposed(2)
    assert [chord_name(c) for c in t.chord_full] == ["Dmaj", "Gmaj", "A7", "Dmaj"]
    assert np.array_equal(t.chord_degree, p.chord_degree) and t.melody.tonic == 2
    assert (t.melody.notes[:, 0] - p.melody.notes[:, 0]).tolist() == [2, 2, 2, 2]
