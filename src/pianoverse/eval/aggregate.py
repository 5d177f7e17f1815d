"""Turn per-episode results into LeRobot's ``eval_info.json``, extended with the piano metrics.

The top level keeps ``lerobot-eval``'s shape (``per_task`` / ``per_group`` / ``overall``, see shared
notes lerobot-0.6.md §2.2) so tools that read LeRobot eval files keep working. Piano metrics are added:

* ``per_task[i].metrics`` holds one list entry per episode for every metric (like ``sum_rewards``),
  plus ``<metric>_mean`` over the song's episodes.
* ``per_group[split].piano`` and ``overall.piano`` hold, for every metric, the spread **over songs**
  (each song counted once, its value the mean over its episodes): mean, median, std, IQR, quartiles,
  min, max and n. Songs are the unit because the papers report "mean F1 over N songs"
  (OmniPianist Fig. 8/9, docs/references.md §3).
* ``per_task[i].metrics.f1_episode_std`` is the SD of F1 over a song's episodes (NaN below 2), and
  ``per_group[split].f1_episode_std`` / ``overall.f1_episode_std`` its spread over songs: how much one episode
  says (the env is deterministic but chaotic, so episodes differ only with ``randomize_hand_positions`` or a
  stochastic policy; README, "what one episode's F1 is worth").
"""

from __future__ import annotations

import json
import math
from collections import defaultdict
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pianoverse.atomic import atomic_write_json

# Headline first: RoboPianist's per-step key-press F1 (docs/references.md §1.5) is what the tables quote.
PIANO_METRICS: tuple[str, ...] = (
    "precision",
    "recall",
    "f1",
    "sustain_precision",
    "sustain_recall",
    "sustain_f1",
    "onset_precision",
    "onset_recall",
    "onset_f1",
    "onset_median_abs_error_ms",
)


@dataclass
class EpisodeResult:
    """One replayed episode: LeRobot's reward/success numbers plus the piano metrics."""

    task_group: str  # the split the song was selected from (e.g. "in", "ood-100")
    task_id: str  # segment id / task string
    episode: int
    seed: int
    n_steps: int
    sum_reward: float
    max_reward: float
    success: bool
    metrics: dict[str, float] = field(default_factory=dict)
    step_s: float = 0.0  # wall time of the episode loop (env + policy), for throughput
    rollout_path: str | None = None  # npz with played / target key arrays (for the piano roll)
    video_path: str | None = None
    audio_path: str | None = None

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _finite(values: list[float] | np.ndarray) -> np.ndarray:
    """The finite values as a float array (NaN = metric undefined for that song or episode)."""
    arr = np.asarray(values, dtype=float)
    return arr[np.isfinite(arr)]


def spread(values: list[float] | np.ndarray) -> dict[str, float]:
    """Mean, median and spread of the finite values (NaN = metric undefined for that song)."""
    arr = _finite(values)
    if arr.size == 0:
        nan = float("nan")
        return {"mean": nan, "median": nan, "std": nan, "q25": nan, "q75": nan, "iqr": nan,
                "min": nan, "max": nan, "n": 0}  # fmt: skip
    q25, q75 = np.percentile(arr, [25, 75])
    return {
        "mean": float(arr.mean()),
        "median": float(np.median(arr)),
        "std": float(arr.std(ddof=0)),
        "q25": float(q25),
        "q75": float(q75),
        "iqr": float(q75 - q25),
        "min": float(arr.min()),
        "max": float(arr.max()),
        "n": int(arr.size),
    }


def _nanmean(xs: list[float]) -> float:
    arr = _finite(xs)
    return float(arr.mean()) if arr.size else float("nan")


def _episode_std(xs: list[float]) -> float:
    """The sample SD of a song's per-episode values (NaN with fewer than two finite ones)."""
    arr = _finite(xs)
    return float(arr.std(ddof=1)) if arr.size > 1 else float("nan")


def _task_entry(group: str, task_id: str, episodes: list[EpisodeResult]) -> dict[str, Any]:
    episodes = sorted(episodes, key=lambda e: e.episode)
    metrics: dict[str, Any] = {
        "sum_rewards": [e.sum_reward for e in episodes],
        "max_rewards": [e.max_reward for e in episodes],
        "successes": [bool(e.success) for e in episodes],
        "video_paths": [e.video_path for e in episodes if e.video_path],
        "predicted_video_paths": [],
        "audio_paths": [e.audio_path for e in episodes if e.audio_path],
        "rollout_paths": [e.rollout_path for e in episodes if e.rollout_path],
        "n_steps": [e.n_steps for e in episodes],
        "seeds": [e.seed for e in episodes],
    }
    for key in PIANO_METRICS:
        vals = [float(e.metrics.get(key, float("nan"))) for e in episodes]
        metrics[key] = vals
        metrics[f"{key}_mean"] = _nanmean(vals)
    metrics["f1_episode_std"] = _episode_std(metrics["f1"])
    return {"task_group": group, "task_id": task_id, "metrics": metrics}


def _group_summary(tasks: list[dict[str, Any]]) -> dict[str, Any]:
    sums = [x for t in tasks for x in t["metrics"]["sum_rewards"]]
    maxs = [x for t in tasks for x in t["metrics"]["max_rewards"]]
    succ = [x for t in tasks for x in t["metrics"]["successes"]]
    videos = [p for t in tasks for p in t["metrics"]["video_paths"]]
    return {
        "avg_sum_reward": _nanmean(sums),
        "avg_max_reward": _nanmean(maxs),
        "pc_success": _nanmean([float(s) for s in succ]) * 100 if succ else float("nan"),
        "n_episodes": len(sums),
        "n_songs": len(tasks),
        "video_paths": videos,
        "predicted_video_paths": [],
        "piano": {key: spread([t["metrics"][f"{key}_mean"] for t in tasks]) for key in PIANO_METRICS},
        "f1_episode_std": spread([t["metrics"]["f1_episode_std"] for t in tasks]),
    }


def build_eval_info(
    results: list[EpisodeResult], eval_s: float, meta: dict[str, Any] | None = None
) -> dict[str, Any]:
    """LeRobot-shaped eval info; ``per_task`` keeps the order in which songs were requested."""
    by_task: dict[tuple[str, str], list[EpisodeResult]] = defaultdict(list)
    for r in results:
        by_task[(r.task_group, r.task_id)].append(r)
    per_task = [_task_entry(g, t, eps) for (g, t), eps in by_task.items()]

    groups: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for entry in per_task:
        groups[entry["task_group"]].append(entry)
    per_group = {g: _group_summary(tasks) for g, tasks in groups.items()}

    overall = _group_summary(per_task)
    overall.pop("n_songs")
    n_eps = overall["n_episodes"]
    overall["n_songs"] = len(per_task)
    overall["eval_s"] = float(eval_s)
    overall["eval_ep_s"] = float(eval_s) / max(1, n_eps)
    info: dict[str, Any] = {"per_task": per_task, "per_group": per_group, "overall": overall}
    if meta is not None:
        info["pianoverse"] = meta
    return info


def _json_safe(obj: Any) -> Any:
    """NaN is not JSON; write null so every JSON reader accepts the file."""
    if isinstance(obj, float):
        return None if not math.isfinite(obj) else obj
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, np.generic):
        return _json_safe(obj.item())
    return obj


def write_json_atomic(obj: Any, path: Path) -> Path:
    """:func:`pianoverse.atomic.atomic_write_json` of ``obj`` with NaN / inf as null (strict JSON readers)."""
    return atomic_write_json(path, _json_safe(obj), indent=2)


def load_eval_info(path: Path) -> dict[str, Any]:
    """Read an ``eval_info.json`` (nulls back to NaN is left to the reader; values are floats or None)."""
    path = Path(path)
    try:
        info = json.loads(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no eval_info.json here (run `pianoverse eval` first)") from None
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: not valid JSON ({e})") from None
    for key in ("per_task", "per_group", "overall"):
        if key not in info:
            raise ValueError(f"{path}: not a LeRobot eval_info.json (missing {key!r})")
    return info
