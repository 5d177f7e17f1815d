"""``pianoverse dataset build CARD_DIR --out DIR``: specialists -> rollouts (+ RP1M++ relabelling) -> LeRobot v3.0.

Per song (in parallel via :func:`pianoverse.runners.run_tasks`): get the specialist (a local dir, a Hub repo,
or train it from a recipe), roll it out ``rollouts.per_song`` times, then -- for RP1M++ -- run the DAgger
relabelling of :mod:`pianoverse.data.relabel`. Every episode is written as its own shard file in the work
dir (:mod:`pianoverse.atomic`), so a build killed at any moment resumes with no lost and no duplicated
episode: a rerun of the same command skips every shard that exists. When all songs are done the shards are
merged in a fixed order (spec song order; expert rollouts, then relabel rounds) into a LeRobot dataset built
in a temp dir next to ``--out``, verified, and renamed into place -- the dataset appears atomically.

Work dir (default ``<out>.work`` beside ``--out``)::

    spec.json                               the spec the shards belong to (another spec -> refuse)
    specialists/<song>/                     specialists trained by the build (resumable themselves)
    songs/<song>/expert/ep-00000.npz        one episode: frame arrays + JSON metadata
    songs/<song>/relabel/r00/ep-00000.npz   DAgger round 0 (student states, expert labels)
    songs/<song>/students/r01.pt            the student after round 0's training
    songs/<song>/song.json                  written last: the song is done (or skipped, with the reason)

Determinism: every seed is derived from the spec seeds and the song id (never from the song's position or
the worker), torch runs single-threaded, so the same spec and inputs give the same files.
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pianoverse.atomic import atomic_dir, atomic_write_json, leftovers
from pianoverse.data import episodes
from pianoverse.data.build_record import read_build_record
from pianoverse.data.episodes import (
    FAIL_AFTER_ENV,
    InjectedFailure,
    ShardMeta,
    derive_seed,
    load_shard,
    run_episode,
    save_shard,
    song_dir,
    song_key,
)
from pianoverse.data.experts import get_expert
from pianoverse.data.merge import write_dataset
from pianoverse.data.report import build_report, write_report
from pianoverse.data.spec import BuildSpec, Card, SpecError, load_card
from pianoverse.data.verify import verify
from pianoverse.env import make
from pianoverse.errors import WorkFailed

__all__ = ["FAIL_AFTER_ENV", "BuildError", "BuildResult", "InjectedFailure", "build", "build_song", "plan"]


class BuildError(WorkFailed):
    """A build that cannot proceed (bad card, foreign work dir, existing output); the message says why."""


# --- one song -----------------------------------------------------------------------------------------------


def _write_json(path: Path, obj: Any) -> None:
    atomic_write_json(path, obj, sort_keys=True)


def expert_seed(spec: BuildSpec, song: str, k: int) -> int:
    return derive_seed(spec.rollouts.seed, song_key(song), k)


def _expert_rollouts(spec: BuildSpec, song: str, sdir: Path, env: Any, expert: Any) -> list[dict[str, float]]:
    """The song's ``rollouts.per_song`` expert episodes (resumed: a shard that exists is read, not rerun)."""
    metrics = []
    for k in range(spec.rollouts.per_song):
        path = sdir / "expert" / f"ep-{k:05d}.npz"
        if path.is_file():
            metrics.append(load_shard(path)[1].metrics)
            continue
        seed = expert_seed(spec, song, k)
        arrays, m = run_episode(env, expert.act, seed, spec.rollouts.action_noise, label=expert.label)
        meta = ShardMeta(
            song_id=song,
            specialist_id=expert.specialist_id,
            label_source="expert",
            relabel_round=-1,
            rollout_index=k,
            rollout_seed=seed,
            action_noise=spec.rollouts.action_noise,
            metrics=m,
        )
        save_shard(path, arrays, meta)
        metrics.append(m)
    return metrics


def build_song(task: dict[str, Any]) -> dict[str, Any]:
    """Picklable per-song job: expert rollouts (+ relabelling); returns the song summary (also song.json).

    The summary's ``cost`` is what this call spent: CPU seconds of its process (expert, env and student
    included) and the frames it wrote, so a build reports its frames per CPU-second (a song resumed after a kill
    counts only its last run)."""
    import torch

    torch.set_num_threads(1)
    cpu0, frames0 = time.process_time(), episodes.new_frame_count()
    card = load_card(task["card_dir"])
    work, song = Path(task["work"]), task["song_id"]
    sdir = song_dir(work, song)
    done_file = sdir / "song.json"
    if done_file.is_file():
        done = json.loads(done_file.read_text())
        done.setdefault("song_id", done.pop("song", song))  # work dirs of pianoverse <= 0.1.0 said "song"
        return done
    spec = card.spec
    torch.manual_seed(derive_seed(spec.rollouts.seed, song_key(song)))
    expert = get_expert(card, song, work)
    env = make(song, options=expert.env_kwargs)
    try:
        metrics = _expert_rollouts(spec, song, sdir, env, expert)
        summary: dict[str, Any] = {
            "song_id": song,
            "specialist_id": expert.specialist_id,
            "env": expert.env_kwargs,
            "expert_episodes": len(metrics),
            "expert_return": float(np.mean([m["return"] for m in metrics])),
            "expert_f1": float(np.nanmean([m.get("f1", np.nan) for m in metrics])),
            "skipped": None,
            "relabel": None,
        }
        if summary["expert_f1"] < spec.specialists.min_f1:
            summary["skipped"] = (
                f"expert F1 {summary['expert_f1']:.3f} < specialists.min_f1 {spec.specialists.min_f1}"
            )
        elif spec.relabel.enabled:
            from pianoverse.data.relabel import relabel_song

            summary["relabel"] = relabel_song(spec, song, sdir, env, expert, summary["expert_return"])
    finally:
        env.close()
    summary["cost"] = {
        "cpu_s": time.process_time() - cpu0,
        "frames": episodes.new_frame_count() - frames0,
    }
    _write_json(done_file, summary)
    return summary


# --- songs --------------------------------------------------------------------------------------------------


def resolve_songs(spec: BuildSpec, src: str = "build.yaml") -> list[str]:
    """The song ids of the spec: explicit ``ids`` or a :func:`pianoverse.music.select` selector, then ``limit``."""
    from pianoverse.music.selector import SelectionError, select

    try:
        songs = select(spec.songs.ids or spec.songs.select or "")
    except SelectionError as e:
        raise SpecError(f"{src}: songs: {e}") from None
    if spec.songs.limit is not None:
        songs = songs[: spec.songs.limit]
    if not songs:
        raise SpecError(f"{src}: songs: the selection is empty")
    return songs


# --- the whole build ----------------------------------------------------------------------------------------


def plan(card_dir: str | Path, out: str | Path, work_dir: str | Path | None = None) -> dict[str, Any]:
    """What :func:`build` would do (``dataset build --dry-run``): the checked spec, its songs, where the
    specialists come from, how many episodes, and the out / work dirs. Runs nothing and writes nothing."""
    card = load_card(card_dir)
    spec = card.spec
    out = Path(out).resolve()
    songs = resolve_songs(spec, str(card.dir / "build.yaml"))
    sp = spec.specialists
    if sp.dir is not None:
        source = f"dir {card.resolve_path(sp.dir, 'specialists.dir')}"
    elif sp.hub is not None:
        source = f"hub {sp.hub}@{sp.revision or 'main'}"
    elif sp.ik is not None:
        source = f"ik (pianoverse.control, no training; overrides {sp.ik or 'none'})"
    elif sp.plan is not None:
        source = (
            f"plan (pianoverse.control.plan, computed per song, no training; options {sp.plan or 'defaults'})"
        )
    else:
        assert sp.train is not None
        recipe = card.resolve_path(sp.train.recipe, "specialists.train.recipe")
        source = f"train {recipe} ({sp.train.steps} steps, seed {sp.train.seed})"
    relabel = spec.relabel.rounds * spec.relabel.episodes_per_round if spec.relabel.enabled else 0
    return {
        **spec.identity(),
        "card": str(card.dir),
        "out": str(out),
        "work_dir": str(Path(work_dir).resolve() if work_dir else out.parent / f"{out.name}.work"),
        "songs": songs,
        "specialists": source,
        "expert_episodes_per_song": spec.rollouts.per_song,
        "relabel_episodes_per_song_at_most": relabel,
        "already_built": (read_build_record(out, error=BuildError) or {}).get("fingerprint")
        == spec.fingerprint(),
    }


@dataclass
class BuildResult:
    out: Path
    report: dict[str, Any]
    already_built: bool = False


def _check_work(work: Path, card: Card) -> None:
    marker = work / "spec.json"
    fp = card.spec.fingerprint()
    if marker.is_file():
        old = json.loads(marker.read_text())
        if old.get("fingerprint") != fp:
            raise BuildError(
                f"{work}: this work dir belongs to another spec ({old.get('name')} {old.get('version')}, "
                f"fingerprint {old.get('fingerprint', '?')[:12]}); use another --work-dir or delete it"
            )
    else:
        _write_json(
            marker,
            {
                "fingerprint": fp,
                "name": card.spec.name,
                "version": card.spec.version,
                "spec": card.spec.to_dict(),
            },
        )


def run_songs(
    tasks: list[dict[str, Any]],
    workers: int,
    backend: str,
    retries: int,
    address: str | None,
    on_done: Callable[[str, dict[str, Any] | None, str | None], None],
) -> dict[str, tuple[dict[str, Any] | None, str | None]]:
    """Run :func:`build_song` over tasks; in-process for one local worker (no spawn cost), else run_tasks."""
    results: dict[str, tuple[dict[str, Any] | None, str | None]] = {}
    if workers == 1 and backend == "local":
        for t in tasks:
            err: str | None = None
            value = None
            for _attempt in range(retries + 1):
                try:
                    value, err = build_song(t), None
                    break
                except InjectedFailure:
                    raise
                except Exception as e:  # noqa: BLE001 - a failing song is reported, never stops the others
                    value, err = None, f"{type(e).__name__}: {e}"
            results[t["song_id"]] = (value, err)
            on_done(t["song_id"], value, err)
        return results
    from pianoverse.runners import run_tasks

    def on_result(res: Any) -> None:
        song = res.item["song_id"]
        results[song] = (res.value, None) if res.ok else (None, (res.error or "").splitlines()[0])
        on_done(song, *results[song])

    run_tasks(
        build_song,
        tasks,
        workers=workers,
        backend=backend,
        retries=retries,
        address=address,
        on_result=on_result,
    )
    return results


def build(
    card_dir: str | Path,
    out: str | Path,
    workers: int = 1,
    backend: str = "local",
    address: str | None = None,
    work_dir: str | Path | None = None,
    progress: bool = True,
    clean_work: bool = False,
) -> BuildResult:
    """Build the dataset defined by ``card_dir`` into ``out`` (see the module docstring)."""
    episodes.reset_shard_counter()
    t0 = time.monotonic()
    card = load_card(card_dir)
    spec = card.spec
    out = Path(out).resolve()
    replace_out = False  # a published build whose failed songs this run retries
    built = read_build_record(out, error=BuildError)
    if built is not None:
        if built.get("fingerprint") == spec.fingerprint():
            if not failed_songs(built):
                rep = out / "build_report.json"
                return BuildResult(
                    out, json.loads(rep.read_text()) if rep.is_file() else {}, already_built=True
                )
            replace_out = True
    if out.exists() and not replace_out:
        raise BuildError(
            f"{out} already exists and is not this spec's build; remove it or choose another --out"
        )
    work = Path(work_dir).resolve() if work_dir else out.parent / f"{out.name}.work"
    work.mkdir(parents=True, exist_ok=True)
    _check_work(work, card)
    songs = resolve_songs(spec, str(card.dir / "build.yaml"))
    tasks = [{"card_dir": str(card.dir), "work": str(work), "song_id": s} for s in songs]

    with _progress(progress, len(songs), spec.name) as advance:
        results = run_songs(
            tasks, workers, backend, spec.retries, address, lambda song, value, err: advance(song, err)
        )

    built, skipped = [], []
    for song in songs:
        value, err = results.get(song, (None, "not run"))
        if err is not None:  # failed after its retries: no song.json, so a rerun of the build tries it again
            skipped.append({"song_id": song, "reason": err, "failed": True})
        elif value and value.get("skipped"):  # left out on purpose (specialists.min_f1): final
            skipped.append({"song_id": song, "reason": value["skipped"], "failed": False})
        else:
            built.append(value)
    if not built:
        raise BuildError(f"no song could be built: {skipped}")

    for stale in leftovers(out):  # a merge killed mid-way: redo it from the shards
        shutil.rmtree(stale, ignore_errors=True)
    # the dataset appears whole at out, and a published build there stays until the new one is complete
    cpu0 = time.process_time()
    with atomic_dir(out, create=False) as tmp:  # EpisodeWriter.create makes the folder
        write_dataset(card, tmp, work, built, skipped)
        problems = verify(tmp)
        if problems:
            raise BuildError(f"the merged dataset failed verification: {problems}")
        merge_cpu_s = time.process_time() - cpu0
        rep = build_report(
            card, tmp, work, built, skipped, wall_s=time.monotonic() - t0, merge_cpu_s=merge_cpu_s
        )
        write_report(tmp, rep)
    if clean_work:
        shutil.rmtree(work, ignore_errors=True)
    return BuildResult(out, rep)


def failed_songs(build_info: dict[str, Any]) -> list[str]:
    """Songs of a published build that failed (an error after the retries), as opposed to songs left out on
    purpose; a rerun of the build retries them. Builds from before the ``failed`` flag: every skip whose
    reason is not the min_f1 filter's was a failure."""
    return [
        s.get("song_id", s.get("song"))
        for s in build_info.get("skipped") or []
        if s.get("failed", not str(s.get("reason", "")).startswith("expert F1"))
    ]


@dataclass
class _Advance:
    """Called once per finished song: advances the bar, or (output not a terminal: a log file, CI) prints a line."""

    bar: Any
    task: Any
    total: int = 0
    done: int = 0
    t0: float = 0.0

    def __call__(self, song: str, err: str | None) -> None:
        self.done += 1
        if self.bar is not None:
            self.bar.advance(self.task)
            if err:
                self.bar.console.print(f"[yellow]skipped {song}: {err}")
        elif self.total:
            note = f" skipped: {err}" if err else ""
            print(f"[{self.done}/{self.total}] {song}{note} ({time.monotonic() - self.t0:.0f} s)", flush=True)


class _progress:
    """A rich progress bar over songs when the output is a terminal, one line per song when it is not, or nothing."""

    def __init__(self, enabled: bool, total: int, name: str) -> None:
        self.enabled, self.total, self.name = enabled, total, name
        self.bar: Any = None

    def __enter__(self) -> _Advance:
        if not self.enabled:
            return _Advance(None, None)
        from rich.console import Console
        from rich.progress import Progress

        if not Console().is_terminal:
            print(f"building {self.name}: {self.total} songs", flush=True)
            return _Advance(None, None, total=self.total, t0=time.monotonic())
        self.bar = Progress()
        self.bar.__enter__()
        return _Advance(self.bar, self.bar.add_task(f"building {self.name} (songs)", total=self.total))

    def __exit__(self, *exc: object) -> None:
        if self.bar is not None:
            self.bar.__exit__(*exc)
