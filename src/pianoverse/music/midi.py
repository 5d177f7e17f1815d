"""MIDI files → :class:`~pianoverse.music.notes.Song`, with mido; and back.

Reading rules (on top of the note rules in :mod:`pianoverse.music.notes`):

* Type 0 and type 1 files; every track is merged onto one timeline and the tempo map is global
  (a ``set_tempo`` in any track applies to all, as the standard says for type 1). Events at the
  same tick keep file order, track 0 first. Type 2 (independent sequences) is refused.
* Running status is decoded by mido. ``note_on`` with velocity 0 is a note-off.
* A ``note_on`` of a pitch already sounding on that track and channel ends the sounding note
  there and starts a new one; a later note-off with nothing sounding is ignored. A note still
  sounding at the end of the file ends at the last event. Channel 10 (GM percussion) is skipped.
* Sustain: all CC64 events drive one pedal, in time order (>= 64 down, < 64 up), as robopianist's
  ``NoteTrajectory`` reads them; intervals are clipped to the end of the last note.
* Notes outside A0..C8 are moved by octaves into range (see ``notes.resolve_notes``).

Anything that cannot become a playable song raises :class:`MidiError` naming the file and the problem:
missing, empty, over :data:`MAX_FILE_BYTES`, not MIDI, truncated or corrupt, type 2 or SMPTE timing,
a tempo outside :data:`MIN_BPM`..:data:`MAX_BPM`, more than :data:`MAX_TICKS` ticks (pretty_midi, so
robopianist's loader, refuses those too), longer than :data:`MAX_SECONDS`, or no notes.
"""

from __future__ import annotations

import hashlib
import io
import os
from pathlib import Path
from typing import Any

from pianoverse.errors import InputError
from pianoverse.music.notes import Note, Song, notes_end, resolve_notes, sustain_from_events

MAX_FILE_BYTES = 5 * 1024 * 1024
MAX_TICKS = 10_000_000  # pretty_midi's MAX_TICK: it refuses longer files
MIN_BPM = 5.0
MAX_BPM = 1000.0
MAX_SECONDS = 3600.0
PERCUSSION_CHANNEL = 9  # channel 10 in 1-based numbering


class MidiError(InputError):
    """A file that cannot be read as a song; ``str()`` names the file and the problem."""

    def __init__(self, path: str | os.PathLike, reason: str):
        self.path = str(path)
        self.reason = reason
        super().__init__(f"{self.path}: {reason}")


def _read_checked(path: Path, max_bytes: int) -> bytes:
    if not path.exists():
        raise MidiError(path, "no such file")
    if path.is_dir():
        raise MidiError(path, "is a directory, not a MIDI file")
    size = path.stat().st_size
    if size == 0:
        raise MidiError(path, "empty file (0 bytes)")
    if size > max_bytes:
        raise MidiError(path, f"file is {size / 2**20:.1f} MiB, over the {max_bytes / 2**20:.0f} MiB limit")
    data = path.read_bytes()
    if data[:4] != b"MThd":
        raise MidiError(path, "not a MIDI file (no 'MThd' header)")
    return data


def load_midi(
    path: str | os.PathLike,
    *,
    max_bytes: int = MAX_FILE_BYTES,
    max_ticks: int = MAX_TICKS,
    max_seconds: float = MAX_SECONDS,
    min_bpm: float = MIN_BPM,
    max_bpm: float = MAX_BPM,
) -> Song:
    """Read a .mid file into a :class:`Song` (``song_id`` = ``midi:`` + content hash). Raises MidiError."""
    path = Path(path)
    data = _read_checked(path, max_bytes)
    mf = _parse(path, data)
    events = _timeline(mf)
    last_tick = events[-1][0] if events else 0
    if last_tick > max_ticks:
        raise MidiError(path, f"{last_tick:,} ticks, over the {max_ticks:,} tick limit")
    raw, cc64, title = _decode(path, events, mf.ticks_per_beat, max_seconds, min_bpm, max_bpm)
    notes = resolve_notes(raw)
    if not notes:
        raise MidiError(path, f"no notes ({len(mf.tracks)} track(s), {len(events)} event(s))")
    sustain = sustain_from_events(cc64, notes_end(notes))
    digest = hashlib.sha256(data).hexdigest()[:16]
    return Song(
        notes=notes,
        sustain=sustain,
        title=title or path.stem,
        song_id=f"midi:{digest}",
        source="midi",
        path=str(path),
    )


def _parse(path: Path, data: bytes) -> Any:
    """The bytes as a ``mido.MidiFile``, refusing type 2 and SMPTE (or zero) time division."""
    import mido

    try:
        mf = mido.MidiFile(file=io.BytesIO(data))
    except EOFError:
        raise MidiError(path, "truncated MIDI data (file ends inside a chunk)") from None
    except (OSError, ValueError, KeyError, IndexError, TypeError) as e:
        raise MidiError(path, f"corrupt MIDI data ({type(e).__name__}: {e})") from None
    if mf.type == 2:
        raise MidiError(path, "type 2 MIDI (independent sequences) is not supported")
    tpb = mf.ticks_per_beat
    if not isinstance(tpb, int) or tpb <= 0 or tpb >= 0x8000:
        raise MidiError(path, f"unsupported time division {tpb!r} (SMPTE timing or zero)")
    return mf


def _timeline(mf: Any) -> list[tuple[int, int, int, Any]]:
    """Every track on one timeline: (abs tick, track, index in track, message), sorted stably."""
    events = []
    for ti, track in enumerate(mf.tracks):
        tick = 0
        for mi, msg in enumerate(track):
            tick += msg.time
            events.append((tick, ti, mi, msg))
    events.sort(key=lambda e: (e[0], e[1], e[2]))
    return events


def _decode(
    path: Path,
    events: list[tuple[int, int, int, Any]],
    tpb: int,
    max_seconds: float,
    min_bpm: float,
    max_bpm: float,
) -> tuple[list[Note], list[tuple[float, int]], str]:
    """The timeline's notes (before the note rules), sustain pedal events (s, value) and first track name.

    Seconds come from absolute ticks, piecewise per tempo (no running sum, so no drift): the same formula
    pretty_midi (robopianist's loader) uses, tick scale = 60 / (bpm * ticks per beat)."""
    scale = 60.0 / ((6e7 / 500_000) * tpb)  # 120 bpm until the first set_tempo
    seg_tick, seg_s = 0, 0.0
    sounding: dict[tuple[int, int, int], tuple[float, int]] = {}
    raw: list[Note] = []
    cc64: list[tuple[float, int]] = []
    title = ""
    t_s = 0.0
    for tick, ti, _, msg in events:
        t_s = seg_s + (tick - seg_tick) * scale
        kind = msg.type
        if kind == "set_tempo":
            bpm = 60e6 / msg.tempo if msg.tempo else float("inf")
            if not min_bpm <= bpm <= max_bpm:
                raise MidiError(
                    path, f"absurd tempo {bpm:.4g} bpm at tick {tick} (allowed {min_bpm:g}..{max_bpm:g})"
                )
            seg_tick, seg_s = tick, t_s
            scale = 60.0 / ((6e7 / msg.tempo) * tpb)
        elif kind == "track_name" and not title and msg.name.strip("\x00 "):
            title = msg.name.strip("\x00 ")
        elif kind in ("note_on", "note_off"):
            if msg.channel == PERCUSSION_CHANNEL:
                continue
            key = (ti, msg.channel, msg.note)
            if kind == "note_on" and msg.velocity > 0:
                if key in sounding:
                    on, vel = sounding.pop(key)
                    raw.append(Note(msg.note, on, t_s, vel))
                sounding[key] = (t_s, msg.velocity)
            elif key in sounding:
                on, vel = sounding.pop(key)
                raw.append(Note(msg.note, on, t_s, vel))
        elif kind == "control_change" and msg.control == 64:
            cc64.append((t_s, msg.value))
        if t_s > max_seconds:
            raise MidiError(path, f"song lasts over {max_seconds:g} s (limit)")
    for (_, _, pitch), (on, vel) in sounding.items():
        raw.append(Note(pitch, on, t_s, vel))
    return raw, cc64, title


def write_midi(obj: Song, path: str | os.PathLike) -> None:
    """Write a Song or Segment as a type-1 MIDI file (atomic)."""
    obj.write_midi(str(path))
