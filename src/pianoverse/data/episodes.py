"""Episode primitives of a dataset build: seeds, one-episode shards, rollouts and the expert that labels them.

Below :mod:`~pianoverse.data.build`, :mod:`~pianoverse.data.relabel`, :mod:`~pianoverse.data.experts` and
:mod:`~pianoverse.data.merge`, so none of them imports another to get these.

A rollout is :func:`pianoverse.env.rollout.rollout` (the project's one episode loop) with this module's
:class:`FrameColumns` recorder: the dataset's frame columns, with the executed action (``act`` plus the rollout's
action noise, :func:`noisy`) and the stored one (the labeller's) told apart.

A shard is one episode as a compressed ``.npz``: the frame arrays of :mod:`pianoverse.data.features` plus
a :class:`ShardMeta` (JSON under the key ``__meta__``). Shards are written atomically, so a build killed at any
moment leaves whole episodes only.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pianoverse.atomic import atomic_write_bytes
from pianoverse.data import features as F
from pianoverse.env.rollout import EpisodeStats, Recorder, Transition, rollout

FAIL_AFTER_ENV = "PIANOVERSE_BUILD_FAIL_AFTER"  # test hook: raise after this many new shards in a process
SHARD_META = "__meta__"
_new_shards = 0
_new_frames = 0

Policy = Callable[[dict[str, np.ndarray], np.random.Generator], np.ndarray]
"""``act(obs, rng) -> action``: what a rollout executes."""


class InjectedFailure(RuntimeError):
    """Raised by the FAIL_AFTER_ENV test hook to simulate a build killed mid-way."""


# --- seeds and names ----------------------------------------------------------------------------------------


def song_key(song_id: str) -> int:
    """A stable 32-bit number per song id (seeds must not depend on the song's position in the list)."""
    return int.from_bytes(hashlib.sha256(song_id.encode()).digest()[:4], "little")


def derive_seed(*parts: int) -> int:
    return int(np.random.SeedSequence([int(p) for p in parts]).generate_state(1)[0])


def song_dirname(song_id: str) -> str:
    """The per-song folder name -- the one ``pianoverse specialist train-many --out DIR`` uses."""
    from pianoverse.rl.specialist import song_dirname as specialist_dirname

    return specialist_dirname(song_id)


def song_dir(work: Path, song_id: str) -> Path:
    """``<work>/songs/<song_dirname>``: the shards, students and ``song.json`` of one song."""
    return work / "songs" / song_dirname(song_id)


# --- shard metadata -----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ShardMeta:
    """Where one episode came from; with its ``metrics`` it is one row of ``meta/pianoverse_episodes.parquet``."""

    song_id: str
    specialist_id: str
    label_source: str  # one of features.LABEL_SOURCES
    relabel_round: int  # -1 for expert rollouts
    rollout_index: int
    rollout_seed: int
    action_noise: float
    metrics: dict[str, float] = field(default_factory=dict)  # run_episode's: return, length, f1, ...

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ShardMeta:
        return cls(**data)

    def row(self) -> dict[str, Any]:
        """The side-table row (without ``episode_index``): provenance fields, then metrics (NaN when absent)."""
        provenance = self.to_dict()
        row: dict[str, Any] = {}
        for col, (kind, _) in F.EPISODE_COLUMNS.items():
            if col == "episode_index":
                continue
            v = provenance[col] if col in provenance and col != "metrics" else self.metrics.get(col)
            if kind == "int64":
                row[col] = int(v) if v is not None else -1
            elif kind == "float64":
                row[col] = float(v) if v is not None else float("nan")
            else:
                row[col] = str(v if v is not None else "")
        return row


# --- shards -------------------------------------------------------------------------------------------------


def reset_shard_counter() -> None:
    """Start the FAIL_AFTER_ENV count afresh (one build = one count)."""
    global _new_shards
    _new_shards = 0


_new_frames = 0


def new_shard_count() -> int:
    """Shards written since the last :func:`reset_shard_counter` (what a resumed build had left to do)."""
    return _new_shards


def new_frame_count() -> int:
    """Frames of the shards this process has written (never reset: callers take differences)."""
    return _new_frames


def save_shard(path: Path, arrays: dict[str, np.ndarray], meta: ShardMeta) -> None:
    """One episode as a compressed npz (frame arrays + JSON metadata), written atomically."""
    global _new_shards, _new_frames
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays, **{SHARD_META: np.array(json.dumps(meta.to_dict(), sort_keys=True))})
    atomic_write_bytes(path, buf.getvalue())
    _new_shards += 1
    _new_frames += len(arrays[F.ACTION])
    limit = os.environ.get(FAIL_AFTER_ENV)
    if limit and _new_shards >= int(limit):
        raise InjectedFailure(f"{FAIL_AFTER_ENV}={limit}: stopping after {_new_shards} new episodes ({path})")


def load_shard(path: Path) -> tuple[dict[str, np.ndarray], ShardMeta]:
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files if k != SHARD_META}
        meta = ShardMeta.from_dict(json.loads(str(z[SHARD_META])))
    return arrays, meta


def song_shards(work: Path, song_id: str) -> list[Path]:
    """A done song's shards in merge order: expert rollouts, then relabel rounds."""
    sdir = song_dir(work, song_id)
    expert = sorted((sdir / "expert").glob("ep-*.npz"))
    relabel = sorted((sdir / "relabel").glob("r*/ep-*.npz"))
    return expert + relabel


# --- rollouts -----------------------------------------------------------------------------------------------


@dataclass
class Expert:
    """A song's specialist as the build uses it: the executed policy, the labeller, its id and env options."""

    act: Policy
    label: Callable[[dict[str, np.ndarray]], np.ndarray]
    specialist_id: str
    env_kwargs: dict[str, Any]


class FrameColumns(Recorder):
    """The frame arrays of one episode (features.py layout), gathered from the loop's hooks.

    Each frame holds the observation, the executed action and the stored ``action``: ``label(obs)`` (the
    expert's mean action, asked before the env executes the step) or, without a labeller, the executed one;
    then the step's reward, done flag, reward terms and OT assignment.
    """

    def __init__(self, label: Callable[[dict[str, np.ndarray]], np.ndarray] | None = None) -> None:
        self.label = label
        self.cols: dict[str, list[np.ndarray]] = {}

    def on_reset(self, obs: Any, info: dict[str, Any]) -> None:
        self.cols = {k: [] for k in F.dataset_features()}

    def on_act(self, obs: Any, action: Any) -> None:
        stored = action if self.label is None else np.asarray(self.label(obs), dtype=np.float32)
        self.cols[F.STATE].append(np.asarray(obs["agent_pos"], np.float32))
        self.cols[F.ENV_STATE].append(np.asarray(obs["environment_state"], np.float32))
        self.cols[F.ACTION].append(stored)
        self.cols[F.EXECUTED_ACTION].append(action)

    def on_step(self, step: Transition) -> None:
        info = step.info
        self.cols[F.REWARD].append(np.float32(step.reward))
        self.cols[F.DONE].append(np.bool_(step.done))
        self.cols[F.REWARD_TERMS_KEY].append(np.array([info[f"r_{t}"] for t in F.REWARD_TERMS], np.float32))
        self.cols[F.OT_ASSIGNMENT].append(np.asarray(info["ot_assignment"]).astype(np.int16))

    def arrays(self) -> dict[str, np.ndarray]:
        spec = F.episode_arrays_spec()
        return {k: np.asarray(v, dtype=spec[k][0]).reshape(len(v), *spec[k][1]) for k, v in self.cols.items()}


def noisy(act: Policy, rng: np.random.Generator, action_noise: float) -> Callable[[Any], np.ndarray]:
    """``act(obs, rng)`` as float32, plus Gaussian ``action_noise`` from the same ``rng`` clipped to [-1, 1]."""

    def executed(obs: Any) -> np.ndarray:
        a = np.asarray(act(obs, rng), dtype=np.float32)
        if action_noise > 0:
            a = np.clip(a + rng.normal(0.0, action_noise, a.shape), -1.0, 1.0).astype(np.float32)
        return a

    return executed


def run_episode(
    env: Any,
    act: Policy,
    seed: int,
    action_noise: float = 0.0,
    label: Callable[[dict[str, np.ndarray]], np.ndarray] | None = None,
) -> tuple[dict[str, np.ndarray], dict[str, float]]:
    """Roll out ``act`` from ``env.reset(seed)``; returns the frame arrays (features.py layout) and metrics.

    ``act(obs, rng)`` chooses the executed action; Gaussian ``action_noise`` is added to it (clipped to
    [-1, 1]) and stored as ``executed_action``. The stored ``action`` is ``label(obs)`` (the expert's mean
    action: the build passes it for expert rollouts and DAgger alike), or the executed one without a labeller.
    """
    stats, columns = EpisodeStats(), FrameColumns(label)
    rollout(env, noisy(act, np.random.default_rng(seed), action_noise), seed, [stats, columns])
    metrics = {k: float(v) for k, v in stats.metrics.items()}
    metrics["return"] = stats.total_reward
    metrics["length"] = float(stats.steps)
    return columns.arrays(), metrics
