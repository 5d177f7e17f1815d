"""The LeRobot env: ``--env.type=pianoverse`` builds ``pianoverse/Piano-v0`` (the RP1M piano env).

lerobot-eval / lerobot-train import the thin plugin dist ``plugins/lerobot_env_pianoverse`` at start-up (its
name starts with ``lerobot_env_``); it imports this module, which registers :class:`PianoverseEnvConfig`.
``--env.task`` is a song selector (:func:`pianoverse.music.select`: song ids, ``robopianist/debug``, a split
name, comma-separated). Each song becomes one LeRobot task of the suite ``pianoverse``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE

from pianoverse.env import layout
from pianoverse.env.factory import ENV_ID, make
from pianoverse.env.options import CONTROL_TIMESTEP, RP1M_EPISODE_STEPS, RP1M_STRETCH, SUCCESS_F1

ENV_TYPE = "pianoverse"
GYM_ID = ENV_ID
DEFAULT_TASK = "robopianist/TwinkleTwinkleRousseau"


def make_one(task: str, gym_kwargs: dict[str, Any], disable_env_checker: bool) -> gym.Env:
    """One env through :func:`pianoverse.env.make`; module-level so AsyncVectorEnv's forkserver workers can
    unpickle it. ``gym_kwargs`` is :attr:`PianoverseEnvConfig.gym_kwargs`."""
    kw = dict(gym_kwargs)
    return make(
        task,
        options=kw.pop("options", None),
        render_mode=kw.pop("render_mode", None),
        time_limit=kw.pop("max_episode_steps", None),
        disable_env_checker=disable_env_checker,
        **kw,
    )


@EnvConfig.register_subclass(ENV_TYPE)
@dataclass
class PianoverseEnvConfig(EnvConfig):
    """The piano env for lerobot-eval; every field is a ``--env.<field>=`` flag."""

    task: str | None = DEFAULT_TASK
    fps: int = round(1.0 / CONTROL_TIMESTEP)  # 20 Hz control [RP-code suite/tasks/base.py]
    episode_length: int = RP1M_EPISODE_STEPS  # cap; a shorter song ends its episode earlier
    stretch: float = RP1M_STRETCH
    trim_silence: bool = True
    initial_buffer_time: float = 0.0
    success_f1: float = SUCCESS_F1
    render_height: int = 240
    render_width: int = 320
    features: dict[str, PolicyFeature] = field(
        default_factory=lambda: {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(layout.ACTION_DIM,)),
            layout.AGENT_POS.key: PolicyFeature(type=FeatureType.STATE, shape=(layout.AGENT_POS.size,)),
            layout.ENVIRONMENT_STATE.key: PolicyFeature(
                type=FeatureType.ENV, shape=(layout.ENVIRONMENT_STATE.size,)
            ),
        }
    )
    features_map: dict[str, str] = field(
        default_factory=lambda: {
            ACTION: ACTION,
            layout.AGENT_POS.key: OBS_STATE,  # observation.state
            layout.ENVIRONMENT_STATE.key: OBS_ENV_STATE,  # observation.environment_state
        }
    )

    @property
    def package_name(self) -> str:
        return "pianoverse.env"

    @property
    def gym_id(self) -> str:
        return GYM_ID

    @property
    def gym_kwargs(self) -> dict[str, Any]:
        return {
            "max_episode_steps": self.episode_length,  # TimeLimit; lerobot's rollout() reads it
            "render_mode": "rgb_array",
            "options": {
                "max_episode_steps": self.episode_length,
                "stretch": self.stretch,
                "trim_silence": self.trim_silence,
                "initial_buffer_time": self.initial_buffer_time,
                "success_f1": self.success_f1,
                "render_height": self.render_height,
                "render_width": self.render_width,
            },
        }

    def tasks(self) -> list[str]:
        """The song ids of ``--env.task`` (:func:`pianoverse.music.select`); LeRobot's task = the song id."""
        from pianoverse.music.selector import select

        return select(self.task or DEFAULT_TASK)

    def create_envs(
        self, n_envs: int, use_async_envs: bool = False
    ) -> dict[str, dict[int, gym.vector.VectorEnv]]:
        """``{"pianoverse": {i: VectorEnv of song i}}``, one LeRobot task per song of ``--env.task``."""
        env_cls = gym.vector.AsyncVectorEnv if (use_async_envs and n_envs > 1) else gym.vector.SyncVectorEnv
        extra: dict[str, Any] = {"context": "forkserver"} if env_cls is gym.vector.AsyncVectorEnv else {}
        out: dict[int, gym.vector.VectorEnv] = {}
        for i, task in enumerate(self.tasks()):
            factory = functools.partial(make_one, task, self.gym_kwargs, self.disable_env_checker)
            out[i] = env_cls(
                [factory for _ in range(n_envs)], autoreset_mode=gym.vector.AutoresetMode.SAME_STEP, **extra
            )
        return {ENV_TYPE: out}


__all__ = ["PianoverseEnvConfig", "make_one"]
