"""The piano env: robopianist's two-Shadow-hand task with RP1M's observation, action, OT fingering and reward.

Importing this package registers the gymnasium id ``pianoverse/Piano-v0``::

    import gymnasium as gym
    import pianoverse.env  # noqa: F401

    env = gym.make("pianoverse/Piano-v0", task="robopianist/CMajorScaleTwoHands")

Heavy modules (mujoco, dm_control, robopianist) load only when an env is built.
"""

from __future__ import annotations

import gymnasium as gym

from pianoverse.env.options import EnvOptions

ENV_ID = "pianoverse/Piano-v0"

if ENV_ID not in gym.registry:
    # No TimeLimit here: the env ends at the song's end and truncates itself at options.max_episode_steps, so
    # ``info["is_success"]`` is always set on the real last step. Pass max_episode_steps to gym.make to add one.
    gym.register(id=ENV_ID, entry_point="pianoverse.env.gym_env:PianoEnv", disable_env_checker=True)

__all__ = ["ENV_ID", "EnvOptions"]
