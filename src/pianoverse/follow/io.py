"""Scores and performances in, via partitura (files) or mido (a live MIDI input port).

* ``load_score(spec)``: a catalogue segment id, a ``.mid`` / ``.midi`` file, or a ``.musicxml`` / ``.xml`` /
  ``.mxl`` file. Hands: a segment's own split; a MIDI file's two tracks or channels (the lower one is the
  left hand, as :meth:`pianoverse.music.Segment.write_midi` writes them); a MusicXML file's staves (1 = right,
  2 = left); else :func:`pianoverse.music.check_hands` picks them per onset. MusicXML quarters become seconds at
  the first tempo mark (else 120 quarters a minute).
* ``load_performance(path)``: the note-ons of a performance MIDI file, in seconds.
* ``port_events(port)``: note-ons from a mido input port as they arrive (the live mode), timed by the clock.

Everything a user can get wrong raises :class:`FollowInputError`, whose message names the file and the problem.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pianoverse.errors import InputError
from pianoverse.follow._partitura import partitura
from pianoverse.follow.score import Score
from pianoverse.music.notes import DEFAULT_VELOCITY, LEFT, RIGHT, Note, resolve_notes

MIDI_SUFFIXES = (".mid", ".midi")
MUSICXML_SUFFIXES = (".musicxml", ".xml", ".mxl")
DEFAULT_QPM = 120.0
MAX_FILE_BYTES = 20 * 2**20


class FollowInputError(InputError):
    """A score or performance that cannot be used; ``str()`` names it and says why."""

    def __init__(self, what: str | os.PathLike, reason: str) -> None:
        self.what, self.reason = str(what), reason
        super().__init__(f"{self.what}: {reason}")


@dataclass(frozen=True)
class NoteEvent:
    """One performed note: onset and offset in performance seconds."""

    perf_s: float
    pitch: int
    velocity: int = DEFAULT_VELOCITY
    offset_s: float | None = None


# --------------------------------------------------------------------------- scores


def load_score(spec: str | os.PathLike) -> Score:
    """The score ``spec`` names (see module doc); raises :class:`FollowInputError`."""
    text = str(spec)
    suffix = Path(text).suffix.lower()
    if suffix in MIDI_SUFFIXES:
        return _score_from_midi(Path(text))
    if suffix in MUSICXML_SUFFIXES:
        return _score_from_musicxml(Path(text))
    if Path(text).exists():
        raise FollowInputError(text, f"unsupported score format {suffix!r}; use .mid, .musicxml or .mxl")
    return _score_from_segment(text)


def _score_from_segment(seg_id: str) -> Score:
    from pianoverse.music import load_segment

    try:
        seg = load_segment(seg_id)
    except (KeyError, FileNotFoundError, ValueError) as err:
        raise FollowInputError(
            seg_id, f"not a catalogue segment id nor a score file (.mid, .musicxml, .mxl): {err}"
        ) from None
    return Score(seg_id, list(seg.notes), list(seg.hands))


def _check_file(path: Path) -> None:
    if not path.is_file():
        raise FollowInputError(path, "no such file" if not path.exists() else "not a file")
    size = path.stat().st_size
    if size == 0:
        raise FollowInputError(path, "empty file (0 bytes)")
    if size > MAX_FILE_BYTES:
        raise FollowInputError(
            path, f"file is {size / 2**20:.1f} MiB, over the {MAX_FILE_BYTES >> 20} MiB limit"
        )


def _read_midi_notes(path: Path) -> np.ndarray:
    """partitura's performance note array of a MIDI file (onset_sec, duration_sec, pitch, track, channel...)."""
    _check_file(path)
    if path.read_bytes()[:4] != b"MThd":
        raise FollowInputError(path, "not a MIDI file (no 'MThd' header)")
    import mido

    try:
        n_on = sum(
            m.type == "note_on" and m.velocity > 0 for track in mido.MidiFile(str(path)).tracks for m in track
        )
    except Exception as err:  # mido raises many types for a corrupt file
        raise FollowInputError(path, f"could not read MIDI data ({type(err).__name__}: {err})") from None
    if n_on == 0:
        raise FollowInputError(path, "no notes")
    pt = partitura()
    try:
        perf = pt.load_performance_midi(str(path), quiet=True)
        notes = perf.note_array()
    except Exception as err:  # mido / partitura raise many types for a corrupt file
        raise FollowInputError(path, f"could not read MIDI data ({type(err).__name__}: {err})") from None
    if len(notes) == 0:
        raise FollowInputError(path, "no notes")
    return np.sort(notes, order=["onset_sec", "pitch"])


def _score_from_midi(path: Path) -> Score:
    na = _read_midi_notes(path)
    notes = [
        Note(
            int(n["pitch"]),
            float(n["onset_sec"]),
            float(n["onset_sec"] + n["duration_sec"]),
            int(n["velocity"]),
        )
        for n in na
    ]
    groups = sorted({(int(n["track"]), int(n["channel"])) for n in na})
    hands = None
    if len(groups) == 2:
        key = [(int(n["track"]), int(n["channel"])) for n in na]
        mean = {g: np.mean([n.pitch for n, k in zip(notes, key, strict=True) if k == g]) for g in groups}
        low = min(groups, key=lambda g: mean[g])
        hands = [LEFT if k == low else RIGHT for k in key]
    return _with_hands(path, notes, hands)


def _score_from_musicxml(path: Path) -> Score:
    _check_file(path)
    pt = partitura()
    try:
        score = pt.load_score(str(path), quiet=True)
        na = score.note_array(include_staff=True)
    except Exception as err:  # partitura raises many types for a bad file
        raise FollowInputError(path, f"could not read MusicXML ({type(err).__name__}: {err})") from None
    if len(na) == 0:
        raise FollowInputError(path, "no notes")
    sec_per_quarter = 60.0 / _first_qpm(pt, score)
    notes = [
        Note(
            int(n["pitch"]),
            float(n["onset_quarter"]) * sec_per_quarter,
            float(n["onset_quarter"] + max(n["duration_quarter"], 1e-3)) * sec_per_quarter,
        )
        for n in na
    ]
    staves = sorted(set(int(s) for s in na["staff"]))
    hands = [RIGHT if int(s) == staves[0] else LEFT for s in na["staff"]] if len(staves) == 2 else None
    return _with_hands(path, notes, hands)


def _first_qpm(pt, score) -> float:
    for part in score.parts:
        for tempo in part.iter_all(pt.score.Tempo):
            qpm = getattr(tempo, "qpm", None) or 60e6 / tempo.microseconds_per_quarter
            if qpm and qpm > 0:
                return float(qpm)
    return DEFAULT_QPM


def _with_hands(path: Path, notes: list[Note], hands: list[str] | None) -> Score:
    """Apply the note rules; keep ``hands`` when given, else pick them with the two-hand check."""
    from pianoverse.music.hands import check_hands

    if hands is not None:
        by_note = {(n.pitch, n.onset_s): h for n, h in zip(notes, hands, strict=True)}
        clean = resolve_notes(notes)
        return Score(str(path), list(clean), [by_note.get((n.pitch, n.onset_s), RIGHT) for n in clean])
    clean = resolve_notes(notes)
    hc = check_hands(clean)
    if hc.ok:
        return Score(str(path), list(clean), list(hc.hands))
    # Unplayable by two hands: still followable; split at middle C so both parts exist.
    return Score(str(path), list(clean), [LEFT if n.pitch < 60 else RIGHT for n in clean])


# --------------------------------------------------------------------------- performances


def load_performance(path: str | os.PathLike) -> list[NoteEvent]:
    """The performed notes of a MIDI file, in onset order; raises :class:`FollowInputError`."""
    path = Path(path)
    if path.suffix.lower() not in MIDI_SUFFIXES:
        raise FollowInputError(path, "a performance must be a MIDI file (.mid / .midi)")
    na = _read_midi_notes(path)
    return [
        NoteEvent(
            float(n["onset_sec"]),
            int(n["pitch"]),
            int(n["velocity"]),
            float(n["onset_sec"] + n["duration_sec"]),
        )
        for n in na
    ]


def write_performance(events: list[NoteEvent], path: str | os.PathLike) -> Path:
    """A performance as a one-track MIDI file (1 ms resolution), written atomically."""
    from pianoverse.music.notes import to_mido

    notes = [
        Note(e.pitch, e.perf_s, e.offset_s if e.offset_s else e.perf_s + 0.1, e.velocity) for e in events
    ]
    import io

    from pianoverse.atomic import atomic_write_bytes

    buf = io.BytesIO()
    to_mido(resolve_notes(notes)).save(file=buf)
    return atomic_write_bytes(path, buf.getvalue())


def port_events(
    port, clock: Callable[[], float] = time.monotonic, poll_s: float = 0.001, idle_stop_s: float | None = None
) -> Iterator[NoteEvent]:
    """Note-ons from a mido input port as they arrive, timed by ``clock`` from the first call.

    ``port`` is anything with mido's ``iter_pending()`` (``mido.open_input(name)``). Stops when the port closes
    or, with ``idle_stop_s``, after that long without a message.
    """
    t0 = clock()
    last = t0
    while not getattr(port, "closed", False):
        got = False
        for msg in port.iter_pending():
            got = True
            if msg.type == "note_on" and msg.velocity > 0:
                yield NoteEvent(clock() - t0, int(msg.note), int(msg.velocity))
        now = clock()
        if got:
            last = now
        elif idle_stop_s is not None and now - last > idle_stop_s:
            return
        else:
            time.sleep(poll_s)
