"""A run directory's files: the model, best/, the curve, checkpoints for an exact resume, and the run's status.

Every file is written atomically (:mod:`pianoverse.atomic`): a kill leaves the last complete version.
"""

from __future__ import annotations

import csv
import io
import json
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from pianoverse.atomic import atomic_dir, atomic_file, atomic_write_json, atomic_write_text
from pianoverse.config import ConfigError
from pianoverse.rl.droq import DroQ
from pianoverse.rl.replay import ReplayBuffer
from pianoverse.rl.specialist.config import SpecialistConfig, config_from_dict

CONFIG_FILE, MODEL_FILE, METRICS_FILE = "config.json", "model.safetensors", "metrics.json"
MODEL_FORMAT = "pianoverse-droq-specialist/1"  # model.safetensors header "format"
CHECKPOINT_DIR, LATEST = "checkpoints", "LATEST"
BEST_DIR = "best"
FINISHED, STOPPED = "finished", "stopped"
# The config fields a resumed run must share with its checkpoint (the others, e.g. steps, may change).
RESUME_KEYS = ("droq", "env_id", "env", "song", "seed", "residual")


@dataclass
class RunState:
    """Where a run stands between two episodes: with the learner, the replay and the RNGs, all a resume needs."""

    step: int = 0
    episode: int = 0
    wall_s: float = 0.0  # wall time of the calls before this one
    curve: list[dict[str, Any]] = field(default_factory=list)
    pending_returns: list[float] = field(default_factory=list)  # training returns since the last evaluation
    last_eval: dict[str, float] = field(default_factory=dict)
    last_ckpt_step: int = 0


# --- the model and best/ ------------------------------------------------------------------------------------


def save_model(
    out: Path, agent: DroQ, low: np.ndarray, high: np.ndarray, evaluation: dict[str, Any] | None = None
) -> None:
    """model.safetensors: actor.* and critic.* tensors; sizes, action bounds (and ``evaluation``) in the header.

    The header carries the evaluation so that best/ names its step in the same atomic write as its weights.
    """
    from safetensors.torch import save_file

    # the actor a deterministic policy uses (the averaged one when droq.policy_average_rate > 0): what was evaluated
    tensors = {f"actor.{k}": v.contiguous() for k, v in agent.policy_actor.state_dict().items()}
    tensors |= {f"critic.{k}": v.contiguous() for k, v in agent.critic.state_dict().items()}
    tensors["log_alpha"] = agent.log_alpha.detach().clone().reshape(1)
    meta = {
        "format": MODEL_FORMAT,
        "obs_dim": str(agent.obs_dim),
        "action_dim": str(agent.act_dim),
        "action_low": json.dumps([float(x) for x in low]),
        "action_high": json.dumps([float(x) for x in high]),
    }
    if evaluation is not None:
        meta["evaluation"] = json.dumps(evaluation)
    with atomic_file(out / MODEL_FILE) as tmp:
        save_file(tensors, str(tmp), metadata=meta)


def model_header(path: str | Path) -> dict[str, str]:
    """The header metadata of a model.safetensors."""
    from safetensors import safe_open

    with safe_open(str(path), framework="pt") as f:
        return f.metadata() or {}


def best_evaluation(path: str | Path) -> dict[str, Any] | None:
    """The curve row a best/ directory (or any run's model) was saved at; None if it has none or no model."""
    model = Path(path) / MODEL_FILE
    if not model.is_file():
        return None
    raw = model_header(model).get("evaluation")
    return None if raw is None else json.loads(raw)


def save_best(out: Path, cfg: SpecialistConfig, agent: DroQ, space, evaluation: dict[str, Any]) -> None:
    """best/: a specialist directory of its own holding the weights of ``evaluation``."""
    best = out / BEST_DIR
    best.mkdir(exist_ok=True)
    atomic_write_json(best / CONFIG_FILE, cfg.to_dict())
    save_model(best, agent, space.low, space.high, evaluation)


def write_curve(out: Path, curve: list[dict[str, Any]]) -> None:
    """curve.json and curve.csv (the union of the rows' columns, in order of appearance)."""
    atomic_write_json(out / "curve.json", curve)
    cols: list[str] = []
    for row in curve:
        cols += [c for c in row if c not in cols]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols)
    w.writeheader()
    w.writerows(curve)
    atomic_write_text(out / "curve.csv", buf.getvalue())


# --- checkpoints --------------------------------------------------------------------------------------------


def latest_checkpoint(out: Path) -> Path | None:
    """The checkpoint ``checkpoints/LATEST`` names, if it is complete."""
    marker = out / CHECKPOINT_DIR / LATEST
    if not marker.is_file():
        return None
    ckpt = out / CHECKPOINT_DIR / marker.read_text().strip()
    return ckpt if (ckpt / "state.pt").is_file() else None


def save_checkpoint(
    out: Path,
    cfg: SpecialistConfig,
    agent: DroQ,
    replay: ReplayBuffer,
    rng: np.random.Generator,
    state: RunState,
) -> Path:
    """Write checkpoints/step_<n> (a folder, atomically), point LATEST at it, keep ``cfg.keep_checkpoints``."""
    root = out / CHECKPOINT_DIR
    name = f"step_{state.step:010d}"
    saved = {
        "config": cfg.to_dict(),
        "agent": agent.training_state(),
        "torch_rng": torch.get_rng_state(),
        "numpy_rng": rng.bit_generator.state,
        "step": state.step,
        "episode": state.episode,
        "wall_s": state.wall_s,
        "curve": state.curve,
        "pending_returns": state.pending_returns,
        "last_eval": state.last_eval,
    }
    with atomic_dir(root / name) as tmp:
        torch.save(saved, tmp / "state.pt")
        np.savez(tmp / "replay.npz", **replay.state_dict())
    atomic_write_text(root / LATEST, name + "\n")
    done = sorted(p for p in root.glob("step_*") if p.is_dir())
    for old in done[: max(len(done) - max(cfg.keep_checkpoints, 1), 0)]:
        shutil.rmtree(old, ignore_errors=True)
    return root / name


def restore_checkpoint(
    ckpt: Path, cfg: SpecialistConfig, agent: DroQ, replay: ReplayBuffer, rng: np.random.Generator
) -> RunState:
    """Load ``ckpt`` into the learner, the replay, torch's and ``rng``'s state; ConfigError if ``cfg`` is not the
    config the checkpoint was trained with (see :data:`RESUME_KEYS`)."""
    st = torch.load(ckpt / "state.pt", weights_only=True)
    saved = config_from_dict(st["config"], str(ckpt / "state.pt")).to_dict()
    wanted = cfg.to_dict()
    for key in RESUME_KEYS:
        if saved.get(key) != wanted.get(key):
            raise ConfigError(f"{ckpt}: cannot resume, '{key}' differs from the checkpoint's config")
    agent.load_training_state(st["agent"])
    with np.load(ckpt / "replay.npz") as z:
        replay.load_state_dict({k: z[k] for k in z.files})
    torch.set_rng_state(st["torch_rng"])
    rng.bit_generator.state = st["numpy_rng"]
    return RunState(
        step=st["step"],
        episode=st["episode"],
        wall_s=st["wall_s"],
        curve=st["curve"],
        pending_returns=st["pending_returns"],
        last_eval=st["last_eval"],
        last_ckpt_step=st["step"],
    )


# --- a run's status -----------------------------------------------------------------------------------------


def run_metrics(out: str | Path) -> dict[str, Any] | None:
    """metrics.json of a run that ended (all its steps, or stopped by ``max_wall_time_s``); None otherwise."""
    path = Path(out) / METRICS_FILE
    return json.loads(path.read_text()) if path.is_file() else None


def run_status(out: str | Path) -> str | None:
    """ "finished", "stopped" (by ``max_wall_time_s``) or None (no metrics.json: never ended, or still running).

    A metrics.json without ``status`` says it through ``stop_reason`` (train-many's test double writes one).
    """
    m = run_metrics(out)
    if m is None:
        return None
    return m.get("status") or (STOPPED if m.get("stop_reason") == "max_wall_time_s" else FINISHED)


def is_finished(out: str | Path) -> bool:
    """True only for a run that did all its steps (a wall-time-stopped run is not finished)."""
    return run_status(out) == FINISHED
