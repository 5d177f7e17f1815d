"""Prediction + voicing time per bar on one core, as the duet's live path runs it, beside baselines measured in
the same run.

For each system, the held-out chorales are played bar by bar: ``BarStream.predict_bar(k)`` (the causal chords of
bar k, decoding only the new steps) and ``BarVoicer.voice`` (its voicings). The table gives the median,
90th and 99th percentile time per bar (on a shared machine the tail measures the scheduler: the bare forward
pass shows how much). Beside them, in the same run: the triad rule through the same path (its prediction is
recomputed over the melody so far, as the rule has no state), and a plain forward pass of each model over one
step of input (the LSTM one step with its state, the Transformer over a full context window): the least a model
can cost. The models are the study's (``--models``, seed 0, augmented) where trained, else fresh ones of the
default size (an untrained model changes chord on every beat, so it voices more chords than a trained one). The
goal: at most 5 ms a bar, so the live path never waits on the model.

    python benchmarks/harmony.py [--pieces 20] [--repeat 8]

``--repeat`` also plays a long melody (a chorale repeated) to show the per-bar time does not grow with length.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np
import torch

from pianoverse.harmony import corpus as hc
from pianoverse.harmony.baselines import TriadRule
from pianoverse.harmony.features import GIVEN_MELODY, N_FEATURES, NEXT_BAR, START
from pianoverse.harmony.harmonize import BarVoicer
from pianoverse.harmony.melody import Melody
from pianoverse.harmony.models import ChordModel, ChordModelConfig
from pianoverse.harmony.predictor import ChordPredictor, beat_chords

GOAL_MS = 5.0


def repeated(mel: Melody, times: int) -> Melody:
    """The melody played ``times`` times in a row (a long piece of the same texture)."""
    span = float(mel.beat_onset_q[-1] + mel.beat_dur_q[-1])
    notes = np.concatenate([mel.notes + np.asarray([0.0, k * span, k * span]) for k in range(times)])
    cat = lambda a, shift: np.concatenate([a + k * shift for k in range(times)])  # noqa: E731
    return Melody(notes, cat(mel.beat_onset_q, span), np.tile(mel.beat_dur_q, times), cat(mel.beat_bar, mel.n_bars),
                  np.tile(mel.beat_pos, times), mel.beats_per_bar, mel.tonic, mel.mode, mel.tempo, mel.title)  # fmt: skip


def time_stream(predictor: ChordPredictor, melodies: list[Melody]) -> list[float]:
    """ms per bar of predict_bar + voicing over each melody, bar by bar."""
    out = []
    for mel in melodies:
        stream, voicer = predictor.stream(mel), BarVoicer()
        for bar in range(mel.n_bars):
            t = time.perf_counter()
            voicer.voice(mel, stream.predict_bar(bar))
            out.append((time.perf_counter() - t) * 1e3)
    return out


def time_rule(rule: TriadRule, melodies: list[Melody]) -> list[float]:
    """ms per bar of the rule over the melody so far + voicing the bar."""
    out = []
    for mel in melodies:
        voicer = BarVoicer()
        for bar in range(mel.n_bars):
            t = time.perf_counter()
            known = mel.truncated(bar + 1)
            chords = [c for c in beat_chords(rule.predict(known), known) if c.bar == bar]
            voicer.voice(mel, chords)
            out.append((time.perf_counter() - t) * 1e3)
    return out


def time_forward(model: ChordModel, n: int = 300) -> list[float]:
    """ms of one bare forward pass: one LSTM step with state, or a Transformer over a full context."""
    t_len = 1 if model.config.arch == "lstm" else model.config.context
    x = torch.randn(1, t_len, N_FEATURES)
    x[..., -13:-1] = 0.0
    x[..., -13] = 1.0
    prev = torch.full((1, t_len), START, dtype=torch.long)
    out, state = [], None
    with torch.inference_mode():
        for _ in range(n):
            t = time.perf_counter()
            *_, new_state = model(x, prev, state)
            out.append((time.perf_counter() - t) * 1e3)
            state = new_state if model.config.arch == "lstm" else None
    return out


def row(name: str, ms: list[float]) -> str:
    a = np.asarray(ms)
    ok = "yes" if np.median(a) <= GOAL_MS else "no"
    p90, p99 = np.percentile(a, 90), np.percentile(a, 99)
    return f"| {name} | {np.median(a):.2f} | {p90:.2f} | {p99:.2f} | {len(a)} | {ok} |"


def load_model(models: Path | None, protocol: str, arch: str) -> tuple[ChordModel, str]:
    """The study's seed-0 augmented model from ``models`` if there, else a fresh one of the default size."""
    folder = models / f"{protocol}-{arch}-aug-s0" if models is not None else None
    if folder is not None and (folder / "config.json").is_file():
        return ChordModel.from_pretrained(folder), "trained"
    return ChordModel(ChordModelConfig(arch=arch, protocol=protocol)).eval(), "untrained"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pieces", type=int, default=20, help="held-out chorales to play")
    ap.add_argument(
        "--repeat", type=int, default=8, help="also a melody of one chorale played this many times"
    )
    ap.add_argument(
        "--models", type=Path, default=Path("runs/harmony"), help="the study's models, if trained"
    )
    args = ap.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    test = hc.by_split(hc.load_chorales(), hc.TEST)[: args.pieces]
    melodies = [p.melody for p in test]
    long = [repeated(melodies[0], args.repeat)] if args.repeat > 1 else []
    lines = [
        "| system (one core) | median ms / bar | p90 | p99 | bars | median within 5 ms |",
        "|---|---|---|---|---|---|",
    ]
    for protocol in (GIVEN_MELODY, NEXT_BAR):
        time_rule(TriadRule(protocol), melodies[:1])  # warm-up (the first call imports music21)
        lines.append(row(f"triad rule, {protocol} (baseline)", time_rule(TriadRule(protocol), melodies)))
        for arch in ("lstm", "transformer"):
            model, kind = load_model(args.models, protocol, arch)
            predictor = ChordPredictor(model)
            time_stream(predictor, melodies[:1])  # warm-up
            lines.append(
                row(f"{arch} ({kind}), {protocol}: predict_bar + voicing", time_stream(predictor, melodies))
            )
            if long:
                lines.append(
                    row(
                        f"{arch} ({kind}), {protocol}, {long[0].n_bars}-bar melody",
                        time_stream(predictor, long),
                    )
                )
            lines.append(row(f"{arch}: one bare forward pass (baseline)", time_forward(model)))
    print(f"{len(melodies)} held-out chorales, {sum(m.n_bars for m in melodies)} bars; torch {torch.__version__}, "
          f"1 thread; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")  # fmt: skip
    print("\n".join(lines))


if __name__ == "__main__":
    main()
