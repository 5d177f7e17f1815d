"""The demo's FMT figure over seeds: how far one ``make demo`` figure can be trusted.

Runs ``pianoverse demo --seed N`` for each seed that has no summary yet in ``--out`` (the seeds share the dataset
and the reference rows; each has its own FMT training, DAgger rounds and eval), then prints one markdown table:
the FMT's F1 in and out of distribution per seed, their mean ± SD and range, beside the zero / IK / plan rows the
demo prints, and each seed's wall time. Several recipes (``--recipe`` repeated, each with its own ``--out``) give
one row block each, so settings are compared on their spread.

    .venv/bin/python experiments/demo_seeds/demo_seeds.py --recipe recipes/demo.yaml --out runs/demo_seeds \\
        --seeds 1000 1001 1002

``experiments/demo_seeds/run.sh`` is the run behind ``docs/results/demo.md``.
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path
from typing import Any


def summary_path(out: Path, seed: int) -> Path:
    return out / f"demo_summary_seed{seed}.json"


def run_missing(recipe: Path, out: Path, seeds: list[int]) -> None:
    """``pianoverse demo --seed N`` for every seed of ``seeds`` without a summary in ``out``."""
    from pianoverse.pipelines.demo import run_demo

    for seed in seeds:
        if not summary_path(out, seed).is_file():
            run_demo(recipe, out, seed=seed)


def spread(values: list[float]) -> str:
    if len(values) == 1:
        return f"{values[0]:.3f}"
    sd = statistics.stdev(values)
    return f"{statistics.mean(values):.3f} ± {sd:.3f} ({min(values):.3f}–{max(values):.3f})"


def rows(label: str, summaries: list[dict[str, Any]]) -> list[str]:
    """The per-seed rows and the spread row of one recipe."""
    out = []
    for s in summaries:
        f1 = s["f1"]
        out.append(
            f"| {label} | {s['seed']} | {s['dagger_rounds']} | {f1['in']['f1_mean']:.3f} | "
            f"{f1['in']['onset_f1_mean']:.3f} | {f1['ood']['f1_mean']:.3f} | {s['wall_s']:.0f} |"
        )
    ins = [s["f1"]["in"]["f1_mean"] for s in summaries]
    onsets = [s["f1"]["in"]["onset_f1_mean"] for s in summaries]
    oods = [s["f1"]["ood"]["f1_mean"] for s in summaries]
    n = f"{len(summaries)} seed" + ("s" if len(summaries) > 1 else "")
    rounds = summaries[0]["dagger_rounds"]
    out.append(
        f"| **{label}** | **{n}** | {rounds} | **{spread(ins)}** | {spread(onsets)} | {spread(oods)} | |"
    )
    return out


def table(blocks: list[tuple[str, list[dict[str, Any]]]]) -> str:
    lines = [
        "| recipe | seed | DAgger rounds | FMT F1 in | FMT onset F1 in | FMT F1 ood | wall s |",
        "|---|---|---|---|---|---|---|",
    ]
    for label, summaries in blocks:
        lines += rows(label, summaries)
    ref = blocks[0][1][0]["reference_f1"]
    lines.append("")
    lines.append(
        "References (the same on every seed): "
        + "; ".join(
            f"{name} {ref[name]['in']['f1_mean']:.3f} in / {ref[name]['ood']['f1_mean']:.3f} ood"
            for name in ref
        )
    )
    lines.append("")
    lines.append(
        "- F1: key-press F1 of one 200-step episode per song, averaged over the demo's 3 in-distribution songs and "
        "2 OOD segments; ± is the sample SD over seeds, the range in brackets."
    )
    lines.append(
        "- wall s: that seed's run; the first seed of a folder also builds the dataset and the reference rows."
    )
    return "\n".join(lines)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--recipe", type=Path, action="append", required=True, help="demo recipe (repeatable)")
    p.add_argument(
        "--out", type=Path, action="append", required=True, help="its output folder (one per recipe)"
    )
    p.add_argument("--seeds", type=int, nargs="+", default=[1000, 1001, 1002])
    p.add_argument("--table-only", action="store_true", help="print the table of the summaries already there")
    a = p.parse_args()
    if len(a.recipe) != len(a.out):
        p.error("give one --out per --recipe")
    blocks = []
    for recipe, out in zip(a.recipe, a.out, strict=True):
        if not a.table_only:
            run_missing(recipe, out, a.seeds)
        found = [
            json.loads(summary_path(out, s).read_text()) for s in a.seeds if summary_path(out, s).is_file()
        ]
        if not found:
            p.error(f"{out}: no demo_summary_seed<N>.json for seeds {a.seeds}")
        blocks.append((recipe.stem, found))
    print(table(blocks))


if __name__ == "__main__":
    main()
