"""Online score followers: one performed note in, the score position and the local tempo out (causal).

Methods (``make_follower(name, score)``):

* ``oltw``: On-Line Time Warping over note features (a performed pitch against the score's onset pitch sets),
  parangonar's single-loop OLTW (``OLTWMatcher(tracker_type="SL_OLTW")``, after Dixon 2005 / Arzt);
* ``toltw``: parangonar's tempo-aware OLTW (``TOLTWMatcher(tracker_type="SLT_OLTW")``, the T-OLTW that the
  Matchmaker benchmark reports as most accurate): the local cost also weighs the timing against a tempo;
* ``hmm``: a hidden Markov model over the score's onsets, written here (no installable library has an online
  one next to numpy 2): the hidden state is the onset being played, a transition moves as far through the score
  as the time since the last note predicts at the current tempo (a Gaussian in score seconds whose width grows
  with the gap), and a note is evidence for the onsets whose pitch set holds it. Missed notes are skips, extra
  and wrong notes are poorly explained by every state (the belief then moves by timing alone), and the notes of
  a chord played slightly apart are "stay" transitions over a near-zero gap. It is the robust option.

All three share the output rule: a note whose pitch is in the located onset reports that onset's score time and
(when it is the first note heard there) becomes a tempo anchor; any other note reports where the tempo model
says the performance is (``TempoModel.score_at``). ``tempo`` is the tempo model's speed relative to the score.

Jumps (``recover``, on by default): players restart a phrase after a slip or skip ahead. The HMM gives a little
probability to a move anywhere within :attr:`HMMFollower.JUMP_RANGE_S` of score, back or ahead, more after a
pause, so a few notes that fit elsewhere move its belief there. When a follower locates a matched note that does
not continue the tempo model's anchors (:meth:`TempoModel.continues`: back in the score, or at a pace far from
the tempo), it takes that as a jump: the tempo model is re-based there (:meth:`TempoModel.rebase`, the tempo
kept, no slope measured across the jump) and the onsets from there on may be heard again.
parangonar's OLTW and T-OLTW only move forward, so they find a restarted player only when it catches up.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pianoverse.follow._partitura import parangonar
from pianoverse.follow.io import NoteEvent
from pianoverse.follow.score import Score
from pianoverse.follow.tempo import TempoModel

METHODS = ("oltw", "toltw", "hmm")
CHORD_SPREAD_S = 0.12  # notes of one onset arrive within this of its first note


@dataclass(frozen=True)
class Estimate:
    """The follower's causal answer after one performed note."""

    perf_s: float
    pitch: int
    score_s: float
    tempo: float
    onset_index: int
    matched: bool  # the pitch is in the located onset's pitch set

    def to_json(self) -> dict:
        return {
            "perf_s": round(self.perf_s, 6),
            "pitch": self.pitch,
            "score_s": round(self.score_s, 6),
            "tempo": round(self.tempo, 6),
            "matched": self.matched,
        }


class Follower:
    """Base: the output rule and the tempo anchors; subclasses implement :meth:`_locate`."""

    name = "base"

    def __init__(self, score: Score, tempo_model: str = "moving-average", recover: bool = True) -> None:
        if not score.notes:
            raise ValueError(f"{score.name}: the score part to follow has no notes")
        self.recover = recover
        self.score = score
        self.onsets = score.onsets
        self.times = score.onset_times
        self.tempo = TempoModel(tempo_model)
        self.reset()

    def reset(self) -> None:
        self.tempo.reset()
        self._anchored: dict[int, float] = {}  # onset index -> when it was first heard
        self._last_perf_s: float | None = None

    def _locate(self, event: NoteEvent) -> int:
        raise NotImplementedError

    def heard(self, score_s: float) -> bool:
        """Whether the onset at ``score_s`` has been heard (matched) already."""
        j = int(np.searchsorted(self.times, score_s + 1e-6, side="right")) - 1
        return j >= 0 and abs(self.times[j] - score_s) <= 0.025 and j in self._anchored

    def update(self, event: NoteEvent) -> Estimate:
        """Take one performed note-on (in time order) and return the estimate after it."""
        j = int(np.clip(self._locate(event), 0, len(self.onsets) - 1))
        matched = event.pitch in self.onsets[j].pitches
        if matched and self.recover and not self.tempo.continues(event.perf_s, float(self.times[j])):
            self._jumped(j, event.perf_s)
        if matched and j in self._anchored and event.perf_s - self._anchored[j] > CHORD_SPREAD_S:
            matched = False  # that onset was heard a while ago: this is an extra (repeated) note
        if matched:
            score_s = float(self.times[j])
            if j not in self._anchored:
                self._anchored[j] = event.perf_s
                self.tempo.add(event.perf_s, score_s)
        elif self.tempo.n_anchors:
            score_s = float(np.clip(self.tempo.score_at(event.perf_s), self.times[0], self.score.end_s))
        else:
            score_s = float(self.times[j])
        self._last_perf_s = event.perf_s
        return Estimate(event.perf_s, event.pitch, score_s, self.tempo.tempo, j, matched)

    def _jumped(self, j: int, perf_s: float) -> None:
        """The player jumped to onset ``j``: re-base the tempo there; the onsets from ``j`` on may be heard again."""
        self._anchored = {i: t for i, t in self._anchored.items() if i < j}
        self._anchored[j] = perf_s
        self.tempo.rebase(perf_s, float(self.times[j]))

    def follow(self, events: list[NoteEvent]) -> list[Estimate]:
        """Every estimate of a whole performance, each computed from the notes up to it only."""
        self.reset()
        return [self.update(e) for e in events]


def _score_note_array(score: Score) -> np.ndarray:
    """The score as parangonar wants it: one row per note, score seconds as beats (a chord shares its onset)."""
    times = score.onset_times
    idx = np.searchsorted(times, [n.onset_s for n in score.notes], side="right") - 1
    dtype = [
        ("onset_beat", "f4"),
        ("duration_beat", "f4"),
        ("onset_quarter", "f4"),
        ("duration_quarter", "f4"),
        ("pitch", "i4"),
        ("id", "U16"),
    ]
    rows = [
        (times[i], n.offset_s - n.onset_s, times[i], n.offset_s - n.onset_s, n.pitch, f"n{k}")
        for k, (i, n) in enumerate(zip(idx, score.notes, strict=True))
    ]
    return np.array(rows, dtype=dtype)


_PERF_DTYPE = [("onset_sec", "f4"), ("pitch", "i4"), ("id", "U16")]


class ParangonarOLTW(Follower):
    """parangonar's note-based OLTW (``oltw``) or tempo-aware T-OLTW (``toltw``), one note at a time."""

    WINDOW = 40  # onsets either side of the current position (parangonar's default)
    MAX_RUN = 10  # at most this many onsets forward per note (parangonar's default)

    def __init__(
        self, score: Score, tempo_model: str = "moving-average", timed: bool = False, recover: bool = True
    ) -> None:
        self.timed = timed
        self.name = "toltw" if timed else "oltw"
        super().__init__(score, tempo_model, recover)

    def reset(self) -> None:
        super().reset()
        pa = parangonar()
        sna = _score_note_array(self.score)
        if self.timed:
            self._matcher = pa.TOLTWMatcher(
                sna,
                tracker_type="SLT_OLTW",
                init_tempo=1.0,
                window_size=self.WINDOW,
                max_run_count=self.MAX_RUN,
            )
        else:
            self._matcher = pa.OLTWMatcher(
                sna, tracker_type="SL_OLTW", window_size=self.WINDOW, max_run_count=self.MAX_RUN
            )
        onsets = np.asarray(self._matcher.unique_onsets, dtype=np.float64)
        if len(onsets) != len(self.times):  # float32 rounding merged or split an onset: fail loudly
            raise RuntimeError(
                f"{self.score.name}: parangonar sees {len(onsets)} onsets, we see {len(self.times)}"
            )
        self._n = 0

    def _locate(self, event: NoteEvent) -> int:
        row = np.array([(event.perf_s, event.pitch, f"p{self._n}")], dtype=_PERF_DTYPE)[0]
        self._n += 1
        return int(self._matcher(row))


class HMMFollower(Follower):
    """Forward filtering over the score's onsets (see the module doc); the estimate is the most probable onset."""

    name = "hmm"
    P_HIT = 0.9  # the note's pitch is in the onset's pitch set
    P_NEAR = 0.05  # within two semitones of one of them (a wrong note)
    P_MISS = 0.03  # anything else (an extra note)
    SIGMA0_S = 0.04  # timing spread in score seconds, plus a share of the predicted advance:
    SIGMA_REL = 0.25  # the tempo can be this far off over one gap
    WIDE_WEIGHT = 0.01  # a wide component (rests, extra notes between onsets, tempo jumps): heavy tails
    WIDE0_S, WIDE_REL = 0.3, 0.5
    JUMP_FLOOR = 1e-6  # a little mass to any onset up to JUMP_AHEAD ahead, so a lost follower can recover
    JUMP_AHEAD = 16
    # With ``recover``: a move to any onset within JUMP_RANGE_S of score (back or ahead), this likely per note,
    # and JUMP_AFTER_PAUSE after a silence of PAUSE_S beyond the predicted next onset (a player restarting).
    JUMP_RANGE_S = 8.0
    JUMP_WEIGHT = 1e-3
    JUMP_AFTER_PAUSE = 0.05
    PAUSE_S = 0.3
    START_S = 2.0  # the performance starts within about this much of the score's start
    PRUNE = 1e-9

    def reset(self) -> None:
        super().reset()
        self._belief: np.ndarray | None = None
        self._last_match: tuple[int, float] | None = None  # (onset, perf time) of the last note that fit
        hit = np.zeros((len(self.onsets), 128), dtype=bool)
        for j, onset in enumerate(self.onsets):
            hit[j, sorted(onset.pitches)] = True
        near = np.zeros_like(hit)
        for d in (-2, -1, 1, 2):
            near |= np.roll(hit, d, axis=1)
        self._lik = np.where(hit, self.P_HIT, np.where(near, self.P_NEAR, self.P_MISS))  # (onsets, pitch)

    def _predict(self, dt: float, now: float) -> np.ndarray:
        """The belief moved forward by ``dt`` performance seconds (to ``now``) at the current tempo."""
        b = self._belief
        active = np.flatnonzero(b > self.PRUNE * b.max())
        delta = max(dt, 0.0) / self.tempo.slope  # predicted advance in score seconds
        sigma = self.SIGMA0_S + self.SIGMA_REL * delta
        wide = self.WIDE0_S + self.WIDE_REL * delta
        gap = self.times[None, :] - self.times[active, None]  # (active, M) score-time distance i -> j
        forward = gap >= -1e-9
        narrow_pdf = np.exp(-0.5 * ((gap - delta) / sigma) ** 2) / sigma
        wide_pdf = np.exp(-0.5 * ((gap - delta) / wide) ** 2) / wide
        trans = np.where(forward, (1 - self.WIDE_WEIGHT) * narrow_pdf + self.WIDE_WEIGHT * wide_pdf, 0.0)
        steps = np.arange(len(self.times))[None, :] - active[:, None]
        trans += self.JUMP_FLOOR * ((steps >= -1) & (steps <= self.JUMP_AHEAD))
        trans /= trans.sum(axis=1, keepdims=True)
        if self.recover:
            near = np.abs(gap) <= self.JUMP_RANGE_S
            w = self.JUMP_AFTER_PAUSE if self._paused(now) else self.JUMP_WEIGHT
            trans = (1 - w) * trans + w * near / near.sum(axis=1, keepdims=True)
        return b[active] @ trans

    def _paused(self, now: float) -> bool:
        """Whether the player has been silent (but for notes that fit nowhere) for PAUSE_S past the onset due
        after the last matched note."""
        if self._last_match is None:
            return False
        j, t = self._last_match
        due = self.times[min(j + 1, len(self.times) - 1)] - self.times[j]
        return now - t - due * self.tempo.slope > self.PAUSE_S

    def _locate(self, event: NoteEvent) -> int:
        if self._belief is None:
            prior = np.exp(-self.times / self.START_S)
        else:
            prior = self._predict(event.perf_s - self._last_perf_s, event.perf_s)
        post = prior * self._lik[:, event.pitch]
        self._belief = post / post.sum()
        j = int(np.argmax(self._belief))
        if event.pitch in self.onsets[j].pitches:
            self._last_match = (j, event.perf_s)
        return j


def make_follower(
    method: str, score: Score, tempo_model: str = "moving-average", recover: bool = True
) -> Follower:
    """A follower of ``score`` by ``method`` (one of :data:`METHODS`); ``recover``: find a player who jumps."""
    if method == "oltw":
        return ParangonarOLTW(score, tempo_model, timed=False, recover=recover)
    if method == "toltw":
        return ParangonarOLTW(score, tempo_model, timed=True, recover=recover)
    if method == "hmm":
        return HMMFollower(score, tempo_model, recover)
    raise ValueError(f"unknown follower method {method!r}; choose one of {', '.join(METHODS)}")
