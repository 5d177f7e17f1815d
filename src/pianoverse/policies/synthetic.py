"""A small synthetic LeRobot v3.0 dataset in the RP1M layout, for policy tests, demos and benchmarks.

Not piano data: random sparse binary goals, smooth joint trajectories, and actions that are a fixed
deterministic function of the current state, so a policy can learn something in a few steps.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pianoverse.env import layout

FPS = layout.CONTROL_HZ
GOAL_DENSITY = 0.05  # fraction of goal keys pressed in the synthetic score


def features() -> dict[str, dict]:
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


def episode(rng: np.random.Generator, n_frames: int) -> list[dict[str, np.ndarray]]:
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


def make_dataset(
    root: Path,
    repo_id: str = "local/pianoverse_synthetic",
    episodes: int = 3,
    frames: int = 40,
    seed: int = 0,
):
    """Write the dataset to ``root`` (which must not exist yet) and return the opened ``LeRobotDataset``."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    rng = np.random.default_rng(seed)
    ds = LeRobotDataset.create(
        repo_id,
        fps=FPS,
        features=features(),
        root=root,
        robot_type="robopianist_shadowhands",
        use_videos=False,
    )
    for e in range(episodes):
        for frame in episode(rng, frames):
            ds.add_frame({**frame, "task": f"synthetic song {e}"})
        ds.save_episode()
    ds.finalize()
    return LeRobotDataset(repo_id, root=root)
