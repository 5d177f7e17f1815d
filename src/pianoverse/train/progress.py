"""How far a training run is: ``<output_dir>/train_progress.json``, written by our loop, read by whoever follows it.

:mod:`pianoverse.train.loop` rewrites the file (atomically, from the main process only) when it starts, at every
``log_freq`` step with the loss averaged since the last one, and when it ends, and calls an ``on_progress``
callback with the same :class:`Progress` when it runs in-process. A follower in another process (``pianoverse
demo`` runs ``pianoverse train`` as a child) polls :func:`read_progress`.

``lerobot-train`` (``data_source: lerobot``) runs unchanged and writes no such file; :func:`read_progress` then
falls back to the step of LeRobot's own last checkpoint (``training_state/training_step.json``), so a follower
sees progress at every ``save_freq`` step instead of every ``log_freq`` step.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

from pianoverse.atomic import atomic_write_json, leftovers
from pianoverse.policies.checkpoint import LAST_TRAINING_STEP

PROGRESS_FILE = "train_progress.json"


@dataclass(frozen=True)
class Progress:
    """``step`` of ``total`` optimiser steps done (``total`` 0: not known); ``loss`` averaged since the last report."""

    step: int
    total: int
    loss: float | None = None
    done: bool = False


OnProgress = Callable[[Progress], None]


def progress_path(output_dir: str | Path) -> Path:
    return Path(output_dir) / PROGRESS_FILE


def write_progress(output_dir: str | Path, progress: Progress) -> Path:
    """Replace ``<output_dir>/train_progress.json`` with ``progress`` (a reader never sees half a file)."""
    return atomic_write_json(progress_path(output_dir), asdict(progress))


def read_progress(output_dir: str | Path) -> Progress | None:
    """The run's last reported progress; LeRobot's last checkpoint step when the loop wrote none; else None."""
    path = progress_path(output_dir)
    if path.is_file():
        raw = json.loads(path.read_text())
        return Progress(int(raw["step"]), int(raw["total"]), raw.get("loss"), bool(raw.get("done", False)))
    step_file = Path(output_dir) / LAST_TRAINING_STEP
    if step_file.is_file():
        return Progress(int(json.loads(step_file.read_text())["step"]), total=0)
    return None


class Reporter:
    """What the loop calls: writes the file (main process only) and forwards to ``on_progress``."""

    def __init__(self, output_dir: str | Path, total: int, main: bool, on_progress: OnProgress | None = None):
        self.output_dir, self.total, self.main, self.on_progress = Path(output_dir), total, main, on_progress

    def __call__(self, step: int, loss: float | None = None, done: bool = False) -> None:
        if not self.main:
            return
        progress = Progress(step, self.total, None if loss is None else float(loss), done)
        write_progress(self.output_dir, progress)
        if self.on_progress is not None:
            self.on_progress(progress)


def never_checkpointed(output_dir: str | Path) -> bool:
    """True when ``output_dir`` holds nothing but this progress file: a run stopped before its first checkpoint,
    so there is nothing to resume and the folder may be started again."""
    folder, progress = Path(output_dir), progress_path(output_dir)
    if not folder.is_dir():
        return False
    entries = set(folder.iterdir())
    return bool(entries) and entries <= {progress, *leftovers(progress)}


def clear_never_checkpointed(output_dir: str | Path) -> None:
    """Remove ``output_dir`` if :func:`never_checkpointed` (LeRobot refuses to start in an existing folder)."""
    if never_checkpointed(output_dir):
        shutil.rmtree(output_dir)
