"""An episode restored from a checkpoint replays bit for bit (the learning loop's search relies on it)."""

from __future__ import annotations

import numpy as np

from pianoverse.control.plan import checkpoint
from pianoverse.env import make


def test_a_restored_episode_replays_exactly() -> None:
    env = make("robopianist/CMajorScaleTwoHands", options={})
    try:
        env.reset(seed=0)
        actions = np.random.default_rng(0).uniform(-0.5, 0.5, (50, 39)).astype(np.float32)
        for a in actions[:20]:
            env.step(a)
        saved = checkpoint.save(env)

        def play() -> list:
            out = []
            for a in actions[20:]:
                obs, reward, *_, info = env.step(a)
                out.append((obs["agent_pos"].copy(), obs["environment_state"].copy(), reward,
                            info["key_activation"].copy(), info["key_downs"].copy()))  # fmt: skip
            return out

        first = play()
        checkpoint.restore(env, saved)
        second = play()
        for a, b in zip(first, second, strict=True):
            assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    finally:
        env.close()
