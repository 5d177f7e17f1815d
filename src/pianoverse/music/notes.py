"""The canonical note form every source is reduced to, and its converters.

A piece is a list of ``Note(pitch, onset_s, offset_s, velocity, fingering)`` plus sustain-pedal
intervals ``[(on_s, off_s)]``. Every source (MIDI files via mido, robopianist's pieces, the music21
corpus) ends up in this form through :func:`resolve_notes`, which applies the house rules:

* pitches outside the piano (MIDI 21..108, A0..C8) are moved by whole octaves into range, so the
  line keeps its shape and its pitch class;
* notes need ``offset > onset`` (zero-length notes, e.g. grace notes without duration, are dropped);
* one piano key sounds one note at a time: a new onset of a sounding pitch ends the previous note
  there (when two notes of a pitch start together, the longer one is kept).

Converters produce what robopianist consumes: a note_seq ``NoteSequence`` (``part`` = fingering
0-4 right thumb..pinky, 5-9 left, the convention of robopianist's library; all 0 when unknown, which
robopianist reads as "no fingering"), a robopianist ``MidiFile``, and the per-step goal roll the
env shows the policy (``goal_roll``), computed exactly as ``robopianist.music.midi_file.
NoteTrajectory.from_midi`` does. ``note_seq`` (1.3 s to import) is only imported by the converters
that return its types.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    import mido
    from note_seq import NoteSequence
    from robopianist.music.midi_file import MidiFile

# The piano: 88 keys, MIDI 21 (A0) .. 108 (C8); key index = pitch - 21 (robopianist/music/constants.py).
MIN_PITCH = 21
MAX_PITCH = 108
NUM_KEYS = MAX_PITCH - MIN_PITCH + 1
SUSTAIN_CC = 64  # CC64 >= 64 is "pedal down" (General MIDI; robopianist's NoteTrajectory uses the same rule)
DEFAULT_VELOCITY = 80  # robopianist's built-in pieces use 80
CONTROL_FPS = 20  # robopianist control timestep 0.05 s (suite/tasks/base.py)
RIGHT, LEFT = "right", "left"


class Note(NamedTuple):
    """One piano note. ``fingering``: -1 unknown, 0-4 right thumb..pinky, 5-9 left thumb..pinky."""

    pitch: int
    onset_s: float
    offset_s: float
    velocity: int = DEFAULT_VELOCITY
    fingering: int = -1


class NoteList(list):
    """A list of :class:`Note`; calling it returns itself, so ``seg.notes`` and ``seg.notes()`` agree."""

    def __call__(self) -> NoteList:
        return self


def octave_into_range(pitch: int) -> int:
    """Move ``pitch`` by whole octaves into MIDI 21..108 (A0..C8)."""
    while pitch < MIN_PITCH:
        pitch += 12
    while pitch > MAX_PITCH:
        pitch -= 12
    return pitch


def resolve_notes(notes: Iterable[Note]) -> NoteList:
    """Apply the house rules (see module doc) and sort by (onset, pitch)."""
    by_pitch: dict[int, list[Note]] = {}
    for n in notes:
        p = octave_into_range(int(n.pitch))
        vel = min(127, max(1, int(n.velocity)))
        if not n.offset_s > n.onset_s:
            continue
        by_pitch.setdefault(p, []).append(Note(p, float(n.onset_s), float(n.offset_s), vel, int(n.fingering)))
    out: list[Note] = []
    for group in by_pitch.values():
        # Same onset: the longer note first, so it is the one kept.
        group.sort(key=lambda n: (n.onset_s, -n.offset_s))
        cur: Note | None = None
        for n in group:
            if cur is not None and n.onset_s < cur.offset_s:
                if n.onset_s == cur.onset_s:
                    continue  # a duplicate onset of the sounding pitch: keep the longer note
                cur = cur._replace(offset_s=n.onset_s)  # the new onset ends the previous note
            if cur is not None:
                out.append(cur)
            cur = n
        if cur is not None:
            out.append(cur)
    out.sort(key=lambda n: (n.onset_s, n.pitch))
    return NoteList(out)


def sustain_from_events(events: Iterable[tuple[float, int]], end_s: float) -> list[tuple[float, float]]:
    """Pedal intervals from time-ordered CC64 ``(time_s, value)`` events of one pedal.

    Value >= 64 presses, < 64 releases; a pedal still down at the end is released at ``end_s``.
    A release and a press at the same instant leave the pedal down (robopianist's roll takes the
    last event of a frame), so touching intervals are merged. Intervals are clipped to
    ``[0, end_s]``; empty ones are dropped.
    """
    out: list[tuple[float, float]] = []
    down_at: float | None = None
    for t, v in events:
        if v >= 64 and down_at is None:
            if out and out[-1][1] == t:  # released and pressed again at once: still down
                down_at = out.pop()[0]
            else:
                down_at = t
        elif v < 64 and down_at is not None:
            out.append((down_at, t))
            down_at = None
    if down_at is not None:
        out.append((down_at, end_s))
    return clip_sustain(out, 0.0, end_s)


def clip_sustain(
    sustain: Iterable[tuple[float, float]], start_s: float, end_s: float, shift_s: float = 0.0
) -> list[tuple[float, float]]:
    """Clip intervals to ``[start_s, end_s]``, shift them by ``-shift_s`` and drop empty ones."""
    out = []
    for on, off in sustain:
        on, off = max(on, start_s), min(off, end_s)
        if off > on:
            out.append((on - shift_s, off - shift_s))
    return out


def notes_end(notes: Sequence[Note]) -> float:
    """The time the last note ends (robopianist's ``NoteSequence.total_time``)."""
    return max((n.offset_s for n in notes), default=0.0)


def hands_from_fingering(notes: Sequence[Note]) -> list[str] | None:
    """Per-note hand from robopianist fingering, or None when any note has none."""
    if not notes or any(n.fingering < 0 for n in notes):
        return None
    return [RIGHT if n.fingering < 5 else LEFT for n in notes]


# --------------------------------------------------------------------------- converters


def to_note_sequence(
    notes: Sequence[Note],
    sustain: Sequence[tuple[float, float]] = (),
    *,
    title: str = "",
    artist: str = "",
    hands: Sequence[str] | None = None,
) -> NoteSequence:
    """A note_seq ``NoteSequence`` as robopianist's ``MidiFile`` wraps it.

    ``part`` carries the fingering where every note has one, else 0 for all notes (robopianist's
    ``has_fingering()`` is then False and its fingering reward off). ``instrument`` is 0 for the right
    hand and 1 for the left when ``hands`` is given (note_seq writes one MIDI track per instrument).
    Sustain becomes CC64 127 / 0 pairs; a pedal still down when the last note ends gets no release
    (as in a window cut from a longer piece). ``total_time`` is the end of the last note, as note_seq
    sets it.
    """
    from note_seq import music_pb2

    seq = music_pb2.NoteSequence()
    seq.ticks_per_quarter = 220  # note_seq's STANDARD_PPQ
    seq.tempos.add(time=0.0, qpm=120.0)
    seq.sequence_metadata.title = title
    seq.sequence_metadata.artist = artist
    fingered = bool(notes) and all(n.fingering >= 0 for n in notes)
    for i, n in enumerate(notes):
        seq.notes.add(
            pitch=int(n.pitch),
            start_time=float(n.onset_s),
            end_time=float(n.offset_s),
            velocity=int(n.velocity),
            part=int(n.fingering) if fingered else 0,
            instrument=(1 if hands[i] == LEFT else 0) if hands is not None else 0,
            program=0,
        )
    for t, v in _pedal_events(sustain, notes_end(notes)):
        seq.control_changes.add(time=float(t), control_number=SUSTAIN_CC, control_value=v)
    seq.total_time = notes_end(notes)
    return seq


def _pedal_events(sustain: Sequence[tuple[float, float]], end_s: float) -> list[tuple[float, int]]:
    """CC64 (time, value) events in time order; no release for a pedal held to ``end_s``."""
    ev: list[tuple[float, int]] = []
    for on, off in sorted(sustain):
        ev.append((on, 127))
        if off < end_s:
            ev.append((off, 0))
    return ev


def to_midi_file(notes: Sequence[Note], sustain: Sequence[tuple[float, float]] = (), **kw: Any) -> MidiFile:
    """robopianist's ``MidiFile`` (what its tasks take as ``midi=``)."""
    from robopianist.music.midi_file import MidiFile

    return MidiFile(seq=to_note_sequence(notes, sustain, **kw))


def goal_roll(
    notes: Sequence[Note], sustain: Sequence[tuple[float, float]] = (), fps: float = CONTROL_FPS
) -> np.ndarray:
    """(T, 89) float32 binary goal: 88 keys (index = pitch - 21) + sustain, one row per control step.

    Re-implements ``NoteTrajectory.from_midi(to_midi_file(...), dt=1/fps)`` with the same float
    arithmetic: T = int(total_time * fps + 1); a note covers frames [int(on*fps), max(that+1,
    ceil(off*fps))); a key is left out of the frame where it is struck again while it was down in the
    frame before (the one-frame release robopianist uses to show a repeated note); the pedal state
    of a frame is that of the last CC64 event in it, else the previous frame's.
    """
    fps = 1 / (1 / fps)  # robopianist passes frames_per_second = 1 / dt
    total = notes_end(notes)
    T = int(total * fps + 1)
    active = np.zeros((T, NUM_KEYS), dtype=bool)
    onset = np.zeros((T, NUM_KEYS), dtype=bool)
    for n in sorted(notes, key=lambda n: n.onset_s):
        k = n.pitch - MIN_PITCH
        s = int(n.onset_s * fps)
        e = max(s + 1, int(math.ceil(n.offset_s * fps)))
        active[s:e, k] = True
        if s < T:
            onset[s, k] = True
    goal = active.copy()
    goal[1:] &= ~(active[:-1] & onset[1:])
    events = np.zeros(T, dtype=np.int32)  # CC value + 1 of the last event in the frame, 0 = none
    for t, v in _pedal_events(sustain, total):
        f = int(t * fps)
        if f < T:
            events[f] = v + 1
    ped = np.zeros(T, dtype=np.float32)
    prev = 0
    for f in range(T):
        ev = events[f]
        if 1 <= ev <= SUSTAIN_CC:
            prev = 0
        elif ev > SUSTAIN_CC:
            prev = 1
        ped[f] = prev
    return np.concatenate([goal.astype(np.float32), ped[:, None]], axis=1)


MIDI_TICKS_PER_BEAT = 500  # with 120 bpm (500000 us a beat) one tick is exactly 1 ms
MIDI_TEMPO_US = 500_000


def to_mido(
    notes: Sequence[Note],
    sustain: Sequence[tuple[float, float]] = (),
    *,
    title: str = "",
    hands: Sequence[str] | None = None,
) -> mido.MidiFile:
    """A type-1 ``mido.MidiFile``: a tempo track, then one track per hand (right ch 0, left ch 1).

    Times are written at 1 ms resolution (500 ticks a beat at 120 bpm), so the ms-quantised
    segment id survives export and re-import. Sustain goes on channel 0. At one tick note-offs come
    before note-ons, so a re-struck key sounds twice.
    """
    import mido

    def tick(t: float) -> int:
        return int(round(t * 1000))

    mf = mido.MidiFile(type=1, ticks_per_beat=MIDI_TICKS_PER_BEAT)
    meta = mido.MidiTrack()
    if title:
        meta.append(mido.MetaMessage("track_name", name=title[:120], time=0))
    meta.append(mido.MetaMessage("set_tempo", tempo=MIDI_TEMPO_US, time=0))
    meta.append(mido.MetaMessage("end_of_track", time=0))
    mf.tracks.append(meta)
    groups = [(RIGHT, 0), (LEFT, 1)] if hands is not None else [(None, 0)]
    for hand, ch in groups:
        ev: list[tuple[int, int, mido.Message]] = []  # (tick, order: off=0 cc=1 on=2, message)
        for i, n in enumerate(notes):
            if hand is not None and hands[i] != hand:
                continue
            ev.append(
                (tick(n.onset_s), 2, mido.Message("note_on", channel=ch, note=n.pitch, velocity=n.velocity))
            )
            ev.append((tick(n.offset_s), 0, mido.Message("note_off", channel=ch, note=n.pitch, velocity=0)))
        if ch == 0:
            for on, off in sustain:  # the reader clips a held pedal to the last note again
                ev.append(
                    (tick(on), 1, mido.Message("control_change", channel=0, control=SUSTAIN_CC, value=127))
                )
                ev.append(
                    (tick(off), 1, mido.Message("control_change", channel=0, control=SUSTAIN_CC, value=0))
                )
        if not ev and hand is not None:
            continue
        ev.sort(key=lambda e: (e[0], e[1]))
        tr = mido.MidiTrack()
        tr.append(mido.MetaMessage("track_name", name=hand or "piano", time=0))
        tr.append(mido.Message("program_change", channel=ch, program=0, time=0))
        last = 0
        for t, _, msg in ev:
            tr.append(msg.copy(time=t - last))
            last = t
        tr.append(mido.MetaMessage("end_of_track", time=0))
        mf.tracks.append(tr)
    return mf


@dataclass
class NoteContainer:
    """Shared converters for :class:`Song` and ``Segment`` (anything with notes, sustain, title)."""

    def _hands_or_none(self) -> list[str] | None:
        return None

    def to_note_sequence(self) -> NoteSequence:
        return to_note_sequence(self.notes, self.sustain, title=self.title, hands=self._hands_or_none())

    def to_midi_file(self) -> MidiFile:
        from robopianist.music.midi_file import MidiFile

        return MidiFile(seq=self.to_note_sequence())

    def goal_roll(self, fps: float = CONTROL_FPS) -> np.ndarray:
        return goal_roll(self.notes, self.sustain, fps)

    def to_mido(self) -> mido.MidiFile:
        return to_mido(self.notes, self.sustain, title=self.title, hands=self._hands_or_none())

    def write_midi(self, path: str) -> None:
        """Write a .mid file atomically (temp file + rename)."""
        import io

        from pianoverse.music._io import atomic_write_bytes

        buf = io.BytesIO()
        self.to_mido().save(file=buf)
        atomic_write_bytes(path, buf.getvalue())


@dataclass
class Song(NoteContainer):
    """A whole piece in canonical form. ``song_id`` is stable (a path in a corpus, or a content hash)."""

    notes: NoteList
    sustain: list[tuple[float, float]] = field(default_factory=list)
    title: str = ""
    song_id: str = ""
    source: str = ""
    path: str = ""
    hands: list[str] | None = None  # per note, when known (e.g. from fingering)

    def _hands_or_none(self) -> list[str] | None:
        return self.hands

    @property
    def duration_s(self) -> float:
        return notes_end(self.notes)

    def __len__(self) -> int:
        return len(self.notes)
