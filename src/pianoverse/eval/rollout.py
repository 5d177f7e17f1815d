"""Replay a policy in the piano env over a list of songs, one episode at a time (one worker process per song).

:mod:`pianoverse.eval.lockstep` is the batched alternative (N episodes per process, one policy call per step);
both write each episode through :func:`episode_result`.

Per step we record which keys the piano reports as pressed and which keys the score asks for (the goal row
the step is scored against), exactly the two arrays RoboPianist's ``MidiEvaluationWrapper`` compares
(docs/references.md §1.5). The metrics themselves come from :mod:`pianoverse.metrics`; this module only collects,
through :class:`TraceRecorder` on the project's one episode loop (:mod:`pianoverse.env.rollout`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pianoverse.atomic import atomic_file
from pianoverse.env.layout import CONTROL_HZ, N_KEYS
from pianoverse.env.rollout import Frames, Recorder, Rollout, Transition, rollout
from pianoverse.eval.aggregate import EpisodeResult
from pianoverse.eval.policy import PolicyAdapter, PolicySpec, load_policy

ROLLOUT_DIR = "rollouts"
MEDIA_DIR = "media"


@dataclass(frozen=True)
class SongJob:
    """Everything a worker needs to evaluate one song (picklable: plain values only)."""

    task_group: str
    task_id: str
    policy: PolicySpec
    out_dir: str
    episodes: int = 1
    seed: int = 0
    max_steps: int | None = None
    video_episodes: int = 0  # render the first N episodes of this song to MP4
    audio_episodes: int = 0  # synthesise the played notes of the first N episodes (fluidsynth)
    env_options: dict[str, Any] = field(default_factory=dict)


@dataclass
class EpisodeTrace:
    """What one episode played, step by step (bool arrays of shape (T, 88) and (T,))."""

    played_keys: np.ndarray
    target_keys: np.ndarray
    played_sustain: np.ndarray
    target_sustain: np.ndarray
    rewards: np.ndarray
    success: bool
    frames: list[np.ndarray] | None = None
    control_hz: float = float(CONTROL_HZ)
    # (n, 2) [time s, key]: the score's note onsets and the keys' down times at physics-substep resolution
    # (pianoverse.metrics); None for a trace without them (then onsets come from the step rolls).
    score_onsets: np.ndarray | None = None
    key_downs: np.ndarray | None = None

    @property
    def n_steps(self) -> int:
        return int(self.played_keys.shape[0])

    def save(self, path: Path) -> Path:
        """An ``.npz`` of the trace, written atomically (the temp name keeps ``.npz``: numpy would append it)."""
        with atomic_file(path) as tmp:
            np.savez_compressed(
                tmp,
                played_keys=self.played_keys,
                target_keys=self.target_keys,
                played_sustain=self.played_sustain,
                target_sustain=self.target_sustain,
                rewards=self.rewards,
                control_hz=np.float64(self.control_hz),
                **{
                    k: v
                    for k, v in (("score_onsets", self.score_onsets), ("key_downs", self.key_downs))
                    if v is not None
                },
            )
        return path


def make_env(
    task: str, env_options: dict[str, Any] | None = None, max_steps: int | None = None, render: bool = False
):
    """:func:`pianoverse.env.make`; ``max_steps`` caps the episode through the env's own option, so the last step
    still carries ``is_success`` and ``episode_metrics``."""
    from pianoverse.env import make

    options = dict(env_options or {})
    if max_steps is not None:
        options["max_episode_steps"] = int(max_steps)
    return make(task, options=options, render_mode="rgb_array" if render else None)


class TraceRecorder(Recorder):
    """Builds one episode's :class:`EpisodeTrace` from the loop's hooks: the env's per-step key activations and
    goal (through :class:`pianoverse.metrics.RolloutRecorder`, with the task's score onsets), the rewards, and
    the success flag of the last step; with ``render``, the frames too."""

    def __init__(self, env: Any, render: bool = False) -> None:
        self.env = env
        opts = getattr(env.unwrapped, "options", None)
        self.dt = float(getattr(opts, "control_timestep", 1.0 / CONTROL_HZ))
        self.frames = Frames(env) if render else None
        self.keys: Any = None
        self.rewards: list[float] = []
        self.success = False

    def on_reset(self, obs: Any, info: dict[str, Any]) -> None:
        from pianoverse.metrics import RolloutRecorder

        self.keys = RolloutRecorder(dt=self.dt)
        task = getattr(self.env.unwrapped, "piano_task", None)
        self.keys.reset(task.score_onsets() if task is not None else None)
        self.rewards, self.success = [], False
        if self.frames is not None:
            self.frames.on_reset(obs, info)

    def on_step(self, step: Transition) -> None:
        self.keys.add_info(step.info)
        self.rewards.append(float(step.reward))
        if self.frames is not None:
            self.frames.on_step(step)

    def on_end(self, run: Rollout) -> None:
        self.success = bool(run.info.get("is_success", False))

    def trace(self) -> EpisodeTrace:
        a = self.keys.arrays()
        return EpisodeTrace(
            played_keys=a["key_activation"].reshape(-1, N_KEYS),
            target_keys=a["goal_keys"].reshape(-1, N_KEYS),
            played_sustain=a["sustain_activation"],
            target_sustain=a["goal_sustain"],
            rewards=np.asarray(self.rewards, dtype=np.float64),
            success=self.success,
            frames=self.frames.frames if self.frames is not None else None,
            control_hz=1.0 / self.dt,
            score_onsets=self.keys.score_onsets,
            key_downs=self.keys.key_downs(),
        )


def run_episode(env: Any, policy: PolicyAdapter, seed: int, render: bool = False) -> EpisodeTrace:
    """One episode until terminated / truncated (:func:`pianoverse.env.rollout.rollout`), recording the env's
    per-step key activations and goal."""
    policy.reset(seed)
    recorder = TraceRecorder(env, render)
    rollout(env, policy.act, seed, [recorder])
    return recorder.trace()


def episode_metrics(trace: EpisodeTrace) -> dict[str, float]:
    """Piano metrics of one episode, computed by :mod:`pianoverse.metrics` (one definition for the project)."""
    from pianoverse import metrics

    return metrics.episode_metrics(
        trace.target_keys,
        trace.played_keys,
        trace.target_sustain,
        trace.played_sustain,
        dt=1.0 / trace.control_hz,
        score_onsets=trace.score_onsets,
        key_downs=trace.key_downs,
    )


_POLICY_CACHE: dict[PolicySpec, PolicyAdapter] = {}


def _policy(spec: PolicySpec) -> PolicyAdapter:
    """Load each policy once per worker process (checkpoints are read once, not once per song)."""
    if spec not in _POLICY_CACHE:
        _POLICY_CACHE[spec] = load_policy(spec)
    return _POLICY_CACHE[spec]


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)


def evaluate_song(job: SongJob) -> list[EpisodeResult]:
    """Run ``job.episodes`` episodes of one song; write traces (+ media) under ``job.out_dir``."""
    policy = _policy(job.policy)
    results: list[EpisodeResult] = []
    env = make_env(job.task_id, job.env_options, job.max_steps, render=job.video_episodes > 0)
    if hasattr(policy, "bind_env"):  # the IK specialist reads the env's kinematics
        policy.bind_env(env.unwrapped)
    if hasattr(policy, "task"):  # what lerobot-eval puts in batch["task"]: the env's task_description
        policy.task = getattr(env.unwrapped, "task_description", job.task_id)
    try:
        for ep in range(job.episodes):
            seed = job.seed + ep
            t0 = time.perf_counter()
            trace = run_episode(env, policy, seed=seed, render=ep < job.video_episodes)
            results.append(episode_result(job, ep, seed, trace, time.perf_counter() - t0, env))
    finally:
        env.close()
    return results


def episode_result(
    job: SongJob, ep: int, seed: int, trace: EpisodeTrace, step_s: float, env: Any
) -> EpisodeResult:
    """Write episode ``ep``'s trace (+ media) under ``job.out_dir`` and score it; shared by both eval modes."""
    out = Path(job.out_dir)
    stem = f"{_safe(job.task_group)}_{_safe(job.task_id)}"
    rollout_rel = Path(ROLLOUT_DIR) / f"{stem}_ep{ep}.npz"
    trace.save(out / rollout_rel)
    render, audio = ep < job.video_episodes, ep < job.audio_episodes
    video_path = audio_path = None
    if render or audio:
        video_path, audio_path = _write_media(trace, env, out / MEDIA_DIR / f"{stem}_ep{ep}", render, audio)
    return EpisodeResult(
        task_group=job.task_group,
        task_id=job.task_id,
        episode=ep,
        seed=seed,
        n_steps=trace.n_steps,
        sum_reward=float(trace.rewards.sum()),
        max_reward=float(trace.rewards.max()) if trace.n_steps else float("nan"),
        success=trace.success,
        metrics=episode_metrics(trace),
        step_s=step_s,
        rollout_path=str(rollout_rel),
        video_path=video_path,
        audio_path=audio_path,
    )


def _write_media(
    trace: EpisodeTrace, env: Any, stem: Path, video: bool, audio: bool
) -> tuple[str | None, str | None]:
    """MP4 of the rendered frames (with the played notes muxed in when ``audio``), WAV + MIDI of what was played.

    Reuses :mod:`pianoverse.env.media`: the sound is the piano's own MIDI output rendered by FluidSynth.
    """
    from pianoverse.env import media

    stem.parent.mkdir(parents=True, exist_ok=True)
    wav = None
    if audio:
        messages = media.played_messages(env.unwrapped)
        media.write_midi(messages, stem.with_suffix(".mid"))
        wav = media.write_wav(
            media.synthesize(messages, trace.n_steps / trace.control_hz), stem.with_suffix(".wav")
        )
    mp4 = None
    if video and trace.frames:
        if wav is None:
            mp4 = media.write_video(trace.frames, stem.with_suffix(".mp4"), round(trace.control_hz))
        else:
            silent = media.write_video(
                trace.frames, stem.with_name(stem.name + "_silent.mp4"), round(trace.control_hz)
            )
            mp4 = media.mux(silent, wav, stem.with_suffix(".mp4"))
            silent.unlink()
    return (str(mp4) if mp4 else None), (str(wav) if wav else None)
