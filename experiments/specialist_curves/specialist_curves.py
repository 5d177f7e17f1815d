"""Learning curves of plain vs residual DroQ specialists, side by side (the runs of ``run.sh`` beside this script).

    .venv/bin/python experiments/specialist_curves/specialist_curves.py runs/curves [--png curves.png] [--no-step0]
    .venv/bin/python experiments/specialist_curves/specialist_curves.py runs/curves --at 0 50000 200000 \
        --table-only [--markdown]
    .venv/bin/python experiments/specialist_curves/specialist_curves.py runs/curves --at 0 50000 --best 50000 \
        --table-only --markdown
    .venv/bin/python experiments/specialist_curves/specialist_curves.py runs/curves --methods residual_lift_eval5 \
        --no-step0 --at 2500 50000 200000 --window 150000 200000 --grid 11 --table-only --markdown

``--at`` adds the side-by-side table: one row per song, each method's F1 / onset F1 at the named steps (a step the
run has not reached is "-"), the wall time to the last of them, and a median row over the songs that reached each
step; ``--best STEP`` adds each method's best evaluation up to STEP (what its ``best/`` directory held then), and
``--window FROM TO`` the median F1 of its evaluations between those steps, and ``--grid N`` its residual-minus-prior
difference over the fixed grid of N hand offsets, as ``experiments/residual_offsets`` last saved it for the run's
model (with the step of that model). ``--methods`` keeps only the runs with those labels.

Reads every run directory under the root (one named ``<method>__<song>``, as ``run.sh`` writes them, is labelled
``<method>``; any other specialist run dir works, its label is taken from its config.json) and prints, per song,
one row per evaluation step with eval F1 and onset F1 of each method, then a summary row per run: steps reached,
wall time and env steps/s (from metrics.json when the run has stopped). Step 0 is evaluated here (``--no-step0``
skips it): the untrained policy the run started from, scored as the run scores its curve
(``pianoverse.rl.specialist.evaluate_start``: the trainer's ``init_agent`` and ``Evaluator``; for a residual run
that is the prior alone, its residual starts at zero), and kept in the run's ``step0.json``. The load average is
printed beside the figures because the machine the curves come from is shared.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import torch  # noqa: E402
from rich.console import Console  # noqa: E402
from rich.table import Table  # noqa: E402

from pianoverse.atomic import atomic_write_json  # noqa: E402
from pianoverse.control.ik import IKConfig  # noqa: E402
from pianoverse.rl.residual import ResidualConfig  # noqa: E402
from pianoverse.rl.specialist import SpecialistConfig, config_from_dict, evaluate_start  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "residual_offsets"))
from residual_offsets import load_grid  # noqa: E402  (the grid results' format is that study's)

# The config fields step 0's evaluation depends on: a step0.json made under other ones is made again.
STEP0_FIELDS = (
    "song",
    "env_id",
    "env",
    "seed",
    "droq",
    "residual",
    "eval_episodes",
    "eval_env",
    "eval_offsets",
)


def method_of(cfg: SpecialistConfig) -> str:
    """The run's column name: plain, or residual with its prior, the prior's options that differ from the IK's
    defaults, its scale and a non-default warm-up, so runs on differently set priors or learners get their own
    columns; an evaluation other than one episode of the training env is named too."""
    protocol = ""
    if cfg.eval_episodes != 1 or cfg.eval_env:
        protocol = f"eval {cfg.eval_episodes} ep" + "".join(
            f" {k}={v}" for k, v in sorted(cfg.eval_env.items())
        )
    if cfg.residual is None:
        return f"plain DroQ ({protocol})" if protocol else "plain DroQ"
    res = cfg.residual
    changed = ""
    if res.prior == "ik":
        defaults = IKConfig().to_dict()
        changed = "".join(
            f" {k}={v}" for k, v in sorted(res.prior_options.items()) if k in defaults and defaults[k] != v
        )
    learner = f", warmup={res.warmup}" if res.warmup != ResidualConfig().warmup else ""
    learner += f", penalty={res.penalty:g}" if res.penalty != ResidualConfig().penalty else ""
    evaluation = f"; {protocol}" if protocol else ""
    return f"residual DroQ ({res.prior}{changed}, {res.scale:g}{learner}{evaluation})"


def method_label(run: Path, cfg: SpecialistConfig) -> str:
    """The method a run directory names (``<method>__<song>``, as ``run.sh`` writes them, so its field flags need
    not be spelled out again), else :func:`method_of` its config."""
    method, sep, song = run.name.partition("__")
    if sep and cfg.song and song == cfg.song.replace("/", "_"):
        return method
    return method_of(cfg)


def step0(run: Path, cfg: SpecialistConfig) -> dict[str, float]:
    """The evaluation the run would have made before its first step, scored by the run's own protocol (the
    offset grid of ``eval_offsets`` included), kept in ``run/step0.json`` with the fields it depends on."""
    key = {k: v for k, v in cfg.to_dict().items() if k in STEP0_FIELDS}
    cached = run / "step0.json"
    if cached.is_file():
        saved = json.loads(cached.read_text())
        if isinstance(saved, dict) and saved.get("config") == key:
            return saved["evaluation"]
    torch.set_num_threads(1)
    evaluation = evaluate_start(cfg)
    atomic_write_json(cached, {"config": key, "evaluation": evaluation})
    return evaluation


def load_run(
    run: Path, with_step0: bool, grid: int | None = None, methods: list[str] | None = None
) -> dict | None:
    """A run's config, curve (with its step-0 evaluation), metrics and saved grid result; None when ``methods`` is
    given and the run's label is not among them, decided before the step-0 evaluation, which plays episodes."""
    cfg = config_from_dict(json.loads((run / "config.json").read_text()), str(run / "config.json"))
    label = method_label(run, cfg)
    if methods and label not in methods:
        return None
    curve = json.loads((run / "curve.json").read_text()) if (run / "curve.json").is_file() else []
    if with_step0:
        curve = [{"step": 0, "wall_s": 0.0, **step0(run, cfg)}, *curve]
    done = json.loads((run / "metrics.json").read_text()) if (run / "metrics.json").is_file() else {}
    out = {"dir": run, "cfg": cfg, "method": label, "curve": curve, "metrics": done}
    return {**out, "grid": load_grid(run, grid) if grid else None}


def _fmt(x: float | None) -> str:
    return "-" if x is None else f"{x:.3f}"


def best_until(curve: list[dict], step: int) -> dict | None:
    """The evaluation with the highest F1 among those after the start and at most ``step`` (None: the run has not
    reached ``step``). It is what the run's ``best/`` held at that step."""
    if not any(x["step"] >= step for x in curve):
        return None
    return max((x for x in curve if 0 < x["step"] <= step), key=lambda x: x["f1"], default=None)


def window_median(curve: list[dict], low: int, high: int) -> float | None:
    """The median F1 of the evaluations from env step ``low`` to ``high`` (None: the run has not reached ``high``).
    One evaluation moves by about 0.1 from the next, so this says more of where a run stands than its last one."""
    if not any(x["step"] >= high for x in curve):
        return None
    got = [x["f1"] for x in curve if low <= x["step"] <= high]
    return float(np.median(got)) if got else None


def grid_cell(result: dict | None) -> tuple[str, float | None]:
    """A saved grid result as ``prior → residual, difference (SE), above prior @ step``, and the difference (the
    value the median row takes); ``-`` for a run whose model has no saved grid."""
    if result is None:
        return "-", None
    step = str(result.get("step", "?"))
    at = f"{int(step) / 1000:g}k" if step.isdigit() else step
    text = (
        f"{result['prior_mean']:.3f} → {result['specialist_mean']:.3f}, {result['diff_mean']:+.3f} "
        f"({result['diff_se']:.3f}), {int(result['above_prior'])} of {int(result['offsets'])} @ {at}"
    )
    return text, result["diff_mean"]


def table_at(
    runs: list[dict],
    steps: list[int],
    best_to: int | None = None,
    window: tuple[int, int] | None = None,
    grid: int | None = None,
) -> tuple[list[str], list[list[str]]]:
    """The side-by-side table: per song, each method's (F1, onset F1) at each step, then the median per column.

    A song with several runs of one method keeps the run that reached furthest; the median of a column counts only
    the songs that reached its step, and says how many (``n=``). ``best_to`` adds a column per method: the best
    evaluation up to that step and where it was (``0.823 @ 40k``), for the runs that reached it; ``window`` one
    more: the median F1 of the evaluations in that range of steps (:func:`window_median`); ``grid`` one more: the
    run's saved result on the fixed grid of that many offsets (``run["grid"]``, :func:`grid_cell`), whose median
    row is the median residual-minus-prior difference.
    """

    def furthest(r: dict) -> int:
        return max((x["step"] for x in r["curve"]), default=-1)

    methods = list(dict.fromkeys(r["method"] for r in runs))
    chosen: dict[tuple[str, str], dict] = {}
    for r in runs:
        key = (r["cfg"].song, r["method"])
        if key not in chosen or furthest(r) > furthest(chosen[key]):
            chosen[key] = r
    header = ["song"]
    for m in methods:
        header += [f"{m} @ {s / 1000:g}k {what}" for s in steps for what in ("F1", "onset")]
        if best_to is not None:
            header.append(f"{m} best ≤ {best_to / 1000:g}k")
        if window is not None:
            header.append(f"{m} median {window[0] / 1000:g}k–{window[1] / 1000:g}k")
        if grid is not None:
            header.append(f"{m} grid {grid}: prior → residual, diff (SE), above")
        header.append(f"{m} wall min")
    rows, scores = [], []  # scores: per song, the F1 / onset values behind the cells (None = not reached)
    for song in dict.fromkeys(r["cfg"].song for r in runs):
        cells, values = [song], []
        for m in methods:
            run = chosen.get((song, m))
            by_step = {x["step"]: x for x in run["curve"]} if run else {}
            points = [by_step.get(s, {}).get(what) for s in steps for what in ("f1", "onset_f1")]
            reached = [s for s in steps if s in by_step and s > 0]  # step 0 is the start: no time spent
            wall = by_step[reached[-1]].get("wall_s") if reached else None
            values += points
            cells += list(map(_fmt, points))
            if best_to is not None:
                best = best_until(run["curve"], best_to) if run else None
                values.append(None if best is None else best["f1"])
                cells.append("-" if best is None else f"{best['f1']:.3f} @ {best['step'] / 1000:g}k")
            if window is not None:
                med = window_median(run["curve"], *window) if run else None
                values.append(med)
                cells.append(_fmt(med))
            if grid is not None:
                text, diff = grid_cell(run.get("grid") if run else None)
                values.append(diff)
                cells.append(text)
            cells.append("-" if wall is None else f"{wall / 60:.1f}")
        rows.append(cells)
        scores.append(values)
    median = ["median"]
    per_method = 2 * len(steps) + (best_to is not None) + (window is not None) + (grid is not None)
    for i, column in enumerate(zip(*scores, strict=True)):
        got = [v for v in column if v is not None]
        signed = grid is not None and (i + 1) % per_method == 0  # the grid column: a difference
        median.append(f"{float(np.median(got)):{'+' if signed else ''}.3f} (n={len(got)})" if got else "")
        if (i + 1) % per_method == 0:
            median.append("")  # the wall-time column has no median
    return header, [*rows, median]


def _print_curves(console: Console, runs: list[dict], songs: list[str]) -> None:
    """Per song, every evaluation step of each run; then a summary row per run."""
    for song in songs:
        mine = [r for r in runs if r["cfg"].song == song]
        table = Table(title=f"{song}: eval F1 / onset F1 (mean action) vs env steps")
        table.add_column("step", justify="right")
        for r in mine:
            table.add_column(f"{r['method']} F1", justify="right")
            table.add_column("onset F1", justify="right")
        steps = sorted({row["step"] for r in mine for row in r["curve"]})
        for s in steps:
            cells = [str(s)]
            for r in mine:
                row = next((x for x in r["curve"] if x["step"] == s), {})
                cells += [_fmt(row.get("f1")), _fmt(row.get("onset_f1"))]
            table.add_row(*cells)
        console.print(table)
    summary = Table(title="runs: steps reached, wall time, throughput")
    for col in ("song", "method", "steps", "wall (min)", "env steps/s", "final F1", "best F1"):
        summary.add_column(col, justify="left" if col in ("song", "method") else "right")
    for r in runs:
        last = r["curve"][-1] if r["curve"] else {}
        # metrics.json (written when a run stops) has the step and wall time reached past the last evaluation.
        wall = r["metrics"].get("wall_s", last.get("wall_s") or 0.0)
        step = r["metrics"].get("step", last.get("step", 0))
        best = max((x.get("f1") or 0.0 for x in r["curve"]), default=None)
        summary.add_row(r["cfg"].song, r["method"], str(step), f"{wall / 60:.1f}",
                        f"{step / wall:.2f}" if wall else "-", _fmt(last.get("f1")), _fmt(best))  # fmt: skip
    console.print(summary)
    load = os.getloadavg()
    console.print(f"load average now: {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} on {os.cpu_count()} CPUs")


def _plot(runs: list[dict], songs: list[str], png: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(songs), figsize=(5 * len(songs), 3.5), squeeze=False)
    for ax, song in zip(axes[0], songs, strict=True):
        for r in (r for r in runs if r["cfg"].song == song):
            xs = [row["step"] for row in r["curve"]]
            ax.plot(xs, [row.get("f1") for row in r["curve"]], marker="o", label=f"{r['method']} F1")
            ax.plot(xs, [row.get("onset_f1") for row in r["curve"]], ls="--", label="onset F1")
        ax.set(title=song, xlabel="env steps", ylim=(0, 1))
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(png, dpi=100)


def _print_table(console: Console, header: list[str], rows: list[list[str]], markdown: bool) -> None:
    if markdown:
        print("\n".join("| " + " | ".join(r) + " |" for r in [header, ["---"] * len(header), *rows]))
        return
    table = Table(title="F1 / onset F1 at fixed env steps (mean action)")
    for col in header:
        table.add_column(col, justify="left" if col == "song" else "right")
    for row in rows:
        table.add_row(*row)
    console.print(table)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("root", type=Path, help="directory holding the run directories")
    ap.add_argument("--png", type=Path, default=None, help="also plot the curves (needs matplotlib)")
    ap.add_argument("--no-step0", action="store_true", help="do not evaluate the untrained policies")
    ap.add_argument("--at", type=int, nargs="+", default=None, metavar="STEP",
                    help="also print the per-song table of F1 / onset F1 at these env steps (0 = the start)")  # fmt: skip
    ap.add_argument("--best", type=int, default=None, metavar="STEP",
                    help="with --at: add each method's best evaluation up to this env step")  # fmt: skip
    ap.add_argument("--window", type=int, nargs=2, default=None, metavar=("FROM", "TO"),
                    help="with --at: add each method's median F1 of the evaluations from FROM to TO steps")  # fmt: skip
    ap.add_argument("--grid", type=int, default=None, metavar="N",
                    help="with --at: add each run's saved result on the N-offset grid (experiments/residual_offsets)")  # fmt: skip
    ap.add_argument("--methods", nargs="+", default=None, metavar="LABEL",
                    help="keep only the runs with these labels (a curves-script run dir's method name)")  # fmt: skip
    ap.add_argument("--table-only", action="store_true", help="with --at: print only that table")
    ap.add_argument("--markdown", action="store_true", help="with --at: print that table as Markdown")
    args = ap.parse_args()
    if (
        args.table_only or args.markdown or args.best is not None or args.window or args.grid
    ) and not args.at:
        ap.error("--table-only, --markdown, --best, --window and --grid need --at")
    if not args.root.is_dir():
        ap.error(f"{args.root}: no such directory")
    try:
        loaded = [
            load_run(d, not args.no_step0, args.grid, args.methods)
            for d in sorted(args.root.iterdir())
            if (d / "config.json").is_file()
        ]
    except ValueError as err:  # a broken saved grid result names its file
        raise SystemExit(str(err)) from None
    runs = [r for r in loaded if r is not None]
    if not runs:
        which = f" labelled {', '.join(args.methods)}" if args.methods else ""
        raise SystemExit(f"{args.root}: no run directories (with config.json){which} found")
    console = Console(width=240)
    songs = list(dict.fromkeys(r["cfg"].song for r in runs))
    if args.at:
        header, rows = table_at(runs, sorted(set(args.at)), args.best, args.window, args.grid)
        _print_table(console, header, rows, args.markdown)
        if args.table_only:
            return
    _print_curves(console, runs, songs)
    if args.png:
        _plot(runs, songs, args.png)
        console.print(f"wrote {args.png}")


if __name__ == "__main__":
    main()
