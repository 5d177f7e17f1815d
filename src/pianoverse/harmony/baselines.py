"""The two baselines every chord model is scored beside, under the same protocols and steps.

* :class:`MostFrequent`: the chord most often found on a training step, relative to the key (per mode: its
  interval above the tonic and its quality, so in a major key it is the tonic triad, not a fixed G major), and
  the mean duration and keystroke count.
* :class:`TriadRule`: of the key's 7 diatonic triads (:func:`pianoverse.harmony.labels.diatonic_triads`), the
  one whose pitch classes cover most of the melody's duration in the span the step may see: the beat itself
  for ``given-melody``, the bar just heard for ``next-bar`` (the bar to come is not known yet). Ties go to the
  primary triads first (I, V, IV, vi, ii, iii, vii); a span of rests keeps the previous chord.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence

import numpy as np

from pianoverse.harmony.corpus import Piece
from pianoverse.harmony.features import START, steps_for
from pianoverse.harmony.labels import MAJOR, MINOR, full_id, split_full_id
from pianoverse.harmony.melody import Melody
from pianoverse.harmony.predictor import Prediction

TIE_ORDER = (0, 4, 3, 5, 1, 2, 6)  # degree ids: I, V, IV, vi, ii, iii, vii
RULE_DURATION = 1.0


class MostFrequent:
    """The most frequent training chord relative to the key (see the module doc)."""

    name = "most frequent chord"

    def __init__(self, protocol: str) -> None:
        self.protocol = protocol
        self.by_mode: dict[str, tuple[int, str, int]] = {MAJOR: (0, "maj", 0), MINOR: (0, "min", 0)}
        self.rhythm = np.ones(2, np.float32)

    def fit(self, pieces: Sequence[Piece]) -> MostFrequent:
        counts: dict[str, Counter] = {MAJOR: Counter(), MINOR: Counter()}
        degrees: dict[str, Counter] = {MAJOR: Counter(), MINOR: Counter()}
        rhythm = []
        for p in pieces:
            s = steps_for(self.protocol, p.melody, p.chord_full, p.chord_degree)
            ok = s.full >= 0
            for cls, deg in zip(s.full[ok], s.degree[ok], strict=True):
                root, quality = split_full_id(int(cls))
                counts[p.melody.mode][((root - p.melody.tonic) % 12, quality)] += 1
                degrees[p.melody.mode][int(deg)] += 1
            rhythm.append(s.rhythm[ok])
        for mode in (MAJOR, MINOR):
            if counts[mode]:
                (interval, quality), _ = counts[mode].most_common(1)[0]
                self.by_mode[mode] = (interval, quality, degrees[mode].most_common(1)[0][0])
        if rhythm:
            self.rhythm = np.concatenate(rhythm).mean(0).astype(np.float32)
        return self

    def predict(self, melody: Melody) -> Prediction:
        steps = steps_for(self.protocol, melody)
        interval, quality, degree = self.by_mode.get(melody.mode, self.by_mode[MAJOR])
        n = len(steps.features)
        full = np.full(n, full_id((melody.tonic + interval) % 12, quality), np.int64)
        return Prediction(
            self.protocol, full, np.full(n, degree, np.int64), np.tile(self.rhythm, (n, 1)), steps.beats
        )


class TriadRule:
    """The diatonic triad covering most of the melody the step may see (see the module doc)."""

    name = "triad rule"

    def __init__(self, protocol: str) -> None:
        self.protocol = protocol

    def fit(self, pieces: Sequence[Piece]) -> TriadRule:  # noqa: ARG002 - nothing to learn
        return self

    def predict(self, melody: Melody) -> Prediction:
        from pianoverse.harmony.labels import diatonic_triads

        steps = steps_for(self.protocol, melody)
        triads = diatonic_triads(melody.tonic, melody.mode)
        cover = np.zeros((12, 7), np.float32)
        for d, (_, _, pcs) in enumerate(triads):
            cover[[(pc - melody.tonic) % 12 for pc in pcs], d] = 1.0
        hist = steps.features[:, :12]  # counted from the tonic
        score = hist @ cover  # (T, 7) melody duration each triad covers
        order = np.asarray(TIE_ORDER)
        n = len(hist)
        degree = np.zeros(n, np.int64)
        prev = 0
        for t in range(n):
            if hist[t].sum() <= 1e-6:
                degree[t] = prev
                continue
            best = score[t, order].max()
            prev = degree[t] = int(order[np.flatnonzero(score[t, order] >= best - 1e-6)[0]])
        full = np.asarray([full_id(triads[d][0], triads[d][1]) for d in degree], np.int64)
        rhythm = np.tile(np.asarray([RULE_DURATION, 1.0], np.float32), (n, 1))
        return Prediction(self.protocol, full, degree, rhythm, steps.beats)


def composer_prediction(piece: Piece, protocol: str) -> Prediction:
    """The composer's own chords as a prediction (to voice them, and to check a scorer on itself)."""
    s = steps_for(protocol, piece.melody, piece.chord_full, piece.chord_degree)
    full = s.full.copy()
    for t in range(len(full)):  # an unlabelled step keeps the chord before it
        if full[t] < 0:
            full[t] = full[t - 1] if t else s.prev[0] if s.prev[0] != START else 0
    degree = np.where(s.degree >= 0, s.degree, 0)
    return Prediction(protocol, full, degree, s.rhythm, s.beats)
