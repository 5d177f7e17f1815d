"""Save and restore a running piano episode, so the search can try several continuations from one state.

dm_control's composer environments cannot be copied (their MJCF elements have attachments), so a checkpoint
keeps exactly what stepping the episode reads and writes: MuJoCo's integration state (``mj_getState``: positions,
velocities, actuator states, controls, warm start, time) and the few Python attributes of the task, the piano and
the env wrappers that change from step to step (the step index and goal of robopianist's task, the piano's key
states, the env's own step counter and key-down bookkeeping). ``tests/control/test_plan_checkpoint.py`` checks that
a restored episode replays bit for bit.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

_TASK = (
    "_t_idx",
    "_should_terminate",
    "_discount",
    "_goal_state",
    "_goal_current",
    "_failure_termination",
    "_raw_terms",
    "_assignment",
    "_key_q",
    "_key_down",
    "_n_substeps",
    "_step_downs",
)
_PIANO = ("_state", "_sustain_state", "_activation", "_sustain_activation", "_normalized_state")
_GYM = ("_t", "_done", "_recorder")
_DM = ("_reset_next_step",)
_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION


@dataclass
class EnvCheckpoint:
    physics: np.ndarray
    attrs: list[tuple[Any, dict[str, Any]]]


def _owners(env: Any) -> list[tuple[Any, tuple[str, ...]]]:
    base = getattr(env, "unwrapped", env)
    task = base.piano_task
    return [(task, _TASK), (task.piano, _PIANO), (base, _GYM), (base.dm_env, _DM)]


def save(env: Any) -> EnvCheckpoint:
    """The episode's state now (see the module docstring)."""
    base = getattr(env, "unwrapped", env)
    physics = base.physics
    model, data = physics.model.ptr, physics.data.ptr
    state = np.empty(mujoco.mj_stateSize(model, _SPEC))
    mujoco.mj_getState(model, data, state, _SPEC)
    attrs = []
    for owner, names in _owners(env):
        attrs.append((owner, {n: copy.deepcopy(getattr(owner, n)) for n in names if hasattr(owner, n)}))
    return EnvCheckpoint(physics=state, attrs=attrs)


def restore(env: Any, checkpoint: EnvCheckpoint) -> None:
    """Put the episode back in the state of ``checkpoint`` (the next ``step`` continues from there)."""
    base = getattr(env, "unwrapped", env)
    physics = base.physics
    model, data = physics.model.ptr, physics.data.ptr
    mujoco.mj_setState(model, data, checkpoint.physics, _SPEC)
    mujoco.mj_forward(model, data)
    for owner, values in checkpoint.attrs:
        for name, value in values.items():
            current = getattr(owner, name)
            if (
                isinstance(current, np.ndarray)
                and isinstance(value, np.ndarray)
                and current.shape == value.shape
            ):
                current[...] = value  # keep views (the task reads the physics' qpos through one) intact
            else:
                setattr(owner, name, copy.deepcopy(value))
