"""A plan specialist on disk: compute it for a song (resumably), save it, load it.

A plan directory holds:

* ``config.json``: ``{"kind": "plan", "song", "env", "plan": PlanConfig fields, "version"}``, which
  :func:`pianoverse.eval.policy.detect_kind` recognises;
* ``plan.npz``: the song's score, fingering, slide plan, the best iteration's corrections and the history of every
  finished iteration: the one file a resumed run continues from, rewritten atomically after each iteration;
* ``metrics.json``: what each iteration reached (key F1, onset F1, misses, task-space errors, CPU-seconds), the best
  one and the CPU-seconds of the whole plan (planning included, over all resumed runs).

:func:`compute` plans the song (iteration 0 is the plan as computed) and runs the learning iterations; killed, it
continues from its last finished iteration, and since each iteration starts from the best one so far, the resumed
run ends where an uninterrupted one would. A directory made with other options (``iterations`` aside) is refused.

:func:`compute_cached` is :func:`compute` for callers with no directory of their own (``--policy plan``, the DAgger
labeller): the plan is kept under ``$PIANOVERSE_PLAN_CACHE`` (default ``$PIANOVERSE_HOME/plans``; ``0`` turns it
off), keyed on the song (and a MIDI file's bytes), the env options, the options and ``PLAN_VERSION``, so an eval,
each DAgger worker and the next run share one planning of a song instead of repeating it.

:func:`compute_shared` is :func:`compute` into a directory of the caller's own (a dataset build's work dir, kept
self-contained) that also goes through the cache: a finished plan there is copied in rather than planned again, and a
plan finished here is published to it, so nested cards and a card's RP1M twin plan each of their songs once.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import re
import shutil
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pianoverse.atomic import atomic_dir, atomic_file, atomic_write_json
from pianoverse.control.plan.config import PLAN_VERSION, PlanConfig
from pianoverse.control.plan.fingering import Fingering
from pianoverse.control.plan.learning import Iteration
from pianoverse.control.plan.model import CORRECTION_FIELDS, Corrections, SongPlan
from pianoverse.control.plan.score import SongScore
from pianoverse.control.schedule import Note
from pianoverse.errors import InputError

KIND = "plan"
CACHE_ENV = "PIANOVERSE_PLAN_CACHE"
CONFIG = "config.json"
PLAN = "plan.npz"
METRICS = "metrics.json"


@dataclass
class SavedPlan:
    """A loaded plan directory: the best plan, its options, and the iterations run so far."""

    plan: SongPlan
    config: PlanConfig
    history: list[Iteration]
    best: int
    cpu_s: float

    @property
    def finished(self) -> bool:
        return len(self.history) > self.config.iterations


def is_plan_dir(path: str | Path) -> bool:
    cfg = Path(path) / CONFIG
    if not cfg.is_file():
        return False
    try:
        return json.loads(cfg.read_text()).get("kind") == KIND
    except (json.JSONDecodeError, AttributeError):
        return False


def _arrays(plan: SongPlan) -> dict[str, np.ndarray]:
    f, notes = plan.fingering, plan.fingering.notes
    out = {
        "roll": plan.score.roll,
        "sustain": plan.score.sustain,
        "note_key": np.array([n.key for n in notes], dtype=np.int64),
        "note_start": np.array([n.start for n in notes], dtype=np.int64),
        "note_end": np.array([n.end for n in notes], dtype=np.int64),
        "fingers": f.fingers,
        "onsets": f.onsets,
        "tx": f.tx,
        "active": f.active,
        "start": plan.start,
        "slide_params": plan.slide_params,
        "path": plan.path,
        "command": plan.command,
    }
    out.update({f"c_{k}": v for k, v in plan.corrections.arrays().items()})
    return out


def save(out: Path, saved: SavedPlan) -> None:
    """Write ``plan.npz`` (the state a resume needs) then ``metrics.json`` and ``config.json``, each atomically."""
    out.mkdir(parents=True, exist_ok=True)
    plan = saved.plan
    meta = {"history": [h.to_dict() for h in saved.history], "best": saved.best, "cpu_s": saved.cpu_s}
    with atomic_file(out / PLAN) as tmp:
        np.savez_compressed(tmp, meta=np.array(json.dumps(meta)), **_arrays(plan))
    config = {"kind": KIND, "song": plan.song, "env": plan.env_options, "plan": saved.config.to_dict()}
    atomic_write_json(out / CONFIG, {**config, "version": PLAN_VERSION})
    best = saved.history[saved.best] if saved.history else None
    atomic_write_json(
        out / METRICS,
        {
            "song": plan.song,
            "status": "finished" if saved.finished else "running",
            "iterations": meta["history"],
            "best_iteration": saved.best,
            "f1": None if best is None else best.f1,
            "onset_f1": None if best is None else best.onset_f1,
            "f1_per_iteration": [h.f1 for h in saved.history],
            "cpu_s": saved.cpu_s,
        },
    )


def load(path: str | Path) -> SavedPlan:
    """Read a plan directory (one-line errors for a missing or foreign one)."""
    path = Path(path)
    if not is_plan_dir(path):
        raise InputError(f"{path}: not a plan specialist (no {CONFIG} with kind 'plan')")
    cfg = json.loads((path / CONFIG).read_text())
    if cfg.get("version") != PLAN_VERSION:
        raise InputError(
            f"{path}: a plan of version {cfg.get('version')!r}; this pianoverse reads {PLAN_VERSION!r}"
        )
    try:
        data = np.load(path / PLAN)
    except (OSError, ValueError) as e:
        raise InputError(f"{path / PLAN}: cannot be read ({e})") from None
    meta = json.loads(str(data["meta"]))
    notes = tuple(
        Note(int(k), int(s), int(e))
        for k, s, e in zip(data["note_key"], data["note_start"], data["note_end"], strict=True)
    )
    fingering = Fingering(notes, data["fingers"], data["onsets"], data["tx"], data["active"])
    corrections = Corrections(*(np.array(data[f"c_{k}"]) for k in CORRECTION_FIELDS))
    plan = SongPlan(
        song=cfg["song"],
        env_options=cfg["env"],
        score=SongScore(roll=data["roll"], sustain=data["sustain"], notes=notes),
        fingering=fingering,
        start=data["start"],
        slide_params=data["slide_params"],
        path=data["path"],
        command=data["command"],
        corrections=corrections,
    )
    history = [Iteration(**h) for h in meta["history"]]
    return SavedPlan(
        plan, PlanConfig.from_dict(cfg["plan"]), history, int(meta["best"]), float(meta["cpu_s"])
    )


def compute(
    song: str,
    out: Path | None,
    config: PlanConfig,
    env_options: dict[str, Any] | None = None,
    progress: Callable[[Iteration], None] | None = None,
) -> SavedPlan:
    """Plan ``song`` and run its learning iterations, saving after each one under ``out`` (None: keep in memory);
    an unfinished ``out`` is resumed, a finished one is returned as it is (or extended, with more iterations)."""
    from pianoverse.control import IKController
    from pianoverse.control.plan.learning import learn
    from pianoverse.control.plan.planner import plan_song
    from pianoverse.env import make

    prior = _resumable(out, song, config)
    if prior is not None and len(prior.history) > config.iterations:
        return prior
    c0 = time.process_time()
    env = make(song, options=dict(env_options or {}) if prior is None else prior.plan.env_options)
    try:
        ik = IKController.from_env(env.unwrapped)
        base = plan_song(env, song, ik, config.feedforward) if prior is None else prior.plan
        spent = 0.0 if prior is None else prior.cpu_s
        state = {"best": 0 if prior is None else prior.best, "plan": base}

        def saver(record: Iteration, candidate: SongPlan, is_best: bool) -> None:
            if is_best:
                state["best"], state["plan"] = record.index, candidate
            saved = SavedPlan(state["plan"], config, history, state["best"], spent + time.process_time() - c0)
            if out is not None:
                save(out, saved)
            if progress is not None:
                progress(record)

        history: list[Iteration] = [] if prior is None else list(prior.history)  # learn appends to it
        start = (state["best"], base.corrections, history)
        best, history = learn(env, base, ik, config, start=start, on_iteration=saver)
    finally:
        env.close()
    return SavedPlan(best, config, history, state["best"], spent + time.process_time() - c0)


def _resumable(out: Path | None, song: str, config: PlanConfig) -> SavedPlan | None:
    """The plan already in ``out`` to continue, if any; a foreign one is refused with a one-line error."""
    if out is None or not (Path(out) / PLAN).is_file():
        if out is not None and Path(out).is_dir() and any(Path(out).iterdir()) and not is_plan_dir(out):
            raise InputError(f"--out {out}: exists and is not a plan specialist; choose a new directory")
        return None
    prior = load(out)
    if prior.plan.song != song:
        raise InputError(f"--out {out}: holds the plan of {prior.plan.song!r}, not {song!r}")
    mine = {k: v for k, v in config.to_dict().items() if k != "iterations"}
    theirs = {k: v for k, v in prior.config.to_dict().items() if k != "iterations"}
    if mine != theirs:
        raise InputError(f"--out {out}: a plan made with other options {theirs}; choose a new directory")
    return prior


def cache_path(song: str, config: PlanConfig, env_options: dict[str, Any] | None = None) -> Path | None:
    """The cache directory of this plan (see :func:`compute_cached`); None when ``$PIANOVERSE_PLAN_CACHE`` is 0."""
    from pianoverse.music._io import pianoverse_home

    root = os.environ.get(CACHE_ENV)
    if root == "0":
        return None
    midi = Path(song)
    key = {
        "song": song,
        "midi_sha256": hashlib.sha256(midi.read_bytes()).hexdigest() if midi.is_file() else None,
        "env": dict(sorted((env_options or {}).items())),
        "plan": config.to_dict(),
        "version": PLAN_VERSION,
    }
    digest = hashlib.sha256(json.dumps(key, sort_keys=True, default=str).encode()).hexdigest()[:16]
    name = re.sub(r"[^A-Za-z0-9_.-]+", "_", midi.stem if midi.is_file() else song)[:60]
    return (Path(root).expanduser() if root else pianoverse_home() / "plans") / f"{name}-{digest}"


def compute_cached(song: str, config: PlanConfig, env_options: dict[str, Any] | None = None) -> SavedPlan:
    """:func:`compute` through the plan cache: planned once, then loaded (a process that finds another one planning
    the same song waits for it under a file lock rather than planning it again)."""
    path = cache_path(song, config, env_options)
    if path is None:
        return compute(song, None, config, env_options)
    with _locked(path):
        return compute(song, path, config, env_options)


@contextmanager
def _locked(path: Path) -> Iterator[None]:
    """Hold the cache's file lock of one plan: one process plans (or copies) it, the others wait for it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path.with_name(path.name + ".lock"), "w") as lock:  # closing the file releases the lock
        fcntl.flock(lock, fcntl.LOCK_EX)
        yield


def compute_shared(
    song: str, out: Path, config: PlanConfig, env_options: dict[str, Any] | None = None
) -> SavedPlan:
    """:func:`compute` under ``out``, sharing finished plans with the plan cache both ways (see the module
    docstring); with the cache off (``$PIANOVERSE_PLAN_CACHE=0``) it is :func:`compute` as it is."""
    out = Path(out)
    path = cache_path(song, config, env_options)
    if path is None:
        return compute(song, out, config, env_options)
    with _locked(path):
        if not (out / PLAN).is_file() and _finished(path):
            _copy_dir(path, out)
        saved = compute(song, out, config, env_options)
        if saved.finished and not _finished(path):
            _copy_dir(out, path)
    return saved


def _finished(path: Path) -> bool:
    """Whether ``path`` holds a finished plan of this version (a foreign, old or broken one counts as not)."""
    try:
        return (path / PLAN).is_file() and load(path).finished
    except (InputError, KeyError, ValueError, OSError):
        return False


def _copy_dir(src: Path, dst: Path) -> None:
    """Copy a plan directory to ``dst`` atomically (:func:`~pianoverse.atomic.atomic_dir`), replacing what was there,
    so a reader never sees half a plan."""
    with atomic_dir(dst) as tmp:
        shutil.copytree(src, tmp, dirs_exist_ok=True)
