"""Causality: the chords a system gives for bar k do not change when the melody stops after bar k (or after bar
k-1 for next-bar), nor when everything after that horizon is replaced; bar-by-bar streaming gives the same."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pianoverse.harmony.baselines import MostFrequent, TriadRule
from pianoverse.harmony.features import GIVEN_MELODY, N_FEATURES, NEXT_BAR, beat_steps, steps_for
from pianoverse.harmony.melody import Melody
from pianoverse.harmony.models import ChordModel, ChordModelConfig
from pianoverse.harmony.predictor import ChordPredictor, beat_chords

BARS, BEATS = 8, 4


def melody(seed: int = 0, bars: int = BARS) -> Melody:
    """A random melody in G major: eighths and quarters, one bar of 4/4 after another."""
    rng = np.random.default_rng(seed)
    notes, t = [], 0.0
    while t < bars * BEATS - 1e-9:
        d = float(rng.choice([0.5, 1.0]))
        notes.append((int(rng.integers(62, 80)), t, t + d))
        t += d
    n = bars * BEATS
    return Melody(np.asarray(notes, float), np.arange(n, dtype=float), np.ones(n), np.arange(n) // BEATS,
                  np.arange(n) % BEATS, BEATS, 7, "major")  # fmt: skip


def tiny_model(arch: str, protocol: str) -> ChordModel:
    torch.manual_seed(0)
    cfg = ChordModelConfig(arch=arch, protocol=protocol, hidden=16, lstm_layers=2, d_model=16, n_heads=2,
                           n_layers=1, context=12, dropout=0.0)  # fmt: skip
    model = ChordModel(cfg).eval()
    with torch.no_grad():  # large random weights: varied chords, so a leak would show
        for p in model.parameters():
            p.mul_(4.0)
    return model


def systems(protocol: str):
    yield ChordPredictor(tiny_model("lstm", protocol))
    yield ChordPredictor(tiny_model("transformer", protocol))
    yield TriadRule(protocol)
    yield MostFrequent(protocol)


def _chords(system, mel: Melody) -> list[tuple[int, int, int]]:
    return [(c.beat, c.full, c.degree) for c in beat_chords(system.predict(mel), mel)]


@pytest.mark.parametrize("protocol", [GIVEN_MELODY, NEXT_BAR])
def test_chords_of_bar_k_do_not_depend_on_the_melody_after_it(protocol):
    full = melody(0)
    for system in systems(protocol):
        whole = _chords(system, full)
        assert len({c[1] for c in whole}) > 1 or isinstance(system, MostFrequent)
        for k in (1, 3, 6):
            stopped = full.truncated(k)
            part = _chords(system, stopped)
            assert part == whole[: stopped.n_beats], (system.name, k)
            # Everything after the horizon replaced by another melody: the same chords up to bar k.
            other = melody(1)
            horizon = k if protocol == GIVEN_MELODY else k - 1
            keep = full.notes[:, 1] < horizon * BEATS
            swapped = Melody(np.concatenate([full.notes[keep], other.notes[other.notes[:, 1] >= horizon * BEATS]]),
                             full.beat_onset_q, full.beat_dur_q, full.beat_bar, full.beat_pos, BEATS, 7, "major")  # fmt: skip
            assert _chords(system, swapped)[: k * BEATS] == whole[: k * BEATS], (system.name, k)


@pytest.mark.parametrize("protocol", [GIVEN_MELODY, NEXT_BAR])
def test_bar_by_bar_streaming_gives_the_whole_piece_chords(protocol):
    full = melody(2)
    for arch in ("lstm", "transformer"):
        predictor = ChordPredictor(tiny_model(arch, protocol))
        whole = [(c.beat, c.full) for c in beat_chords(predictor.predict(full), full)]
        stream = predictor.stream(full)
        bars = [(c.beat, c.full) for b in range(BARS) for c in stream.predict_bar(b)]
        assert bars == whole
        # The next-bar model may be asked bar k before a note of bar k is known.
        if protocol == NEXT_BAR:
            stream = predictor.stream(full.truncated(3))
            early = [(c.beat, c.full) for b in range(3) for c in stream.predict_bar(b)]
            assert early == whole[: 3 * BEATS]


def test_features_stop_at_the_horizon():
    full = melody(3)
    beats = beat_steps(full)
    assert beats.features.shape == (BARS * BEATS, N_FEATURES)
    cut = beat_steps(full.truncated(2))
    assert np.array_equal(cut.features, beats.features[: 2 * BEATS])
    bars = steps_for(NEXT_BAR, full)
    assert bars.features.shape[0] == BARS and not bars.features[0, :39].any()  # step 0: the start token
    assert np.array_equal(steps_for(NEXT_BAR, full.truncated(4)).features, bars.features[:4])


def test_the_transformer_window_slides_over_a_long_melody():
    mel = melody(4, bars=12)  # 48 beats, over the tiny model's 12-step context
    predictor = ChordPredictor(tiny_model("transformer", GIVEN_MELODY))
    pred = predictor.predict(mel)
    assert len(pred.full) == mel.n_beats


def test_bars_are_streamed_in_order():
    full = melody(5)
    stream = ChordPredictor(tiny_model("lstm", GIVEN_MELODY)).stream(full)
    first = stream.predict_bar(0)
    assert stream.predict_bar(0) == first  # asked again: the same chords, nothing decoded twice
    with pytest.raises(ValueError, match="in order"):
        stream.predict_bar(2)
    assert [c.bar for c in stream.predict_bar(1)] == [1] * BEATS
