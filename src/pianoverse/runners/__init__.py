"""Run one function over many items on a local process pool or a Ray cluster, with bounded retries.

The same call serves per-song specialists (``pianoverse specialist train-many``), the dataset builder and
evaluation::

    results = run_tasks(fn, items, workers=4, backend="local", retries=2)

``fn`` must be picklable (a module-level function) and take one item. A failing item is retried up to ``retries``
times and then reported with its error; it never stops the others. Local workers are started with ``spawn``
(no forked torch / MuJoCo state) and run torch with one thread each, so N workers use N cores. The backends are
:mod:`pianoverse.runners.local` and :mod:`pianoverse.runners.ray`; what they share is in
:mod:`pianoverse.runners.tasks`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

from pianoverse.runners.local import spawn_pool
from pianoverse.runners.tasks import BACKENDS, OnResult, TaskError, TaskResult

__all__ = ["BACKENDS", "TaskError", "TaskResult", "run_tasks", "spawn_pool"]


def run_tasks(
    fn: Callable[[Any], Any],
    items: Iterable[Any],
    workers: int = 1,
    backend: str = "local",
    retries: int = 0,
    address: str | None = None,
    on_result: OnResult | None = None,
    on_attempt_failed: OnResult | None = None,
) -> list[TaskResult]:
    """Apply ``fn`` to every item; returns one TaskResult per item, in input order.

    ``on_result`` is called in the parent as soon as an item is final (for manifests and progress bars);
    ``on_attempt_failed`` after each failed try that will be retried.
    """
    items = list(items)
    if backend not in BACKENDS:
        raise TaskError(f"unknown backend {backend!r}; choose one of {BACKENDS}")
    if workers < 1:
        raise TaskError(f"workers must be >= 1, got {workers}")
    if retries < 0:
        raise TaskError(f"retries must be >= 0, got {retries}")
    results = [TaskResult(i, it, ok=False) for i, it in enumerate(items)]
    if not items:
        return results
    if backend == "ray":
        from pianoverse.runners.ray import run_ray as run
    else:
        from pianoverse.runners.local import run_local as run
    run(fn, results, workers, retries, address, on_result, on_attempt_failed)
    return results
