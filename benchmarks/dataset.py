"""The dataset build's data path, side by side, on real piano-env rollouts with the full RP1M++ feature set.

One run:

1. rolls out the piano env (seeded random actions; no specialist needed) for a few 550-step episodes with
   :func:`pianoverse.data.episodes.run_episode` -- the build's own rollout code -- and times it (env included);
2. writes those episodes three ways and times each (env excluded): LeRobot's ``add_frame`` + ``save_episode``
   (baseline), :class:`~pianoverse.data.writer.EpisodeWriter` with LeRobot's parquet settings, and the build's
   default (``COMPACT_PARQUET``: zstd + byte-stream-split), and the build's frames/s with the env included;
3. bytes per frame on disk (data/) against raw float32 of observation + action (1183 x 4 B);
4. frames/s read through a torch DataLoader over ``LeRobotDataset`` with FMT windows (observation 2 frames,
   action chunk 4), for the baseline-encoded and the compact dataset;
5. the on-disk size of full-scale RP1M++ (~1M episodes x 550 frames) from the measured bytes/frame.

Random actions make the hands jitter more than a specialist's, so the joint columns compress a little worse
than real RP1M data would (the goal and key-state columns do not depend on the policy).

    .venv/bin/python benchmarks/dataset.py              # ~2 min on 2 cores
    .venv/bin/python benchmarks/dataset.py --episodes 2 # quicker
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_DATASETS_DISABLE_PROGRESS_BARS", "1")

import numpy as np  # noqa: E402

from pianoverse.data import features as F  # noqa: E402
from pianoverse.data.episodes import run_episode  # noqa: E402
from pianoverse.data.writer import COMPACT_PARQUET, LEROBOT_PARQUET, EpisodeWriter  # noqa: E402
from pianoverse.env import make  # noqa: E402

SONG = "robopianist/NocturneRousseau"  # 26 s after trimming x stretch 1.25 > 27.5 s: full 550-step episodes
EPISODE_FRAMES = 550  # [RP1M-paper §4.3]
RP1M_PP_EPISODES = 1_000_000  # "~1M episodes x 550 frames" (RP1M: 2089 agents x 500 rollouts, + relabelling)
RAW_BYTES_PER_FRAME = (76 + 1068 + 39) * 4
TARGET_RATIO = 0.08
WINDOWS = {
    F.STATE: [-1 / F.FPS, 0.0],
    F.ENV_STATE: [-1 / F.FPS, 0.0],
    F.ACTION: [k / F.FPS for k in range(4)],
}


OU_THETA, OU_SIGMA = 0.05, 0.1  # smooth policy: mean-reverting noise, ~20-step correlation (specialist-like)


def random_policy(_obs, rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(-1, 1, 39).astype(np.float32)


class SmoothPolicy:
    """Ornstein-Uhlenbeck actions: temporally correlated like a trained policy's, unlike uniform noise."""

    def __init__(self) -> None:
        self.a = np.zeros(39, np.float32)

    def __call__(self, _obs, rng: np.random.Generator) -> np.ndarray:
        self.a = (1 - OU_THETA) * self.a + OU_SIGMA * rng.standard_normal(39).astype(np.float32)
        return np.clip(self.a, -1, 1)


def rollouts(n: int, policy_factory) -> tuple[list[dict[str, np.ndarray]], float]:
    env = make(SONG, options={"stretch": 1.25, "max_episode_steps": EPISODE_FRAMES})
    t0 = time.perf_counter()
    eps = []
    for k in range(n):
        arrays, _ = run_episode(env, policy_factory(), seed=k)
        eps.append(arrays)
    dt = time.perf_counter() - t0
    env.close()
    return eps, dt


def write_add_frame(root: Path, eps: list[dict[str, np.ndarray]]) -> None:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset.create(
        "bench/add_frame",
        fps=F.FPS,
        features=F.dataset_features(),
        root=root,
        robot_type=F.ROBOT_TYPE,
        use_videos=False,
        video_backend="pyav",
    )
    for ep in eps:
        for t in range(len(ep[F.ACTION])):
            ds.add_frame({**{k: v[t] for k, v in ep.items()}, "task": SONG})
        ds.save_episode()
    ds.finalize()


def write_batched(root: Path, eps: list[dict[str, np.ndarray]], parquet) -> None:
    with EpisodeWriter.create(
        root, "bench/batched", F.FPS, F.dataset_features(), F.ROBOT_TYPE, parquet=parquet
    ) as w:
        for ep in eps:
            w.add_episode(ep, task=SONG)


def data_bytes(root: Path) -> int:
    return sum(p.stat().st_size for p in (root / "data").rglob("*.parquet"))


def read_fps(root: Path, seconds: float) -> float:
    import torch
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset("bench/read", root=root, delta_timestamps=WINDOWS, video_backend="pyav")
    loader = torch.utils.data.DataLoader(
        ds, batch_size=64, shuffle=True, num_workers=0, generator=torch.Generator().manual_seed(0)
    )
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for batch in loader:
            n += len(batch[F.ACTION])
            if time.perf_counter() - t0 >= seconds:
                break
    return n / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--read-seconds", type=float, default=10.0)
    args = ap.parse_args()

    rows, read, roots = [], {}, {}
    tmp = Path(tempfile.mkdtemp())
    try:
        for pname, factory in (("random actions", lambda: random_policy), ("smooth actions", SmoothPolicy)):
            eps, t_env = rollouts(args.episodes, factory)
            frames = sum(len(e[F.ACTION]) for e in eps)
            print(
                f"{pname}: {args.episodes} rollouts of {SONG}, {frames} frames in {t_env:.1f} s "
                f"({frames / t_env:.0f} frames/s, env only)"
            )
            writers = [
                ("EpisodeWriter, LeRobot parquet", lambda r, e=eps: write_batched(r, e, LEROBOT_PARQUET)),
                (
                    "EpisodeWriter, COMPACT (build default)",
                    lambda r, e=eps: write_batched(r, e, COMPACT_PARQUET),
                ),
            ]
            if pname == "random actions":
                writers.insert(0, ("LeRobot add_frame (baseline)", lambda r, e=eps: write_add_frame(r, e)))
            for wname, fn in writers:
                root = tmp / f"{len(roots)}"
                t0 = time.perf_counter()
                fn(root)
                dt = time.perf_counter() - t0
                roots[(pname, wname)] = root
                b = data_bytes(root) / frames
                rows.append((pname, wname, frames / dt, frames / (dt + t_env), b, b / RAW_BYTES_PER_FRAME))
        for key in (
            ("random actions", "LeRobot add_frame (baseline)"),
            ("random actions", "EpisodeWriter, COMPACT (build default)"),
        ):
            read[key[1]] = read_fps(roots[key], args.read_seconds)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    print()
    print(
        f"| data | writer | write frames/s (env excluded) | build frames/s (env included) | B/frame on disk "
        f"| x raw float32 ({RAW_BYTES_PER_FRAME} B) |"
    )
    print("|---|---|---|---|---|---|")
    for pname, wname, w, wi, b, r in rows:
        print(f"| {pname} | {wname} | {w:,.0f} | {wi:,.0f} | {b:,.1f} | {r:.4f} |")
    base = rows[0]
    compact = [r for r in rows if r[1].startswith("EpisodeWriter, COMPACT")]
    print(
        f"\nbuild writer vs add_frame (random actions): x{compact[0][2] / base[2]:.1f} frames/s, "
        f"x{compact[0][4] / base[4]:.3f} bytes; goal <= {TARGET_RATIO}x raw: "
        + ", ".join(f"{r[0]} {'met' if r[5] <= TARGET_RATIO else 'NOT met'} ({r[5]:.4f})" for r in compact)
    )
    print()
    print(
        "| dataset (random actions) read via DataLoader(LeRobotDataset, obs 2 / action 4 frames), batch 64 | frames/s |"
    )
    print("|---|---|")
    for name, v in read.items():
        print(f"| {name} | {v:,.0f} |")
    print()
    full = RP1M_PP_EPISODES * EPISODE_FRAMES
    print(
        f"| full-scale RP1M++ ({RP1M_PP_EPISODES:,} episodes x {EPISODE_FRAMES} frames = {full:.3g} frames) | on disk |"
    )
    print("|---|---|")
    print(f"| raw float32 | {full * RAW_BYTES_PER_FRAME / 1e12:.2f} TB |")
    for pname, wname, _, _, b, _ in rows:
        print(f"| {pname}, {wname} | {full * b / 1e12:.3f} TB |")


if __name__ == "__main__":
    main()
