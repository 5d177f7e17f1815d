"""The harmony study: chord accuracy on held-out chorale tunes, and the generated harmony against Bach's.

Prints one markdown document (docs/results/harmony.md is this script's output, see run.sh):

1. chord accuracy on the held-out tunes under both protocols (pianoverse.harmony.features): 7 triad classes
   (Wang et al.'s protocol) and the full vocabulary, for the LSTM and the Transformer, each over the seeds given
   (mean and min-max), with and without transposition augmentation, beside the two baselines;
2. the generated harmony against the composer's, beat by beat, and the share of beats where the voicing clashes
   with the melody by a semitone (modulo the octave), with Bach's own chords voiced the same way as reference.

Every trained model is saved under --out (config.json with its held-out scores, model.safetensors), and a run
already there is loaded instead of trained again, so an interrupted study resumes.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

import numpy as np

from pianoverse.atomic import atomic_write_json
from pianoverse.harmony import corpus as hc
from pianoverse.harmony.baselines import MostFrequent, TriadRule
from pianoverse.harmony.evaluate import harmony_agreement, score
from pianoverse.harmony.features import GIVEN_MELODY, NEXT_BAR
from pianoverse.harmony.models import ChordModel, ChordModelConfig
from pianoverse.harmony.predictor import ChordPredictor
from pianoverse.harmony.train import TrainConfig, train_model

WANG_ACC7_GOAL = (
    0.90  # the 7-class goal checked here; Wang, Zhang & Iida (T-RO 2024) report 92.87% on their own data
)
ARCH_NAMES = {"lstm": "LSTM (2 x 80)", "transformer": "Transformer"}


def run_one(out: Path, protocol: str, arch: str, augment: bool, seed: int, steps: int, data: dict,
            baselines: list[dict]) -> tuple[ChordModel, dict]:  # fmt: skip
    """Train (or load) one model and score it on the held-out tunes; returns the model and its scores."""
    folder = out / f"{protocol}-{arch}-{'aug' if augment else 'noaug'}-s{seed}"
    if (folder / "config.json").is_file():
        model = ChordModel.from_pretrained(folder)
        return model, model.config.eval["self"]
    cfg = ChordModelConfig(arch=arch, protocol=protocol)
    log = lambda m: print(f"  [{folder.name}] {m}", file=sys.stderr)  # noqa: E731
    model = train_model(
        cfg, data["train"], data["val"], TrainConfig(steps=steps, seed=seed, augment=augment), log
    )
    res = score(ChordPredictor(model), data["test"])
    cfg.eval = {"split": "test", "self": res, "rows": [
        {"system": f"this model ({arch}, seed {seed})", **res}, *baselines]}  # fmt: skip
    model.save_pretrained(folder)
    return model, res


def fmt(values: list[float]) -> str:
    """``mean (min-max)`` of the seeds, or the one value."""
    if len(values) == 1:
        return f"{values[0]:.3f}"
    return f"{np.mean(values):.3f} ({min(values):.3f}-{max(values):.3f})"


def accuracy_table(results: dict, base: dict, protocols: list[str]) -> list[str]:
    lines = ["| protocol | system | augmentation | 7-class accuracy | full-vocabulary accuracy | duration MSE (beats²) "
             "| keystroke count right |", "|---|---|---|---|---|---|---|"]  # fmt: skip
    for protocol in protocols:
        for name, r in base[protocol].items():
            lines.append(f"| {protocol} | {name} | - | {r['acc7']:.3f} | {r['acc_full']:.3f} | "
                         f"{r['duration_mse']:.3f} | {r['strikes_acc']:.3f} |")  # fmt: skip
        for (p, arch, aug), runs in results.items():
            if p != protocol:
                continue
            acc7, full, mse, keys = (
                fmt([r[k] for r in runs]) for k in ("acc7", "acc_full", "duration_mse", "strikes_acc")
            )
            lines.append(f"| {protocol} | {ARCH_NAMES[arch]} | {'12 keys' if aug else 'none'} | {acc7} | {full} | "
                         f"{mse} | {keys} |")  # fmt: skip
    return lines


def goal_lines(results: dict, base: dict, protocols: list[str]) -> list[str]:
    """Per protocol and model: its margin over the better baseline against the seeds' spread (max - min)."""
    out = []
    for (p, arch, aug), runs in results.items():
        if p not in protocols:
            continue
        for key, label in (("acc7", "7-class"), ("acc_full", "full")):
            vals = [r[key] for r in runs]
            best = max(b[key] for b in base[p].values())
            margin, spread = float(np.mean(vals)) - best, max(vals) - min(vals)
            verdict = "beats both baselines by more than the spread" if margin > spread else "does not"
            out.append(f"- {p}, {ARCH_NAMES[arch]}, {'augmented' if aug else 'not augmented'}, {label}: "
                       f"{margin:+.3f} over the better baseline, spread {spread:.3f}: {verdict}")  # fmt: skip
    for p in protocols:
        best = max(
            (float(np.mean([r["acc7"] for r in runs])), arch)
            for (q, arch, _), runs in results.items()
            if q == p
        )
        verdict = "reached" if best[0] >= WANG_ACC7_GOAL else "not reached"
        out.append(f"- {p}: best 7-class accuracy {best[0]:.3f} ({ARCH_NAMES[best[1]]}) against the goal of "
                   f"{WANG_ACC7_GOAL:.2f} (Wang et al.: 0.9287 on their data): {verdict}")  # fmt: skip
    return out


def agreement_table(data: dict, systems: list[tuple[str, object | None]]) -> list[str]:
    lines = ["| system | beats agreeing with Bach (7-class) | (full vocabulary) | beats with a semitone clash |",
             "|---|---|---|---|"]  # fmt: skip
    for name, system in systems:
        r = harmony_agreement(system, data["test"])
        lines.append(f"| {name} | {r['agree7']:.3f} | {r['agree_full']:.3f} | {r['clash_share']:.3f} |")
    return lines


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("runs/harmony"), help="where the trained models go")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--steps", type=int, default=600, help="training updates per model")
    ap.add_argument("--protocols", nargs="+", default=[GIVEN_MELODY, NEXT_BAR])
    ap.add_argument("--archs", nargs="+", default=["lstm", "transformer"])
    ap.add_argument("--pieces", type=int, default=0, help="use only this many pieces per split (a smoke run)")
    args = ap.parse_args(argv)
    t0 = time.time()
    pieces = hc.load_chorales()
    data = {s: hc.by_split(pieces, s) for s in (hc.TRAIN, hc.VAL, hc.TEST)}
    if args.pieces:
        data = {s: v[: args.pieces] for s, v in data.items()}
    base, results, models = {}, {}, {}
    for protocol in args.protocols:
        systems = {
            "most frequent chord": MostFrequent(protocol).fit(data["train"]),
            "triad rule": TriadRule(protocol),
        }
        base[protocol] = {name: score(s, data["test"]) for name, s in systems.items()}
        rows = [{"system": n, **r} for n, r in base[protocol].items()]
        for arch in args.archs:
            for augment in (False, True):
                for seed in args.seeds:
                    model, res = run_one(args.out, protocol, arch, augment, seed, args.steps, data, rows)
                    results.setdefault((protocol, arch, augment), []).append(res)
                    if seed == args.seeds[0] and augment:
                        models[(protocol, arch)] = model
    summary = hc.summary(pieces)
    cmd = "python experiments/harmony/harmony.py " + shlex.join(argv if argv is not None else sys.argv[1:])
    doc = ["# Harmony: chord models on held-out Bach chorale tunes", "",
           f"Printed by `{cmd.strip()}` (driver: `experiments/harmony/run.sh`), one CPU thread per model.", "",
           f"Data: {summary['pieces']} chorales of the music21 corpus ({summary['tunes']} tunes, "
           f"{summary['beats']} beats, {summary['labelled_share']:.1%} labelled), split by tune: "
           f"{len(data['train'])} train / {len(data['val'])} validation / {len(data['test'])} held-out pieces. "
           f"The key is the whole score's (`analyze('key')`); estimated from the melody alone it matches in "
           f"{summary['melody_key_matches_score_key']:.1%} of the pieces.", "",
           "## Chord accuracy on the held-out tunes", "",
           f"Models over seeds {', '.join(map(str, args.seeds))}: mean (min-max); {args.steps} updates of 32 "
           "pieces each, the validation tunes picking the checkpoint. Chords chosen by each system itself "
           "(free running). `given-melody`: per beat, the melody's score up to the end of the beat and the rest "
           "of its bar; `next-bar` (Wang et al.): per bar, the melody up to the end of the bar before. Duration: "
           "beats the chord lasts from the step (regression); keystrokes: chord onsets in the bar, rounded. The "
           "features count pitch classes from the tonic and the models answer in the key, so the augmentation "
           "(12 transpositions of every training tune) changes only the register the models see.", "",
           *accuracy_table(results, base, args.protocols), "", *goal_lines(results, base, args.protocols), "",
           "## The generated harmony against Bach's (held-out tunes, block chords)", "",
           "Per beat with a label: the chord each system plays there against the composer's; a clash is a voiced "
           "note sounding with a melody note a semitone away, modulo the octave. Models: seed "
           f"{args.seeds[0]}, augmented.", "",
           *agreement_table(data, [("Bach's chords (our voicing)", None),
                                   ("triad rule (given-melody)", TriadRule(GIVEN_MELODY)),
                                   *[(f"{ARCH_NAMES[a]} ({p})", ChordPredictor(m)) for (p, a), m in models.items()]]),
           "", f"Total time {time.time() - t0:.0f} s."]  # fmt: skip
    print("\n".join(doc))
    atomic_write_json(args.out / "results.json", {f"{p}|{a}|{g}": r for (p, a, g), r in results.items()})


if __name__ == "__main__":
    main()
