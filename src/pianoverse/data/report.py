"""Build report (``build_report.json`` + ``.md``), state-coverage metrics and the rendered dataset card.

Coverage (why RP1M++ relabels): computed on ``observation.state`` (the hands' 76-d state; the goal part of the
observation is fixed by the song) per song, for the expert rollouts alone and for expert + relabelled episodes:

* ``mean_std``: mean per-dimension standard deviation;
* ``pca_log_volume``: sum of log std along the top principal axes of the union (standardised), i.e. the log
  volume of the covariance ellipsoid; the gain is in nats (``exp(gain / k)`` = per-axis spread ratio);
* ``grid_cells``: occupied cells of a 10-per-axis grid over the union's top-3 principal axes, counted on
  equally many frames from each set (the larger set is subsampled).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from pianoverse.atomic import atomic_write_bytes, atomic_write_json
from pianoverse.data import features as F
from pianoverse.data.build_record import read_build_record
from pianoverse.data.columns import column_array

PCA_AXES = 10
GRID_AXES, GRID_BINS = 3, 10
MAX_COVERAGE_FRAMES = 20_000  # subsample per set, for speed
RAW_FRAME_BYTES = (
    F.dataset_features()[F.STATE]["shape"][0]
    + F.dataset_features()[F.ENV_STATE]["shape"][0]
    + F.dataset_features()[F.ACTION]["shape"][0]
) * 4  # 1183 float32 values
RP1M_F1_BANDS = (0.75, 0.5)  # RP1M quality: 79.00% of agents > 0.75, 99.89% > 0.5 [RP1M-paper §4.3]


def _subsample(x: np.ndarray, seed: int = 0) -> np.ndarray:
    if len(x) <= MAX_COVERAGE_FRAMES:
        return x
    return x[np.random.default_rng(seed).choice(len(x), MAX_COVERAGE_FRAMES, replace=False)]


def coverage(expert: np.ndarray, union: np.ndarray) -> dict[str, float]:
    """Spread of the expert-only states vs the union (see module docstring); deterministic."""
    expert, union = _subsample(expert.astype(np.float64)), _subsample(union.astype(np.float64))
    mu, sd = union.mean(0), np.maximum(union.std(0), 1e-6)
    zu, ze = (union - mu) / sd, (expert - mu) / sd
    _, _, vt = np.linalg.svd(zu - zu.mean(0), full_matrices=False)
    k = min(PCA_AXES, vt.shape[0])
    pu, pe = zu @ vt[:k].T, ze @ vt[:k].T
    logvol = lambda p: float(np.sum(np.log(np.maximum(p.std(0), 1e-9))))  # noqa: E731
    g = min(GRID_AXES, k)
    lo, hi = np.quantile(pu[:, :g], 0.005, axis=0), np.quantile(pu[:, :g], 0.995, axis=0)
    width = np.maximum(hi - lo, 1e-9) / GRID_BINS

    def cells(p: np.ndarray) -> int:
        # equal sample sizes: a bigger set would fill more cells from its size alone
        p = p[np.random.default_rng(0).choice(len(p), n_cells, replace=False)] if len(p) > n_cells else p
        return len({tuple(c) for c in np.clip(((p[:, :g] - lo) // width).astype(int), 0, GRID_BINS - 1)})

    n_cells = min(len(pe), len(pu))

    out = {
        "expert_frames": float(len(expert)),
        "union_frames": float(len(union)),
        "expert_mean_std": float(expert.std(0).mean()),
        "union_mean_std": float(union.std(0).mean()),
        "expert_pca_log_volume": logvol(pe),
        "union_pca_log_volume": logvol(pu),
        "expert_grid_cells": float(cells(pe)),
        "union_grid_cells": float(cells(pu)),
        "pca_axes": float(k),
    }
    out["mean_std_ratio"] = out["union_mean_std"] / max(out["expert_mean_std"], 1e-12)
    out["pca_log_volume_gain"] = out["union_pca_log_volume"] - out["expert_pca_log_volume"]
    out["grid_cells_ratio"] = out["union_grid_cells"] / max(out["expert_grid_cells"], 1.0)
    return out


def _load_states(root: Path) -> tuple[np.ndarray, np.ndarray]:
    """(observation.state (N, 76), episode_index (N,)) of the whole dataset."""
    import pyarrow.parquet as pq

    states, eps = [], []
    for p in sorted((root / "data").rglob("*.parquet")):
        t = pq.read_table(p, columns=[F.STATE, "episode_index"])
        states.append(column_array(t, F.STATE))
        eps.append(column_array(t, "episode_index"))
    return np.concatenate(states), np.concatenate(eps)


def dataset_coverage(root: Path) -> dict[str, Any]:
    """Coverage per song (songs that have relabelled episodes) and its mean over songs."""
    import pyarrow.parquet as pq

    side = pq.read_table(root / F.EPISODES_TABLE).to_pylist()
    states, ep = _load_states(root)
    per_song: dict[str, dict[str, float]] = {}
    for song in dict.fromkeys(r["song_id"] for r in side):
        rows = [r for r in side if r["song_id"] == song]
        exp_eps = [r["episode_index"] for r in rows if r["label_source"] == "expert"]
        all_eps = [r["episode_index"] for r in rows]
        if len(all_eps) == len(exp_eps) or not exp_eps:
            continue
        per_song[song] = coverage(states[np.isin(ep, exp_eps)], states[np.isin(ep, all_eps)])
    if not per_song:
        return {"per_song": {}, "mean": None}
    keys = next(iter(per_song.values())).keys()
    return {
        "per_song": per_song,
        "mean": {k: float(np.mean([v[k] for v in per_song.values()])) for k in keys},
    }


def _dir_bytes(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file()) if path.exists() else 0


def _distribution(x: list[float]) -> dict[str, float]:
    a = np.asarray([v for v in x if np.isfinite(v)], dtype=np.float64)
    if a.size == 0:
        return {"n": 0.0}
    q = np.quantile(a, [0.1, 0.5, 0.9])
    out = {
        "n": float(a.size),
        "mean": float(a.mean()),
        "std": float(a.std()),
        "min": float(a.min()),
        "q10": float(q[0]),
        "median": float(q[1]),
        "q90": float(q[2]),
        "max": float(a.max()),
    }
    for band in RP1M_F1_BANDS:
        out[f"frac_above_{band}"] = float(np.mean(a > band))
    return out


def build_cost(built: list[dict[str, Any]], frames: int, merge_cpu_s: float) -> dict[str, float | None]:
    """CPU cost of the build: the songs' (expert, env and student: each song's last run, as its song.json
    records it) and the merge's, and frames per CPU-second of each and of both together. A rate that is not
    defined (no frame rolled out: a work dir seeded with finished episodes; an unmeasured merge) is None, so
    ``build_report.json`` stays strict JSON."""
    costs = [s["cost"] for s in built if s.get("cost")]
    cpu = float(sum(c["cpu_s"] for c in costs))
    new_frames = int(sum(c["frames"] for c in costs))
    songs_rate = new_frames / cpu if cpu > 0 and new_frames > 0 else None
    merge_rate = frames / merge_cpu_s if merge_cpu_s > 0 and np.isfinite(merge_cpu_s) else None
    both = None if songs_rate is None or merge_rate is None else 1.0 / (1.0 / songs_rate + 1.0 / merge_rate)
    return {
        "songs_measured": float(len(costs)),
        "songs_cpu_s": cpu,
        "songs_frames": float(new_frames),
        "songs_frames_per_cpu_s": songs_rate,
        "merge_cpu_s": merge_cpu_s if np.isfinite(merge_cpu_s) else None,
        "merge_frames_per_cpu_s": merge_rate,
        "frames_per_cpu_s": both,  # CPU per frame adds up
    }


def build_report(
    card: Any,
    root: Path,
    work: Path,
    built: list[dict[str, Any]],
    skipped: list[dict[str, Any]],
    wall_s: float,
    merge_cpu_s: float = float("nan"),
) -> dict[str, Any]:
    import pyarrow.parquet as pq

    info = json.loads((root / "meta" / "info.json").read_text())
    side = pq.read_table(root / F.EPISODES_TABLE).to_pylist()
    expert = [r for r in side if r["label_source"] == "expert"]
    frames = int(info["total_frames"])
    data_bytes, total_bytes = _dir_bytes(root / "data"), _dir_bytes(root / "data") + _dir_bytes(root / "meta")
    spec = card.spec
    return {
        **spec.identity(),
        "work_dir": str(work),
        "wall_s_this_run": wall_s,
        "cost": build_cost(built, frames, merge_cpu_s),
        "songs": {
            "built": [s["song_id"] for s in built],
            "skipped": skipped,
            "n_built": len(built),
            "n_skipped": len(skipped),
        },
        "episodes": {"total": len(side), "expert": len(expert), "relabel": len(side) - len(expert)},
        "frames": frames,
        "bytes": {
            "data": data_bytes,
            "data_and_meta": total_bytes,
            "per_frame": data_bytes / max(frames, 1),
            "raw_float32_per_frame": RAW_FRAME_BYTES,
            "ratio_to_raw_float32": data_bytes / max(frames * RAW_FRAME_BYTES, 1),
        },
        "expert_f1": {
            "per_rollout": _distribution([r["f1"] for r in expert]),
            "per_song": _distribution([s["expert_f1"] for s in built]),
        },
        "expert_return": _distribution([r["return"] for r in expert]),
        "relabel": {s["song_id"]: s["relabel"] for s in built if s.get("relabel")},
        "coverage": dataset_coverage(root) if len(side) > len(expert) else None,
    }


def _fmt(v: Any) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def _cost_lines(cost: dict[str, float | None] | None) -> list[str]:
    if not cost or cost.get("songs_cpu_s") is None:
        return []
    if cost.get("songs_frames_per_cpu_s") is None:
        songs = f"songs {cost['songs_cpu_s']:.0f} s, no frame rolled out (every episode was in the work dir)"
    else:
        songs = (
            f"songs {cost['songs_cpu_s']:.0f} s for {cost['songs_frames']:.0f} frames "
            f"({cost['songs_frames_per_cpu_s']:.1f} frames per CPU-second, expert included)"
        )
    merge = (
        ""
        if cost.get("merge_frames_per_cpu_s") is None
        else f", merge {cost['merge_cpu_s']:.0f} s ({cost['merge_frames_per_cpu_s']:.0f} frames/CPU-s)"
    )
    both = (
        ""
        if cost.get("frames_per_cpu_s") is None
        else f"; together {cost['frames_per_cpu_s']:.1f} frames per CPU-second"
    )
    return [f"- CPU: {songs}{merge}{both}"]


def render_report_md(rep: dict[str, Any]) -> str:
    b, e = rep["bytes"], rep["episodes"]
    lines = [
        f"# Build report: {rep['name']} {rep['version']} (`{rep['version_tag']}`)",
        "",
        f"- songs built: {rep['songs']['n_built']}, skipped: {rep['songs']['n_skipped']}",
        f"- episodes: {e['total']} ({e['expert']} expert rollouts, {e['relabel']} relabelled)",
        f"- frames: {rep['frames']}",
        f"- bytes on disk (data/): {b['data']} ({b['per_frame']:.1f} B/frame, {b['ratio_to_raw_float32']:.3f}x raw float32 "
        f"of {b['raw_float32_per_frame']} B/frame)",
        f"- wall time of this run: {rep['wall_s_this_run']:.1f} s (a resumed build counts only its own run)",
        *_cost_lines(rep.get("cost")),
        "",
        "## Expert F1 (per rollout)",
        "",
        "| " + " | ".join(rep["expert_f1"]["per_rollout"]) + " |",
        "|" + "---|" * len(rep["expert_f1"]["per_rollout"]),
        "| " + " | ".join(_fmt(v) for v in rep["expert_f1"]["per_rollout"].values()) + " |",
        "",
    ]
    if rep["songs"]["skipped"]:
        lines += (
            ["## Skipped songs", ""]
            + [
                f"- `{s['song_id']}`{' (failed; a rerun of the build retries it)' if s.get('failed') else ''}: "
                f"{s['reason']}"
                for s in rep["songs"]["skipped"]
            ]  # fmt: skip
            + [""]
        )
    if rep["relabel"]:
        lines += [
            "## Relabelling (DAgger rounds)",
            "",
            "| song | round | student return | x expert | student F1 | train loss |",
            "|---|---|---|---|---|---|",
        ]
        for song, r in rep["relabel"].items():
            for x in r["rounds"]:
                lines.append(
                    f"| {song} | {x['round']} | {x['student_return']:.3g} | {x['return_fraction']:.3f} | "
                    f"{x['student_f1']:.3f} | {_fmt(x['train_loss'])} |"
                )
        lines.append("")
    cov = rep.get("coverage")
    if cov and cov.get("mean"):
        m = cov["mean"]
        lines += [
            "## State coverage (observation.state, mean over songs)",
            "",
            "| metric | expert only | expert + relabel | gain |",
            "|---|---|---|---|",
            f"| mean per-dim std | {m['expert_mean_std']:.4g} | {m['union_mean_std']:.4g} | x{m['mean_std_ratio']:.3f} |",
            f"| PCA log-volume ({int(m['pca_axes'])} axes) | {m['expert_pca_log_volume']:.3f} | "
            f"{m['union_pca_log_volume']:.3f} | {m['pca_log_volume_gain']:+.3f} nats |",
            f"| occupied grid cells (top-3 PCs) | {m['expert_grid_cells']:.0f} | {m['union_grid_cells']:.0f} | "
            f"x{m['grid_cells_ratio']:.3f} |",
            "",
        ]
    return "\n".join(lines) + "\n"


def write_report(root: Path, rep: dict[str, Any]) -> None:
    atomic_write_json(root / "build_report.json", rep, sort_keys=True)
    atomic_write_bytes(root / "build_report.md", render_report_md(rep).encode())


def _licence_counts(root: Path) -> dict[str, int]:
    build = read_build_record(root, required=True)
    out: dict[str, int] = {}
    for s in build["songs"]:
        out[s["licence"]] = out.get(s["licence"], 0) + 1
    return out


def render_card(card: Any, root: Path, rows: list[dict[str, Any]]) -> str:
    """The card README as shipped with the data: the card as written plus a generated 'This build' section.

    Deterministic (no times, no paths), so a rebuild gives the same README.
    """
    info = json.loads((root / "meta" / "info.json").read_text())
    songs = list(dict.fromkeys(r["song_id"] for r in rows))
    n_relabel = sum(r["label_source"] == "relabel" for r in rows)
    f1 = [r["f1"] for r in rows if r["label_source"] == "expert" and np.isfinite(r["f1"])]
    spec = card.spec
    body = [
        "",
        "## This build (generated)",
        "",
        f"- version `{spec.version}` (Hub tag `{spec.version_tag}`), LeRobot codebase `{spec.codebase_version}`",
        f"- spec fingerprint `{spec.fingerprint()[:16]}`",
        f"- songs: {len(songs)}; episodes: {info['total_episodes']} ({len(rows) - n_relabel} expert, {n_relabel} relabelled); "
        f"frames: {info['total_frames']} at {info['fps']} Hz",
        f"- expert rollout key F1: mean {np.mean(f1):.3f}, median {np.median(f1):.3f}"
        if f1
        else "- expert F1: n/a",
        "",
        "Licences of the songs in this build (from their sources):",
        "",
        *[f"- {lic} ({n} song{'s' if n > 1 else ''})" for lic, n in _licence_counts(root).items()],
        "",
        "Per-episode metadata (song, specialist, seed, F1, label source) is in "
        f"`{F.EPISODES_TABLE}`; file checksums in `{F.CHECKSUMS_FILE}`.",
        "",
    ]
    return card.readme.rstrip("\n") + "\n" + "\n".join(body)
