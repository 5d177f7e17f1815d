"""The accompaniment's goal rows, revealed step by step from the tempo model (no env, no policy here).

At control step ``k`` every accompaniment note that has not started is placed where the tempo model predicts its
score onset will be played (``round(predict(onset) / dt)`` steps, minus ``lead_steps``). A note whose predicted
step has come starts *now* and is then fixed (start and length), so what the robot already plays never moves;
a note predicted so late that it would already be over is dropped. Notes further ahead keep moving with the
tempo estimate: the look-ahead rows the policy sees are the current prediction. A re-struck key is released for
the step before its new onset, as robopianist's own goal roll does.

An accompaniment note that sounds *with* a solo onset waits for it: it starts as soon as the follower has heard
that onset, or ``patience_steps`` after its predicted step if the soloist is later than that. A prediction is
tens of ms off (onset jitter, tempo drift), a heard note is at most one control step old.

When the soloist jumps (the tempo model is re-based, :meth:`pianoverse.follow.tempo.TempoModel.rebase`), the
notes from the new place on are planned again (a restarted phrase is accompanied again), the unplayed ones
behind it are dropped (a skipped passage is not), and what sounds at that moment is let finish.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from pianoverse.follow.score import Score
from pianoverse.follow.tempo import TempoModel
from pianoverse.music.notes import MIN_PITCH, NUM_KEYS, Note

SYNC_TOLERANCE_S = 0.025  # an accompaniment note this close to a solo onset sounds with it
PATIENCE_STEPS = 2  # wait this long past the prediction for a late soloist


@dataclass
class _Planned:
    key: int
    start: int | None = None  # fixed once the note has started
    end: int | None = None
    dropped: bool = False


class AccompanimentSchedule:
    """Goal rows (steps x 88 keys) of ``part`` under ``tempo``, one control step at a time."""

    def __init__(
        self,
        part: Score,
        tempo: TempoModel,
        dt: float,
        lead_steps: int = 0,
        solo_onsets: np.ndarray | None = None,
        heard: Callable[[float], bool] | None = None,
        patience_steps: int = PATIENCE_STEPS,
    ) -> None:
        self.part = part
        self.tempo = tempo
        self.dt = float(dt)
        self.lead_steps = int(lead_steps)
        self.heard = heard
        self.patience_steps = int(patience_steps)
        self._solo = np.asarray(solo_onsets if solo_onsets is not None else [], dtype=np.float64)
        self.on_s, self.off_s = np.zeros(0), np.zeros(0)
        self.with_solo = np.zeros(0, dtype=bool)
        self.notes: list[_Planned] = []
        self._epoch = tempo.epoch
        self.add(part.notes)

    def add(self, notes: Sequence[Note]) -> None:
        """More notes of the part (score seconds), planned from now on like the others (a duet's next bar)."""
        on = np.array([n.onset_s for n in notes], dtype=np.float64)
        solo = self._solo
        with_solo = [solo.size > 0 and np.abs(solo - t).min() <= SYNC_TOLERANCE_S for t in on]
        self.on_s = np.concatenate([self.on_s, on])
        self.off_s = np.concatenate([self.off_s, [n.offset_s for n in notes]])
        self.with_solo = np.concatenate([self.with_solo, np.array(with_solo, dtype=bool)])
        self.notes += [_Planned(n.pitch - MIN_PITCH) for n in notes]

    @property
    def finished(self) -> bool:
        return all(p.dropped or p.start is not None for p in self.notes)

    @property
    def last_end(self) -> int:
        return max((p.end for p in self.notes if p.end is not None), default=0)

    def _predicted(self) -> tuple[np.ndarray, np.ndarray]:
        on = np.round(np.asarray(self.tempo.predict(self.on_s)) / self.dt) - self.lead_steps
        length = np.maximum(1, np.round((self.off_s - self.on_s) * self.tempo.slope / self.dt))
        return on.astype(int), (on + length).astype(int)

    def advance(self, k: int) -> None:
        """Start the notes that are due at step ``k`` (needs a tempo anchor; before that nothing is due)."""
        if not self.tempo.n_anchors:
            return
        if self.tempo.epoch != self._epoch:
            self._epoch = self.tempo.epoch
            self._replan(k)
        on, off = self._predicted()
        for i, p in enumerate(self.notes):
            if p.start is not None or p.dropped:
                continue
            if self.with_solo[i] and self.heard is not None:
                if not (self.heard(self.on_s[i]) or on[i] + self.patience_steps <= k):
                    continue
            elif on[i] > k:
                continue
            if off[i] <= k:
                p.dropped = True  # would already be over: too late to play
                continue
            p.start, p.end = k, k + int(off[i] - on[i])

    def _replan(self, k: int) -> None:
        """The soloist jumped to the tempo model's last anchor: plan the notes from there on again, drop the
        unplayed ones behind it; a note sounding at step ``k`` finishes."""
        anchor = self.tempo.last_anchor
        at = anchor[1] - SYNC_TOLERANCE_S
        for i, p in enumerate(self.notes):
            if p.start is not None and p.start <= k < (p.end or 0):
                continue
            if self.on_s[i] >= at:
                p.start, p.end, p.dropped = None, None, False
            elif p.start is None:
                p.dropped = True

    def rows(self, k: int, n: int) -> np.ndarray:
        """(n, 88) bool goal for steps ``k .. k + n - 1``: the fixed notes plus the current prediction."""
        out = np.zeros((n, NUM_KEYS), dtype=bool)
        if not self.tempo.n_anchors:
            return out
        on, off = self._predicted()
        spans = []
        for i, p in enumerate(self.notes):
            if p.dropped:
                continue
            s, e = (p.start, p.end) if p.start is not None else (max(on[i], k + 1), max(off[i], k + 2))
            spans.append((s, e, p.key))
        for s, e, key in sorted(spans):
            a, b = max(s - k, 0), min(e - k, n)
            if a < b:
                if a > 0 and out[a - 1, key]:
                    out[a - 1, key] = False  # release before the re-strike
                out[a:b, key] = True
        return out
