"""The IK specialist behind the ``PolicyAdapter`` interface the rollout loops use (``--policy ik``).

The eval workers load a policy before they build the env, so the adaptor builds its controller when it first
sees one: :meth:`IKPolicy.bind_env` reuses the env's task (exact kinematics, same options); without an env it
builds a scene with the default env options on the first ``act``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pianoverse.control.ik import IKConfig, IKController


class IKPolicy:
    """``--policy ik``: :class:`IKController` with ``config`` (IKConfig fields), one per env it is bound to."""

    name = "ik"

    def __init__(self, config: IKConfig | dict[str, Any] | None = None) -> None:
        self.config = config if isinstance(config, IKConfig) else IKConfig.from_dict(config)
        self._ctrl: IKController | None = None
        self._env: Any = None

    def bind_env(self, env: Any) -> None:
        """Use ``env``'s task for the kinematics (rebuilt only when the env changes)."""
        base = getattr(env, "unwrapped", env)
        if base is not self._env:
            self._ctrl = IKController.from_env(base, self.config)
            self._env = base

    def reset(self, seed: int) -> None:
        if self._ctrl is not None:
            self._ctrl.reset(seed)

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        if self._ctrl is None:
            self._ctrl = IKController(None, self.config)
        return self._ctrl.act(obs)
