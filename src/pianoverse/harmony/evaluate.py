"""Scoring chord systems on held-out pieces: step accuracy, and the generated harmony against the composer's.

* :func:`score`: over the steps of the system's protocol that carry a label, the share whose predicted 7-class
  chord (``acc7``) and full-vocabulary chord (``acc_full``) match the composer's; the mean squared error of the
  predicted duration (beats), and the share of bars whose keystroke count is right (rounded).
* :func:`harmony_agreement`: the system harmonises each piece as ``pianoverse harmonize`` would; per beat with a
  label, its chord against the composer's (7-class and full), and the share of beats where a voiced note and a
  melody note sound together a semitone apart, modulo the octave (a minor second, a major seventh or a minor
  ninth: interval class 1).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from pianoverse.harmony.corpus import Piece
from pianoverse.harmony.features import Steps, steps_for
from pianoverse.harmony.harmonize import melody_notes, voice_chords
from pianoverse.harmony.melody import Melody
from pianoverse.harmony.predictor import ChordSystem, Prediction, beat_chords
from pianoverse.music.notes import Note


def score_steps(system: ChordSystem, pieces: Sequence[Piece], steps: Sequence[Steps]) -> dict[str, Any]:
    """Accuracy of ``system`` over the labelled steps (``steps`` = the pieces' steps in its protocol)."""
    hit7 = hit_full = n = 0
    sq, n_rhythm, strikes_ok = 0.0, 0, 0
    for p, s in zip(pieces, steps, strict=True):
        pred = system.predict(p.melody)
        ok = s.full >= 0
        hit7 += int((pred.degree[ok] == s.degree[ok]).sum())
        hit_full += int((pred.full[ok] == s.full[ok]).sum())
        n += int(ok.sum())
        sq += float(((pred.rhythm[ok, 0] - s.rhythm[ok, 0]) ** 2).sum())
        strikes_ok += int((np.rint(pred.rhythm[ok, 1]) == s.rhythm[ok, 1]).sum())
        n_rhythm += int(ok.sum())
    d = max(n, 1)
    return {"acc7": hit7 / d, "acc_full": hit_full / d, "n": n, "duration_mse": sq / max(n_rhythm, 1),
            "strikes_acc": strikes_ok / max(n_rhythm, 1)}  # fmt: skip


def score(system: ChordSystem, pieces: Sequence[Piece]) -> dict[str, Any]:
    """:func:`score_steps` with the steps computed here."""
    return score_steps(system, pieces, [steps_for(system.protocol, p.melody, p.chord_full, p.chord_degree)
                                        for p in pieces])  # fmt: skip


def clash_beats(melody: Melody, harmony: Sequence[Note]) -> np.ndarray:
    """Per beat: whether a harmony note and a melody note sound together in it a semitone apart (mod 12)."""
    mel = melody_notes(melody)
    starts = melody.seconds(melody.beat_onset_q)
    ends = melody.seconds(melody.beat_onset_q + melody.beat_dur_q)
    out = np.zeros(melody.n_beats, bool)
    if not harmony or not mel:
        return out
    h = np.asarray([(n.pitch, n.onset_s, n.offset_s) for n in harmony], float)
    m = np.asarray([(n.pitch, n.onset_s, n.offset_s) for n in mel], float)
    semitone = np.isin((h[:, None, 0] - m[None, :, 0]) % 12, (1, 11))  # (H, M)
    lo = np.maximum(h[:, None, 1], m[None, :, 1])
    hi = np.minimum(h[:, None, 2], m[None, :, 2])
    for j in range(melody.n_beats):
        a, b = np.maximum(lo, starts[j]), np.minimum(hi, ends[j])
        out[j] = bool((semitone & (b - a > 1e-6)).any())
    return out


def harmony_agreement(system: ChordSystem | None, pieces: Sequence[Piece], style: str = "block",
                      composer_protocol: str = "given-melody") -> dict[str, Any]:  # fmt: skip
    """The harmony ``system`` generates against the composer's, beat by beat (``None``: the composer's own
    chords, voiced the same way, as the reference for the clash share)."""
    from pianoverse.harmony.baselines import composer_prediction

    agree7 = agree_full = labelled = clashes = beats = 0
    for p in pieces:
        pred: Prediction = (composer_prediction(p, composer_protocol) if system is None
                            else system.predict(p.melody))  # fmt: skip
        chords = beat_chords(pred, p.melody)
        full = np.asarray([c.full for c in chords])
        degree = np.asarray([c.degree for c in chords])
        ok = p.chord_full[: len(chords)] >= 0
        agree_full += int((full[ok] == p.chord_full[: len(chords)][ok]).sum())
        agree7 += int((degree[ok] == p.chord_degree[: len(chords)][ok]).sum())
        labelled += int(ok.sum())
        events = voice_chords(p.melody, chords, style)
        clashes += int(clash_beats(p.melody, [n for e in events for n in e.notes]).sum())
        beats += p.melody.n_beats
    return {"agree7": agree7 / max(labelled, 1), "agree_full": agree_full / max(labelled, 1),
            "clash_share": clashes / max(beats, 1), "beats": beats}  # fmt: skip
