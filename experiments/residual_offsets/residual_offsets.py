"""Residual specialists against their priors over a fixed grid of hand offsets (``EnvOptions.hand_offset``).

Random starts (robopianist's ``randomize_hand_positions``) make a noisy *paired* comparison: the residual's F1
minus its prior's changes from one offset to the next, and which offsets were drawn can decide its sign
(``pianoverse.rl.specialist.evaluation``). This evaluates each run's saved model (its last checkpoint, or
``best/`` with ``--best``) and its prior from the same evenly spaced offsets, one deterministic episode each, and
prints per run: the mean F1 of both over the grid, the paired difference with its standard error, on how many
offsets the residual is above its prior, and the difference near the trained start (|offset| <= 1 cm) and far
from it (|offset| >= 4 cm). Each result is also kept beside the model it scored (``offsets_<n>.json``, with the
model's env step and the per-offset rows: :func:`save_grid`), where
``experiments/specialist_curves/specialist_curves.py --grid N`` reads it back (:func:`load_grid`).

    .venv/bin/python experiments/residual_offsets/residual_offsets.py runs/curves/residual_lift_eval5__seg-*/ \
        --workers 2 --markdown
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("OMP_NUM_THREADS", "1")

NEAR, FAR = 0.01, 0.04  # m: "near the trained start" and "far from it"


def grid_file(model_dir: str | Path, n: int) -> Path:
    """Where a saved model's result on the grid of ``n`` offsets is kept: ``offsets_<n>.json`` beside its
    ``model.safetensors``, so tables of many runs read it back instead of re-evaluating 2n episodes per run."""
    return Path(model_dir) / f"offsets_{n}.json"


def save_grid(model_dir: str | Path, n: int, result: dict) -> Path:
    """Write a grid result atomically; it names the env step of the model it scored (``result["step"]``)."""
    from pianoverse.atomic import atomic_write_json

    return atomic_write_json(grid_file(model_dir, n), result)


def load_grid(model_dir: str | Path, n: int) -> dict | None:
    """A saved grid result, or None if the model has none for ``n`` offsets."""
    path = grid_file(model_dir, n)
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(
            f"{path}: not valid JSON ({err}); delete it and rerun {Path(__file__).name}"
        ) from err


def _run(task: tuple[str, int]) -> dict:
    import torch

    from pianoverse.env.options import offset_grid
    from pianoverse.rl.specialist import evaluate_offsets, load_specialist, summarise

    torch.set_num_threads(1)
    path, n = task
    sp = load_specialist(path)
    if getattr(sp, "residual", None) is None:
        raise SystemExit(
            f"{path}: a plain specialist; this study compares residual specialists with their prior"
        )
    rows = evaluate_offsets(sp, offset_grid(n), prior=True)
    out = {"run": path, "song": sp.config.song, "step": _step(Path(path)), **summarise(rows)}
    for name, keep in (("near", lambda o: abs(o) <= NEAR + 1e-9), ("far", lambda o: abs(o) >= FAR - 1e-9)):
        out[f"diff_{name}"] = summarise([r for r in rows if keep(r["offset"])])["diff_mean"]
    save_grid(path, n, {**out, "rows": rows})
    return out


def _step(path: Path) -> str:
    """The env step of the saved model: best/'s evaluation, a finished run's metrics, else its last checkpoint."""
    from pianoverse.rl.specialist import METRICS_FILE, best_evaluation, latest_checkpoint

    if path.name == "best":
        return str((best_evaluation(path) or {}).get("step", "?"))
    if (path / METRICS_FILE).is_file():
        return str(json.loads((path / METRICS_FILE).read_text()).get("step", "?"))
    ckpt = latest_checkpoint(path)  # checkpoints/step_<step>
    return str(int(ckpt.name.rsplit("_", 1)[-1])) if ckpt is not None else "?"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument(
        "runs", nargs="+", help="residual specialist directories (config.json + model.safetensors)"
    )
    ap.add_argument(
        "--offsets", type=int, default=11, help="grid points over +-5 cm (default 11: 1 cm apart)"
    )
    ap.add_argument("--best", action="store_true", help="evaluate each run's best/ weights instead")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--markdown", action="store_true")
    args = ap.parse_args()
    runs = []
    for r in args.runs:
        p = Path(r) / "best" if args.best else Path(r)
        if not (p / "model.safetensors").is_file():
            raise SystemExit(f"{p}: no model.safetensors (not a specialist directory)")
        runs.append(str(p))
    tasks = [(r, args.offsets) for r in runs]
    if args.workers > 1:
        with ProcessPoolExecutor(args.workers) as pool:
            results = list(pool.map(_run, tasks))
    else:
        results = [_run(t) for t in tasks]
    head = [
        "run",
        "step",
        "prior F1",
        "residual F1",
        "difference (SE)",
        "above prior",
        "near (<=1 cm)",
        "far (>=4 cm)",
    ]
    lines = []
    for r in results:
        lines.append(
            [
                Path(r["run"]).name if not args.best else Path(r["run"]).parent.name,
                r["step"],
                f"{r['prior_mean']:.3f}",
                f"{r['specialist_mean']:.3f}",
                f"{r['diff_mean']:+.3f} ({r['diff_se']:.3f})",
                f"{int(r['above_prior'])} of {int(r['offsets'])}",
                f"{r['diff_near']:+.3f}",
                f"{r['diff_far']:+.3f}",
            ]
        )
    if len(results) > 1:
        med = lambda k: statistics.median(r[k] for r in results)  # noqa: E731
        lines.append(
            [
                "median",
                "",
                f"{med('prior_mean'):.3f}",
                f"{med('specialist_mean'):.3f}",
                f"{med('diff_mean'):+.3f}",
                "",
                f"{med('diff_near'):+.3f}",
                f"{med('diff_far'):+.3f}",
            ]
        )
    print(f"{args.offsets} hand offsets over +-5 cm, one deterministic episode each; F1 = mean over the grid")
    if args.markdown:
        print("| " + " | ".join(head) + " |")
        print("|" + "---|" * len(head))
        for row in lines:
            print("| " + " | ".join(row) + " |")
    else:
        widths = [max(len(str(x)) for x in col) for col in zip(head, *lines, strict=True)]
        for row in [head, *lines]:
            print("  ".join(str(x).ljust(w) for x, w in zip(row, widths, strict=True)))


if __name__ == "__main__":
    main()
