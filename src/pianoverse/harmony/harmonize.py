"""A melody in, its harmony out: chords from a chord system, voiced for one hand, written as ``chords.json`` and
``harmony.mid``.

:func:`harmonize` runs the system over the whole melody (causally, as it would live), spreads its chords over
the beats with their keystrokes (:func:`pianoverse.harmony.predictor.beat_chords`) and voices each struck chord
for the time it is held (:mod:`pianoverse.harmony.voicing`): below the lowest melody note it sounds with, near
the voicing before it. :func:`write_outputs` writes

* ``chords.json``: the key, the system and, per struck chord, its bar and beat, start and end (seconds and
  quarter notes), chord name, music21's Roman numeral in the key, and the voiced notes;
* ``harmony.mid``: the melody (track ``right``, channel 0) and the harmony (track ``left``, channel 1), the
  two-track layout :func:`pianoverse.music.notes.to_mido` writes and the MIDI loader and the score follower read
  back (the harmony is the lower part, the left hand).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pianoverse.harmony.labels import DEGREE_NAMES, chord_name, key_name, music21_key, split_full_id
from pianoverse.harmony.melody import EPS, Melody
from pianoverse.harmony.predictor import BeatChord, ChordSystem, beat_chords
from pianoverse.harmony.voicing import HARMONY_VELOCITY, Voicing, chord_pitch_classes, voice
from pianoverse.music.notes import DEFAULT_VELOCITY, LEFT, RIGHT, Note

FALLBACK_CEILING = 67  # G4: the top of a voicing when no melody note sounds with it (a rest)


@dataclass
class ChordEvent:
    """One struck chord: where it starts and ends, what it is, and the notes that voice it."""

    bar: int
    beat: int
    start_q: float
    end_q: float
    start_s: float
    end_s: float
    full: int
    degree: int
    notes: list[Note] = field(default_factory=list)
    figure: str = ""


@dataclass
class Harmonization:
    melody: Melody
    events: list[ChordEvent]
    system: str
    protocol: str
    style: str

    @property
    def notes(self) -> list[Note]:
        return [n for e in self.events for n in e.notes]


def melody_notes(melody: Melody, velocity: int = DEFAULT_VELOCITY) -> list[Note]:
    """The melody in seconds, as pianoverse notes."""
    on = melody.seconds(melody.notes[:, 1])
    off = melody.seconds(melody.notes[:, 2])
    return [
        Note(int(p), float(a), float(b), velocity)
        for p, a, b in zip(melody.notes[:, 0], on, off, strict=True)
    ]


def sounding_with(melody: Melody, start_q: float, end_q: float) -> np.ndarray:
    """Pitches of the melody notes that overlap [start_q, end_q)."""
    n = melody.notes
    return n[(n[:, 1] < end_q - EPS) & (n[:, 2] > start_q + EPS), 0].astype(int)


class BarVoicer:
    """Voices struck chords one after another, each near the voicing before it (the duet calls it bar by bar)."""

    def __init__(self, style: str = "block", velocity: int = HARMONY_VELOCITY) -> None:
        self.style, self.velocity = style, velocity
        self.previous: Voicing | None = None

    def voice(self, melody: Melody, chords: list[BeatChord]) -> list[ChordEvent]:
        """Each struck chord of ``chords`` voiced over the beats it is held (see the module doc)."""
        events: list[ChordEvent] = []
        ends_q = melody.beat_onset_q + melody.beat_dur_q
        for c in chords:
            if not c.strike:
                continue
            last = min(c.beat + c.hold_beats, melody.n_beats) - 1
            start_q, end_q = float(melody.beat_onset_q[c.beat]), float(ends_q[last])
            with_melody = sounding_with(melody, start_q, end_q)
            ceiling = int(with_melody.min()) if len(with_melody) else FALLBACK_CEILING
            start_s, end_s = (float(x) for x in melody.seconds(np.asarray([start_q, end_q])))
            beat_s = float(melody.seconds(start_q + melody.beat_dur_q[c.beat]) - start_s)
            notes, v = voice(c.full, start_s, end_s, ceiling=ceiling, previous=self.previous,
                             avoid=frozenset(int(p) % 12 for p in with_melody), style=self.style, beat_s=beat_s,
                             velocity=self.velocity)  # fmt: skip
            if v.pitches:
                self.previous = v
            events.append(ChordEvent(c.bar, int(melody.beat_pos[c.beat]), start_q, end_q, start_s, end_s, c.full,
                                     c.degree, notes))  # fmt: skip
        return events


def voice_chords(melody: Melody, chords: list[BeatChord], style: str = "block",
                 velocity: int = HARMONY_VELOCITY) -> list[ChordEvent]:  # fmt: skip
    """Every struck chord of a whole piece voiced, in order (:class:`BarVoicer` over all of them)."""
    return BarVoicer(style, velocity).voice(melody, chords)


def harmonize(
    melody: Melody, system: ChordSystem, style: str = "block", figures: bool = True
) -> Harmonization:
    """Chords for ``melody`` from ``system``, voiced in ``style``; ``figures`` adds music21's Roman numerals."""
    pred = system.predict(melody)
    events = voice_chords(melody, beat_chords(pred, melody), style)
    if figures:
        add_figures(events, melody)
    return Harmonization(melody, events, system.name, system.protocol, style)


def add_figures(events: list[ChordEvent], melody: Melody) -> None:
    """Each event's Roman numeral in the melody's key, from music21 (the voiced pitches, else the chord's)."""
    from music21 import chord, roman

    k = music21_key(melody.tonic, melody.mode)
    for e in events:
        pitches = [n.pitch for n in e.notes[:4]] or [48 + pc for pc in chord_pitch_classes(e.full)]
        e.figure = str(roman.romanNumeralFromChord(chord.Chord(sorted(set(pitches))), k).figure)


def chords_json(h: Harmonization, source: str = "") -> dict[str, Any]:
    """The ``chords.json`` document (see the module doc)."""
    m = h.melody
    degree_names = DEGREE_NAMES[m.mode]
    chords = []
    for e in h.events:
        root, quality = split_full_id(e.full)
        chords.append({
            "bar": e.bar, "beat": e.beat, "start_s": round(e.start_s, 4), "end_s": round(e.end_s, 4),
            "start_q": e.start_q, "end_q": e.end_q, "chord": chord_name(e.full), "root_pc": root,
            "quality": quality, "roman": e.figure, "degree": degree_names[e.degree],
            "key": key_name(m.tonic, m.mode),
            "notes": [{"pitch": n.pitch, "start_s": round(n.onset_s, 4), "end_s": round(n.offset_s, 4),
                       "velocity": n.velocity} for n in e.notes],
        })  # fmt: skip
    return {
        "melody": source, "title": m.title, "key": key_name(m.tonic, m.mode), "system": h.system,
        "protocol": h.protocol, "style": h.style, "beats_per_bar": m.beats_per_bar, "bars": m.n_bars,
        "tempo": [{"start_q": q, "seconds_per_quarter": s} for q, s in m.tempo],
        "tracks": {"right": "melody", "left": "harmony"}, "chords": chords,
    }  # fmt: skip


def write_outputs(h: Harmonization, out: str | Path, source: str = "") -> tuple[Path, Path]:
    """Write ``chords.json`` and ``harmony.mid`` into ``out`` (each atomically); returns both paths."""
    import io

    from pianoverse.atomic import atomic_write_bytes, atomic_write_json
    from pianoverse.music.notes import to_mido

    out = Path(out)
    mel = melody_notes(h.melody)
    harm = h.notes
    notes = mel + harm
    hands = [RIGHT] * len(mel) + [LEFT] * len(harm)
    order = sorted(range(len(notes)), key=lambda i: (notes[i].onset_s, notes[i].pitch))
    mf = to_mido(
        [notes[i] for i in order], title=h.melody.title or "harmony", hands=[hands[i] for i in order]
    )
    buf = io.BytesIO()
    mf.save(file=buf)
    mid = atomic_write_bytes(out / "harmony.mid", buf.getvalue())
    js = atomic_write_json(out / "chords.json", chords_json(h, source))
    return js, mid
