"""A chord and the time it lasts become notes that one Shadow hand can play: within the hand's reach, below the
melody, near the previous voicing, as block chords or broken (Alberti) figures.

**Reach.** A voicing's lowest and highest keys lie at most :data:`VOICING_SPAN_M` apart, centre to centre across
the keyboard. That is the IK's ``reach`` (``pianoverse.control.schedule.REACH`` = 0.14 m, the window inside
which a hand plays every new note without skipping one), under its hand span (``schedule.SPAN`` = 0.18 m). Key
centres: white keys :data:`WHITE_KEY_PITCH_M` = 23.5 mm apart (robopianist ``piano_constants``:
``WHITE_KEY_WIDTH`` 0.0225 m + ``SPACING_BETWEEN_WHITE_KEYS`` 0.001 m); a black key halfway between its two
white neighbours (robopianist puts it within 0.5 mm of that). So a voicing spans at most five and a half
white-key steps (0.129 m): every close-position triad and most sevenths, never an octave (0.1645 m).

**Choice.** The candidates are the chord in close position on every bass note: each of its pitch classes once,
the fifth optionally left out (never the root, third or seventh). A candidate must fit the reach, lie wholly
below the lowest melody note it sounds with, and above :data:`LOWEST_PITCH`. Of those, the voicing with the
least cost wins: the voice-leading distance to the previous voicing (the mean move of a note to the nearest note
of the other voicing, both ways, in semitones), plus :data:`CLASH_COST` for each note a semitone (or a major seventh) from a melody
note it sounds with, plus :data:`REGISTER_COST` per semitone of its mean away from :data:`CENTRE_BELOW` under
the melody, plus :data:`OMIT_COST` for a missing fifth. No candidate at all (a melody in the bass) gives an
empty voicing: the beat has no harmony.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from pianoverse.harmony.labels import split_full_id
from pianoverse.music.notes import MAX_PITCH, MIN_PITCH, Note

# robopianist piano_constants: WHITE_KEY_WIDTH + SPACING_BETWEEN_WHITE_KEYS
WHITE_KEY_PITCH_M = 0.0225 + 0.001
VOICING_SPAN_M = 0.14  # pianoverse.control.schedule.REACH (under schedule.SPAN = 0.18 m)
LOWEST_PITCH = 36  # C2: lower, close-position chords turn to mud
CENTRE_BELOW = 9  # semitones: the voicing's mean sits about a sixth under the melody
CLASH_COST = 4.0
REGISTER_COST = 0.15
OMIT_COST = 1.0
# one control step: a held block chord lifts before the next one, so a repeated key sounds again
RELEASE_S = 0.05
HARMONY_VELOCITY = 64  # under the melody's 80 (pianoverse's default velocity)
STYLES = ("block", "broken")
QUALITY_INTERVALS = {
    "maj": (0, 4, 7), "min": (0, 3, 7), "dim": (0, 3, 6), "aug": (0, 4, 8), "7": (0, 4, 7, 10),
    "maj7": (0, 4, 7, 11), "min7": (0, 3, 7, 10), "hdim7": (0, 3, 6, 10), "dim7": (0, 3, 6, 9),
}  # fmt: skip
_WHITE_PCS = (0, 2, 4, 5, 7, 9, 11)


@dataclass(frozen=True)
class Voicing:
    """The pitches of one voiced chord, low to high (empty: no harmony here)."""

    pitches: tuple[int, ...] = ()


def key_x(pitch: int) -> float:
    """Centre of a key across the keyboard in metres from C-1's white key (see the module doc)."""
    octave, pc = divmod(int(pitch), 12)
    if pc in _WHITE_PCS:
        white = octave * 7 + _WHITE_PCS.index(pc)
    else:
        white = octave * 7 + _WHITE_PCS.index(pc - 1) + 0.5
    return white * WHITE_KEY_PITCH_M


def span_m(pitches: tuple[int, ...] | list[int]) -> float:
    """Distance between the outer keys' centres, in metres (0 for fewer than two notes)."""
    return key_x(max(pitches)) - key_x(min(pitches)) if len(pitches) > 1 else 0.0


def chord_pitch_classes(cls: int) -> tuple[int, ...]:
    """The pitch classes of a full-vocabulary chord: root, third, fifth[, seventh]."""
    root, quality = split_full_id(cls)
    return tuple((root + i) % 12 for i in QUALITY_INTERVALS[quality])


@dataclass(frozen=True)
class _Candidates:
    """Every close-position voicing of one chord on the keyboard, as arrays: ``pitches`` (C, 4) padded with -1,
    ``size``, ``omit`` (fifth left out), ``low`` / ``high`` pitch, ``mean`` pitch and ``span`` in metres."""

    pitches: np.ndarray
    size: np.ndarray
    omit: np.ndarray
    low: np.ndarray
    high: np.ndarray
    mean: np.ndarray
    span: np.ndarray


@lru_cache(maxsize=256)
def _candidates(cls: int) -> _Candidates:
    pcs = chord_pitch_classes(cls)
    fifth = pcs[2]
    rows, omits = [], []
    for bass in range(MIN_PITCH, MAX_PITCH + 1):
        if bass % 12 not in pcs:
            continue
        full = sorted(bass + ((pc - bass) % 12) for pc in pcs)
        if full[-1] > MAX_PITCH:
            continue
        rows.append(full)
        omits.append(False)
        rows.append([p for p in full if p % 12 != fifth])
        omits.append(True)
    pitches = np.full((len(rows), 4), -1, np.int64)
    for i, r in enumerate(rows):
        pitches[i, : len(r)] = r
    valid = pitches >= 0
    size = valid.sum(1)
    low = np.where(valid, pitches, 999).min(1)
    high = pitches.max(1)
    mean = np.where(valid, pitches, 0).sum(1) / size
    span = np.asarray([key_x(h) - key_x(lo) for lo, h in zip(low, high, strict=True)])
    return _Candidates(pitches, size, np.asarray(omits), low, high, mean, span)


def choose_voicing(cls: int, ceiling: int, previous: Voicing | None = None, avoid: frozenset[int] = frozenset(),
                   span_limit_m: float = VOICING_SPAN_M) -> Voicing:  # fmt: skip
    """The cheapest playable voicing of chord ``cls`` wholly below ``ceiling`` (the lowest melody pitch it
    sounds with), ``avoid`` being the melody's pitch classes there (see the module doc for the cost)."""
    c = _candidates(cls)
    ok = (c.high < ceiling) & (c.low >= LOWEST_PITCH) & (c.span <= span_limit_m + 1e-9)
    if not ok.any():
        return Voicing()
    p, valid, size = c.pitches[ok], c.pitches[ok] >= 0, c.size[ok]
    cost = REGISTER_COST * np.abs(c.mean[ok] - (ceiling - CENTRE_BELOW)) + OMIT_COST * c.omit[ok]
    if avoid:
        clashing = np.zeros(12, bool)  # pitch classes a semitone from a melody note
        for m in avoid:
            clashing[(m + 1) % 12] = clashing[(m - 1) % 12] = True
        cost = cost + CLASH_COST * (clashing[p % 12] & valid).sum(1)
    if previous is not None and previous.pitches:
        prev = np.asarray(previous.pitches)
        d = np.abs(p[:, :, None] - prev[None, None])  # (C, 4, P)
        there = np.where(valid, d.min(2), 0).sum(1) / size
        back = np.where(valid[:, :, None], d, 10**6).min(1).mean(1)
        cost = (
            cost + (there + back) / 2
        )  # voice leading: the mean nearest move, both ways (see the module doc)
    best = int(np.argmin(cost))
    return Voicing(tuple(int(x) for x in p[best, : size[best]]))


def realise(voicing: Voicing, start_s: float, end_s: float, style: str = "block", beat_s: float = 0.5,
            velocity: int = HARMONY_VELOCITY) -> list[Note]:  # fmt: skip
    """The voicing's notes over [start_s, end_s): one block chord, or an Alberti figure in half beats."""
    if style not in STYLES:
        raise ValueError(f"style {style!r}: choose one of {', '.join(STYLES)}")
    pitches = voicing.pitches
    if not pitches or end_s <= start_s:
        return []
    if style == "block":
        end = end_s - RELEASE_S if end_s - start_s > 2 * RELEASE_S else end_s
        return [Note(p, start_s, end, velocity) for p in pitches]
    low, high = pitches[0], pitches[-1]
    pattern = [low, high, pitches[len(pitches) // 2], high] if len(pitches) > 2 else list(pitches)
    sub = max(beat_s / 2, 1e-3)
    out, t, i = [], start_s, 0
    while t < end_s - 1e-6:
        out.append(Note(pattern[i % len(pattern)], t, min(t + sub, end_s), velocity))
        t, i = t + sub, i + 1
    return out


def voice(cls: int, start_s: float, end_s: float, *, ceiling: int, previous: Voicing | None = None,
          avoid: frozenset[int] = frozenset(), style: str = "block", beat_s: float = 0.5,
          velocity: int = HARMONY_VELOCITY) -> tuple[list[Note], Voicing]:  # fmt: skip
    """Chord ``cls`` over [start_s, end_s) as notes, and the voicing chosen (pass it as the next ``previous``)."""
    v = choose_voicing(cls, ceiling, previous, avoid)
    return realise(v, start_s, end_s, style, beat_s, velocity), v
