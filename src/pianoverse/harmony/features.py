"""What a chord model sees and predicts at each step, for the two prediction protocols.

* ``next-bar`` (Wang, Zhang & Iida's protocol): one step per bar. Step ``k`` predicts the chord of bar ``k``
  (the chord on its first beat), how many beats that chord lasts in the bar, and the bar's keystroke count
  (chord onsets in the bar), from the melody **up to the end of bar k-1** and the chords chosen for bars before
  ``k``. Step 0 sees only the key (a start token). This is what a live accompanist can do from the performance
  alone.
* ``given-melody``: one step per beat. Step ``j`` predicts the chord of beat ``j`` (and how many beats it lasts
  from there, and its bar's keystroke count) from the melody **up to the end of beat j** and the chords chosen
  for earlier beats. The duet can do this because it knows the melody's score in advance: when bar ``k``
  ends, the chords of bar ``k+1`` come from the score of bar ``k+1`` and what was chosen so far.

Both are causal: nothing after the step's horizon enters its features (``tests/harmony`` checks it).

Per step, :data:`N_FEATURES` numbers: the melody of the span (beat or bar) as a duration-weighted pitch-class
histogram, the pitch classes of its first and last note, its rest share, onset count and mean register; the same
for the rest of the beat's bar after it (``given-melody`` only: the score of the bar is known; zeros for
``next-bar``); the beat's position in the bar (one-hot), start-token and pickup flags; the key (tonic one-hot +
minor flag). Pitch classes are counted from the tonic (0 = the tonic), so a melody and its transposition give the
same features but for the tonic one-hot, which the models read only to turn their key-relative answers back into
chords (:mod:`pianoverse.harmony.models`); transposing the training data then moves only the register.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pianoverse.harmony.labels import MINOR, N_FULL
from pianoverse.harmony.melody import EPS, Melody

NEXT_BAR, GIVEN_MELODY = "next-bar", "given-melody"
PROTOCOLS = (NEXT_BAR, GIVEN_MELODY)
FEATURE_VERSION = "1"
MAX_POS = 8
MELODY_DIMS = 12 * 3 + 3
CONTEXT_DIMS = MAX_POS + 2
KEY_DIMS = 13
TONIC_DIMS = slice(2 * MELODY_DIMS + CONTEXT_DIMS, 2 * MELODY_DIMS + CONTEXT_DIMS + 12)
N_FEATURES = 2 * MELODY_DIMS + CONTEXT_DIMS + KEY_DIMS
START, UNKNOWN = N_FULL, N_FULL + 1  # previous-chord tokens besides the chord classes
N_CHORD_TOKENS = N_FULL + 2
MAX_DURATION_BEATS = 8.0


@dataclass
class Steps:
    """One piece as model steps: ``features`` (T, N_FEATURES), targets ``full`` / ``degree`` (T,, -1 =
    unlabelled), ``rhythm`` (T, 2) = beats the chord lasts, keystrokes in its bar; ``prev`` (T,) the previous
    step's chord token (teacher forcing); ``beats`` (T,) the first beat of each step."""

    features: np.ndarray
    full: np.ndarray
    degree: np.ndarray
    rhythm: np.ndarray
    prev: np.ndarray
    beats: np.ndarray


def span_features(notes: np.ndarray, starts: np.ndarray, ends: np.ndarray, tonic: int = 0) -> np.ndarray:
    """(S, MELODY_DIMS) melody features of the spans [starts, ends) in quarter notes, pitch classes counted
    from ``tonic`` (see the module doc)."""
    s = len(starts)
    out = np.zeros((s, MELODY_DIMS), np.float32)
    if s == 0 or len(notes) == 0:
        if s:
            out[:, 36] = 1.0
        return out
    on, off, pc = notes[:, 1], notes[:, 2], (notes[:, 0].astype(int) - tonic) % 12
    a, b = starts[:, None], ends[:, None]
    overlap = np.clip(np.minimum(off[None], b) - np.maximum(on[None], a), 0.0, None)  # (S, N)
    length = np.maximum(ends - starts, EPS)
    onehot = np.eye(12, dtype=np.float32)[pc]
    out[:, :12] = (overlap @ onehot) / length[:, None]
    present = overlap > EPS
    any_note = present.any(1)
    first = np.where(present, np.arange(len(notes))[None], len(notes)).min(1)
    last = np.where(present, np.arange(len(notes))[None], -1).max(1)
    rows = np.flatnonzero(any_note)
    out[rows, 12 + pc[first[rows]]] = 1.0
    out[rows, 24 + pc[last[rows]]] = 1.0
    out[:, 36] = 1.0 - np.clip(overlap.sum(1) / length, 0.0, 1.0)
    out[:, 37] = ((on[None] >= a - EPS) & (on[None] < b - EPS)).sum(1) / 4.0
    weight = overlap.sum(1)
    mean_pitch = (overlap @ notes[:, 0]) / np.maximum(weight, EPS)
    out[:, 38] = np.where(any_note, (mean_pitch - 60.0) / 12.0, 0.0)
    return out


def key_features(tonic: int, mode: str, n: int) -> np.ndarray:
    out = np.zeros((n, KEY_DIMS), np.float32)
    out[:, tonic % 12] = 1.0
    out[:, 12] = 1.0 if mode == MINOR else 0.0
    return out


def _pickup_bar(mel: Melody) -> bool:
    """Whether the melody holds bar 0 and it is shorter than a full bar (an anacrusis)."""
    first = mel.beat_bar == 0
    return bool(first.any()) and int(first.sum()) < mel.beats_per_bar


def _rhythm_targets(mel: Melody, full: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per beat: beats until the chord changes (capped) and the keystrokes (chord onsets) of its bar."""
    n = len(full)
    remaining = np.zeros(n, np.float32)
    run = 0.0
    for j in range(n - 1, -1, -1):
        same = j + 1 < n and full[j + 1] == full[j] and mel.beat_bar[j + 1] == mel.beat_bar[j]
        run = run + 1.0 if same else 1.0
        remaining[j] = min(run, MAX_DURATION_BEATS)
    onset = np.ones(n, bool)
    onset[1:] = (full[1:] != full[:-1]) | (mel.beat_bar[1:] != mel.beat_bar[:-1])
    strikes = np.zeros(n, np.float32)
    for bar in np.unique(mel.beat_bar):
        idx = mel.beat_bar == bar
        strikes[idx] = onset[idx].sum()
    return remaining, strikes


def _prev_tokens(full: np.ndarray) -> np.ndarray:
    prev = np.empty(len(full), np.int64)
    if len(full):
        prev[0] = START
        prev[1:] = np.where(full[:-1] >= 0, full[:-1], UNKNOWN)
    return prev


def beat_steps(mel: Melody, full: np.ndarray | None = None, degree: np.ndarray | None = None) -> Steps:
    """The ``given-melody`` steps of a melody (targets -1 where no labels are given)."""
    n = mel.n_beats
    full = np.full(n, -1, np.int64) if full is None else np.asarray(full, np.int64)
    degree = np.full(n, -1, np.int64) if degree is None else np.asarray(degree, np.int64)
    ends = mel.beat_onset_q + mel.beat_dur_q
    ctx = np.zeros((n, CONTEXT_DIMS), np.float32)
    ctx[np.arange(n), np.clip(mel.beat_pos, 0, MAX_POS - 1)] = 1.0
    if _pickup_bar(mel):
        ctx[mel.beat_bar == 0, MAX_POS + 1] = 1.0
    bar_end = np.zeros(n)
    for bar in np.unique(mel.beat_bar):
        idx = mel.beat_bar == bar
        bar_end[idx] = ends[idx].max()
    rest = span_features(mel.notes, ends, bar_end, mel.tonic)
    rest[bar_end - ends <= EPS] = 0.0  # the bar's last beat: nothing after it in the bar
    feats = np.concatenate([span_features(mel.notes, mel.beat_onset_q, ends, mel.tonic), rest, ctx,
                            key_features(mel.tonic, mel.mode, n)], axis=1)  # fmt: skip
    remaining, strikes = _rhythm_targets(mel, full)
    rhythm = np.stack([remaining, strikes], axis=1)
    return Steps(feats, full, degree, rhythm, _prev_tokens(full), np.arange(n))


def bar_rows(mel: Melody, steps: Sequence[int]) -> np.ndarray:
    """The ``next-bar`` feature rows of ``steps``: step k reads bar k-1's melody (step 0: a start token). ``mel``
    needs to hold only the bars those steps read (a window of the melody, bar numbers kept)."""
    ks = np.asarray(list(steps), int)
    melody = np.zeros((len(ks), MELODY_DIMS), np.float32)
    heard = ks > 0
    if heard.any():
        spans = np.asarray([mel.bar_span_q(k - 1) for k in ks[heard]], float).reshape(-1, 2)
        melody[heard] = span_features(mel.notes, spans[:, 0], spans[:, 1], mel.tonic)
    ctx = np.zeros((len(ks), CONTEXT_DIMS), np.float32)
    ctx[ks == 0, MAX_POS] = 1.0
    if _pickup_bar(mel):
        ctx[ks == 1, MAX_POS + 1] = 1.0  # the bar just heard was a pickup
    ahead = np.zeros((len(ks), MELODY_DIMS), np.float32)  # the bar to come is not heard yet
    return np.concatenate([melody, ahead, ctx, key_features(mel.tonic, mel.mode, len(ks))], axis=1)


def bar_steps(mel: Melody, full: np.ndarray | None = None, degree: np.ndarray | None = None) -> Steps:
    """The ``next-bar`` steps of a melody, one per bar (targets: the chord on each bar's first beat)."""
    n_beats, n_bars = mel.n_beats, mel.n_bars
    full_b = np.full(n_beats, -1, np.int64) if full is None else np.asarray(full, np.int64)
    degree_b = np.full(n_beats, -1, np.int64) if degree is None else np.asarray(degree, np.int64)
    firsts = np.asarray([mel.bar_beats(k)[0] for k in range(n_bars)], int)
    feats = bar_rows(mel, range(n_bars))
    remaining, strikes = _rhythm_targets(mel, full_b)
    full = full_b[firsts] if n_bars else np.zeros(0, np.int64)
    rhythm = (
        np.stack([remaining[firsts], strikes[firsts]], axis=1) if n_bars else np.zeros((0, 2), np.float32)
    )
    return Steps(feats, full, degree_b[firsts] if n_bars else full, rhythm, _prev_tokens(full), firsts)


def steps_for(protocol: str, mel: Melody, full: np.ndarray | None = None,
              degree: np.ndarray | None = None) -> Steps:  # fmt: skip
    """The steps of ``protocol`` (one of :data:`PROTOCOLS`)."""
    if protocol == NEXT_BAR:
        return bar_steps(mel, full, degree)
    if protocol == GIVEN_MELODY:
        return beat_steps(mel, full, degree)
    raise ValueError(f"unknown protocol {protocol!r}; choose one of {', '.join(PROTOCOLS)}")
