"""The piano env: robopianist's two-Shadow-hand task with RP1M's observation, action, OT fingering and reward.

``import pianoverse`` registers the gymnasium id ``pianoverse/Piano-v0``; :func:`make` is the one factory::

    import pianoverse.env

    env = pianoverse.env.make("robopianist/CMajorScaleTwoHands", options={"stretch": 1.0})
    # the same env as: gymnasium.make("pianoverse/Piano-v0", task=..., options={...})

Heavy modules (mujoco, dm_control, robopianist) load only when an env is built.
"""

from __future__ import annotations

from pianoverse.env.factory import ENV_ID, make, register
from pianoverse.env.options import EnvOptions

register()

__all__ = ["ENV_ID", "EnvOptions", "make", "register"]
