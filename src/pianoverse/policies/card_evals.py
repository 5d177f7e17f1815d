"""A model card's eval table, from the ``eval_info.json`` files ``pianoverse eval`` (or a compare cell) wrote.

Each eval becomes one row (its songs, episodes, step cap and seed; key-press F1 with its spread over songs,
precision, recall, onset F1) and the ``pianoverse eval`` command that replays it from the Hub, so a user can
check the figures. The same figures go into the card's ``model-index`` metadata (huggingface_hub's
:class:`~huggingface_hub.EvalResult`), which the Hub and ``ModelCard.load(...).data.eval_results`` read.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pianoverse.errors import InputError

EVAL_INFO = "eval_info.json"
METRICS = (("f1", "key-press F1"), ("precision", "key-press precision"), ("recall", "key-press recall"),
           ("onset_f1", "note-onset F1"))  # fmt: skip


class CardEvalError(InputError):
    """An ``--eval`` path that holds no pianoverse eval_info.json; the message names it."""


def eval_files(path: Path) -> list[Path]:
    """``path`` itself (an eval_info.json), ``path/eval_info.json``, or the ``eval_info.json`` of its
    sub-folders (a compare cell: ``eval_in/``, ``eval_ood/``), in name order."""
    path = Path(path)
    if path.is_file():
        return [path]
    if (path / EVAL_INFO).is_file():
        return [path / EVAL_INFO]
    found = sorted(path.glob(f"*/{EVAL_INFO}"))
    if not found:
        raise CardEvalError(
            f"{path}: no {EVAL_INFO} here or in its sub-folders (run `pianoverse eval` first)"
        )
    return found


def _row(path: Path) -> dict[str, Any]:
    try:
        info = json.loads(path.read_text())
        meta, overall = info["pianoverse"], info["overall"]
        piano = overall["piano"]
    except (OSError, ValueError, KeyError) as e:
        raise CardEvalError(f"{path}: not an eval_info.json written by pianoverse eval ({e})") from None
    row = {"songs": meta["songs"], "n_songs": overall["n_songs"], "episodes": meta.get("episodes", 1),
           "max_steps": meta.get("max_steps"), "seed": meta.get("seed", 0),
           "env_options": meta.get("env_options") or {}, "f1_std": (piano.get("f1") or {}).get("std")}  # fmt: skip
    for key, _ in METRICS:
        row[key] = (piano.get(key) or {}).get("mean")
    return row


def eval_rows(paths: Sequence[Path]) -> list[dict[str, Any]]:
    """One row per eval_info.json found under ``paths`` (see :func:`eval_files`)."""
    return [_row(f) for p in paths for f in eval_files(p)]


def eval_command(row: dict[str, Any], repo_id: str) -> str:
    """The ``pianoverse eval`` command that replays this row's eval with the policy from the Hub."""
    cmd = f"pianoverse eval --policy {repo_id} --songs {row['songs']} --episodes {row['episodes']} --seed {row['seed']}"
    if row["max_steps"]:
        cmd += f" --max-steps {row['max_steps']}"
    return cmd + " --out eval/"


def _f(x: Any) -> str:
    return "–" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.3f}"


def eval_section(rows: list[dict[str, Any]], repo_id: str) -> str:
    """The card's ``## Evaluation`` section: the table and the commands that reproduce it."""
    if not rows:
        return "Not evaluated when it was pushed: run `pianoverse eval --policy " + repo_id + " --songs ...`."
    head = "| songs | n songs | episodes / song | step cap | seed | F1 (± SD over songs) | P | R | onset F1 |"
    lines = [head, "|" + "---|" * 9]
    for r in rows:
        cap = str(r["max_steps"]) if r["max_steps"] else "none"
        lines.append(f"| `{r['songs']}` | {r['n_songs']} | {r['episodes']} | {cap} | {r['seed']} | "
                     f"{_f(r['f1'])} ± {_f(r['f1_std'])} | {_f(r['precision'])} | {_f(r['recall'])} | "
                     f"{_f(r['onset_f1'])} |")  # fmt: skip
    lines += ["", "Key-press F1, precision and recall per control step (RoboPianist's metric), averaged over each "
              "song's episodes, then over the songs. Reproduce each row with:", "", "```bash"]  # fmt: skip
    lines += [eval_command(r, repo_id) for r in rows] + ["```"]
    extra = [r for r in rows if r["env_options"]]
    if extra:
        lines += ["", "Env options of those evals (put them in an eval recipe's `env:`): "
                  + "; ".join(f"`{r['songs']}`: {json.dumps(r['env_options'])}" for r in extra)]  # fmt: skip
    return "\n".join(lines)


def model_index_yaml(rows: list[dict[str, Any]], repo_id: str) -> str:
    """The ``model-index`` front-matter block of these rows ('' when there are none)."""
    if not rows:
        return ""
    from huggingface_hub import EvalResult, ModelCardData

    results = [
        EvalResult(
            task_type="robotics",
            task_name="robotic piano playing",
            dataset_type="pianoverse-songs",
            dataset_name=r["songs"],
            dataset_split=r["songs"],
            metric_type=key,
            metric_name=name,
            metric_value=round(float(r[key]), 4),
        )  # fmt: skip
        for r in rows
        for key, name in METRICS
        if r[key] is not None and math.isfinite(r[key])
    ]
    return ModelCardData(model_name=repo_id, eval_results=results).to_yaml()
