"""Batched evaluation: one process steps N episodes in lockstep, one batched policy call per control step.

Why: a large policy costs about as much for a batch of N observations as for one (at batch 1 the time goes
into streaming the weights), so N envs sharing one call per step evaluate N episodes for little more than
the price of one. The env steps stay serial (MuJoCo on one core each).

How: the episodes of all songs (song order, then episode order) are cut into waves of ``batch_envs``. A wave
resets its envs with their own episode seeds and the policy with one seed per row
(:meth:`pianoverse.eval.policy.BatchPolicy.reset_batch`), then steps until every episode has ended. An
episode that ends early is no longer stepped; its row keeps its last observation in the batch (a policy's
action queues are per batch, so rows cannot be refilled with a new episode mid-wave) and its action is
dropped. Each episode is one :class:`pianoverse.env.rollout.Rollout` (the project's one episode loop, stepped
by the wave) recorded by the serial eval's :class:`~pianoverse.eval.rollout.TraceRecorder`, and then gets
exactly what :func:`pianoverse.eval.rollout.evaluate_song` writes (trace, media,
:class:`~pianoverse.eval.aggregate.EpisodeResult`), so ``eval_info.json`` is the same either way. The wave
loop itself stays here: N episodes share one policy call per step, which :func:`~pianoverse.env.rollout.rollout`
(one env, one ``act`` per step) does not express.

A list of envs rather than ``gymnasium.vector.SyncVectorEnv``: the vector env autoresets finished envs and
keeps stepping them, which is wasted physics here, and its per-env seeding is the same ``reset(seed=...)``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from pianoverse.env.rollout import Rollout
from pianoverse.eval.aggregate import EpisodeResult
from pianoverse.eval.policy import as_batch_policy
from pianoverse.eval.rollout import EpisodeTrace, SongJob, TraceRecorder, _policy, episode_result, make_env


@dataclass
class _Slot:
    """One episode of one song: its env, stepped through :class:`~pianoverse.env.rollout.Rollout` with the
    serial eval's :class:`~pianoverse.eval.rollout.TraceRecorder`."""

    job: SongJob
    episode: int
    env: Any = None
    run: Rollout | None = None
    recorder: TraceRecorder | None = None
    busy_s: float = 0.0  # env time of this episode + its share of each batched policy call

    @property
    def seed(self) -> int:
        return self.job.seed + self.episode

    @property
    def render(self) -> bool:
        return self.episode < self.job.video_episodes

    @property
    def done(self) -> bool:
        return self.run is not None and self.run.done

    def reset(self) -> None:
        t0 = time.perf_counter()
        self.recorder = TraceRecorder(self.env, self.render)
        self.run = Rollout(self.env, [self.recorder])
        self.run.reset(self.seed)
        self.busy_s += time.perf_counter() - t0

    def trace(self) -> EpisodeTrace:
        return self.recorder.trace()


def _stack(observations: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    return {k: np.stack([np.asarray(o[k]) for o in observations]) for k in observations[0]}


def _run_wave(slots: list[_Slot], policy: Any) -> None:
    """Reset every slot's env with its seed, then step all of them until each episode has ended."""
    tasks = [getattr(s.env.unwrapped, "task_description", s.job.task_id) for s in slots]
    policy.reset_batch([s.seed for s in slots], tasks)
    for s in slots:
        s.reset()
    while not all(s.done for s in slots):
        t0 = time.perf_counter()
        actions = policy.act_batch(_stack([s.run.obs for s in slots]))
        active = [i for i, s in enumerate(slots) if not s.done]
        share = (time.perf_counter() - t0) / len(active)
        for i in active:
            s = slots[i]
            t0 = time.perf_counter()
            s.run.step(actions[i])
            s.busy_s += time.perf_counter() - t0 + share


def evaluate_songs_lockstep(
    jobs: list[SongJob], batch_envs: int
) -> tuple[list[list[EpisodeResult]], list[dict[str, str]]]:
    """All episodes of ``jobs`` in waves of ``batch_envs`` envs; ``(results per song, failed songs)``.

    Songs whose env cannot be built (bad MIDI, unknown id) are reported as failed; the others still run.
    """
    if batch_envs < 1:
        raise ValueError(f"batch_envs must be >= 1, got {batch_envs}")
    if not jobs:
        return [], []
    if len({j.policy for j in jobs}) != 1:
        raise ValueError("a lockstep batch evaluates one policy; got several PolicySpecs")
    policy = as_batch_policy(_policy(jobs[0].policy), batch_envs)
    failed: dict[int, str] = {}
    results: dict[int, list[EpisodeResult]] = {i: [] for i in range(len(jobs))}
    pending = [(i, ep) for i, job in enumerate(jobs) for ep in range(job.episodes)]
    while pending:
        wave, pending = pending[:batch_envs], pending[batch_envs:]
        slots: list[tuple[int, _Slot]] = []
        try:
            for i, ep in wave:
                if i in failed:
                    continue
                job = jobs[i]
                try:
                    env = make_env(
                        job.task_id, job.env_options, job.max_steps, render=ep < job.video_episodes
                    )
                except (ValueError, FileNotFoundError, RuntimeError) as e:
                    failed[i] = str(e)
                    continue
                slots.append((i, _Slot(job, ep, env=env)))
            if slots:
                _run_wave([s for _, s in slots], policy)
            for i, s in slots:
                results[i].append(episode_result(s.job, s.episode, s.seed, s.trace(), s.busy_s, s.env))
        finally:
            for _, s in slots:
                s.env.close()
    done = [results[i] for i in range(len(jobs)) if i not in failed]
    bad = [
        {"task_group": jobs[i].task_group, "task_id": jobs[i].task_id, "error": e} for i, e in failed.items()
    ]
    return done, bad


def evaluate_group(args: tuple[list[SongJob], int]) -> tuple[list[list[EpisodeResult]], list[dict[str, str]]]:
    """``evaluate_songs_lockstep(jobs, batch_envs)`` as one picklable task for a worker process."""
    jobs, batch_envs = args
    return evaluate_songs_lockstep(jobs, batch_envs)
