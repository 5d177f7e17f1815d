"""A melody in score time: its notes, its beat grid (bars, beats), its key and tempo, read through music21.

Every melody the harmony code sees has this form: a corpus chorale's soprano, a user's MIDI or MusicXML file
(:func:`load_melody`), or a melody built in a test. Times are quarter notes from the start of the piece; the
tempo map turns them into seconds (:meth:`Melody.seconds`).

* **Beats** follow the time signature's beat (``TimeSignature.beatDuration``: a quarter in 4/4 and 3/4, a half
  in 3/2, a dotted quarter in 6/8), bar by bar from the first part's measures; a pickup bar has only the beats
  it holds, numbered from the end (its last beat has position ``beats_per_bar - 1``).
* **Top line**: a file with several notes at once (chords, two hands, several tracks) becomes its skyline, the
  highest note at each onset, each cut where the next one starts.
* **Key**: music21's Krumhansl-Schmuckler estimate (``analyze('key')``). Where the file has a key signature the
  estimate is restricted to its two keys (major and relative minor), the better correlated one: an unaided
  estimate on a melody alone often lands on a neighbouring key.
* **Tempo**: the file's metronome marks (a MIDI file's ``set_tempo``); 120 quarters a minute without one.

Bad input raises :class:`pianoverse.errors.InputError` naming the file: missing, not MIDI / MusicXML, unreadable,
or without a note.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pianoverse.errors import InputError
from pianoverse.harmony.labels import MAJOR, MINOR

MIDI_SUFFIXES = (".mid", ".midi")
MUSICXML_SUFFIXES = (".musicxml", ".xml", ".mxl")
DEFAULT_SECONDS_PER_QUARTER = 0.5  # 120 quarters a minute, music21's and MIDI's default
EPS = 1e-6


@dataclass
class Melody:
    """A monophonic line with its beat grid. Arrays: ``notes`` (N, 3) = pitch, onset_q, offset_q; per beat
    ``beat_onset_q``, ``beat_dur_q``, ``beat_bar`` (0-based bar index), ``beat_pos`` (beat within the bar)."""

    notes: np.ndarray
    beat_onset_q: np.ndarray
    beat_dur_q: np.ndarray
    beat_bar: np.ndarray
    beat_pos: np.ndarray
    beats_per_bar: int
    tonic: int
    mode: str
    tempo: list[tuple[float, float]] = field(default_factory=lambda: [(0.0, DEFAULT_SECONDS_PER_QUARTER)])
    title: str = ""

    @property
    def n_beats(self) -> int:
        return len(self.beat_onset_q)

    @property
    def n_bars(self) -> int:
        return int(self.beat_bar.max()) + 1 if self.n_beats else 0

    def bar_beats(self, bar: int) -> np.ndarray:
        """Indices of the beats of ``bar``."""
        return np.flatnonzero(self.beat_bar == bar)

    def bar_span_q(self, bar: int) -> tuple[float, float]:
        idx = self.bar_beats(bar)
        return float(self.beat_onset_q[idx[0]]), float(self.beat_onset_q[idx[-1]] + self.beat_dur_q[idx[-1]])

    def seconds(self, q: float | np.ndarray) -> np.ndarray:
        """Quarter-note times -> seconds through the tempo map (piecewise constant seconds per quarter)."""
        starts = [s for s, _ in self.tempo]
        spq = [v for _, v in self.tempo]
        t_at = [0.0]
        for k in range(1, len(starts)):
            t_at.append(t_at[-1] + (starts[k] - starts[k - 1]) * spq[k - 1])
        q = np.asarray(q, dtype=float)
        idx = np.clip(np.searchsorted(starts, q, side="right") - 1, 0, None)
        return np.asarray(t_at)[idx] + (q - np.asarray(starts)[idx]) * np.asarray(spq)[idx]

    def window(self, first_bar: int, last_bar: int) -> Melody:
        """Bars ``first_bar``..``last_bar`` only (bar numbers kept), with the notes that sound in them."""
        keep = (self.beat_bar >= first_bar) & (self.beat_bar <= last_bar)
        idx = np.flatnonzero(keep)
        a, b = float(self.beat_onset_q[idx[0]]), float(self.beat_onset_q[idx[-1]] + self.beat_dur_q[idx[-1]])
        notes = self.notes[(self.notes[:, 1] < b - EPS) & (self.notes[:, 2] > a + EPS)]
        return Melody(notes, self.beat_onset_q[keep], self.beat_dur_q[keep], self.beat_bar[keep],
                      self.beat_pos[keep], self.beats_per_bar, self.tonic, self.mode, self.tempo, self.title)  # fmt: skip

    def truncated(self, n_bars: int) -> Melody:
        """The first ``n_bars`` bars only: the melody as it stands when a performance stops there."""
        keep = self.beat_bar < n_bars
        end_q = float(self.beat_onset_q[keep][-1] + self.beat_dur_q[keep][-1]) if keep.any() else 0.0
        notes = self.notes[self.notes[:, 1] < end_q - EPS].copy()
        notes[:, 2] = np.minimum(notes[:, 2], end_q)
        return Melody(notes, self.beat_onset_q[keep], self.beat_dur_q[keep], self.beat_bar[keep],
                      self.beat_pos[keep], self.beats_per_bar, self.tonic, self.mode, list(self.tempo),
                      self.title)  # fmt: skip


def skyline(notes: list[tuple[int, float, float]]) -> np.ndarray:
    """The top line of possibly overlapping notes: the highest pitch at each onset, each note cut at the next
    kept onset. Returns (N, 3) float: pitch, onset_q, offset_q."""
    by_onset: dict[float, tuple[int, float]] = {}
    for p, on, off in notes:
        if off - on <= EPS:
            continue
        key = round(on, 6)
        if key not in by_onset or p > by_onset[key][0]:
            by_onset[key] = (p, off)
    onsets = sorted(by_onset)
    out = []
    for i, on in enumerate(onsets):
        p, off = by_onset[on]
        if i + 1 < len(onsets):
            off = min(off, onsets[i + 1])
        out.append((p, on, off))
    return np.asarray(out, dtype=float).reshape(-1, 3)


def part_notes(part: Any) -> list[tuple[int, float, float]]:
    """(MIDI pitch, onset_q, offset_q) of every note of a music21 part or score, ties joined, chords spread."""
    flat = part.stripTies().flatten().notes
    out = []
    for el in flat:
        on = float(el.offset)
        off = on + float(el.duration.quarterLength)
        for p in el.pitches:
            out.append((int(p.midi), on, off))
    return out


def beat_grid(part: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """Beats of a music21 part from its measures: (onset_q, dur_q, bar, pos) arrays and the beats of a full bar."""
    from music21 import meter

    measures = list(part.getElementsByClass("Measure"))
    if not measures:
        part = part.makeMeasures()
        measures = list(part.getElementsByClass("Measure"))
    ts = part.recurse().getElementsByClass(meter.TimeSignature).first() or meter.TimeSignature("4/4")
    onsets, durs, bars, pos = [], [], [], []
    bar = 0
    for m in measures:
        ts = m.timeSignature or ts
        beat_q = float(ts.beatDuration.quarterLength)
        full = int(round(float(ts.barDuration.quarterLength) / beat_q))
        length = float(m.duration.quarterLength)
        n = int(np.ceil(length / beat_q - EPS))
        if n <= 0:
            continue
        start = float(m.offset)
        # A pickup holds the last beats of a bar; a fuller bar than the signature keeps counting.
        first_pos = max(full - n, 0)
        for i in range(n):
            onsets.append(start + i * beat_q)
            durs.append(min(beat_q, start + length - (start + i * beat_q)))
            bars.append(bar)
            pos.append(first_pos + i)
        bar += 1
    first_ts = part.recurse().getElementsByClass(meter.TimeSignature).first() or meter.TimeSignature("4/4")
    beats_per_bar = int(
        round(float(first_ts.barDuration.quarterLength) / float(first_ts.beatDuration.quarterLength))
    )
    return (np.asarray(onsets, float), np.asarray(durs, float), np.asarray(bars, int), np.asarray(pos, int),
            beats_per_bar)  # fmt: skip


def estimate_key(stream: Any) -> tuple[int, str]:
    """(tonic pitch class, mode) of a music21 stream; see the module doc for the key-signature rule."""
    from music21 import key as m21key

    est = stream.analyze("key")
    ks = stream.recurse().getElementsByClass(m21key.KeySignature).first()
    if ks is not None:
        allowed = {ks.asKey(MAJOR).tonicPitchNameWithCase, ks.asKey(MINOR).tonicPitchNameWithCase}
        for k in [est, *est.alternateInterpretations]:
            if k.tonicPitchNameWithCase in allowed:
                est = k
                break
    return int(est.tonic.pitchClass), str(est.mode) if est.mode in (MAJOR, MINOR) else MAJOR


def tempo_map(stream: Any) -> list[tuple[float, float]]:
    """[(start_q, seconds per quarter)] from a stream's metronome marks (the first one at an offset wins)."""
    from music21 import tempo

    marks: dict[float, float] = {}
    for mm in stream.recurse().getElementsByClass(tempo.MetronomeMark):
        if mm.number is None and mm.numberSounding is None:
            continue
        spq = float(mm.secondsPerQuarter())
        if 0.005 < spq < 20:
            marks.setdefault(float(mm.getOffsetInHierarchy(stream)), spq)
    if not marks:
        return [(0.0, DEFAULT_SECONDS_PER_QUARTER)]
    starts = sorted(marks)
    out = [(s, marks[s]) for s in starts]
    out[0] = (0.0, out[0][1])
    return out


def melody_from_score(score: Any, *, part: int | None = None, key: tuple[int, str] | None = None,
                      title: str = "") -> Melody:  # fmt: skip
    """A :class:`Melody` from a parsed music21 score: ``part`` picks one part (a chorale's soprano is 0), else
    the skyline of all parts. ``key`` overrides the estimate."""
    parts = list(getattr(score, "parts", [])) or [score]
    line_src = parts[part] if part is not None else score
    notes = skyline(part_notes(line_src))
    onset, dur, bar, pos, bpb = beat_grid(parts[0])
    if key is None:
        key = estimate_key(line_src if part is not None else score)
    return Melody(notes, onset, dur, bar, pos, bpb, key[0], key[1], tempo_map(score), title)


def _check_path(path: Path) -> str:
    if not path.exists():
        raise InputError(f"{path}: no such file")
    if path.is_dir():
        raise InputError(f"{path}: is a directory, not a melody file")
    suffix = path.suffix.lower()
    if suffix not in MIDI_SUFFIXES + MUSICXML_SUFFIXES:
        raise InputError(
            f"{path}: not a melody file ({suffix or 'no suffix'}); use .mid, .midi, .musicxml, .xml or .mxl"
        )
    if path.stat().st_size == 0:
        raise InputError(f"{path}: empty file (0 bytes)")
    return suffix


def load_melody(path: str | Path, key: tuple[int, str] | None = None) -> Melody:
    """Read a MIDI or MusicXML melody (top line of all parts); raises InputError naming the file."""
    from music21 import converter

    path = Path(path)
    suffix = _check_path(path)
    if suffix in MIDI_SUFFIXES and path.read_bytes()[:4] != b"MThd":
        raise InputError(f"{path}: not a MIDI file (no 'MThd' header)")
    try:
        score = converter.parse(str(path), forceSource=True)
    except Exception as e:  # noqa: BLE001 - music21 raises many types for a bad file
        raise InputError(f"{path}: cannot be read as {'MIDI' if suffix in MIDI_SUFFIXES else 'MusicXML'} "
                         f"({type(e).__name__}: {str(e)[:200]})") from None  # fmt: skip
    if not list(score.recurse().notes):
        raise InputError(f"{path}: empty melody (no notes)")
    try:
        mel = melody_from_score(score, key=key, title=path.stem)
    except Exception as e:  # noqa: BLE001 - a score music21 parses but cannot measure
        raise InputError(f"{path}: no usable bars or beats ({type(e).__name__}: {str(e)[:200]})") from None
    if len(mel.notes) == 0 or mel.n_beats == 0:
        raise InputError(f"{path}: empty melody (no notes)")
    return mel


def beats_at(melody: Melody, q: np.ndarray) -> np.ndarray:
    """The beat index holding each quarter-note time (the last beat for times past the end)."""
    idx = np.searchsorted(melody.beat_onset_q, np.asarray(q, float) + EPS, side="right") - 1
    return np.clip(idx, 0, max(melody.n_beats - 1, 0))


__all__ = ["Melody", "beats_at", "estimate_key", "load_melody", "melody_from_score", "skyline"]
