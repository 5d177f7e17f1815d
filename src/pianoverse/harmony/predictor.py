"""Chords from a melody, causally: a trained model decoded step by step, whole pieces or bar by bar.

Every system (a model here, a baseline in :mod:`pianoverse.harmony.baselines`) answers ``predict(melody)`` with
a :class:`Prediction`: one chord per step of its protocol (:mod:`pianoverse.harmony.features`). A model runs
free: the previous-chord token it reads at step t is its own choice at step t-1, never the composer's, so what
it outputs for the first k bars depends on those bars only; :meth:`ChordPredictor.stream` gives the same
chords bar by bar for a live duet (:meth:`BarStream.predict_bar`), decoding only the steps not yet decoded.

:func:`beat_chords` spreads a prediction over the beats with the keystrokes the robot plays: for
``given-melody`` a chord is struck where it changes and on every downbeat; for ``next-bar`` the bar's chord is
struck as often as the predicted keystroke count, evenly through the bar (Wang et al.'s chord + keystrokes).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from pianoverse.harmony.features import NEXT_BAR, START, Steps, bar_rows, beat_steps, steps_for
from pianoverse.harmony.melody import Melody


@dataclass
class Prediction:
    """Per step: ``full`` / ``degree`` class, ``rhythm`` (beats the chord lasts, keystrokes in its bar), and
    ``beats``, the first beat each step covers."""

    protocol: str
    full: np.ndarray
    degree: np.ndarray
    rhythm: np.ndarray
    beats: np.ndarray


@dataclass(frozen=True)
class BeatChord:
    """The chord on one beat: its classes, whether the robot strikes it there, and for how many beats."""

    beat: int
    bar: int
    full: int
    degree: int
    strike: bool
    hold_beats: int


class ChordSystem(Protocol):
    name: str
    protocol: str

    def predict(self, melody: Melody) -> Prediction: ...


class CausalDecoder:
    """Feeds one step at a time to a model, its own previous chord as the next step's chord token."""

    def __init__(self, model: Any) -> None:
        import torch

        self.model = model.eval()
        self.torch = torch
        self.rows: list[np.ndarray] = []
        self.tokens: list[int] = []  # previous-chord token of each step
        self.state: Any = None

    def step(self, row: np.ndarray) -> tuple[int, int, np.ndarray]:
        """The (full, degree, rhythm) of the next step from its feature row."""
        torch = self.torch
        prev = START if not self.rows else self._last_full
        self.rows.append(np.asarray(row, np.float32))
        self.tokens.append(prev)
        cfg = self.model.config
        with torch.inference_mode():
            if cfg.arch == "lstm":
                x = torch.from_numpy(self.rows[-1][None, None])
                full, degree, rhythm, self.state = self.model(x, None, self.state)
            else:
                lo = max(0, len(self.rows) - cfg.context)
                x = torch.from_numpy(np.stack(self.rows[lo:])[None])
                p = torch.tensor(self.tokens[lo:], dtype=torch.long)[None]
                full, degree, rhythm, _ = self.model(x, p)
        self._last_full = int(full[0, -1].argmax())
        return self._last_full, int(degree[0, -1].argmax()), rhythm[0, -1].numpy().astype(np.float32)

    def steps(self, rows: np.ndarray) -> list[tuple[int, int, np.ndarray]]:
        """:meth:`step` over several rows; the LSTM takes them in one call (it reads no chord token)."""
        if self.model.config.arch != "lstm" or len(rows) == 0:
            return [self.step(r) for r in rows]
        torch = self.torch
        with torch.inference_mode():
            x = torch.from_numpy(np.asarray(rows, np.float32)[None])
            full, degree, rhythm, self.state = self.model(x, None, self.state)
        self.rows.extend(np.asarray(rows, np.float32))
        f, d, r = full[0].argmax(-1).tolist(), degree[0].argmax(-1).tolist(), rhythm[0].numpy()
        self._last_full = f[-1]
        return [(f[i], d[i], r[i].astype(np.float32)) for i in range(len(f))]


class ChordPredictor:
    """A trained :class:`pianoverse.harmony.models.ChordModel` as a chord system."""

    def __init__(self, model: Any, name: str | None = None) -> None:
        self.model = model.eval()
        self.protocol = model.config.protocol
        self.name = name or model.config.arch

    def predict(self, melody: Melody) -> Prediction:
        """Free-running chords for a whole melody (the same as bar-by-bar streaming)."""
        steps = steps_for(self.protocol, melody)
        return self.decode(steps)

    def decode(self, steps: Steps) -> Prediction:
        return _stack(self.protocol, CausalDecoder(self.model).steps(steps.features), steps.beats)

    def stream(self, melody: Melody) -> BarStream:
        """A bar-by-bar predictor over ``melody`` (the score, or the melody as performed so far)."""
        return BarStream(self, melody)


def _stack(protocol: str, outs: list[tuple[int, int, np.ndarray]], beats: np.ndarray) -> Prediction:
    full = np.asarray([o[0] for o in outs], np.int64)
    degree = np.asarray([o[1] for o in outs], np.int64)
    rhythm = np.stack([o[2] for o in outs]) if outs else np.zeros((0, 2), np.float32)
    return Prediction(protocol, full, degree, rhythm, np.asarray(beats, np.int64))


class BarStream:
    """Causal bar-by-bar chords for a duet: ``predict_bar(k)`` reads the melody only up to its horizon
    (``next-bar``: the end of bar k-1; ``given-melody``: the end of bar k), only the bars it needs (so a bar costs
    the same late in a long piece), and decodes only the new steps."""

    def __init__(self, predictor: ChordPredictor, melody: Melody) -> None:
        self.predictor = predictor
        self.melody = melody
        self.decoder = CausalDecoder(predictor.model)
        self.done: dict[int, list[BeatChord]] = {}

    def predict_bar(self, bar: int, melody: Melody | None = None) -> list[BeatChord]:
        """The chords of bar ``bar``. Bars are asked in order from 0 (asking one again returns the same chords);
        ``melody`` replaces the one known so far (it must hold the bar's beats)."""
        if bar in self.done:
            return self.done[bar]
        if bar != len(self.done):
            raise ValueError(f"bar {bar} asked before bar {len(self.done)}: bars are predicted in order")
        if melody is not None:
            self.melody = melody
        protocol = self.predictor.protocol
        beats = self.melody.bar_beats(bar)
        if protocol == NEXT_BAR:  # step k reads bar k-1 only; the beat grid of bar k is the score's
            outs = self.decoder.steps(bar_rows(self.melody.window(max(bar - 1, 0), bar), [bar]))
            outs = outs * len(beats)
        else:
            outs = self.decoder.steps(beat_steps(self.melody.window(bar, bar)).features)
        full = np.asarray([o[0] for o in outs], np.int64)
        degree = np.asarray([o[1] for o in outs], np.int64)
        self.done[bar] = bar_chords(protocol, beats, bar, full, degree, float(outs[0][2][1]))
        return self.done[bar]


def bar_chords(protocol: str, beats: np.ndarray, bar: int, full: np.ndarray, degree: np.ndarray,
               keystrokes: float) -> list[BeatChord]:  # fmt: skip
    """The chords on the beats of one bar, with strikes and holds (see the module doc)."""
    n = len(beats)
    strike = np.zeros(n, bool)
    if protocol == NEXT_BAR:
        k = int(np.clip(np.rint(keystrokes), 1, n))
        strike[(np.arange(k) * n) // k] = True
    else:
        strike[0] = True
        strike[1:] = full[1:] != full[:-1]
    hold = np.ones(n, np.int64)
    for j in range(n - 2, -1, -1):
        if not strike[j + 1]:
            hold[j] = hold[j + 1] + 1
    return [BeatChord(int(beats[j]), bar, int(full[j]), int(degree[j]), bool(strike[j]),
                      int(hold[j]) if strike[j] else 0) for j in range(n)]  # fmt: skip


def beat_chords(pred: Prediction, melody: Melody) -> list[BeatChord]:
    """The prediction spread over the beats it covers, bar by bar, with strikes and holds."""
    out: list[BeatChord] = []
    covered = min(len(pred.full), melody.n_beats)  # given-melody: one step per beat, from beat 0
    for bar in range(melody.n_bars):
        beats = melody.bar_beats(bar)
        if pred.protocol == NEXT_BAR:
            if bar >= len(pred.full):
                break
            out += bar_chords(NEXT_BAR, beats, bar, np.full(len(beats), pred.full[bar]),
                              np.full(len(beats), pred.degree[bar]), float(pred.rhythm[bar, 1]))  # fmt: skip
        else:
            beats = beats[beats < covered]
            if len(beats) == 0:
                break
            out += bar_chords(pred.protocol, beats, bar, pred.full[beats], pred.degree[beats], 0.0)
    return out
