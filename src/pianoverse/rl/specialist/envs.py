"""The envs a specialist run plays: training, evaluation and fixed-offset envs, with their seeds and action scale."""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from pianoverse.rl.observation import OBS_KEYS, flatten_obs, obs_dim_of
from pianoverse.rl.specialist.route import PlainRoute, route_for

if TYPE_CHECKING:
    import gymnasium as gym

    from pianoverse.rl.specialist.config import SpecialistConfig

__all__ = ["OBS_KEYS", "ActionScaler", "episode_seed", "flatten_obs", "make_env", "obs_dim_of", "offset_env"]


def base_env(cfg: SpecialistConfig, evaluation: bool = False) -> gym.Env:
    """The task's env, before any route wraps it: the piano env through :func:`pianoverse.env.make`
    (``cfg.env`` = its options); any other gymnasium id through ``gymnasium.make(env_id, **env)`` (tests use
    small classic-control envs). ``evaluation``: the evaluation env, ``cfg.env`` updated by ``cfg.eval_env``."""
    import gymnasium as gym

    from pianoverse.env import ENV_ID, make

    options = cfg.env_options(evaluation)
    if cfg.env_id == ENV_ID:
        return make(cfg.song, options=options, render_mode="rgb_array")
    kwargs = dict(options)
    if cfg.song:
        kwargs["task"] = cfg.song
    return gym.make(cfg.env_id, **kwargs)


def make_env(cfg: SpecialistConfig, evaluation: bool = False, route: PlainRoute | None = None) -> gym.Env:
    """The env the learner acts in: :func:`base_env` wrapped by the run's route (a residual run's actions are
    residuals around its prior's)."""
    route = route or route_for(cfg)
    return route.wrap_env(base_env(cfg, evaluation), cfg.env_options(evaluation))


def offset_env(cfg: SpecialistConfig, offset: float, evaluation: bool = False) -> gym.Env:
    """The run's env (``evaluation``: its evaluation env) started from the fixed hand offset ``offset`` (m),
    robopianist's random offset off: what the offset grid plays."""
    options = {**cfg.env_options(evaluation), "randomize_hand_positions": False, "hand_offset": float(offset)}
    return make_env(dataclasses.replace(cfg, env=options, eval_env={}))


def episode_seed(seed: int, episode: int) -> int:
    """A distinct, reproducible reset seed per training episode (what makes resume exact)."""
    return int(np.random.SeedSequence([seed, episode]).generate_state(1)[0])


class ActionScaler:
    """Maps the actor's [-1, 1] output onto the env's Box bounds (identity for the piano env)."""

    def __init__(self, low: np.ndarray, high: np.ndarray) -> None:
        self.low, self.high = np.asarray(low, np.float32), np.asarray(high, np.float32)

    def __call__(self, a: np.ndarray) -> np.ndarray:
        return self.low + (np.clip(a, -1.0, 1.0) + 1.0) * 0.5 * (self.high - self.low)
