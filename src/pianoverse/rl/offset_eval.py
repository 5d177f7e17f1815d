"""Evaluate a specialist, and a residual specialist's prior beside it, from a fixed grid of hand offsets.

Why: the 5-offset protocol (``--eval_env.randomize_hand_positions=true``) draws each start from robopianist's
U(-5, 5) cm, and a residual's F1 minus its prior's varies by ~0.1 from one offset to the next (seg-2958ea084375
at 200k: +0.13 at +2 cm, -0.11 at -2 cm). Five draws then leave the paired difference with a standard error of 0.02-0.04
(four runs at 200k), and which offsets were drawn can decide its sign. An evenly spaced grid (``EnvOptions.hand_offset``) is the same for
every run, checkpoint and prior, deterministic, and says *where* a residual gains: near the start it trained
from, or across the whole range robopianist randomises over.
"""

from __future__ import annotations

import statistics
from typing import Any

import numpy as np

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
