"""``pianoverse.env.make``: the one way every part of pianoverse builds the piano env (cf. robopianist's ``suite.load``).

The data build, evaluation, the specialist trainer, ``pianoverse env`` and the LeRobot env plugin all call it, so
an :class:`~pianoverse.env.options.EnvOptions` field means the same thing everywhere. Options go in the env's
``options`` (not as ``gym.make`` keywords): ``gym.make`` would take ``max_episode_steps`` itself and add a
``TimeLimit`` that ends episodes without the env's end-of-episode metrics.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from pianoverse.env.options import EnvOptions

ENV_ID = "pianoverse/Piano-v0"
ENTRY_POINT = "pianoverse.env.gym_env:PianoEnv"


def register() -> None:
    """Register ``pianoverse/Piano-v0`` with gymnasium (a string entry point: nothing heavy is imported)."""
    if ENV_ID not in gym.registry:
        # No TimeLimit here: the env ends at the song's end and truncates itself at options.max_episode_steps,
        # so ``info["is_success"]`` is always set on the real last step.
        gym.register(id=ENV_ID, entry_point=ENTRY_POINT, disable_env_checker=True)


def make(
    task: str,
    options: EnvOptions | dict[str, Any] | None = None,
    *,
    render_mode: str | None = None,
    time_limit: int | None = None,
    disable_env_checker: bool = True,
    **option_overrides: Any,
) -> gym.Env:
    """``gym.make("pianoverse/Piano-v0", task=task, options=...)``.

    ``task`` is one song (see :func:`pianoverse.music.select` for what names a song). ``options`` and
    ``option_overrides`` (later wins) are :class:`EnvOptions` fields; a wrong name is a ``ValueError`` naming it.
    ``time_limit`` adds gymnasium's ``TimeLimit`` wrapper (LeRobot's rollout reads it); the env's own cap is the
    ``max_episode_steps`` option.
    """
    register()
    base = options.to_dict() if isinstance(options, EnvOptions) else dict(options or {})
    return gym.make(
        ENV_ID,
        task=task,
        options={**base, **option_overrides},
        render_mode=render_mode,
        max_episode_steps=time_limit,
        disable_env_checker=disable_env_checker,
    )
