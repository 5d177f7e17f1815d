"""Songs → fixed-length segments with content-derived ids.

A segment is a window of at most :attr:`SegmentConfig.n_steps` control steps (default 550 at 20 Hz =
27.5 s, RP1M's episode length) *as the env plays it*, i.e. after the env's tempo stretch
(:attr:`SegmentConfig.stretch`, RP1M's 1.25): a window lasts at most ``(n_steps - 1) / (fps * stretch)``
= 21.96 s of the score, so robopianist's episode of ``int(21.96 * 1.25 * 20 + 1)`` = 550 steps plays every
note of it and the env's 550-step cap never cuts a segment short. Each segment records the stretch it
was cut for. Windows start on a note (leading silence is trimmed), hold the notes whose
onset falls inside (offsets clipped to the window end, as ``note_seq``'s ``extract_subsequence``
does), and never overlap. A window two hands cannot play (:mod:`pianoverse.music.hands`) is cut
short at the first unplayable onset; the part before it is kept when it lasts at least
``min_steps``, and the next window starts at that onset. Windows with fewer than ``min_notes``
notes, or shorter than ``min_steps`` (the tail of a song), are dropped; every drop is counted.

Why ``min_steps`` is 200 (10 s of score): full-length windows that two hands can play are too few for the
2,000 distinct music21 segments the catalogue must hold; keeping windows down to 10 s (the tail of a song, or
the playable stretch before an unplayable chord) gives enough (``docs/results/catalogue.md``). Windows stay
non-overlapping; ``duration_s`` says how long each one is in the score, ``n_steps`` how many control steps
the env runs for it.

Segment ids are ``seg-`` + 12 hex digits of a SHA-256 over the notes quantised to whole
milliseconds — (pitch, onset ms, offset ms), relative to the segment start, sorted — and the
sustain intervals in ms. Velocity, fingering and hand assignment are left out: they do not change
the task's goal. The same notes give the same id on every machine, from any source.
"""

from __future__ import annotations

import bisect
import hashlib
from collections import Counter
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from pianoverse.music.hands import MAX_KEYS_PER_HAND, MAX_SPAN_SEMITONES, check_hands
from pianoverse.music.notes import (
    CONTROL_FPS,
    LEFT,
    RIGHT,
    Note,
    NoteContainer,
    NoteList,
    Song,
    clip_sustain,
    notes_end,
)

ID_VERSION = "1"  # bump only if the id recipe changes (it renames every segment)


@dataclass(frozen=True)
class SegmentConfig:
    """How songs are cut. Part of every catalogue's cache key."""

    n_steps: int = 550  # RP1M: 550 control steps per episode
    fps: float = CONTROL_FPS
    # The env's tempo stretch the windows are cut for: RP1M slows every song by 25% [RP1M-paper App. B.2,
    # Table 4] (pianoverse.env.options.RP1M_STRETCH, the env's default).
    stretch: float = 1.25
    min_notes: int = 8
    # 10 s: shorter windows (song tails, stretches before an unplayable onset) are dropped.
    min_steps: int = 200
    max_keys_per_hand: int = MAX_KEYS_PER_HAND
    max_span: int = MAX_SPAN_SEMITONES

    @property
    def length_s(self) -> float:
        """Longest window in score seconds: robopianist runs ``int(T * stretch * fps + 1)`` steps for T s."""
        return (self.n_steps - 1) / (self.fps * self.stretch)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


DEFAULT_CONFIG = SegmentConfig()


def segment_id(notes: Sequence[Note], sustain: Sequence[tuple[float, float]] = ()) -> str:
    """``seg-<12 hex>`` from the ms-quantised notes and sustain (see module doc)."""
    q = sorted((round(n.onset_s * 1000), n.pitch, round(n.offset_s * 1000)) for n in notes)
    parts = [f"{p},{on},{off}" for on, p, off in q]
    ped = [f"{round(a * 1000)},{round(b * 1000)}" for a, b in sustain]
    text = f"v{ID_VERSION}|" + ";".join(parts) + "|" + ";".join(ped)
    return "seg-" + hashlib.sha256(text.encode()).hexdigest()[:12]


@dataclass(eq=False)
class Segment(NoteContainer):
    """One segment: catalogue metadata plus its notes (times relative to the segment start).

    Notes are kept as arrays; ``.notes`` (also callable: ``.notes()``) builds the Note list once.
    ``.hands`` gives each note's hand ('left' / 'right') from the two-hand check or the fingering.
    """

    id: str
    song_id: str
    source: str
    title: str
    start_s: float
    duration_s: float
    n_notes: int
    split: str = ""
    licence: str = ""
    collection: str = ""
    composer: str = ""
    hands_used: int = 2  # 1: every note in one hand; 2: both hands play
    path: str = ""
    stretch: float = 1.0  # the env tempo stretch this segment was cut for (its n_steps fit the episode cap)
    pitch: np.ndarray = field(default=None, repr=False)  # type: ignore[assignment]
    onset: np.ndarray = field(default=None, repr=False)  # type: ignore[assignment]
    offset: np.ndarray = field(default=None, repr=False)  # type: ignore[assignment]
    velocity: np.ndarray = field(default=None, repr=False)  # type: ignore[assignment]
    fingering: np.ndarray = field(default=None, repr=False)  # type: ignore[assignment]
    left: np.ndarray = field(default=None, repr=False)  # type: ignore[assignment]  # bool per note
    sustain_arr: np.ndarray = field(default=None, repr=False)  # type: ignore[assignment]  # (k, 2)

    _notes_cache: NoteList | None = field(default=None, repr=False, compare=False)

    @property
    def notes(self) -> NoteList:
        if self._notes_cache is None:
            self._notes_cache = NoteList(
                Note(int(p), float(a), float(b), int(v), int(f))
                for p, a, b, v, f in zip(
                    self.pitch, self.onset, self.offset, self.velocity, self.fingering, strict=True
                )
            )
        return self._notes_cache

    @property
    def sustain(self) -> list[tuple[float, float]]:
        return [(float(a), float(b)) for a, b in self.sustain_arr]

    @property
    def hands(self) -> list[str]:
        return [LEFT if x else RIGHT for x in self.left]

    def _hands_or_none(self) -> list[str]:
        return self.hands

    @property
    def n_steps(self) -> int:
        """Control steps robopianist runs for this segment at 20 Hz and its stretch
        (``int(duration * stretch * 20 + 1)``)."""
        return int(self.duration_s * self.stretch * CONTROL_FPS + 1)

    def meta(self) -> dict[str, Any]:
        """The JSON-able metadata (what ``pianoverse songs list --json`` prints)."""
        return {
            "id": self.id,
            "song_id": self.song_id,
            "source": self.source,
            "collection": self.collection,
            "title": self.title,
            "composer": self.composer,
            "start_s": round(self.start_s, 3),
            "duration_s": round(self.duration_s, 3),
            "n_notes": self.n_notes,
            "hands_used": self.hands_used,
            "stretch": self.stretch,
            "n_steps": self.n_steps,
            "split": self.split,
            "licence": self.licence,
            "path": self.path,
        }

    def __repr__(self) -> str:
        return (
            f"Segment({self.id}, {self.title!r} @ {self.start_s:.1f}s, {self.duration_s:.1f}s, "
            f"{self.n_notes} notes, {self.source}, split={self.split})"
        )


def make_segment(
    notes: Sequence[Note],
    sustain: Sequence[tuple[float, float]],
    hands: Sequence[str],
    *,
    song: Song,
    start_s: float,
    **meta: Any,
) -> Segment:
    """Build a Segment from notes already relative to its start."""
    notes = sorted(zip(notes, hands, strict=True), key=lambda nh: (nh[0].onset_s, nh[0].pitch))
    ns = [n for n, _ in notes]
    hs = [h for _, h in notes]
    return Segment(
        id=segment_id(ns, sustain),
        song_id=song.song_id,
        source=song.source,
        title=song.title,
        start_s=float(start_s),
        duration_s=notes_end(ns),
        n_notes=len(ns),
        hands_used=len(set(hs)),
        path=song.path,
        pitch=np.array([n.pitch for n in ns], dtype=np.int16),
        onset=np.array([n.onset_s for n in ns], dtype=np.float64),
        offset=np.array([n.offset_s for n in ns], dtype=np.float64),
        velocity=np.array([n.velocity for n in ns], dtype=np.int16),
        fingering=np.array([n.fingering for n in ns], dtype=np.int8),
        left=np.array([h == LEFT for h in hs], dtype=bool),
        sustain_arr=np.array(list(sustain), dtype=np.float64).reshape(-1, 2),
        **meta,
    )


def _window(onsets: Sequence[float], t0: float, t1: float) -> list[int]:
    """Indices of the notes with onset in [t0, t1) (``onsets``: every note's onset, sorted)."""
    return list(range(bisect.bisect_left(onsets, t0), bisect.bisect_left(onsets, t1)))


def cut_song(
    song: Song, config: SegmentConfig = DEFAULT_CONFIG, **meta: Any
) -> tuple[list[Segment], Counter]:
    """Cut ``song`` into segments (see module doc). Returns (segments, counts of what was dropped).

    When ``song.hands`` is set (robopianist's fingered pieces) that hand assignment is used as is;
    otherwise each window must pass :func:`~pianoverse.music.hands.check_hands`.
    """
    stats: Counter = Counter()
    order = sorted(range(len(song.notes)), key=lambda i: (song.notes[i].onset_s, song.notes[i].pitch))
    notes = [song.notes[i] for i in order]
    given_hands = [song.hands[i] for i in order] if song.hands is not None else None
    note_onsets = [n.onset_s for n in notes]
    onset_times = sorted(set(note_onsets))
    length, min_len = config.length_s, config.min_steps / config.fps
    out: list[Segment] = []

    def emit(t0: float, t1: float, idx: list[int], hands: list[str] | None) -> None:
        win = [
            notes[i]._replace(onset_s=notes[i].onset_s - t0, offset_s=min(notes[i].offset_s, t1) - t0)
            for i in idx
        ]
        if len(win) < config.min_notes:
            stats["too_few_notes"] += 1
            return
        dur = notes_end(win)
        if dur < min_len:
            stats["too_short"] += 1
            return
        if hands is None:
            hc = check_hands(win, config.max_keys_per_hand, config.max_span)
            if not hc.ok:  # cannot happen for a prefix of a playable window; keep the count honest
                stats[f"unplayable_{hc.reason}"] += 1
                return
            hands = hc.hands
        ped = clip_sustain(song.sustain, t0, t0 + dur, shift_s=t0)
        out.append(make_segment(win, ped, hands, song=song, start_s=t0, stretch=config.stretch, **meta))

    i = 0
    last_fail: float | None = None
    while i < len(onset_times):
        t0 = onset_times[i]
        t1 = t0 + length
        idx = _window(note_onsets, t0, t1)
        if given_hands is not None:
            emit(t0, t1, idx, [given_hands[j] for j in idx])
            i = bisect.bisect_left(onset_times, t1)
            continue
        win = [notes[j] for j in idx]
        hc = check_hands(win, config.max_keys_per_hand, config.max_span)
        if hc.ok:  # clipping offsets at t1 changes no sounding set, so the assignment still holds
            emit(t0, t1, idx, hc.hands)
            i = bisect.bisect_left(onset_times, t1)
            continue
        tf = hc.fail_time
        if tf != last_fail:  # a window restarted at a failing onset reports it once
            stats[f"unplayable_{hc.reason}"] += 1
        last_fail = tf
        if tf > t0:
            if tf - t0 >= min_len:
                emit(t0, tf, _window(note_onsets, t0, tf), None)
            else:
                stats["too_short"] += 1
            i = bisect.bisect_left(onset_times, tf)
        else:
            i += 1
    return out, stats
