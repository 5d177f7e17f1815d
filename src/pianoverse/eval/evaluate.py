"""``evaluate()``: songs -> rollouts -> ``eval_info.json`` (+ report). The library side of ``pianoverse eval``.

Two ways to run the episodes, same ``eval_info.json``: ``workers`` (one episode at a time per process, songs
spread over processes) or ``batched`` (``batch_envs`` > 1: :mod:`pianoverse.eval.lockstep`, N episodes per
process in lockstep with one batched policy call per control step; with ``workers`` > 1 each process takes
an equal share of the songs). ``eval_info.json`` records which under ``pianoverse.mode``.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from pianoverse import __version__
from pianoverse.eval.aggregate import EpisodeResult, build_eval_info, write_json_atomic
from pianoverse.eval.policy import BASELINES, PolicySpec, detect_kind, resolve_dir, specialist_env_options
from pianoverse.eval.rollout import SongJob, evaluate_song

EVAL_INFO = "eval_info.json"


def resolve_songs(selector: str) -> list[tuple[str, str]]:
    """``(task_group, song_id)`` pairs of a selector (:func:`pianoverse.music.select_groups`): a split expands to
    its segments with the split as group; a song named directly is in group ``songs``."""
    from pianoverse.music.selector import SelectionError, select_groups

    try:
        return select_groups(selector)
    except SelectionError as e:
        raise ValueError(f"--songs {selector!r}: {e}") from None


def evaluate(
    policy: str,
    songs: list[tuple[str, str]],
    out_dir: Path,
    episodes: int = 1,
    workers: int = 1,
    max_steps: int | None = None,
    video: int = 0,
    audio: int = 0,
    seed: int = 0,
    device: str = "cpu",
    env_options: dict[str, Any] | None = None,
    backend: str = "local",
    report: bool = True,
    songs_label: str | None = None,
    batch_envs: int = 1,
    ik_options: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Evaluate ``policy`` on ``songs``; ``video`` / ``audio`` = how many songs get media for their episode 0;
    ``ik_options``: IKConfig fields of ``policy="ik"``."""
    _check_counts(episodes, max_steps, batch_envs)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    _check_ik_options(policy, ik_options)
    spec = PolicySpec(policy, device=device, ik=tuple(sorted((ik_options or {}).items())))
    if policy not in BASELINES:
        detect_kind(resolve_dir(policy))  # a bad --policy fails here, before any worker starts
    # a specialist replays the env settings it was trained with (e.g. tempo stretch); explicit options win
    env_options = {**specialist_env_options(policy), **(env_options or {})}
    jobs = [
        SongJob(
            task_group=g,
            task_id=t,
            policy=spec,
            out_dir=str(out_dir.resolve()),
            episodes=episodes,
            seed=seed,
            max_steps=max_steps,
            video_episodes=1 if i < video else 0,
            audio_episodes=1 if i < audio else 0,
            env_options=dict(env_options or {}),
        )
        for i, (g, t) in enumerate(songs)
    ]
    t0 = time.perf_counter()
    mode = "batched" if batch_envs > 1 else "workers"
    if mode == "batched":
        per_song, failed = _run_batched(jobs, batch_envs, workers, backend)
    else:
        per_song, failed = _run(jobs, workers, backend)
    eval_s = time.perf_counter() - t0
    if not per_song:
        detail = "; ".join(f"{f['task_id']}: {f['error'].splitlines()[0]}" for f in failed[:3])
        raise RuntimeError(f"every song failed to evaluate ({len(failed)}): {detail}")
    results: list[EpisodeResult] = [r for song in per_song for r in song]
    meta = {
        "version": __version__,
        "policy": policy,
        "songs": songs_label or ",".join(t for _, t in songs),
        "episodes": episodes,
        "max_steps": max_steps,
        "seed": seed,
        "workers": workers,
        "mode": mode,  # "batched": lockstep envs in a process; "workers": one episode at a time per process
        "batch_envs": batch_envs,
        "env_options": dict(env_options or {}),
        **({"ik_options": dict(ik_options)} if ik_options else {}),
        "step_s": sum(r.step_s for r in results),
        "n_steps": sum(r.n_steps for r in results),
        "failed": failed,
    }
    info = build_eval_info(results, eval_s, meta)
    _write(info, out_dir, report)
    return info


def _check_counts(episodes: int, max_steps: int | None, batch_envs: int) -> None:
    if batch_envs < 1:
        raise ValueError(f"--batch-envs must be >= 1, got {batch_envs}")
    if episodes < 1:
        raise ValueError(f"--episodes must be >= 1, got {episodes}")
    if max_steps is not None and max_steps < 1:
        raise ValueError(f"--max-steps must be >= 1, got {max_steps}")


def _check_ik_options(policy: str, ik_options: dict[str, Any] | None) -> None:
    """IK options apply to policy ik only and must parse; a mistake fails here, before any worker starts."""
    if ik_options:
        from pianoverse.control.ik import IKConfig

        if policy != "ik":
            raise ValueError(f"IK options (--ik-options, `ik:`) apply to policy ik only, not {policy!r}")
        IKConfig.from_dict(ik_options)


def _write(info: dict[str, Any], out_dir: Path, report: bool) -> None:
    """``eval_info.json`` (atomic) and, with ``report``, the report made from the file as written."""
    write_json_atomic(info, out_dir / EVAL_INFO)
    if report:
        from pianoverse.eval.aggregate import load_eval_info
        from pianoverse.eval.report import write_report

        write_report(load_eval_info(out_dir / EVAL_INFO), out_dir)


def _run(
    jobs: list[SongJob], workers: int, backend: str
) -> tuple[list[list[EpisodeResult]], list[dict[str, str]]]:
    """One song per task through :func:`pianoverse.runners.run_tasks` (processes or Ray).

    A song that fails (bad MIDI, crashed worker) is reported and left out; the others still count.
    """
    from rich.progress import Progress

    from pianoverse.runners import run_tasks

    if workers <= 1 and backend == "local":  # in-process: no spawn cost, policy loaded once
        done, failed = [], []
        with Progress(transient=True) as bar:
            task = bar.add_task(f"eval {len(jobs)} song(s)", total=len(jobs))
            for job in jobs:
                try:
                    done.append(evaluate_song(job))
                except (ValueError, FileNotFoundError, RuntimeError) as e:
                    failed.append({"task_group": job.task_group, "task_id": job.task_id, "error": str(e)})
                bar.advance(task)
        return done, failed
    with Progress(transient=True) as bar:
        task = bar.add_task(f"eval {len(jobs)} song(s) on {workers} workers", total=len(jobs))
        results = run_tasks(evaluate_song, jobs, workers=workers, backend=backend,
                            on_result=lambda _r: bar.advance(task))  # fmt: skip
    done = [r.value for r in results if r.ok]
    failed = [{"task_group": r.item.task_group, "task_id": r.item.task_id, "error": r.error or ""}
              for r in results if not r.ok]  # fmt: skip
    return done, failed


def _run_batched(
    jobs: list[SongJob], batch_envs: int, workers: int, backend: str
) -> tuple[list[list[EpisodeResult]], list[dict[str, str]]]:
    """Lockstep waves of ``batch_envs`` episodes; with ``workers`` > 1 the songs are dealt out to processes."""
    from pianoverse.eval.lockstep import evaluate_group, evaluate_songs_lockstep

    if workers <= 1 and backend == "local":
        return evaluate_songs_lockstep(jobs, batch_envs)
    from pianoverse.runners import run_tasks

    groups = [jobs[w::workers] for w in range(workers) if jobs[w::workers]]
    results = run_tasks(evaluate_group, [(g, batch_envs) for g in groups], workers=workers, backend=backend)
    done: list[list[EpisodeResult]] = []
    failed: list[dict[str, str]] = []
    for r in results:
        if r.ok:
            done.extend(r.value[0])
            failed.extend(r.value[1])
        else:  # the whole process failed: each of its songs is reported
            failed.extend(
                {"task_group": j.task_group, "task_id": j.task_id, "error": r.error or ""} for j in r.item[0]
            )
    order = {(j.task_group, j.task_id): k for k, j in enumerate(jobs)}
    done.sort(key=lambda song: order[(song[0].task_group, song[0].task_id)])  # per_task in requested order
    return done, failed
