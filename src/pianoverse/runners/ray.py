"""The Ray backend: one Ray task per item (one CPU each), at most ``workers`` in flight."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from pianoverse.runners.tasks import OnResult, TaskResult, call, settle


def run_ray(
    fn: Callable[[Any], Any],
    results: list[TaskResult],
    workers: int,
    retries: int,
    address: str | None,
    on_result: OnResult | None,
    on_attempt_failed: OnResult | None,
) -> None:
    """Run every item of ``results`` to its final outcome on Ray (a cluster at ``address``, else a local one)."""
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
        remote = ray.remote(num_cpus=1, max_retries=0)(call)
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
                if settle(res, value, err, retries, on_result, on_attempt_failed):
                    queue.append(res)
    finally:
        if started_here:
            ray.shutdown()
