"""Tempo models: from the follower's (performance time, score time) anchors to when a score time will be played.

The three of ACCompanion (Cancino-Chacón et al., IJCAI 2023, see docs/references.md), chosen by name:

* ``reactive``: the slope of the last two anchors (the last inter-onset interval ratio);
* ``moving-average``: the mean slope of the last :data:`WINDOW` inter-onset intervals;
* ``linear``: a least-squares line ``perf = a + b * score`` through the last :data:`WINDOW` anchors.

The *slope* ``b`` is performance seconds per score second (1.25 = 20% slower than written); the reported
``tempo`` is its inverse (0.8), the speed relative to the score. Slopes are clamped to
[:data:`MIN_SLOPE`, :data:`MAX_SLOPE`], so one bad anchor cannot make the accompaniment run away (rate limiting).
"""

from __future__ import annotations

from collections import deque

import numpy as np

TEMPO_MODELS = ("reactive", "moving-average", "linear")
WINDOW = 4  # anchors: the tempo can move 10% within a second; a short memory follows it
MIN_SLOPE, MAX_SLOPE = 0.5, 2.0  # half to double the written tempo
MIN_SCORE_GAP_S = 0.1  # a slope spans at least this much score time
# A pair that lies more than JUMP_GAP_S of score back from the last anchor, or more than JUMP_MIN_S of score from
# where the tempo puts the player with a slope from the last anchor more than JUMP_RATIO off the tempo, does not
# continue the anchors: the player jumped or paused (a tempo change moves the place by less than that per note).
# The pair after a re-base continues it unless it lies back: two leaps ahead in a row say the tempo is wrong.
JUMP_GAP_S = 0.3
JUMP_MIN_S = 0.5
JUMP_RATIO = 1.4


class TempoModel:
    """Anchors in, predicted performance times out. ``kind`` is one of :data:`TEMPO_MODELS`."""

    def __init__(
        self, kind: str = "moving-average", initial_slope: float = 1.0, window: int = WINDOW
    ) -> None:
        if kind not in TEMPO_MODELS:
            raise ValueError(f"unknown tempo model {kind!r}; choose one of {', '.join(TEMPO_MODELS)}")
        self.kind = kind
        self._window = window
        self.initial_slope = float(np.clip(initial_slope, MIN_SLOPE, MAX_SLOPE))
        self._anchors: deque[tuple[float, float]] = deque(maxlen=4 * window)
        self._slopes: deque[float] = deque(maxlen=window)
        self.slope = self.initial_slope
        self.epoch = 0  # counts :meth:`rebase` calls: a schedule built on the anchors re-reads them
        self._rebased = False  # the last anchor is a re-base

    def reset(self) -> None:
        self._anchors.clear()
        self._slopes.clear()
        self.slope = self.initial_slope
        self.epoch = 0
        self._rebased = False

    def continues(self, perf_s: float, score_s: float) -> bool:
        """Whether the pair goes on from the last anchor at about the current tempo (see :data:`JUMP_RATIO`): a
        player does not change tempo that much from one note to the next, a jump or a pause does."""
        if not self._anchors:
            return True
        p0, s0 = self._anchors[-1]
        gap = score_s - s0
        if gap < -JUMP_GAP_S:
            return False
        if self._rebased or gap < JUMP_GAP_S or abs(score_s - self.score_at(perf_s)) <= JUMP_MIN_S:
            return True
        ratio = (perf_s - p0) / gap / self.slope
        return 1.0 / JUMP_RATIO <= ratio <= JUMP_RATIO

    def rebase(self, perf_s: float, score_s: float) -> None:
        """The player jumped (restarted a phrase, skipped ahead): forget the old anchors but keep the tempo, and
        start again from this pair, so no slope is measured across the jump."""
        self._anchors.clear()
        self._anchors.append((float(perf_s), float(score_s)))
        self.epoch += 1
        self._rebased = True

    @property
    def n_anchors(self) -> int:
        return len(self._anchors)

    @property
    def last_anchor(self) -> tuple[float, float] | None:
        """The latest (performance, score) time pair, or None before the first."""
        return self._anchors[-1] if self._anchors else None

    @property
    def tempo(self) -> float:
        """Speed relative to the score (1 = as written, 0.8 = 20% slower)."""
        return 1.0 / self.slope

    def add(self, perf_s: float, score_s: float) -> None:
        """A confident (performance, score) time pair; pairs that do not move forward in the score are ignored.

        A slope is measured against the latest anchor at least :data:`MIN_SCORE_GAP_S` earlier in the score, so
        the notes of a chord or an ornament (a few ms apart) do not turn onset jitter into wild tempi.
        """
        if self._anchors and score_s <= self._anchors[-1][1]:
            return
        ref = next((a for a in reversed(self._anchors) if score_s - a[1] >= MIN_SCORE_GAP_S), None)
        if ref is not None:
            slope = (perf_s - ref[0]) / (score_s - ref[1])
            self._slopes.append(float(np.clip(slope, MIN_SLOPE, MAX_SLOPE)))
        self._anchors.append((float(perf_s), float(score_s)))
        self._rebased = False
        self.slope = self._estimate_slope()

    def _estimate_slope(self) -> float:
        if not self._slopes:
            return self.initial_slope
        if self.kind == "reactive":
            return self._slopes[-1]
        if self.kind == "moving-average":
            return float(np.mean(self._slopes))
        perf, score = self._recent()
        b = np.polyfit(score, perf, 1)[0] if len(score) >= 3 else self._slopes[-1]
        return float(np.clip(b, MIN_SLOPE, MAX_SLOPE))

    def _recent(self) -> tuple[np.ndarray, np.ndarray]:
        """The anchors of the last :data:`WINDOW` slopes' worth of score time (at least three anchors)."""
        arr = np.array(self._anchors)
        n = max(3, self._window + 1)
        return arr[-n:, 0], arr[-n:, 1]

    def predict(self, score_s: float | np.ndarray) -> float | np.ndarray:
        """Performance time at which ``score_s`` will be played (needs one anchor)."""
        if not self._anchors:
            raise RuntimeError("the tempo model has no anchor yet")
        if self.kind == "linear" and len(self._anchors) >= 3:
            # The fitted line (through the anchors' centroid with the fitted, clamped slope): smooths jitter.
            perf, score = self._recent()
            return perf.mean() + (np.asarray(score_s) - score.mean()) * self.slope
        p0, s0 = self._anchors[-1]
        return p0 + (np.asarray(score_s) - s0) * self.slope

    def score_at(self, perf_s: float) -> float:
        """The inverse of :meth:`predict`: the score time being played at ``perf_s``."""
        if not self._anchors:
            raise RuntimeError("the tempo model has no anchor yet")
        if self.kind == "linear" and len(self._anchors) >= 3:
            perf, score = self._recent()
            return float(score.mean() + (perf_s - perf.mean()) / self.slope)
        p0, s0 = self._anchors[-1]
        return float(s0 + (perf_s - p0) / self.slope)
