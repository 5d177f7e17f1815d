"""The plan expert behind the ``PolicyAdapter`` interface the rollout loops use.

* ``--policy DIR`` (a saved plan, :mod:`~.store`): the adaptor tracks that plan; bound to an env
  (:meth:`PlanPolicy.bind_env`) it checks that the env plays the plan's song and uses the env's kinematics.
* ``--policy plan``: the adaptor plans the song of each env it is bound to (all its learning iterations, on that
  env), then tracks it; one plan per song, kept for the process and in the plan cache
  (:func:`~.store.compute_cached`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pianoverse.control.plan.config import PlanConfig
from pianoverse.control.plan.score import SongScore
from pianoverse.control.plan.store import SavedPlan, compute_cached, load
from pianoverse.control.plan.tracker import PlanController, plan_controller
from pianoverse.errors import InputError


class PlanPolicy:
    """A plan specialist (``path``) or, with none, the planner itself (``config``: PlanConfig fields)."""

    name = "plan"

    def __init__(
        self, path: str | Path | None = None, config: PlanConfig | dict[str, Any] | None = None
    ) -> None:
        self.saved: SavedPlan | None = load(path) if path is not None else None
        if self.saved is not None:
            self.config = self.saved.config
            self.name = f"plan:{Path(path).name}"
        else:
            self.config = config if isinstance(config, PlanConfig) else PlanConfig.from_dict(config)
        self._plans: dict[str, SavedPlan] = {}
        self._ctrl: PlanController | None = None
        self._env: Any = None

    def bind_env(self, env: Any) -> None:
        """Track the plan of the song ``env`` plays (planned here for ``--policy plan``)."""
        from pianoverse.control import IKController

        base = getattr(env, "unwrapped", env)
        if base is self._env:
            return
        saved = self.saved if self.saved is not None else self._plan_for(base)
        score = SongScore.from_task(base.piano_task)
        if score.roll.shape != saved.plan.score.roll.shape or not np.array_equal(
            score.roll, saved.plan.score.roll
        ):
            raise InputError(f"the plan of {saved.plan.song!r} cannot play {base.task!r}: it is another song")
        self._ctrl = PlanController(saved.plan, IKController.from_env(base), saved.config)
        self._env = base

    def _plan_for(self, base: Any) -> SavedPlan:
        key = f"{base.task}|{sorted(base.options.to_dict().items())}"
        if key not in self._plans:
            self._plans[key] = compute_cached(base.task, self.config, base.options.to_dict())
        return self._plans[key]

    def reset(self, seed: int) -> None:
        if self._ctrl is not None:
            self._ctrl.reset(seed)

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        if self._ctrl is None:
            if self.saved is None:
                raise InputError("--policy plan plans the song of an env: bind it to one first (bind_env)")
            self._ctrl = plan_controller(self.saved.plan, None, self.saved.config)  # a scene of its own
        return self._ctrl.act(obs)


def plan_labeller(song: str, options: dict[str, Any] | None, env: Any) -> PlanController:
    """The plan expert of ``song`` as a labeller of any state of ``env`` (DAgger): planned with PlanConfig
    ``options`` at the nominal start of ``env``'s options (through the plan cache), tracked with its kinematics."""
    from pianoverse.control import IKController

    base = getattr(env, "unwrapped", env)
    config = PlanConfig.from_dict(options)
    saved = compute_cached(song, config, nominal_options(base.options.to_dict()))
    return PlanController(saved.plan, IKController.from_env(base), config)


def nominal_options(env_options: dict[str, Any]) -> dict[str, Any]:
    """``env_options`` with the hands at their nominal start: a plan is made there (its feedback handles others)."""
    return {**env_options, "randomize_hand_positions": False, "hand_offset": 0.0}
