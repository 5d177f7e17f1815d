"""Evaluate a specialist, and a residual specialist's prior beside it, from a fixed grid of hand offsets.

Why: the 5-offset protocol (``--eval_env.randomize_hand_positions=true``) draws each start from robopianist's
U(-5, 5) cm, and a residual's F1 minus its prior's varies by ~0.1 from one offset to the next (seg-2958ea084375
at 200k: +0.13 at +2 cm, -0.11 at -2 cm). Five draws then leave the paired difference with a standard error of 0.02-0.04
(four runs at 200k), and which offsets were drawn can decide its sign. An evenly spaced grid (``EnvOptions.hand_offset``) is the same for
every run, checkpoint and prior, deterministic, and says *where* a residual gains: near the start it trained
from, or across the whole range robopianist randomises over.
"""

from __future__ import annotations

import json
import statistics
from pathlib import Path
from typing import Any

import numpy as np

from pianoverse.atomic import atomic_write_json
from pianoverse.env.factory import ENV_ID
from pianoverse.rl.specialist import SpecialistConfig, evaluate, offset_env


def evaluate_offsets(
    specialist: Any, offsets: list[float], prior: bool = True, config: SpecialistConfig | None = None
) -> list[dict[str, float]]:
    """One deterministic episode per offset from the specialist's *training* env (robopianist's random offset
    off, ``hand_offset`` set), the mean action; with ``prior`` (a residual specialist) also its prior alone.
    ``config``: the specialist's config with changes (another song); default its own.
    Rows: ``offset``, ``policy`` ("specialist" / "prior") and :func:`evaluate`'s metrics."""
    cfg = config or specialist.config
    if cfg.env_id != ENV_ID:
        raise ValueError(f"hand offsets exist only in the piano env ({ENV_ID}), not {cfg.env_id}")
    residual = getattr(specialist, "residual", None)
    if prior and residual is None:
        raise ValueError("prior=True needs a residual specialist; a plain specialist has no prior")
    actor = residual if residual is not None else specialist  # a residual's env wraps its prior
    rows: list[dict[str, float]] = []
    for off in offsets:
        env = offset_env(cfg, off)
        try:
            policies = {"specialist": lambda o: actor.act(o, deterministic=True)}
            if prior:
                zero = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
                policies["prior"] = lambda o, z=zero: z
            for name, policy in policies.items():
                rows.append({"offset": float(off), "policy": name, **evaluate(policy, env, 1, 0)})
        finally:
            env.close()
    return rows


def summarise(rows: list[dict[str, float]], key: str = "f1") -> dict[str, float]:
    """Mean and median of ``key`` per policy over the grid; with a prior, the paired difference (mean, its
    standard error over offsets) and on how many offsets the specialist is above its prior."""
    by = {p: {r["offset"]: r[key] for r in rows if r["policy"] == p} for p in ("specialist", "prior")}
    spec = list(by["specialist"].values())
    out = {"offsets": float(len(spec)), "specialist_mean": statistics.fmean(spec)}
    out["specialist_median"] = statistics.median(spec)
    if by["prior"]:
        diffs = [by["specialist"][o] - by["prior"][o] for o in by["specialist"]]
        out["prior_mean"] = statistics.fmean(by["prior"].values())
        out["prior_median"] = statistics.median(by["prior"].values())
        out["diff_mean"] = statistics.fmean(diffs)
        out["diff_se"] = statistics.stdev(diffs) / len(diffs) ** 0.5 if len(diffs) > 1 else float("nan")
        out["above_prior"] = float(sum(d > 0 for d in diffs))
    return out


def grid_file(model_dir: str | Path, n: int) -> Path:
    """Where ``benchmarks/residual_offsets.py`` keeps a saved model's grid result (``offsets_<n>.json`` beside its
    ``model.safetensors``), so tables of many runs read it back instead of re-evaluating 2n episodes per run."""
    return Path(model_dir) / f"offsets_{n}.json"


def save_grid(model_dir: str | Path, n: int, result: dict[str, Any]) -> Path:
    """Write a grid result atomically; it names the env step of the model it scored (``result["step"]``)."""
    return atomic_write_json(grid_file(model_dir, n), result)


def load_grid(model_dir: str | Path, n: int) -> dict[str, Any] | None:
    """A saved grid result, or None if the model has none for ``n`` offsets."""
    path = grid_file(model_dir, n)
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(
            f"{path}: not valid JSON ({err}); delete it and rerun benchmarks/residual_offsets.py"
        ) from err
