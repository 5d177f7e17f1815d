"""The local backend: a pool of spawned processes (no forked torch / MuJoCo state), one torch thread each."""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from pianoverse.runners.tasks import OnResult, TaskError, TaskResult, call, init_worker, settle


def spawn_pool(workers: int) -> ProcessPoolExecutor:
    """A local pool of ``workers`` spawned processes (no forked torch / MuJoCo state), one torch thread each."""
    import multiprocessing as mp

    return ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), initializer=init_worker)


def run_local(
    fn: Callable[[Any], Any],
    results: list[TaskResult],
    workers: int,
    retries: int,
    address: str | None,
    on_result: OnResult | None,
    on_attempt_failed: OnResult | None,
) -> None:
    """Run every item of ``results`` to its final outcome on a local pool (filled in place)."""
    if address:
        raise TaskError("--address is only for the ray backend")
    todo = list(results)
    while todo:
        # A crashed worker (segfault, OOM kill) breaks the whole pool: rebuild it and resubmit the rest.
        with spawn_pool(min(workers, len(todo))) as pool:
            futures: dict[Future, TaskResult] = {pool.submit(call, fn, r.item): r for r in todo}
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
                    if settle(res, value, err, retries, on_result, on_attempt_failed):
                        if broken:
                            todo.append(res)
                        else:
                            futures[pool.submit(call, fn, res.item)] = res
                if broken:
                    for fut, res in list(futures.items()):
                        futures.pop(fut)
                        fut.cancel()
                        died = BrokenProcessPool("worker pool died")
                        if settle(res, None, died, retries, on_result, on_attempt_failed):
                            todo.append(res)
                    break
