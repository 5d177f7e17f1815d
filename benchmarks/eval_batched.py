"""Batched eval: 16 songs in lockstep against 1 song alone, same policy and steps, measured in the same run.

Rows (all one process, ``--threads`` torch threads, rendering off, an untrained FMT of ``--preset`` size):
  1 song                    ``pianoverse eval`` of one song (batch 1): the baseline
  N songs, batched          the same call with N songs and ``--batch-envs N``: one policy call per step for all
  N songs, one at a time    (``--sequential``) N songs at batch 1, the cost batching removes

The goal (issue 14 §3) is N = 16 songs in <= 3x the wall time of 1 song. A second table splits one control
step into its parts at several batch sizes: the policy call (``select_action`` with processors) and the env
steps, and from them estimates ``--songs-total`` songs of ``--episode-steps`` steps (ood-100: 100 x 550) with
the best batch size. Run: .venv/bin/python benchmarks/eval_batched.py [--preset fmt-base] [--steps 20]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402

from pianoverse.policies.fmt.inference import INFERENCE_DTYPES  # noqa: E402

PRESETS = Path(__file__).resolve().parents[1] / "policies" / "presets"
SIZE_FIELDS = (
    "n_obs_steps",
    "horizon",
    "n_action_steps",
    "dim",
    "n_layers",
    "n_heads",
    "num_inference_steps",
)


def untrained_fmt(path: Path, preset: str, inference_dtype: str = "float32") -> Path:
    """An FMT of the preset's size with random weights and unit normalisation, saved like a checkpoint."""
    from pianoverse import testing

    fields = json.loads((PRESETS / f"{preset}.json").read_text())
    sizes = {k: fields[k] for k in SIZE_FIELDS if k in fields}
    return testing.untrained_fmt(path, inference_dtype=inference_dtype, **sizes)


def eval_wall(policy: str, songs: list[tuple[str, str]], steps: int, batch_envs: int, out: Path) -> dict:
    from pianoverse.eval.evaluate import evaluate

    t0 = time.perf_counter()
    info = evaluate(policy, songs, out, max_steps=steps, batch_envs=batch_envs, report=False)
    meta = info["pianoverse"]
    return {
        "wall": time.perf_counter() - t0,
        "steps": int(meta["n_steps"]),
        "mode": meta["mode"],
        "info": info,
    }


def step_parts(ckpt: Path, song: str, sizes: list[int], calls: int) -> list[tuple[int, float, float]]:
    """(batch, policy s per call, env s per env step) at each batch size."""
    from pianoverse.eval.policy import PolicySpec, load_policy
    from pianoverse.eval.rollout import make_env

    policy = load_policy(PolicySpec(str(ckpt)))
    env = make_env(song, max_steps=1000)
    obs, _ = env.reset(seed=0)
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    t0 = time.perf_counter()
    for _ in range(calls * 2):
        obs, *_ = env.step(zero)
    env_s = (time.perf_counter() - t0) / (calls * 2)
    env.close()
    rows = []
    for n in sizes:
        batch = {k: np.repeat(np.asarray(v)[None], n, axis=0) for k, v in obs.items()}
        policy.reset_batch(list(range(n)), [song] * n)
        policy.act_batch(batch)  # warm-up (first call allocates)
        t0 = time.perf_counter()
        for _ in range(calls):
            policy.act_batch(batch)
        rows.append((n, (time.perf_counter() - t0) / calls, env_s))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", default="fmt-base", help="policies/presets/<name>.json (size fields only)")
    ap.add_argument("--steps", type=int, default=20, help="control steps per episode")
    ap.add_argument("--songs", type=int, default=16)
    ap.add_argument("--split", default="ood-100", help="catalogue split the songs are taken from")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument(
        "--inference-dtype", default="float32", choices=INFERENCE_DTYPES, help="FMT inference_dtype"
    )
    ap.add_argument("--sequential", action="store_true", help="also run the N songs one at a time")
    ap.add_argument("--sizes", default="1,16,32,64,100", help="batch sizes for the step breakdown")
    ap.add_argument("--calls", type=int, default=3, help="policy calls per batch size in the breakdown")
    ap.add_argument("--songs-total", type=int, default=100)
    ap.add_argument("--episode-steps", type=int, default=550)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)

    from pianoverse.eval.evaluate import resolve_songs

    songs = resolve_songs(args.split)[: args.songs]
    load = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        ckpt = untrained_fmt(tmp / "fmt", args.preset, args.inference_dtype)
        eval_wall("zero", songs[:1], 2, 1, tmp / "warm")  # imports and MJCF caches out of the timings
        one = eval_wall(str(ckpt), songs[:1], args.steps, 1, tmp / "one")
        many = eval_wall(str(ckpt), songs, args.steps, len(songs), tmp / "many")
        seq = eval_wall(str(ckpt), songs, args.steps, 1, tmp / "seq") if args.sequential else None
        parts = step_parts(ckpt, songs[0][1], [int(x) for x in args.sizes.split(",")], args.calls)
    n = len(songs)
    print(f"\n{args.preset} (untrained, {args.inference_dtype} weights), {args.steps} steps per episode, {args.threads} torch threads, "
          f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} before the run")  # fmt: skip
    print(f"{'run':<28} {'mode':>8} {'steps':>6} {'wall s':>8} {'x 1 song':>9}")
    rows = [("1 song", one), (f"{n} songs, batched", many)] + (
        [(f"{n} songs, one at a time", seq)] if seq else []
    )
    for name, r in rows:
        print(f"{name:<28} {r['mode']:>8} {r['steps']:6d} {r['wall']:8.1f} {r['wall'] / one['wall']:9.2f}")
    print(f"goal: {n} songs batched <= 3.00 x 1 song -> {many['wall'] / one['wall']:.2f}")

    print(f"\none control step at batch N (policy call + N env steps), {args.threads} threads")
    print(f"{'N':>4} {'policy s':>9} {'env s':>7} {'step s':>7} {'s/episode-step':>15} {'est. total h':>13}")
    best = None
    for size, pol, env_s in parts:
        step = pol + size * env_s
        waves = math.ceil(args.songs_total / size)
        total_h = waves * args.episode_steps * step / 3600
        best = min(best or (total_h, size), (total_h, size))
        print(f"{size:4d} {pol:9.3f} {env_s:7.4f} {step:7.3f} {step / size:15.4f} {total_h:13.2f}")
    print(f"estimate: {args.songs_total} songs x {args.episode_steps} steps at batch {best[1]}: {best[0]:.2f} h "
          f"(batch 1: {parts[0][1] * args.songs_total * args.episode_steps / 3600 + parts[0][2] * args.songs_total * args.episode_steps / 3600:.2f} h)")  # fmt: skip


if __name__ == "__main__":
    main()
