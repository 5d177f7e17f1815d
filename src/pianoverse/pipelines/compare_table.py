"""The comparison's outputs: one flat row per cell, the markdown / CSV / JSON table and the F1-vs-songs plot."""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pianoverse.atomic import atomic_write_text
from pianoverse.eval.aggregate import write_json_atomic


@dataclass
class CompareResult:
    rows: list[dict[str, Any]]
    markdown: str
    files: dict[str, Path]


def table_rows(records: list[dict[str, Any]], columns: list[str]) -> list[dict[str, Any]]:
    """One flat row per cell: model, size, songs, then mean/std/median/IQR of F1 (and P, R) per eval split."""
    rows = []
    for r in records:
        row: dict[str, Any] = {"model": r["model"], "train_size": r["train_size"],
                               "n_train_songs": r["n_train_songs"], "n_train_episodes": r["n_train_episodes"],
                               "train_s": round(float(r["train_s"]), 1)}  # fmt: skip
        budget = r.get("budget") or {}
        row["train_steps"] = budget.get("steps")
        row["epochs_of_cell_frames"] = budget.get("epochs_of_cell_frames")
        for c in columns:
            e = r["eval"].get(c, {})
            row[f"{c}_n_songs"] = e.get("n_songs")
            for stat in ("mean", "std", "median", "iqr"):
                row[f"{c}_f1_{stat}"] = (e.get("f1") or {}).get(stat)
            row[f"{c}_precision"] = (e.get("precision") or {}).get("mean")
            row[f"{c}_recall"] = (e.get("recall") or {}).get("mean")
            row[f"{c}_onset_f1"] = (e.get("onset_f1") or {}).get("mean")
        rows.append(row)
    return rows


def _f(x: Any, d: int = 3) -> str:
    return "–" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{d}f}"


def markdown_table(rows: list[dict[str, Any]], columns: list[str]) -> str:
    head = ["model", "train set", "songs", "episodes", "steps", "epochs (own data)"]
    for c in columns:
        head += [f"{c} F1 (mean ± std)", f"{c} F1 median", f"{c} P", f"{c} R"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [r["model"], r["train_size"], str(r["n_train_songs"]), str(r["n_train_episodes"]),
                 "–" if r.get("train_steps") is None else str(r["train_steps"]), _f(r.get("epochs_of_cell_frames"), 1)]  # fmt: skip
        for c in columns:
            cells += [f"{_f(r[f'{c}_f1_mean'])} ± {_f(r[f'{c}_f1_std'])} (n={r[f'{c}_n_songs']})",
                      _f(r[f"{c}_f1_median"]), _f(r[f"{c}_precision"]), _f(r[f"{c}_recall"])]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot_f1_vs_songs(rows: list[dict[str, Any]], columns: list[str], path: Path) -> Path:
    """F1 against the number of training songs: one colour per model, one line style per eval split."""
    from pianoverse.eval.report import _mpl, _save

    plt = _mpl()
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    base_rows = [r for r in rows if r["n_train_songs"] == 0]
    rows = [r for r in rows if r["n_train_songs"] > 0]
    for bi, r in enumerate(base_rows):
        for ci, c in enumerate(columns):
            if r[f"{c}_f1_mean"] is not None:
                ax.axhline(r[f"{c}_f1_mean"], color="0.5", lw=1, ls=["-", "--", ":", "-."][ci % 4],
                           alpha=0.6 + 0.2 * (bi % 2), label=f"{r['model']} · {c}")  # fmt: skip
    models = list(dict.fromkeys(r["model"] for r in rows))
    styles = ["-o", "--s", ":^", "-.d"]
    cmap = plt.get_cmap("tab10")
    for mi, m in enumerate(models):
        mr = sorted((r for r in rows if r["model"] == m), key=lambda r: r["n_train_songs"])
        x = [r["n_train_songs"] for r in mr]
        for ci, c in enumerate(columns):
            y = [r[f"{c}_f1_mean"] if r[f"{c}_f1_mean"] is not None else float("nan") for r in mr]
            e = [r[f"{c}_f1_std"] or 0.0 for r in mr]
            ax.errorbar(x, y, yerr=e, fmt=styles[ci % len(styles)], color=cmap(mi % 10), capsize=3,
                        label=f"{m} · {c}")  # fmt: skip
    xs = sorted({r["n_train_songs"] for r in rows})
    if xs and xs[-1] / max(1, xs[0]) >= 10:
        ax.set_xscale("log")
    ax.set_xticks(xs, [str(x) for x in xs])
    ax.set_xlabel("training songs")
    ax.set_ylabel("per-step key F1 (mean over songs ± std)")
    vals = [r[f"{c}_f1_mean"] + (r[f"{c}_f1_std"] or 0) for r in rows + base_rows for c in columns
            if r[f"{c}_f1_mean"] is not None]  # fmt: skip
    ax.set_ylim(0, min(1.02, max(0.1, 1.2 * max(vals, default=1.0))))  # tiny CPU-scale F1 stays readable
    ax.set_title("F1 vs training-set size")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def write_table(records: list[dict[str, Any]], columns: list[str], out: Path, title: str) -> CompareResult:
    rows = table_rows(records, columns)
    md = markdown_table(rows, columns)
    out = Path(out)
    files = {"md": out / "compare.md", "csv": out / "compare.csv", "json": out / "compare.json",
             "png": out / "f1_vs_songs.png"}  # fmt: skip
    text = (f"# {title}\n\nF1 = RoboPianist per-step key F1, mean over the songs of each eval split "
            f"(± std over songs).\n\n{md}\n\n![F1 vs training songs](f1_vs_songs.png)\n")  # fmt: skip
    atomic_write_text(files["md"], text)
    buf = io.StringIO()
    if rows:
        w = csv.DictWriter(buf, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    atomic_write_text(files["csv"], buf.getvalue())
    write_json_atomic({"columns": columns, "rows": rows, "cells": records}, files["json"])
    plot_f1_vs_songs(rows, columns, files["png"])
    return CompareResult(rows=rows, markdown=md, files=files)
