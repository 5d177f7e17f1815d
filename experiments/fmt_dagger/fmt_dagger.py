"""DAgger with the FMT as the student: does labelling the FMT's own states lift its F1?

The rounds are :func:`pianoverse.train.dagger.run_rounds` (what ``pianoverse demo``'s ``dagger`` stage runs):
the FMT plays ``--episodes`` episodes per song, the IK labels what it visited, and it is fine-tuned ``--steps``
steps on half dataset, half relabelled windows. After each round this script evaluates the checkpoint with
``pianoverse eval``'s function on the same songs and episode seeds (``--eval-episodes`` per song).

``--episodes 0`` is the control: the same fine-tuning steps on the dataset alone. Prints one line per round and
writes ``OUT/results.json``; each round's checkpoint is ``OUT/round<k>`` (a LeRobot ``pretrained_model`` dir),
its evaluation ``OUT/eval_round<k>``.

    .venv/bin/python experiments/fmt_dagger/fmt_dagger.py --policy runs/demo/fmt/checkpoints/last/pretrained_model \\
        --dataset runs/demo/rp1m-plus-plus-tiny --out runs/fmt_dagger

``experiments/fmt_dagger/run.sh`` runs it for three seeds, with and without relabelling; the figures are in
``docs/results/fmt_dagger.md``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from pianoverse.eval.evaluate import evaluate
from pianoverse.train.dagger import run_rounds

CARD_SONGS = "seg-2958ea084375,seg-027d184bd438,seg-b1af9512e2ff"  # the tiny card's 3 songs (in-distribution)


def evaluate_f1(policy_dir: Path, out: Path, songs: str, episodes: int, max_steps: int) -> list[float]:
    """Per-song F1 of ``pianoverse eval``'s function, written to ``out``. torch's random state is forked around it,
    so the rounds draw the same fine-tuning batches with or without these evaluations (as the demo runs them)."""
    with torch.random.fork_rng():
        info = evaluate(
            str(policy_dir), [("in", s) for s in songs.split(",")], out, episodes=episodes,
            max_steps=max_steps, report=False,
        )  # fmt: skip
    return [float(t["metrics"]["f1_mean"]) for t in info["per_task"]]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--policy", type=Path, required=True, help="FMT pretrained_model dir (the student's start)"
    )
    ap.add_argument("--dataset", type=Path, required=True, help="its LeRobot training dataset dir")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--songs", default=CARD_SONGS, help="task ids, comma-separated")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--steps", type=int, default=500, help="fine-tuning steps per round")
    ap.add_argument(
        "--episodes", type=int, default=2, help="relabelled episodes per song per round (0: control)"
    )
    ap.add_argument("--batch-size", type=int, default=64)
    ap.add_argument("--max-steps", type=int, default=200, help="episode length (rollouts and eval)")
    ap.add_argument("--eval-episodes", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=1, help="rollout processes (the same episodes as one)")
    args = ap.parse_args()

    start = evaluate_f1(args.policy, args.out / "eval_start", args.songs, args.eval_episodes, args.max_steps)
    results: list[dict[str, Any]] = [{"round": -1, "f1": float(np.mean(start)), "per_song": start}]
    print(f"start: F1 {np.mean(start):.3f} per song {[round(x, 3) for x in start]}", flush=True)
    clock = [time.perf_counter()]

    def on_round(r: int, stats: dict[str, Any], checkpoint: Path) -> None:
        wall = time.perf_counter() - clock[0]
        f1 = evaluate_f1(
            checkpoint, args.out / f"eval_round{r}", args.songs, args.eval_episodes, args.max_steps
        )
        row = {"round": r, **stats, "round_s": round(wall, 1), "f1": float(np.mean(f1)), "per_song": f1}
        results.append(row)
        print(
            f"round {r}: {stats['relabelled_frames']} relabelled frames, rollouts + training {wall:.0f} s, "
            f"loss {stats['loss']:.4f}, F1 {row['f1']:.3f} per song {[round(x, 3) for x in f1]}",
            flush=True,
        )
        (args.out / "results.json").write_text(json.dumps(results, indent=2))
        clock[0] = time.perf_counter()

    run_rounds(
        args.policy,
        args.dataset,
        args.songs.split(","),
        args.out,
        args.rounds,
        steps=args.steps,
        episodes=args.episodes,
        batch_size=args.batch_size,
        max_steps=args.max_steps,
        seed=args.seed,
        on_round=on_round,
        workers=args.workers,
    )


if __name__ == "__main__":
    main()
