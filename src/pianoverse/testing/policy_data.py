"""Data a policy can learn in a few steps, and an untrained policy, for tests and timing benchmarks.

:func:`policy_dataset` writes a LeRobot dataset whose actions are a fixed function of the state
(:func:`expert_action`); :func:`untrained_fmt` saves an FMT with random weights like a ``lerobot-train``
checkpoint.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pianoverse.env import layout

FPS = layout.CONTROL_HZ
GOAL_DENSITY = 0.05  # fraction of goal keys pressed in the policy dataset's synthetic score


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
