"""Run one function over many items on a local process pool or a Ray cluster, with bounded retries.

The same call serves per-song specialists (``pianoverse specialist train-many``) and the dataset builder::

    results = run_tasks(fn, items, workers=4, backend="local", retries=2)

``fn`` must be picklable (a module-level function) and take one item. A failing item is retried up to ``retries``
times and then reported with its error; it never stops the others. Local workers are started with ``spawn``
(no forked torch / MuJoCo state) and run torch with one thread each, so N workers use N cores.
"""

from __future__ import annotations

import os
import traceback
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any

BACKENDS = ("local", "ray")
_ONE_THREAD_ENV = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")


@dataclass
class TaskResult:
    """The outcome of one item: ``ok`` with ``value``, or the last ``error`` after ``attempts`` tries."""

    index: int
    item: Any
    ok: bool
    value: Any = None
    error: str | None = None
    attempts: int = 0


class TaskError(RuntimeError):
    """Raised for bad runner arguments (unknown backend, workers < 1)."""


def _init_worker() -> None:
    """One BLAS/OpenMP thread per worker: env vars for libraries not loaded yet (torch reads them at import)."""
    import sys

    for var in _ONE_THREAD_ENV:
        os.environ[var] = "1"
    if "torch" in sys.modules:  # already loaded (e.g. a Ray worker reused after a torch task)
        sys.modules["torch"].set_num_threads(1)


def _call(fn: Callable[[Any], Any], item: Any) -> Any:
    _init_worker()
    return fn(item)


def spawn_pool(workers: int) -> ProcessPoolExecutor:
    """A local pool of ``workers`` spawned processes (no forked torch / MuJoCo state), one torch thread each."""
    import multiprocessing as mp

    return ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), initializer=_init_worker)


def _format_error(e: BaseException) -> str:
    tb = "".join(traceback.format_exception(type(e), e, e.__traceback__)[-6:])
    return f"{type(e).__name__}: {e}\n{tb}".strip()


def run_tasks(
    fn: Callable[[Any], Any],
    items: Iterable[Any],
    workers: int = 1,
    backend: str = "local",
    retries: int = 0,
    address: str | None = None,
    on_result: Callable[[TaskResult], None] | None = None,
    on_attempt_failed: Callable[[TaskResult], None] | None = None,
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
    runner = _run_ray if backend == "ray" else _run_local
    runner(fn, results, workers, retries, address, on_result, on_attempt_failed)
    return results


def _settle(
    res: TaskResult,
    value: Any,
    error: BaseException | None,
    retries: int,
    on_result: Callable[[TaskResult], None] | None,
    on_attempt_failed: Callable[[TaskResult], None] | None,
) -> bool:
    """Record one attempt; True if the item should be tried again."""
    res.attempts += 1
    if error is None:
        res.ok, res.value, res.error = True, value, None
    else:
        res.ok, res.error = False, _format_error(error)
        if res.attempts <= retries:
            if on_attempt_failed:
                on_attempt_failed(res)
            return True
    if on_result:
        on_result(res)
    return False


def _run_local(fn, results, workers, retries, address, on_result, on_attempt_failed) -> None:
    if address:
        raise TaskError("--address is only for the ray backend")
    todo = list(results)
    while todo:
        # A crashed worker (segfault, OOM kill) breaks the whole pool: rebuild it and resubmit the rest.
        with spawn_pool(min(workers, len(todo))) as pool:
            futures: dict[Future, TaskResult] = {pool.submit(_call, fn, r.item): r for r in todo}
            todo = []
            broken = False
            while futures:
                done, _ = wait(futures, return_when=FIRST_COMPLETED)
                for fut in done:
                    res = futures.pop(fut)
                    try:
                        value, err = fut.result(), None
                    except BrokenProcessPool as e:
                        value, err, broken = None, e, True
                    except Exception as e:  # noqa: BLE001 - any task error is recorded, never raised
                        value, err = None, e
                    if _settle(res, value, err, retries, on_result, on_attempt_failed):
                        if broken:
                            todo.append(res)
                        else:
                            futures[pool.submit(_call, fn, res.item)] = res
                if broken:
                    for fut, res in list(futures.items()):
                        futures.pop(fut)
                        fut.cancel()
                        if _settle(
                            res,
                            None,
                            BrokenProcessPool("worker pool died"),
                            retries,
                            on_result,
                            on_attempt_failed,
                        ):
                            todo.append(res)
                    break


def _run_ray(fn, results, workers, retries, address, on_result, on_attempt_failed) -> None:
    import ray

    started_here = False
    if not ray.is_initialized():
        ray.init(
            address=address,
            num_cpus=None if address else workers,
            include_dashboard=False,
            log_to_driver=False,
        )
        started_here = True
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(_call)
        queue = list(results)
        running: dict[Any, TaskResult] = {}
        while queue or running:
            while queue and len(running) < workers:
                res = queue.pop(0)
                running[remote.remote(fn, res.item)] = res
            ready, _ = ray.wait(list(running), num_returns=1)
            for ref in ready:
                res = running.pop(ref)
                try:
                    value, err = ray.get(ref), None
                except Exception as e:  # noqa: BLE001 - RayTaskError wraps the task's exception
                    value, err = None, getattr(e, "cause", None) or e
                if _settle(res, value, err, retries, on_result, on_attempt_failed):
                    queue.append(res)
    finally:
        if started_here:
            ray.shutdown()
