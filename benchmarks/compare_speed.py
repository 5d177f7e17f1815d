"""What one cell of ``pianoverse compare`` costs on this machine: training frames/s per model, eval steps/s.

The scaling study's budget (``recipes/compare_scale_cpu.yaml``) is set from these rates: a cell trains for
``E`` epochs of its own frames, so its training time is ``E * frames / (frames/s)``, and it evaluates every song
of its eval splits for up to ``max_steps`` control steps, so its eval time is ``songs * steps / (steps/s)``.

Training rate: each model's training recipe (the same ones the study uses) runs in this process through
:func:`pianoverse.train.recipe.run` on a built dataset, at the given batch size and torch thread count; the rate
is taken between the loop's first and last progress reports, so start-up (imports, memory-mapping the dataset,
the first batches) is left out. Eval rate: the trained FMT, and the zero policy (the env alone), through
:func:`pianoverse.eval.evaluate.evaluate` on songs of a catalogue selector, one process; ``step_s`` is its
episode loops only.

    .venv/bin/python benchmarks/compare_speed.py --dataset runs/tiny [--steps 300] [--threads 1] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import torch

REPO = Path(__file__).resolve().parents[1]
MODELS = {
    "fmt (fmt-cpu-small)": "recipes/train_fmt_cpu.yaml",
    "fm_unet (cpu-small)": "recipes/train_fm_unet_cpu.yaml",
    "ddim (cpu-small)": "recipes/train_ddim_cpu.yaml",
}


def train_rate(recipe: Path, dataset: Path, repo_id: str, steps: int, batch: int, out: Path) -> dict:
    """Steady-state optimiser steps/s (and frames/s) of one recipe, from the loop's progress reports."""
    from pianoverse.train.recipe import run

    marks: list[tuple[int, float, float]] = []

    def on_progress(p) -> None:
        if p.step > 0 and not p.done:
            marks.append((p.step, time.perf_counter(), time.process_time()))

    log_freq = max(1, steps // 6)
    overrides = [f"--dataset.root={dataset}", f"--dataset.repo_id={repo_id}", f"--steps={steps}",
                 f"--batch_size={batch}", f"--log_freq={log_freq}", f"--save_freq={steps}",
                 f"--output_dir={out}"]  # fmt: skip
    t0 = time.perf_counter()
    run(recipe, overrides, on_progress=on_progress)
    wall = time.perf_counter() - t0
    if len(marks) < 2:
        raise SystemExit(f"{recipe}: fewer than two progress reports; raise --steps")
    (s0, t0, c0), (s1, t1, c1) = marks[0], marks[-1]
    rate, cpu_rate = (s1 - s0) / (t1 - t0), (s1 - s0) / (c1 - c0)
    return {"steps_per_s": rate, "frames_per_s": rate * batch, "frames_per_cpu_s": cpu_rate * batch,
            "wall_s": wall, "steps": steps}  # fmt: skip


def eval_rate(
    policy: str, selector: str, n_songs: int, max_steps: int, out: Path, batch_envs: int = 1
) -> dict:
    """Control steps/s of the eval's episode loops (policy + env + metrics), one process; ``batch_envs`` > 1
    steps that many episodes in lockstep with one batched policy call (``pianoverse eval --batch-envs``)."""
    from pianoverse.eval.evaluate import evaluate
    from pianoverse.music.selector import select

    songs = [("bench", s) for s in select(selector)[:n_songs]]
    t0, c0 = time.perf_counter(), time.process_time()
    info = evaluate(policy, songs, out, episodes=1, workers=1, max_steps=max_steps, report=False,
                    batch_envs=batch_envs)  # fmt: skip
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    meta = info["pianoverse"]
    return {"steps": int(meta["n_steps"]), "loop_steps_per_s": meta["n_steps"] / meta["step_s"],
            "wall_steps_per_s": meta["n_steps"] / wall, "steps_per_cpu_s": meta["n_steps"] / cpu,
            "wall_s": wall}  # fmt: skip


def eval_policy(path: Path) -> Path:
    """fmt-cpu-small as recipes/train_fmt_cpu.yaml trains it (its preset, one Euler step): the same inference cost as
    a trained one, random weights."""
    from pianoverse.testing import untrained_fmt

    preset = json.loads((REPO / "policies" / "presets" / "fmt-cpu-small.json").read_text())
    size = {k: preset[k] for k in ("n_obs_steps", "horizon", "n_action_steps", "dim", "n_layers", "n_heads")}
    return untrained_fmt(path, **size, num_inference_steps=1, prediction="sample")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", type=Path, required=True, help="a built dataset folder (e.g. runs/tiny)")
    ap.add_argument("--steps", type=int, default=300, help="optimiser steps per model")
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    ap.add_argument("--eval-songs", default="train-12", help="catalogue selector of the eval songs")
    ap.add_argument("--eval-n", type=int, default=3, help="how many of its songs")
    ap.add_argument("--eval-max-steps", type=int, default=200)
    ap.add_argument("--eval-batch-envs", type=int, nargs="+", default=[1], help="lockstep episodes per call")
    ap.add_argument("--no-train", action="store_true", help="eval rows only")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    info = json.loads((args.dataset / "meta" / "info.json").read_text())
    repo_id = json.loads((args.dataset / "meta" / "pianoverse_build.json").read_text()).get(
        "repo_id", "pianoverse/bench"
    )
    rows: dict[str, dict] = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for name, recipe in {} if args.no_train else MODELS.items():
            rows[name] = train_rate(REPO / recipe, args.dataset, repo_id, args.steps, args.batch, tmp / name)
        fmt = eval_policy(tmp / "fmt")
        sel = (args.eval_songs, args.eval_n, args.eval_max_steps)
        ev = {
            f"fmt-cpu-small, batch_envs {b}": eval_rate(str(fmt), *sel, tmp / f"ef{b}", b)
            for b in args.eval_batch_envs
        }
        ev["zero policy (env alone)"] = eval_rate("zero", *sel, tmp / "ez")
    print(
        f"\ndataset {args.dataset} ({info['total_frames']} frames), batch {args.batch}, {args.threads} thread(s)"
    )
    print(
        "(per CPU-second: the rate with a core to itself; wall rates drop when other processes share the cores)"
    )
    print(f"{'training':<26} {'steps/s':>8} {'frames/s':>9} {'frames/CPU-s':>13} {'wall s':>7}")
    for name, r in rows.items():
        print(f"{name:<26} {r['steps_per_s']:8.2f} {r['frames_per_s']:9.0f} {r['frames_per_cpu_s']:13.0f} "
              f"{r['wall_s']:7.1f}")  # fmt: skip
    print(f"\n{'eval (' + args.eval_songs + ')':<26} {'steps':>6} {'loop steps/s':>13} {'wall steps/s':>13} "
          f"{'steps/CPU-s':>12}")  # fmt: skip
    for name, r in ev.items():
        print(f"{name:<26} {r['steps']:6d} {r['loop_steps_per_s']:13.1f} {r['wall_steps_per_s']:13.1f} "
              f"{r['steps_per_cpu_s']:12.1f}")  # fmt: skip
    if args.json:
        args.json.write_text(
            json.dumps(
                {"train": rows, "eval": ev, "args": {k: str(v) for k, v in vars(args).items()}}, indent=2
            )
        )


if __name__ == "__main__":
    main()
