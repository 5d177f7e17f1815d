"""One specialist per song, fanned out over processes or Ray, each outcome recorded in ``manifest.json``."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch

from pianoverse.atomic import atomic_write_json
from pianoverse.config import ConfigError
from pianoverse.rl.specialist.checkpoint import FINISHED, STOPPED, latest_checkpoint, run_metrics, run_status
from pianoverse.rl.specialist.config import SpecialistConfig, config_from_dict
from pianoverse.rl.specialist.trainer import train

MANIFEST = "manifest.json"


def song_dirname(song: str) -> str:
    """A filesystem-safe subdirectory name for a song id ("robopianist/X" -> "robopianist__X")."""
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in song.replace("/", "__"))
    return safe.strip(".") or "song"


def train_song_task(task: dict[str, Any]) -> dict[str, Any]:
    """Picklable per-song job for :func:`pianoverse.runners.run_tasks`: resumes if a checkpoint exists."""
    torch.set_num_threads(1)
    cfg = config_from_dict(task["config"], f"train-many config for {task['config'].get('song')!r}")
    out = Path(task["out"])
    res = train(cfg, out, resume=latest_checkpoint(out) is not None, progress=False)
    return res.metrics


def read_manifest(out: Path) -> dict[str, Any]:
    """``out/manifest.json``, or an empty one; ConfigError for a file that is not a train-many manifest."""
    path = out / MANIFEST
    if not path.exists():
        return {"songs": {}}
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ConfigError(
            f"{path}: corrupt manifest ({e}); move it away to rebuild it from the song dirs"
        ) from None
    if not isinstance(data, dict) or not isinstance(data.get("songs"), dict):
        raise ConfigError(f"{path}: not a train-many manifest (no 'songs' mapping)")
    return data


def _plan(
    songs: list[str], cfg: SpecialistConfig, out: Path, entries: dict[str, Any], accept_stopped: bool
) -> list[dict[str, Any]]:
    """Record the songs that are done in ``entries`` and return the jobs of the others (pending)."""
    todo = []
    for song in dict.fromkeys(songs):  # de-duplicate, keep order
        d = out / song_dirname(song)
        status = run_status(d)
        if status == FINISHED or (status == STOPPED and accept_stopped):
            entries[song] = {
                **entries.get(song, {}),
                "dir": d.name,
                "status": "done" if status == FINISHED else STOPPED,
                "metrics": run_metrics(d),
            }
            continue
        attempts = entries.get(song, {}).get("attempts", 0)
        entries[song] = {"dir": d.name, "status": "pending", "attempts": attempts}
        todo.append({"song": song, "out": str(d), "config": dataclasses.replace(cfg, song=song).to_dict()})
    return todo


def train_many(
    songs: list[str],
    cfg: SpecialistConfig,
    out: str | Path,
    workers: int = 1,
    backend: str = "local",
    retries: int = 1,
    address: str | None = None,
    fn: Callable[[dict[str, Any]], Any] = train_song_task,
    progress: bool = True,
    accept_stopped: bool = False,
) -> dict[str, Any]:
    """Train one specialist per song into ``out/<song_dirname>``, recording each outcome in ``manifest.json``.

    Songs whose run is finished (:func:`is_finished`) are skipped; unfinished ones -- including runs stopped by
    ``max_wall_time_s`` -- resume from their checkpoint, unless ``accept_stopped``: then a stopped run counts as
    done too (status "stopped" in the manifest). A failing song is retried ``retries`` times, then marked
    ``failed`` with its error; the others go on. Returns the manifest.
    """
    from rich.progress import Progress

    from pianoverse.runners import run_tasks

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    manifest = read_manifest(out)
    entries: dict[str, Any] = manifest["songs"]
    todo = _plan(songs, cfg, out, entries, accept_stopped)
    atomic_write_json(out / MANIFEST, manifest)

    with Progress(disable=not progress) as bar:
        task = bar.add_task(f"{len(todo)} songs ({len(songs) - len(todo)} already done)", total=len(todo))

        def on_attempt_failed(res) -> None:
            e = entries[res.item["song"]]
            e.update(status="retrying", attempts=e.get("attempts", 0) + 1, error=res.error)
            atomic_write_json(out / MANIFEST, manifest)

        def on_result(res) -> None:
            e = entries[res.item["song"]]
            e["attempts"] = e.get("attempts", 0) + 1
            if res.ok:
                finished = (res.value or {}).get("status", FINISHED) == FINISHED
                e.update(status="done" if finished else STOPPED, metrics=res.value)
                e.pop("error", None)
            else:
                e.update(status="failed", error=res.error)
            atomic_write_json(out / MANIFEST, manifest)
            bar.advance(task)

        run_tasks(fn, todo, workers=workers, backend=backend, retries=retries, address=address,
                  on_result=on_result, on_attempt_failed=on_attempt_failed)  # fmt: skip
    return manifest
