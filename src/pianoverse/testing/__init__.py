"""Synthetic data shaped like pianoverse's, without the simulator: for tests and the benchmarks (documented API).

Not piano data. Everything here exists to exercise encodings, readers, merges and training loops fast:

* :func:`synthetic_episode`: one RP1M-shaped episode (state, environment state, action), for the writer and
  loader benchmarks (``benchmarks/data_path.py``) and their tests;
* :func:`synthetic_work` / :func:`synthetic_dataset`: build shards and a whole merged, verified-shape RP1M++
  dataset from a dataset card, for tests of merge / verify / Hub;
* :func:`policy_dataset`: a LeRobot dataset whose actions are a fixed function of the state
  (:func:`expert_action`), so a policy learns something in a few steps;
* :func:`untrained_fmt`: an FMT checkpoint with random weights, for timing evaluation without a training run.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from pianoverse.data import features as F
from pianoverse.data.episodes import ShardMeta, save_shard, song_dir
from pianoverse.env import layout

FPS = layout.CONTROL_HZ
GOAL_DENSITY = 0.05  # fraction of goal keys pressed in the policy dataset's synthetic score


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


def policy_features() -> dict[str, dict]:
    """LeRobot features dict with the layout's names (the same schema the real datasets use)."""
    return {
        layout.AGENT_POS.lerobot_key: {
            "dtype": "float32",
            "shape": (layout.AGENT_POS.size,),
            "names": layout.AGENT_POS.names(),
        },
        layout.ENVIRONMENT_STATE.lerobot_key: {
            "dtype": "float32",
            "shape": (layout.ENVIRONMENT_STATE.size,),
            "names": layout.ENVIRONMENT_STATE.names(),
        },
        "action": {
            "dtype": "float32",
            "shape": (layout.ACTION_DIM,),
            "names": [f"a{i:02d}" for i in range(layout.ACTION_DIM)],
        },
    }


def expert_action(state: np.ndarray) -> np.ndarray:
    """The synthetic 'expert': a fixed smooth function of the 76-d state, in (-1, 1)."""
    a = np.tanh(state[: layout.ACTION_DIM] + 0.5 * state[layout.AGENT_POS.size - layout.ACTION_DIM :])
    return a.astype(np.float32)


def policy_episode(rng: np.random.Generator, n_frames: int) -> list[dict[str, np.ndarray]]:
    """Frames whose action is :func:`expert_action` of the state (learnable in a few steps)."""
    t = np.arange(n_frames, dtype=np.float64)[:, None] / FPS
    freq = rng.uniform(0.2, 1.0, size=(1, layout.AGENT_POS.size))
    phase = rng.uniform(0, 2 * np.pi, size=(1, layout.AGENT_POS.size))
    state = (np.sin(2 * np.pi * freq * t + phase)).astype(np.float32)
    frames = []
    goal_roll = (rng.random((n_frames + layout.GOAL_ROWS, layout.GOAL_ROW_SIZE)) < GOAL_DENSITY).astype(
        np.float32
    )
    for i in range(n_frames):
        env = np.zeros(layout.ENVIRONMENT_STATE.size, np.float32)
        env[layout.ENVIRONMENT_STATE["goal"].slice] = goal_roll[i : i + layout.GOAL_ROWS].ravel()
        env[layout.ENVIRONMENT_STATE["piano_state"].slice] = goal_roll[i, : layout.N_KEYS] * rng.uniform(
            0.5, 1.0
        )
        env[layout.ENVIRONMENT_STATE["sustain_state"].slice] = goal_roll[i, layout.N_KEYS]
        frames.append(
            {
                layout.AGENT_POS.lerobot_key: state[i],
                layout.ENVIRONMENT_STATE.lerobot_key: env,
                "action": expert_action(state[i]),
            }
        )
    return frames


def policy_dataset(
    root: Path,
    repo_id: str = "local/pianoverse_synthetic",
    episodes: int = 3,
    frames: int = 40,
    seed: int = 0,
):
    """A small LeRobot dataset in the RP1M layout, for policy tests: written to ``root`` (which must not exist yet) and return the opened ``LeRobotDataset``."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    rng = np.random.default_rng(seed)
    ds = LeRobotDataset.create(
        repo_id,
        fps=FPS,
        features=policy_features(),
        root=root,
        robot_type="robopianist_shadowhands",
        use_videos=False,
    )
    for e in range(episodes):
        for frame in policy_episode(rng, frames):
            ds.add_frame({**frame, "task": f"synthetic song {e}"})
        ds.save_episode()
    ds.finalize()
    return LeRobotDataset(repo_id, root=root)


def untrained_fmt(path: str | Path, **config: object) -> Path:
    """An FMT with random weights (seed 0) and unit normalisation, saved like a ``lerobot-train`` checkpoint
    (config, weights, pre/post processors); ``config`` are FMTConfig fields (model size, sampler)."""
    import torch
    from lerobot.configs.types import FeatureType, PolicyFeature
    from lerobot.policies.factory import make_pre_post_processors

    from pianoverse.policies.fmt import FMTConfig, FMTPolicy

    torch.manual_seed(0)
    s, e, a = layout.AGENT_POS, layout.ENVIRONMENT_STATE, layout.ACTION_DIM
    cfg = FMTConfig(
        device="cpu",
        input_features={
            s.lerobot_key: PolicyFeature(FeatureType.STATE, (s.size,)),
            e.lerobot_key: PolicyFeature(FeatureType.ENV, (e.size,)),
        },
        output_features={"action": PolicyFeature(FeatureType.ACTION, (a,))},
        **config,
    )
    stats = {
        s.lerobot_key: {"mean": torch.zeros(s.size), "std": torch.ones(s.size)},
        "action": {"min": -torch.ones(a), "max": torch.ones(a)},
    }
    pre, post = make_pre_post_processors(cfg, dataset_stats=stats)
    for obj in (FMTPolicy(cfg), pre, post):
        obj.save_pretrained(path)
    return Path(path)
