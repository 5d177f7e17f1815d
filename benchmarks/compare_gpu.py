"""One 300-song cell of the paper-scale study on a CUDA GPU, end to end, and its time per epoch.

The cell is ``recipes/compare.yaml``'s FMT (``recipes/train_fmt.yaml``: fmt-base, batch 10,000, BF16) on the
``train-300`` songs, run by ``pianoverse compare`` (:func:`pianoverse.pipelines.compare.run_compare`) for a few
epochs of its own frames, then evaluated on one short song (the eval is not what is timed). Without a built
300-song dataset (``--dataset``), the cell trains on synthetic frames in the RP1M layout
(:func:`pianoverse.testing.synthetic_dataset`) with one episode per song of the catalogue segment's own length
(capped at 550 steps): a training step costs the same on any numbers, so the time per epoch holds for real frames
of the same count.

Printed: the GPU; the cell's frames, batch and steps; the steady-state seconds per optimiser step (between the
loop's first and last progress reports, so start-up is left out) and the time per epoch of the cell's frames;
the whole cell's wall time; and, computed from the measured step time, the time per epoch and per 2,000 epochs
(the paper's budget) for the ``rp1m-plus-plus-300`` card's frames (``--card-episodes`` episodes per song).

    bash benchmarks/compare_gpu.sh            # on a machine with a CUDA GPU and the pianoverse venv
    .venv/bin/python benchmarks/compare_gpu.py --device cpu --recipe recipes/train_fmt_cpu.yaml --songs 3 \\
        --epochs 1 --batch 64 --out /tmp/cg     # the same path on CPU (a smoke run, not a GPU figure)
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from functools import partial
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CARD = REPO / "dataset_cards" / "rp1m-plus-plus-tiny"  # the card text the synthetic dataset carries
PAPER_EPOCHS = 2000  # docs/references.md §3


def synthetic_300(root: Path, songs: list[str]) -> Path:
    """One synthetic episode per song, as long as the song's segment (20 fps, at most 550 steps)."""
    import tempfile

    from pianoverse.data.merge import write_dataset
    from pianoverse.data.spec import load_card
    from pianoverse.music import catalog
    from pianoverse.testing import synthetic_work

    if (root / "meta" / "info.json").is_file():
        return root
    lengths = {s.id: min(550, math.ceil(s.duration_s * 20)) for s in catalog().segments}
    with tempfile.TemporaryDirectory() as tmp:
        built = []
        for i, song in enumerate(songs):  # one call per song: synthetic_work takes one length for its songs
            built += synthetic_work(Path(tmp), [song], episodes=1, frames=lengths[song], seed=i)
        write_dataset(load_card(CARD), root, Path(tmp), built, [])
    return root


def write_recipe(out: Path, args: argparse.Namespace, dataset: Path, repo_id: str) -> Path:
    import yaml

    recipe = {
        "description": f"one 300-song cell of recipes/compare.yaml on {args.device}",
        "out": str(out / "compare"),
        "datasets": {
            "synthetic-300" if args.dataset is None else "dataset": {"repo_id": repo_id, "root": str(dataset)}
        },
        "models": {"fmt": str((REPO / args.recipe).resolve())},
        "train_sizes": [{"name": "train-300", "songs": args.song_ids}],
        "budget": {"epochs": args.epochs},
        "train_overrides": {
            "batch_size": args.batch,
            "log_freq": args.log_freq,
            "save_freq": 10**9,
            "num_workers": args.num_workers,
            "policy.device": args.device,
        },  # fmt: skip
        "eval": {"splits": {"in": "robopianist/CMajorScaleOneHand"}, "max_steps": 10, "workers": 1},
    }
    path = out / "compare_gpu.yaml"
    path.write_text(yaml.safe_dump(recipe, sort_keys=False))
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=REPO / "runs" / "compare_gpu")
    ap.add_argument(
        "--dataset", type=Path, default=None, help="a built 300-song dataset (default: synthetic)"
    )
    ap.add_argument("--recipe", default="recipes/train_fmt.yaml", help="the model's training recipe")
    ap.add_argument("--device", default="cuda")
    ap.add_argument("--songs", type=int, default=300, help="the first N songs of train-300")
    ap.add_argument("--epochs", type=float, default=3.0, help="epochs of the cell's own frames")
    ap.add_argument("--batch", type=int, default=10_000, help="the paper's batch (recipes/train_fmt.yaml)")
    ap.add_argument(
        "--log-freq", type=int, default=4, help="progress reports every N steps (the timing marks)"
    )
    ap.add_argument("--num-workers", type=int, default=8)
    ap.add_argument("--card-episodes", type=int, default=7, help="episodes per song of rp1m-plus-plus-300")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    import torch

    if args.device.startswith("cuda") and not torch.cuda.is_available():
        sys.exit("error: no CUDA device visible to torch; this script times the paper-scale cell on a GPU "
                 "(--device cpu runs the same path on CPU as a smoke run)")  # fmt: skip
    from pianoverse.music.selector import select
    from pianoverse.pipelines.compare import lerobot_trainer, load_compare_recipe, run_compare

    args.song_ids = select("train-300")[: args.songs]
    args.out.mkdir(parents=True, exist_ok=True)
    dataset = args.dataset or synthetic_300(args.out / "synthetic-300", args.song_ids)
    repo_id = json.loads((dataset / "meta" / "pianoverse_build.json").read_text())["repo_id"]
    marks: list[tuple[int, float]] = []
    trainer = partial(lerobot_trainer, on_progress=lambda p: marks.append((p.step, time.perf_counter())))
    t0 = time.perf_counter()
    result = run_compare(load_compare_recipe(write_recipe(args.out, args, dataset, repo_id)), trainer=trainer)
    wall = time.perf_counter() - t0
    del result
    cell = json.loads((args.out / "compare" / "compare.json").read_text())["cells"][0]
    report(args, cell, marks, wall, torch)


def report(args: argparse.Namespace, cell: dict, marks: list, wall: float, torch) -> None:
    steady = [(s, t) for s, t in marks if s > 0]
    if len(steady) < 3:
        sys.exit(f"error: only {len(steady)} progress reports; raise --epochs or lower --log-freq")
    (s0, t0), (s1, t1) = steady[1], steady[-1]  # from the second report: the first steps compile / warm up
    s_per_step = (t1 - t0) / (s1 - s0)
    b = cell["budget"]
    epoch_steps = b["cell_frames"] / b["batch_size"]
    from pianoverse.music.selector import select

    card_frames = sum(min(550, math.ceil(s.duration_s * 20)) for s in _segments(select("train-300")))
    card_frames *= args.card_episodes
    device = torch.cuda.get_device_name() if args.device.startswith("cuda") else f"{args.device} (smoke run)"
    out = {"device": device, "recipe": args.recipe, "cell_frames": b["cell_frames"], "batch": b["batch_size"],
           "steps": b["steps"], "epochs": b["epochs_of_cell_frames"], "s_per_step": s_per_step,
           "epoch_s": s_per_step * epoch_steps, "cell_train_s": cell["train_s"], "compare_wall_s": wall,
           "card_frames": card_frames, "card_epoch_s": s_per_step * card_frames / b["batch_size"]}  # fmt: skip
    print(f"\n{device}: one cell of {args.recipe} on {len(args.song_ids)} songs ({b['cell_frames']} frames), "
          f"batch {b['batch_size']}, {b['steps']} steps = {b['epochs_of_cell_frames']:.2f} epochs")  # fmt: skip
    print(f"  steady state: {s_per_step:.3f} s / step -> {out['epoch_s']:.1f} s per epoch of these frames")
    print(
        f"  whole cell (start-up, training, checkpoint, eval): {wall:.0f} s; training {cell['train_s']:.0f} s"
    )
    print(f"  computed for rp1m-plus-plus-300 ({args.card_episodes} episodes/song, {card_frames} frames): "
          f"{out['card_epoch_s']:.0f} s per epoch, {out['card_epoch_s'] * PAPER_EPOCHS / 3600:.1f} h for "
          f"{PAPER_EPOCHS} epochs")  # fmt: skip
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))


def _segments(ids: list[str]):
    from pianoverse.music import catalog

    by_id = {s.id: s for s in catalog().segments}
    return [by_id[i] for i in ids]


if __name__ == "__main__":
    main()
