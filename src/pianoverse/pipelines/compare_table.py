"""The comparison's outputs: one row per (model, dataset, size) over its seeds, the paper's figures beside it,
the markdown / CSV / JSON table, the comparisons it supports and the F1-vs-songs plot."""

from __future__ import annotations

import csv
import io
import math
import statistics
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pianoverse.atomic import atomic_write_text
from pianoverse.eval.aggregate import write_json_atomic

# OmniPianist (Chen et al. 2025) F1 read off its Fig. 8/9, (policy type, training songs) -> (in, OOD), on RP1M++;
# RP1M++ is 4-6 F1 points above RP1M (docs/references.md §3, [OP-notes]: secondary, quoted from the figures).
PAPER_F1: dict[tuple[str, int], tuple[float, float]] = {
    ("fmt", 300): (0.85, 0.45),
    ("fm_unet", 300): (0.80, 0.35),
    ("ddim_unet", 300): (0.85, 0.25),
    ("fmt", 900): (0.80, 0.55),
}
PAPER_RP1M_GAP = (0.04, 0.06)
PAPER_SOURCE = "OmniPianist Fig. 8/9 (docs/references.md §3, secondary reading of the figures)"


@dataclass
class CompareResult:
    rows: list[dict[str, Any]]
    markdown: str
    files: dict[str, Path]


def _stats(values: list[float]) -> dict[str, Any]:
    """Mean, sample SD (None for one value), min and max of the per-seed figures."""
    vals = [v for v in values if v is not None and math.isfinite(v)]
    if not vals:
        return {"mean": None, "sd": None, "min": None, "max": None}
    sd = statistics.stdev(vals) if len(vals) > 1 else None
    return {"mean": statistics.fmean(vals), "sd": sd, "min": min(vals), "max": max(vals)}


def _group(records: list[dict[str, Any]]) -> list[list[dict[str, Any]]]:
    """Records of the same (model, dataset, size): one row's seeds. Rows go by dataset, then model (each in order
    of first appearance), then training songs; untrained baselines last."""
    groups: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for r in records:
        groups.setdefault((r["model"], r.get("dataset", ""), r["train_size"]), []).append(r)
    datasets = list(dict.fromkeys(k[1] for k in groups))
    models = list(dict.fromkeys(k[0] for k in groups))

    def order(g: list[dict[str, Any]]) -> tuple[int, int, int, int]:
        r = g[0]
        n = int(r["n_train_songs"])
        return (n == 0, datasets.index(r.get("dataset", "")), models.index(r["model"]), n)

    return sorted(groups.values(), key=order)


def _mean_of(records: list[dict[str, Any]], column: str, metric: str, stat: str = "mean") -> float | None:
    vals = [((r["eval"].get(column) or {}).get(metric) or {}).get(stat) for r in records]
    vals = [v for v in vals if v is not None]
    return statistics.fmean(vals) if vals else None


def paper_figures(row: dict[str, Any]) -> str:
    """The paper's in / OOD F1 for this row's model and size, or its RP1M gap for an RP1M row; '' if none."""
    key = (str(row.get("policy_type")), int(row["n_train_songs"]))
    if key not in PAPER_F1:
        return ""
    if row.get("dataset_kind") == "rp1m":
        lo, hi = PAPER_RP1M_GAP
        return f"{lo * 100:.0f}–{hi * 100:.0f} pts below RP1M++"
    f_in, f_ood = PAPER_F1[key]
    return f"{f_in:.2f} / {f_ood:.2f}"


def table_rows(records: list[dict[str, Any]], columns: list[str]) -> list[dict[str, Any]]:
    """One flat row per (model, dataset, size): its cells' budget, then per eval split the F1 over seeds (mean,
    SD, min, max; each seed's figure is the mean over the split's songs), the per-song SD and median, P, R."""
    rows = []
    for group in _group(records):
        r = group[0]
        budget = r.get("budget") or {}
        row: dict[str, Any] = {"model": r["model"], "policy_type": r.get("policy_type", r["model"]),
                               "dataset": r.get("dataset", ""), "dataset_kind": r.get("dataset_kind", ""),
                               "train_size": r["train_size"], "n_train_songs": r["n_train_songs"],
                               "n_train_episodes": r["n_train_episodes"], "n_seeds": len(group),
                               "seeds": " ".join(str(g.get("seed")) for g in group),
                               "train_s": round(statistics.fmean(float(g["train_s"]) for g in group), 1),
                               "train_steps": budget.get("steps"),
                               "epochs_of_cell_frames": budget.get("epochs_of_cell_frames")}  # fmt: skip
        for c in columns:
            per_seed = [((g["eval"].get(c) or {}).get("f1") or {}).get("mean") for g in group]
            s = _stats(per_seed)
            row[f"{c}_n_songs"] = (r["eval"].get(c) or {}).get("n_songs")
            row[f"{c}_f1_mean"], row[f"{c}_f1_sd_seeds"] = s["mean"], s["sd"]
            row[f"{c}_f1_min"], row[f"{c}_f1_max"] = s["min"], s["max"]
            for stat in ("std", "median", "iqr"):  # over the songs of one cell, averaged over the seeds
                row[f"{c}_f1_{stat}"] = _mean_of(group, c, "f1", stat)
            row[f"{c}_precision"] = _mean_of(group, c, "precision")
            row[f"{c}_recall"] = _mean_of(group, c, "recall")
            row[f"{c}_onset_f1"] = _mean_of(group, c, "onset_f1")
        row["paper_in_ood"] = paper_figures(row)
        rows.append(row)
    return rows


def _f(x: Any, d: int = 3) -> str:
    return "–" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{d}f}"


def f1_cell(row: dict[str, Any], c: str) -> str:
    """``mean ± SD (min–max)`` over seeds, or the single seed's figure."""
    if row[f"{c}_f1_sd_seeds"] is None:
        return _f(row[f"{c}_f1_mean"])
    return (f"{_f(row[f'{c}_f1_mean'])} ± {_f(row[f'{c}_f1_sd_seeds'])} "
            f"({_f(row[f'{c}_f1_min'])}–{_f(row[f'{c}_f1_max'])})")  # fmt: skip


def markdown_table(rows: list[dict[str, Any]], columns: list[str]) -> str:
    head = ["model", "dataset", "train set", "songs", "episodes", "steps", "epochs (own data)", "seeds"]
    for c in columns:
        head += [f"{c} F1", f"{c} P", f"{c} R"]
    head.append("paper in / OOD")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [r["model"], r["dataset"] or "–", r["train_size"], str(r["n_train_songs"]),
                 str(r["n_train_episodes"]), "–" if r.get("train_steps") is None else str(r["train_steps"]),
                 _f(r.get("epochs_of_cell_frames"), 1), str(r["n_seeds"])]  # fmt: skip
        for c in columns:
            cells += [f1_cell(r, c), _f(r[f"{c}_precision"]), _f(r[f"{c}_recall"])]
        cells.append(r["paper_in_ood"] or "–")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def caption(columns: list[str], rows: list[dict[str, Any]], info: dict[str, Any] | None) -> str:
    """How the figures were made: the metric, the spread, the eval cap, and where our songs differ."""
    info = info or {}
    splits = info.get("splits") or {}
    n_songs = {c: next((r[f"{c}_n_songs"] for r in rows), "?") for c in columns}
    where = ", ".join(f"{c} = `{splits.get(c, c)}` ({n_songs[c]} song{'' if n_songs[c] == 1 else 's'})"
                      for c in columns)  # fmt: skip
    cap = info.get("max_steps")
    lines = [
        f"F1 = RoboPianist per-step key-press F1 (P, R: precision, recall) of {info.get('episodes', 1)} episode(s) "
        f"per song, averaged over the songs of each eval split: {where}.",
        "With several seeds a cell reads mean ± SD over seeds (sample SD, n = the seeds column) and the seeds' "
        "min–max in brackets; with one seed, that seed's figure. The CSV also has each cell's spread over songs.",
        f"Each eval episode is capped at {cap} control steps ({cap / 20:g} s at 20 Hz) of its song."
        if cap
        else "Eval episodes play each song to its end.",
        f"Paper: {PAPER_SOURCE}. Its OOD set is 100 GiantMIDI-Piano pieces and its in-distribution set ETUDE-12; "
        "ours are the catalogue segments named above (pianoverse.music: robopianist and the music21 corpus), "
        "so the columns are read side by side, not as the same measurement.",
    ]
    return "\n".join(f"- {line}" for line in lines)


def _spread(row: dict[str, Any], c: str) -> float:
    return row[f"{c}_f1_sd_seeds"] or 0.0


def comparisons(rows: list[dict[str, Any]], columns: list[str]) -> list[str]:
    """What the table says, computed from it: each model's F1 against training songs, each model against the
    others at the same dataset and size, and RP1M++ against RP1M. A difference is 'beyond the spread' when the
    two rows' mean ± SD (over seeds) intervals do not overlap."""
    trained = [r for r in rows if r["n_train_songs"] > 0]
    out = []
    c = "ood" if "ood" in columns else columns[-1]
    for key in dict.fromkeys((r["model"], r["dataset"]) for r in trained):
        series = sorted(
            (r for r in trained if (r["model"], r["dataset"]) == key), key=lambda r: r["n_train_songs"]
        )
        vals = [r[f"{c}_f1_mean"] for r in series]
        if len(series) > 1 and None not in vals:
            rises = all(b > a for a, b in zip(vals, vals[1:], strict=False))
            steps = ", ".join(f"{r['n_train_songs']}: {f1_cell(r, c)}" for r in series)
            out.append(f"{key[0]} on {key[1]}, {c} F1 by training songs: {steps}; rises at every step: "
                       f"{'yes' if rises else 'no'}")  # fmt: skip
    order = {id(r): (r.get("policy_type") != "fmt", r["model"]) for r in trained}  # FMT first: "fmt − ddim"
    for a in trained:
        for b in trained:
            same = (a["dataset"], a["n_train_songs"]) == (b["dataset"], b["n_train_songs"])
            if same and order[id(a)] < order[id(b)] and None not in (a[f"{c}_f1_mean"], b[f"{c}_f1_mean"]):
                out.append(
                    _versus(
                        a, b, c, f"{a['model']} − {b['model']} ({a['dataset']}, {a['n_train_songs']} songs)"
                    )
                )
            if (a["model"], a["n_train_songs"]) == (b["model"], b["n_train_songs"]) and (
                a.get("dataset_kind"), b.get("dataset_kind")) == ("rp1m-plus-plus", "rp1m"):  # fmt: skip
                lo, hi = PAPER_RP1M_GAP
                out.append(_versus(a, b, c, f"RP1M++ − RP1M ({a['model']}, {a['n_train_songs']} songs)")
                           + f"; paper: +{lo * 100:.0f} to +{hi * 100:.0f} points")  # fmt: skip
    return out


def _versus(a: dict[str, Any], b: dict[str, Any], c: str, label: str) -> str:
    diff = a[f"{c}_f1_mean"] - b[f"{c}_f1_mean"]
    seeds = f"seeds {a['n_seeds']} / {b['n_seeds']}"
    if max(a["n_seeds"], b["n_seeds"]) < 2:  # one seed each: no spread to measure a difference against
        return f"{label}: {c} F1 {diff * 100:+.1f} points ({seeds}); no seed spread to compare with"
    beyond = abs(diff) > _spread(a, c) + _spread(b, c)
    return (f"{label}: {c} F1 {diff * 100:+.1f} points ({seeds}); "
            f"{'beyond' if beyond else 'within'} the seed spread")  # fmt: skip


def plot_f1_vs_songs(rows: list[dict[str, Any]], columns: list[str], path: Path) -> Path:
    """F1 against the number of training songs: one colour per (model, dataset), one line style per eval split,
    error bars = SD over seeds where a row has several."""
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
    lines = list(dict.fromkeys((r["model"], r["dataset"]) for r in rows))
    several = len({d for _, d in lines}) > 1
    styles = ["-o", "--s", ":^", "-.d"]
    cmap = plt.get_cmap("tab10")
    for mi, (m, d) in enumerate(lines):
        mr = sorted(
            (r for r in rows if (r["model"], r["dataset"]) == (m, d)), key=lambda r: r["n_train_songs"]
        )
        x = [r["n_train_songs"] for r in mr]
        for ci, c in enumerate(columns):
            y = [r[f"{c}_f1_mean"] if r[f"{c}_f1_mean"] is not None else float("nan") for r in mr]
            e = [r[f"{c}_f1_sd_seeds"] or 0.0 for r in mr]
            ax.errorbar(x, y, yerr=e, fmt=styles[ci % len(styles)], color=cmap(mi % 10), capsize=3,
                        label=f"{m}{' (' + d + ')' if several else ''} · {c}")  # fmt: skip
    xs = sorted({r["n_train_songs"] for r in rows})
    if xs and xs[-1] / max(1, xs[0]) >= 10:
        ax.set_xscale("log")
    ax.set_xticks(xs, [str(x) for x in xs])
    ax.set_xlabel("training songs")
    ax.set_ylabel("key F1 (mean over songs; bars: SD over seeds)")
    vals = [r[f"{c}_f1_mean"] + _spread(r, c) for r in rows + base_rows for c in columns
            if r[f"{c}_f1_mean"] is not None]  # fmt: skip
    ax.set_ylim(0, min(1.02, max(0.1, 1.2 * max(vals, default=1.0))))  # tiny CPU-scale F1 stays readable
    ax.set_title("F1 vs training-set size")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return _save(fig, path)


def write_table(records: list[dict[str, Any]], columns: list[str], out: Path, title: str,
                caption_info: dict[str, Any] | None = None) -> CompareResult:  # fmt: skip
    rows = table_rows(records, columns)
    md = markdown_table(rows, columns)
    out = Path(out)
    files = {"md": out / "compare.md", "csv": out / "compare.csv", "json": out / "compare.json",
             "png": out / "f1_vs_songs.png"}  # fmt: skip
    found = comparisons(rows, columns)
    text = (f"# {title}\n\n{md}\n\n{caption(columns, rows, caption_info)}\n\n"
            + ("## What the table shows\n\n" + "\n".join(f"- {f}" for f in found) + "\n\n" if found else "")
            + "![F1 vs training songs](f1_vs_songs.png)\n")  # fmt: skip
    atomic_write_text(files["md"], text)
    buf = io.StringIO()
    if rows:
        w = csv.DictWriter(buf, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    atomic_write_text(files["csv"], buf.getvalue())
    write_json_atomic(
        {"columns": columns, "rows": rows, "comparisons": found, "cells": records}, files["json"]
    )
    plot_f1_vs_songs(rows, columns, files["png"])
    return CompareResult(rows=rows, markdown=md, files=files)
