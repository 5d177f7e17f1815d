"""Markdown + self-contained HTML report of an ``eval_info.json``, with matplotlib PNG plots.

Plots: F1 per song (bar, one colour per split), F1 distribution per split (box + points), and for a
few songs a piano roll of the score (target keys) against what was played.
"""

from __future__ import annotations

import base64
import html
import math
from pathlib import Path
from typing import Any

import numpy as np

from pianoverse.atomic import atomic_file, atomic_write_text
from pianoverse.env.layout import CONTROL_HZ, N_KEYS

HEADLINE = ("f1", "precision", "recall", "sustain_f1", "onset_f1", "onset_median_abs_error_ms")
N_PIANOROLLS = 3
DPI = 110


def _mpl():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _fmt(x: Any, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    if isinstance(x, float):
        return f"{x:.{digits}f}"
    return str(x)


def _split_colors(groups: list[str]) -> dict[str, Any]:
    plt = _mpl()
    cmap = plt.get_cmap("tab10")
    return {g: cmap(i % 10) for i, g in enumerate(groups)}


def plot_f1_per_song(info: dict[str, Any], path: Path) -> Path:
    """Bar per song (mean F1 over its episodes), coloured by split, error bar = std over episodes."""
    plt = _mpl()
    tasks = info["per_task"]
    groups = list(dict.fromkeys(t["task_group"] for t in tasks))
    colors = _split_colors(groups)
    f1 = [_nan(t["metrics"].get("f1_mean")) for t in tasks]
    err = [float(np.nanstd(_arr(t["metrics"].get("f1", [])))) if len(t["metrics"].get("f1", [])) > 1 else 0.0
           for t in tasks]  # fmt: skip
    width = max(6.0, min(24.0, 0.35 * len(tasks) + 2))
    fig, ax = plt.subplots(figsize=(width, 4))
    x = np.arange(len(tasks))
    ax.bar(x, np.nan_to_num(f1), yerr=err, color=[colors[t["task_group"]] for t in tasks], capsize=2)
    ax.set_xticks(x, [_short(t["task_id"]) for t in tasks], rotation=60, ha="right", fontsize=7)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("per-step key F1")
    ax.set_title("F1 per song (mean over episodes)")
    from matplotlib.patches import Patch

    ax.legend(handles=[Patch(color=colors[g], label=g) for g in groups], title="split", fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    return _save(fig, path)


def plot_f1_by_split(info: dict[str, Any], path: Path) -> Path:
    """Box plot of per-song F1 for each split, with the songs as jittered points (n is often small)."""
    plt = _mpl()
    tasks = info["per_task"]
    groups = list(dict.fromkeys(t["task_group"] for t in tasks))
    colors = _split_colors(groups)
    data = [[_nan(t["metrics"].get("f1_mean")) for t in tasks if t["task_group"] == g] for g in groups]
    data = [[v for v in d if math.isfinite(v)] for d in data]
    fig, ax = plt.subplots(figsize=(max(4.0, 1.6 * len(groups) + 2), 4))
    ax.boxplot([d if d else [np.nan] for d in data], tick_labels=groups, showmeans=True)
    rng = np.random.default_rng(0)
    for i, (g, d) in enumerate(zip(groups, data, strict=True)):
        ax.scatter(i + 1 + rng.uniform(-0.12, 0.12, len(d)), d, s=14, color=colors[g], alpha=0.8, zorder=3)
    ax.set_ylim(-0.02, 1.05)
    ax.set_ylabel("per-step key F1 (one point per song)")
    ax.set_title("F1 distribution per split")
    ax.grid(axis="y", alpha=0.3)
    return _save(fig, path)


def plot_pianoroll(rollout_npz: Path, path: Path, title: str) -> Path:
    """Score vs played: grey = target only (missed), red = played only (wrong), green = both (hit)."""
    plt = _mpl()
    with np.load(rollout_npz) as z:
        target = z["target_keys"].astype(bool)
        played = z["played_keys"].astype(bool)
        hz = float(z["control_hz"]) if "control_hz" in z else float(CONTROL_HZ)
    used = np.flatnonzero(target.any(0) | played.any(0))
    lo, hi = (int(used.min()), int(used.max()) + 1) if used.size else (0, N_KEYS)
    lo, hi = max(0, lo - 2), min(N_KEYS, hi + 2)
    img = np.ones((hi - lo, target.shape[0], 3))
    hit, miss, wrong = (target & played), (target & ~played), (~target & played)
    for mask, rgb in ((miss, (0.6, 0.6, 0.6)), (wrong, (0.85, 0.15, 0.15)), (hit, (0.1, 0.65, 0.2))):
        img[mask[:, lo:hi].T] = rgb
    fig, ax = plt.subplots(figsize=(10, 3.6))
    t_end = target.shape[0] / hz
    ax.imshow(
        img, aspect="auto", origin="lower", extent=(0, t_end, lo - 0.5, hi - 0.5), interpolation="nearest"
    )
    ax.set_xlabel("time (s)")
    ax.set_ylabel("key (0 = A0)")
    ax.set_title(title, loc="left", fontsize=10)
    for rgb, label in (((0.1, 0.65, 0.2), "hit"), ((0.6, 0.6, 0.6), "missed"), ((0.85, 0.15, 0.15), "wrong")):
        ax.plot([], [], "s", color=rgb, label=label)
    ax.legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), fontsize=8, ncol=3, frameon=False)
    return _save(fig, path)


def write_report(info: dict[str, Any], out_dir: Path, pianoroll_songs: int = N_PIANOROLLS) -> dict[str, Path]:
    """Write ``report.md``, ``report.html`` and ``plots/*.png`` next to ``eval_info.json``."""
    out_dir = Path(out_dir)
    plots = out_dir / "plots"
    files: dict[str, Path] = {
        "f1_per_song": plot_f1_per_song(info, plots / "f1_per_song.png"),
        "f1_by_split": plot_f1_by_split(info, plots / "f1_by_split.png"),
    }
    for t in _pianoroll_tasks(info, pianoroll_songs):
        npz = Path(t["metrics"]["rollout_paths"][0])
        if not npz.is_absolute():
            npz = out_dir / npz
        name = f"pianoroll_{_safe(t['task_id'])}"
        title = f"{t['task_id']} ({t['task_group']}), episode 0, F1 {_fmt(_nan(t['metrics']['f1'][0]))}"
        files[name] = plot_pianoroll(npz, plots / f"{name}.png", title)
    md = _markdown(info, files, out_dir)
    atomic_write_text(out_dir / "report.md", md)
    atomic_write_text(out_dir / "report.html", _html(info, files, out_dir))
    files["report.md"] = out_dir / "report.md"
    files["report.html"] = out_dir / "report.html"
    return files


# ------------------------------------------------------------------ text


def summary_table(info: dict[str, Any]) -> list[list[str]]:
    """Rows: one per split plus 'all', columns = n songs, n episodes, mean / median / SD / IQR of the songs' F1, the
    median over songs of the SD of F1 over a song's episodes ("-" with one episode per song), then the rest."""
    rows = [["split", "songs", "episodes", "F1 mean", "F1 median", "F1 SD (songs)", "F1 IQR", "F1 SD (episodes)",
             "P mean", "R mean", "sustain F1", "onset F1", "onset err (ms)"]]  # fmt: skip
    groups = list(info["per_group"].items()) + [("all", info["overall"])]
    for name, g in groups:
        p = g["piano"]
        rows.append([
            name, str(g.get("n_songs", "")), str(g["n_episodes"]), _fmt(p["f1"]["mean"]), _fmt(p["f1"]["median"]),
            _fmt(p["f1"]["std"]), _fmt(p["f1"]["iqr"]), _fmt(g.get("f1_episode_std", {}).get("median", float("nan"))),
            _fmt(p["precision"]["mean"]), _fmt(p["recall"]["mean"]),
            _fmt(p["sustain_f1"]["mean"]), _fmt(p["onset_f1"]["mean"]), _fmt(p["onset_median_abs_error_ms"]["median"]),
        ])  # fmt: skip
    return rows


def _md_table(rows: list[list[str]]) -> str:
    head, *body = rows
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(r) + " |" for r in body]
    return "\n".join(lines)


def song_table(info: dict[str, Any]) -> list[list[str]]:
    rows = [["split", "song", "episodes", "steps", "F1", "P", "R", "sustain F1", "onset F1", "onset err (ms)",
             "sum reward"]]  # fmt: skip
    for t in info["per_task"]:
        m = t["metrics"]
        rows.append([
            t["task_group"], f"`{t['task_id']}`", str(len(m["sum_rewards"])), str(int(np.mean(m["n_steps"]))),
            _fmt(_nan(m["f1_mean"])), _fmt(_nan(m["precision_mean"])), _fmt(_nan(m["recall_mean"])),
            _fmt(_nan(m["sustain_f1_mean"])), _fmt(_nan(m["onset_f1_mean"])), _fmt(_nan(m["onset_median_abs_error_ms_mean"])),
            _fmt(float(np.mean(m["sum_rewards"])), 1),
        ])  # fmt: skip
    return rows


def _markdown(info: dict[str, Any], files: dict[str, Path], out_dir: Path) -> str:
    meta = info.get("pianoverse", {})
    o = info["overall"]
    lines = [
        f"# Evaluation of `{meta.get('policy', '?')}`",
        "",
        f"Songs: `{meta.get('songs', '?')}` · episodes per song: {meta.get('episodes', '?')} · "
        f"max steps: {meta.get('max_steps', '?')} · {o['n_episodes']} episodes in {o['eval_s']:.1f} s "
        f"({o['eval_ep_s']:.2f} s/episode).",
        "",
        "F1 is RoboPianist's per-step key-press F1 averaged over the steps of an episode (silent steps "
        "with no press count as 1). Per split, each song counts once (its mean over episodes).",
        "",
        "## Per split",
        "",
        _md_table(summary_table(info)),
        "",
        "## Plots",
        "",
    ]
    for name, p in files.items():
        lines += [f"![{name}]({p.relative_to(out_dir)})", ""]
    lines += ["## Per song", "", _md_table(song_table(info)), ""]
    media = [(t["task_id"], v) for t in info["per_task"] for v in t["metrics"].get("video_paths", [])]
    media += [(t["task_id"], a) for t in info["per_task"] for a in t["metrics"].get("audio_paths", [])]
    if media:
        lines += (
            ["## Media", ""] + [f"- `{tid}`: [{Path(p).name}]({_rel(p, out_dir)})" for tid, p in media] + [""]
        )
    return "\n".join(lines)


def _html(info: dict[str, Any], files: dict[str, Path], out_dir: Path) -> str:
    """One file with the PNGs inlined as base64, so it can be mailed or attached as is."""
    meta = info.get("pianoverse", {})

    def table(rows: list[list[str]]) -> str:
        head, *body = rows
        th = "".join(f"<th>{html.escape(c)}</th>" for c in head)
        trs = "".join(
            "<tr>" + "".join(f"<td>{html.escape(c.strip('`'))}</td>" for c in r) + "</tr>" for r in body
        )
        return f"<table><thead><tr>{th}</tr></thead><tbody>{trs}</tbody></table>"

    imgs = "".join(
        f'<figure><img alt="{html.escape(n)}" src="data:image/png;base64,'
        f'{base64.b64encode(p.read_bytes()).decode()}"/><figcaption>{html.escape(n)}</figcaption></figure>'
        for n, p in files.items()
    )
    style = ("body{font-family:sans-serif;max-width:1100px;margin:auto}table{border-collapse:collapse;font-size:13px}"
             "td,th{border:1px solid #ccc;padding:3px 6px;text-align:right}img{max-width:100%}")  # fmt: skip
    return (
        f"<!doctype html><html><head><meta charset='utf-8'><title>pianoverse eval</title><style>{style}</style>"
        f"</head><body><h1>Evaluation of {html.escape(str(meta.get('policy', '?')))}</h1>"
        f"<p>Songs: {html.escape(str(meta.get('songs', '?')))}</p><h2>Per split</h2>{table(summary_table(info))}"
        f"<h2>Plots</h2>{imgs}<h2>Per song</h2>{table(song_table(info))}</body></html>\n"
    )


# ------------------------------------------------------------------ helpers


def _pianoroll_tasks(info: dict[str, Any], n: int) -> list[dict[str, Any]]:
    """The first song of each split, then the next ones, up to ``n`` songs with a saved rollout."""
    with_roll = [t for t in info["per_task"] if t["metrics"].get("rollout_paths")]
    firsts = list({t["task_group"]: t for t in reversed(with_roll)}.values())[::-1]
    rest = [t for t in with_roll if t not in firsts]
    return (firsts + rest)[:n]


def _save(fig, path: Path) -> Path:
    path = Path(path)
    fig.tight_layout()
    with atomic_file(path) as tmp:  # the temp name ends in .png: savefig picks the format from it
        fig.savefig(tmp, dpi=DPI)
    _mpl().close(fig)
    return path


def _nan(x: Any) -> float:
    return float("nan") if x is None else float(x)


def _arr(xs: list[Any]) -> np.ndarray:
    return np.array([_nan(x) for x in xs], dtype=float)


def _short(task_id: str, n: int = 28) -> str:
    return task_id if len(task_id) <= n else "…" + task_id[-(n - 1) :]


def _safe(task_id: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in task_id)


def _rel(p: str, out_dir: Path) -> str:
    try:
        return str(Path(p).resolve().relative_to(out_dir.resolve()))
    except ValueError:
        return p
