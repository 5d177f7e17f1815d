"""Training-data path, side by side: LeRobot 0.6 (add_frame / LeRobotDataset[i]) vs pianoverse.data.

One run measures, on synthetic RP1M-shaped episodes (binary look-ahead goal from a random score, key
states following it, smooth joint trajectories; 550 frames each):

* frames/s written: ``add_frame`` + ``save_episode`` vs :class:`EpisodeWriter` (default and compact);
* bytes/frame of the data parquet files for several encodings, against raw float32 (1183 x 4 B);
* items/s read, random indices, without and with FMT's windows (observation 2 frames, action chunk 4):
  ``LeRobotDataset[i]`` vs :meth:`WindowedFrames.get_batch` (batch 256 and 10,000) and the streaming reader;
* peak RSS of a reader subprocess over two dataset sizes, with and without ``max_resident_mb``.

    .venv/bin/python benchmarks/data_path.py            # a few minutes on 2 cores
    .venv/bin/python benchmarks/data_path.py --quick    # under a minute
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("HF_DATASETS_DISABLE_PROGRESS_BARS", "1")

import numpy as np  # noqa: E402

from pianoverse.data.writer import (  # noqa: E402
    COMPACT_PARQUET,
    LEROBOT_PARQUET,
    EpisodeWriter,
    ParquetOptions,
    rp1m_features,
)
from pianoverse.testing import synthetic_episode  # noqa: E402

FPS = 20
EPISODE_FRAMES = 550  # RP1M episode length at 20 Hz
RAW_BYTES_PER_FRAME = (76 + 1068 + 39) * 4  # float32 observation.state + environment_state + action
WINDOWS = {  # FMT: 2 observation frames, 4-step action chunk
    "observation.state": [-1 / FPS, 0.0],
    "observation.environment_state": [-1 / FPS, 0.0],
    "action": [k / FPS for k in range(4)],
}
ENCODINGS = {
    "lerobot default (snappy, dictionary)": LEROBOT_PARQUET,
    "zstd-3, dictionary": ParquetOptions(compression="zstd", compression_level=3),
    "zstd-3, no float dictionary": ParquetOptions(
        compression="zstd", compression_level=3, dictionary="non_float"
    ),
    "zstd-3 + BSS": ParquetOptions(
        compression="zstd", compression_level=3, dictionary="non_float", byte_stream_split=True
    ),
    "zstd-9 + BSS (COMPACT_PARQUET)": COMPACT_PARQUET,
    "zstd-19 + BSS": ParquetOptions(
        compression="zstd", compression_level=19, dictionary="non_float", byte_stream_split=True
    ),
}


class Clock:
    """Wall and CPU seconds of a block: the machine may be shared, so rates are given per CPU-second too."""

    def __enter__(self) -> Clock:
        self.w0, self.c0 = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc: object) -> None:
        self.wall = time.perf_counter() - self.w0
        self.cpu = time.process_time() - self.c0

    def rates(self, n: float) -> tuple[float, float]:
        return n / self.wall, n / max(self.cpu, 1e-9)


def fmt(rates: tuple[float, float]) -> str:
    return f"{rates[0]:,.0f} ({rates[1]:,.0f})"


def log(msg: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


def make_episodes(n: int, seed: int = 0) -> list[dict[str, np.ndarray]]:
    rng = np.random.default_rng(seed)
    return [synthetic_episode(rng, EPISODE_FRAMES) for _ in range(n)]


def write_ours(root: Path, episodes: list[dict], parquet: ParquetOptions, repeat: int = 1) -> Clock:
    with Clock() as c, EpisodeWriter.create(root, "bench/ours", FPS, rp1m_features(), parquet=parquet) as w:
        for r in range(repeat):
            for i, ep in enumerate(episodes):
                w.add_episode(ep, task=f"segment {(r * len(episodes) + i) % 50}")
    return c


def write_lerobot(root: Path, episodes: list[dict]) -> Clock:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    with Clock() as c:
        ds = LeRobotDataset.create(
            "bench/ref", fps=FPS, features=rp1m_features(), root=root, use_videos=False
        )
        for i, ep in enumerate(episodes):
            for j in range(EPISODE_FRAMES):
                ds.add_frame({**{k: v[j] for k, v in ep.items()}, "task": f"segment {i % 50}"})
            ds.save_episode()
        ds.finalize()
    return c


def data_bytes(root: Path) -> int:
    return sum(p.stat().st_size for p in (root / "data").glob("*/*.parquet"))


def rate_lerobot(root: Path, deltas: dict | None, seconds: float) -> tuple[float, float]:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset("bench/ref", root=root, delta_timestamps=deltas)
    rng = np.random.default_rng(0)
    ds[0]
    n = 0
    with Clock() as c:
        while time.perf_counter() - c.w0 < seconds:
            for i in rng.integers(0, len(ds), 20):
                ds[int(i)]
            n += 20
    return c.rates(n)


def rate_ours(frames, batch: int, seconds: float, sort: bool) -> tuple[float, float]:
    rng = np.random.default_rng(0)
    frames.get_batch(rng.integers(0, len(frames), batch))
    n = 0
    with Clock() as c:
        while time.perf_counter() - c.w0 < seconds or n == 0:
            idx = rng.integers(0, len(frames), batch)
            if sort:
                idx.sort()
            frames.get_batch(idx)
            n += batch
    return c.rates(n)


def rate_stream(root: Path, deltas: dict, batch: int, seconds: float) -> tuple[float, float]:
    from pianoverse.data.loader import WindowedIterableDataset

    ds = WindowedIterableDataset(root, batch, deltas, buffer_shards=8)
    n = 0
    with Clock() as c:
        for b in ds:
            n += len(b["index"])
            if time.perf_counter() - c.w0 > seconds:
                break
    return c.rates(n)


RSS_CHILD = r"""
import json, mmap, sys, time
import numpy as np
from pianoverse.data.loader import WindowedFrames

def rss_mb():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * mmap.PAGESIZE / 2**20

root, cache, cap, passes = sys.argv[1], sys.argv[2], sys.argv[3], float(sys.argv[4])
deltas = json.loads(sys.argv[5])
frames = WindowedFrames(root, deltas, cache_dir=cache, max_resident_mb=None if cap == "none" else float(cap))
frames.get_batch(np.arange(256))
base = peak = rss_mb()
rng = np.random.default_rng(0)
n, t = 0, time.perf_counter()
while n < passes * len(frames):
    idx = np.sort(rng.integers(0, len(frames), 4096))
    frames.get_batch(idx)
    n += len(idx)
    peak = max(peak, rss_mb())
print(json.dumps({"base_mb": base, "peak_mb": peak, "items_s": n / (time.perf_counter() - t)}))
"""


def rss_run(root: Path, cache: Path, cap: float | None, passes: float) -> dict:
    cmd = [
        sys.executable,
        "-c",
        RSS_CHILD,
        str(root),
        str(cache),
        "none" if cap is None else str(cap),
        str(passes),
    ]
    cmd.append(json.dumps(WINDOWS))
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout.strip().splitlines()[-1]
    return json.loads(out)


def dir_bytes(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def table(title: str, header: list[str], rows: list[list[str]]) -> str:
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header))]
    line = lambda r: "| " + " | ".join(str(c).ljust(w) for c, w in zip(r, widths, strict=True)) + " |"  # noqa: E731
    sep = "|" + "|".join("-" * (w + 2) for w in widths) + "|"
    return "\n".join([f"\n### {title}", line(header), sep, *[line(r) for r in rows]])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes (under a minute)")
    ap.add_argument("--workdir", type=Path, default=None, help="where datasets go (default: a temp dir)")
    ap.add_argument("--keep", action="store_true", help="keep the work directory")
    args = ap.parse_args()
    q = args.quick
    n_eps, n_ref_eps, secs = (6, 1, 0.5) if q else (30, 3, 2.0)
    rss_sizes, rss_cap = ((20, 60), 16.0) if q else ((100, 300), 64.0)  # episodes; MB
    work = args.workdir or Path(tempfile.mkdtemp(prefix="pv-data-bench-"))
    work.mkdir(parents=True, exist_ok=True)
    out: list[str] = []
    try:
        log(f"generating {n_eps} synthetic episodes x {EPISODE_FRAMES} frames")
        eps = make_episodes(n_eps)
        out.append(bench_writing(work, eps, n_ref_eps))
        out.append(bench_size(work, eps, n_ref_eps))
        out.append(bench_reading(work, len(eps) * EPISODE_FRAMES, secs))
        out.append(bench_memory(work, eps, rss_sizes, rss_cap))
    finally:
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)
    print("\n".join(out))


def bench_writing(work: Path, eps: list[dict], n_ref_eps: int) -> str:
    """Frames/s written by lerobot's add_frame (into ``work/ref``) and by EpisodeWriter (``work/ours``)."""
    frames_total = len(eps) * EPISODE_FRAMES
    log(f"lerobot add_frame: {n_ref_eps} episodes")
    ref = write_lerobot(work / "ref", eps[:n_ref_eps]).rates(n_ref_eps * EPISODE_FRAMES)
    log("EpisodeWriter default / compact")
    ours = write_ours(work / "ours", eps, LEROBOT_PARQUET).rates(frames_total)
    compact = write_ours(work / "compact", eps, COMPACT_PARQUET).rates(frames_total)
    rows = [
        ["LeRobotDataset.add_frame + save_episode", fmt(ref), "1.0x"],
        ["EpisodeWriter (lerobot parquet options)", fmt(ours), f"{ours[1] / ref[1]:.0f}x"],
        ["EpisodeWriter (COMPACT_PARQUET)", fmt(compact), f"{compact[1] / ref[1]:.0f}x"],
    ]
    return table(
        "Writing, frames/s wall (per CPU-second)",
        ["writer", "frames/s", "speed-up per CPU-s"],
        rows,
    )


def bench_size(work: Path, eps: list[dict], n_ref_eps: int) -> str:
    """Data parquet bytes per frame of each encoding, beside lerobot's own file (``work/ref``)."""
    frames_total = len(eps) * EPISODE_FRAMES
    rows = []
    for name, opts in ENCODINGS.items():
        root = work / f"enc-{len(rows)}"
        r = write_ours(root, eps, opts).rates(frames_total)
        b = data_bytes(root) / frames_total
        rows.append([name, f"{b:,.0f}", f"{b / RAW_BYTES_PER_FRAME:.3f}", fmt(r)])
        shutil.rmtree(root)
    ref_b = data_bytes(work / "ref") / (n_ref_eps * EPISODE_FRAMES)
    rows.insert(
        0, ["lerobot add_frame (reference)", f"{ref_b:,.0f}", f"{ref_b / RAW_BYTES_PER_FRAME:.3f}", "-"]
    )
    return table(
        f"Data parquet size (raw float32 = {RAW_BYTES_PER_FRAME} B/frame)",
        ["encoding", "B/frame", "x raw", "write frames/s (per CPU-s)"],
        rows,
    )


def bench_reading(work: Path, frames_total: int, secs: float) -> str:
    """Random items/s from ``work/ours``: LeRobotDataset[i], WindowedFrames batches and the streaming reader."""
    from pianoverse.data.loader import WindowedFrames

    log("reading: LeRobotDataset")
    lr_plain = rate_lerobot(work / "ours", None, secs)
    lr_win = rate_lerobot(work / "ours", WINDOWS, secs)
    cache = work / "cache"
    with Clock() as build:
        plain = WindowedFrames(work / "ours", cache_dir=cache)
    win = WindowedFrames(work / "ours", WINDOWS, cache_dir=cache)
    log("reading: WindowedFrames")
    rows = [["LeRobotDataset[i]", "1", fmt(lr_plain), fmt(lr_win), "1x / 1x"]]
    for batch in (256, 10_000):
        for sort in (False, True):
            a = rate_ours(plain, batch, secs, sort)
            b = rate_ours(win, batch, secs, sort)
            label = "WindowedFrames.get_batch" + (" (sorted batch)" if sort else "")
            rows.append(
                [
                    label,
                    f"{batch:,}",
                    fmt(a),
                    fmt(b),
                    f"{a[1] / lr_plain[1]:,.0f}x / {b[1] / lr_win[1]:,.0f}x",
                ]
            )
    s = rate_stream(work / "ours", WINDOWS, 256, secs)
    rows.append(
        [
            "WindowedIterableDataset (parquet streaming)",
            "256",
            "-",
            fmt(s),
            f"- / {s[1] / lr_win[1]:,.0f}x",
        ]
    )
    return table(
        "Reading, random items/s wall (per CPU-second); one process; "
        f"one-off cache build {fmt(build.rates(frames_total))} frames/s",
        ["reader", "batch", "frames", "obs 2 + action 4", "speed-up per CPU-s"],
        rows,
    )


def bench_memory(work: Path, eps: list[dict], rss_sizes: tuple[int, ...], rss_cap: float) -> str:
    """Peak RSS of a reader subprocess per dataset size, without and with ``max_resident_mb``."""
    from pianoverse.data.loader import WindowedFrames

    rows = []
    pool = eps[: min(len(eps), 10)]
    for n in rss_sizes:
        root = work / f"rss-{n}"
        log(f"RSS: writing {n} episodes")
        write_ours(root, pool, COMPACT_PARQUET, repeat=n // len(pool))
        c = work / f"rss-cache-{n}"
        WindowedFrames(root, cache_dir=c)  # build the cache outside the measurement
        for cap in (None, rss_cap):
            log(f"RSS: reading {n} episodes, cap {cap}")
            r = rss_run(root, c, cap, passes=1.0)
            rows.append(
                [
                    f"{n * EPISODE_FRAMES:,}",
                    f"{data_bytes(root) / 2**20:,.0f}",
                    f"{dir_bytes(c) / 2**20:,.0f}",
                    "none" if cap is None else f"{cap:.0f}",
                    f"{r['base_mb']:,.0f}",
                    f"{r['peak_mb']:,.0f}",
                    f"{r['peak_mb'] - r['base_mb']:,.0f}",
                    f"{r['items_s']:,.0f}",
                ]
            )
        shutil.rmtree(c)
        shutil.rmtree(root)
    return table(
        "RSS of a reader subprocess reading as many random frames as the dataset holds (sorted batches of 4096, windows)",
        [
            "frames",
            "parquet MB",
            "cache MB",
            "cap MB",
            "RSS after open MB",
            "peak RSS MB",
            "growth MB",
            "items/s",
        ],
        rows,
    )


if __name__ == "__main__":
    main()
