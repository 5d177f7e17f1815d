"""RP1M-shaped data without the simulator: episodes, build shards and a whole merged dataset.

Not piano data: a random score's goal, key states following it, smooth random joint trajectories. For the
writer and loader benchmarks and for tests of merge / verify / Hub.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from pianoverse.data import features as F
from pianoverse.data.episodes import ShardMeta, save_shard, song_dir
from pianoverse.env import layout


def synthetic_episode(rng: np.random.Generator, n_frames: int = 550) -> dict[str, np.ndarray]:
    """An RP1M-shaped episode: a random score's binary look-ahead goal, key states following it, and
    smooth (low-pass random-walk) joint trajectories and actions. Not a simulation — data *shaped* like one,
    for exercising encodings and readers.
    """
    rows = n_frames + layout.N_STEPS_LOOKAHEAD
    roll = np.zeros((rows, layout.GOAL_ROW_SIZE), np.float32)
    t = 0
    while t < rows:  # a score: chords of 1-3 notes held for 2-10 steps
        dur = int(rng.integers(2, 11))
        keys = rng.choice(layout.N_KEYS, size=int(rng.integers(1, 4)), replace=False)
        roll[t : t + dur, keys] = 1.0
        t += dur + int(rng.integers(0, 3))
    roll[:, layout.N_KEYS] = (np.arange(rows) // 40) % 2  # sustain pedal
    goal = np.lib.stride_tricks.sliding_window_view(roll, (layout.GOAL_ROWS, layout.GOAL_ROW_SIZE))[
        :n_frames, 0
    ]
    goal = goal.reshape(n_frames, -1)
    pressed = roll[:n_frames, : layout.N_KEYS]
    piano = np.clip(pressed * rng.uniform(0.7, 1.0, pressed.shape), 0, 1).astype(np.float32)
    piano[pressed == 0] = 0.0
    sustain = roll[:n_frames, layout.N_KEYS : layout.N_KEYS + 1]
    env = np.concatenate([goal, piano, sustain], axis=1).astype(np.float32)

    def smooth(dim: int, scale: float) -> np.ndarray:
        walk = np.cumsum(rng.normal(0, scale, (n_frames, dim)), axis=0)
        kernel = np.ones(5) / 5
        return np.stack([np.convolve(walk[:, i], kernel, mode="same") for i in range(dim)], 1).astype(
            np.float32
        )

    state = smooth(layout.AGENT_POS.size, 0.01)
    action = smooth(layout.ACTION_DIM, 0.02)
    return {"observation.state": state, "observation.environment_state": env, "action": action}


def synthetic_work(
    work: Path, songs: list[str], episodes: int, frames: int, relabel: int = 0, seed: int = 0
) -> list[dict]:
    """Shards shaped like real ones (:func:`synthetic_episode` + reward, done, OT), without the simulator.

    For tests of merge / verify / Hub and for the writer benchmark; returns the ``built`` song summaries.
    """
    rng = np.random.default_rng(seed)
    built = []
    for song in songs:
        sdir = song_dir(work, song)
        for source, count in (("expert", episodes), ("relabel", relabel)):
            for k in range(count):
                ep = synthetic_episode(rng, frames)
                arrays = {
                    **ep,
                    F.EXECUTED_ACTION: np.clip(
                        ep[F.ACTION] + rng.normal(0, 0.05, ep[F.ACTION].shape), -1, 1
                    ).astype(np.float32),
                    F.REWARD: rng.random((frames, 1), dtype=np.float32),
                    F.DONE: (np.arange(frames) == frames - 1)[:, None],
                    F.REWARD_TERMS_KEY: rng.random((frames, len(F.REWARD_TERMS)), dtype=np.float32),
                    F.OT_ASSIGNMENT: rng.integers(-1, 88, (frames, F.N_FINGERS)).astype(np.int16),
                }
                m = {
                    "return": float(arrays[F.REWARD].sum()),
                    "length": float(frames),
                    "f1": float(rng.random()),
                }
                meta = ShardMeta(
                    song_id=song,
                    specialist_id="synthetic",
                    label_source=source,
                    relabel_round=-1 if source == "expert" else 0,
                    rollout_index=k,
                    rollout_seed=k,
                    action_noise=0.0,
                    metrics=m,
                )
                sub = sdir / "expert" if source == "expert" else sdir / "relabel" / "r00"
                save_shard(sub / f"ep-{k:05d}.npz", arrays, meta)
        built.append(
            {
                "song_id": song,
                "specialist_id": "synthetic",
                "env": {},
                "expert_episodes": episodes,
                "expert_f1": 0.5,
                "skipped": None,
                "relabel": None,
            }
        )
    return built


def synthetic_dataset(
    root: str | Path,
    card_dir: str | Path,
    songs: list[str],
    episodes: int = 2,
    frames: int = 50,
    relabel: int = 1,
    seed: int = 0,
) -> Path:
    """A complete dataset (merge of :func:`synthetic_work` shards with ``card_dir``'s card) at ``root``."""
    root = Path(root)
    with tempfile.TemporaryDirectory() as tmp:
        built = synthetic_work(Path(tmp), songs, episodes, frames, relabel, seed)
        from pianoverse.data.merge import write_dataset
        from pianoverse.data.spec import load_card

        write_dataset(load_card(card_dir), root, Path(tmp), built, [])
    return root
