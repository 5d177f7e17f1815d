"""Run one episode of the piano env with a simple policy and collect what the CLI and media need."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

Policy = Callable[[dict[str, np.ndarray]], np.ndarray]


def simple_policy(name: str, action_dim: int, seed: int) -> Policy:
    """``random``: uniform in [-1, 1]; ``zero``: 0 in the normalised space (the middle of every joint range)."""
    if name == "zero":
        zero = np.zeros(action_dim, dtype=np.float32)
        return lambda obs: zero
    if name == "random":
        rng = np.random.default_rng(seed)
        return lambda obs: rng.uniform(-1.0, 1.0, size=action_dim).astype(np.float32)
    raise ValueError(f"unknown policy {name!r}; choose 'random' or 'zero'")


@dataclass
class EpisodeResult:
    metrics: dict[str, float]
    steps: int
    total_reward: float
    reward_terms: dict[str, float]  # episode sums of the unweighted terms
    terminated: bool
    frames: list[np.ndarray] = field(default_factory=list)


def run_episode(
    env, policy: Policy, seed: int | None = None, render: bool = False, progress=None
) -> EpisodeResult:
    """Reset, step until the episode ends, return metrics (and frames: reset frame + one per step if ``render``).

    ``progress`` is an optional callable ``progress(step, max_steps)`` (e.g. a rich progress bar update).
    """
    obs, _ = env.reset(seed=seed)
    frames = [env.render()] if render else []
    total, sums, steps = 0.0, {}, 0
    terminated = truncated = False
    info: dict = {}
    while not (terminated or truncated):
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        steps += 1
        total += reward
        for k, v in info.items():
            if k.startswith("r_"):
                sums[k] = sums.get(k, 0.0) + float(v)
        if render:
            frames.append(env.render())
        if progress is not None:
            progress(steps, env.max_episode_steps)
    return EpisodeResult(info["episode_metrics"], steps, total, sums, terminated, frames)
