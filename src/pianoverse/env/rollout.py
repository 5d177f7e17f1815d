"""The one episode loop of the project, with recorder hooks for what each caller keeps.

:func:`rollout` resets the env with a seed, asks ``act(obs)`` for each action and steps until the episode is
terminated or truncated. What a caller keeps of the episode (metrics, frames, dataset columns, an eval trace,
relabelled states) is the job of small :class:`Recorder` objects that the loop calls at the episode's reset,
before each step (the observation and the action about to be executed), after each step and at its end. The loop
itself keeps nothing but the step count and the last step's outcome, so every rollout of the project (``pianoverse
env rollout``, the dataset build, eval, DAgger, a specialist's evaluation) plays the same steps in the same order,
and a new caller adds a recorder instead of another loop.

:class:`Rollout` is the same loop one step at a time, for callers that drive several episodes themselves (lockstep
eval: one batched policy call for N envs) or interleave other work between steps (the accompanist). A policy's own
``reset(seed)`` is the caller's: the loop knows only ``act``.

This module also holds the recorders that need nothing but the env: :class:`EpisodeStats` (return, reward-term
sums, the env's episode metrics), :class:`Frames` (rendered images) and :class:`StepProgress` (a progress bar);
the recorders of datasets, eval and DAgger live with those callers.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pianoverse.errors import InputError

Obs = dict[str, np.ndarray]
Act = Callable[[Any], np.ndarray]
Policy = Callable[[Obs], np.ndarray]


@dataclass(frozen=True, slots=True)
class Transition:
    """One env step as the recorders see it: what was observed and done, and what came of it."""

    obs: Any
    action: Any
    reward: float
    next_obs: Any
    terminated: bool
    truncated: bool
    info: dict[str, Any]

    @property
    def done(self) -> bool:
        return bool(self.terminated or self.truncated)


class Recorder:
    """The hooks of the loop, each a no-op here: a recorder overrides those it needs."""

    def on_reset(self, obs: Any, info: dict[str, Any]) -> None:
        """The episode's first observation (after ``env.reset(seed=...)``)."""

    def on_act(self, obs: Any, action: Any) -> None:
        """The action chosen for ``obs``, before the env executes it (the env still shows ``obs``' state)."""

    def on_step(self, step: Transition) -> None:
        """One executed step."""

    def on_end(self, run: Rollout) -> None:
        """The episode has ended (its last step was terminated or truncated)."""


class Rollout:
    """One episode of ``env`` stepped by its caller, calling ``recorders`` at every hook (see the module doc)."""

    def __init__(self, env: Any, recorders: Sequence[Recorder] = ()) -> None:
        self.env, self.recorders = env, list(recorders)
        self.obs: Any = None
        self.steps = 0
        self.terminated = self.truncated = False
        self.info: dict[str, Any] = {}  # the last step's info (the reset's before the first step)

    @property
    def done(self) -> bool:
        return self.terminated or self.truncated

    def reset(self, seed: int | None) -> Any:
        """``env.reset(seed=seed)``; returns the first observation."""
        self.obs, self.info = self.env.reset(seed=seed)
        self.steps, self.terminated, self.truncated = 0, False, False
        for r in self.recorders:
            r.on_reset(self.obs, self.info)
        return self.obs

    def step(self, action: Any) -> Transition:
        """Execute ``action`` (chosen for :attr:`obs`); the recorders see it before and after the env does."""
        if self.done:
            raise RuntimeError("Rollout.step after the episode ended; call reset() first")
        for r in self.recorders:
            r.on_act(self.obs, action)
        next_obs, reward, terminated, truncated, info = self.env.step(action)
        step = Transition(self.obs, action, reward, next_obs, bool(terminated), bool(truncated), info)
        self.obs, self.info, self.steps = next_obs, info, self.steps + 1
        self.terminated, self.truncated = step.terminated, step.truncated
        for r in self.recorders:
            r.on_step(step)
        if self.done:
            for r in self.recorders:
                r.on_end(self)
        return step


def rollout(env: Any, act: Act, seed: int | None, recorders: Sequence[Recorder] = ()) -> Rollout:
    """Reset ``env`` with ``seed``, play ``act(obs)`` until the episode ends; returns the finished episode."""
    run = Rollout(env, recorders)
    run.reset(seed)
    while not run.done:
        run.step(act(run.obs))
    return run


# --- recorders that need only the env -----------------------------------------------------------------------


@dataclass
class EpisodeStats(Recorder):
    """The episode's return, length and sums of the unweighted reward terms the env reports (``info["r_*"]``);
    ``metrics``: the piano env's ``episode_metrics`` from the last step's info ({} for envs without them)."""

    total_reward: float = 0.0
    steps: int = 0
    reward_terms: dict[str, float] = field(default_factory=dict)
    last_info: dict[str, Any] = field(default_factory=dict)

    def on_reset(self, obs: Any, info: dict[str, Any]) -> None:
        self.total_reward, self.steps, self.reward_terms, self.last_info = 0.0, 0, {}, {}

    def on_step(self, step: Transition) -> None:
        self.total_reward += float(step.reward)
        self.steps += 1
        for k, v in step.info.items():
            if k.startswith("r_"):
                self.reward_terms[k] = self.reward_terms.get(k, 0.0) + float(v)
        self.last_info = step.info

    @property
    def metrics(self) -> dict[str, float]:
        return dict(self.last_info.get("episode_metrics", {}))


class Frames(Recorder):
    """``env.render()`` after the reset and after every step (``len(frames)`` = steps + 1)."""

    def __init__(self, env: Any) -> None:
        self.env = env
        self.frames: list[np.ndarray] = []

    def on_reset(self, obs: Any, info: dict[str, Any]) -> None:
        self.frames = [self.env.render()]

    def on_step(self, step: Transition) -> None:
        self.frames.append(self.env.render())


class StepProgress(Recorder):
    """Calls ``progress(steps_done, total)`` after every step (e.g. a rich progress bar's update)."""

    def __init__(self, progress: Callable[[int, int], Any], total: int) -> None:
        self.progress, self.total, self._n = progress, total, 0

    def on_reset(self, obs: Any, info: dict[str, Any]) -> None:
        self._n = 0

    def on_step(self, step: Transition) -> None:
        self._n += 1
        self.progress(self._n, self.total)


# --- `pianoverse env rollout` -------------------------------------------------------------------------------


def simple_policy(name: str, action_dim: int, seed: int) -> Policy:
    """``random``: uniform in [-1, 1]; ``zero``: 0 in the normalised space (the middle of every joint range)."""
    if name == "zero":
        zero = np.zeros(action_dim, dtype=np.float32)
        return lambda obs: zero
    if name == "random":
        rng = np.random.default_rng(seed)
        return lambda obs: rng.uniform(-1.0, 1.0, size=action_dim).astype(np.float32)
    raise InputError(f"unknown policy {name!r}; choose 'random' or 'zero'")


@dataclass
class EpisodeResult:
    """What ``pianoverse env rollout`` reports of one episode."""

    metrics: dict[str, float]
    steps: int
    total_reward: float
    reward_terms: dict[str, float]  # episode sums of the unweighted terms
    terminated: bool
    frames: list[np.ndarray] = field(default_factory=list)


def run_episode(
    env, policy: Policy, seed: int | None = None, render: bool = False, progress=None
) -> EpisodeResult:
    """:func:`rollout` with the episode's stats (and frames: reset frame + one per step if ``render``).

    ``progress`` is an optional callable ``progress(step, max_steps)`` (e.g. a rich progress bar update).
    """
    stats = EpisodeStats()
    frames = Frames(env) if render else None
    recorders: list[Recorder] = [stats, *([frames] if frames else [])]
    if progress is not None:
        recorders.append(StepProgress(progress, env.max_episode_steps))
    run = rollout(env, policy, seed, recorders)
    shown = frames.frames if frames else []
    return EpisodeResult(
        run.info["episode_metrics"], run.steps, stats.total_reward, stats.reward_terms, run.terminated, shown
    )
