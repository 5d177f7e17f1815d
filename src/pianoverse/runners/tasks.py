"""What both backends share: one item's result, the argument error, the worker set-up and the retry rule."""

from __future__ import annotations

import os
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pianoverse.errors import InputError

BACKENDS = ("local", "ray")
_ONE_THREAD_ENV = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")

OnResult = Callable[["TaskResult"], None]


@dataclass
class TaskResult:
    """The outcome of one item: ``ok`` with ``value``, or the last ``error`` after ``attempts`` tries."""

    index: int
    item: Any
    ok: bool
    value: Any = None
    error: str | None = None
    attempts: int = 0


class TaskError(InputError, RuntimeError):
    """Raised for bad runner arguments (unknown backend, workers < 1)."""


def init_worker() -> None:
    """One BLAS/OpenMP thread per worker: env vars for libraries not loaded yet (torch reads them at import)."""
    import sys

    for var in _ONE_THREAD_ENV:
        os.environ[var] = "1"
    if "torch" in sys.modules:  # already loaded (e.g. a Ray worker reused after a torch task)
        sys.modules["torch"].set_num_threads(1)


def call(fn: Callable[[Any], Any], item: Any) -> Any:
    """``fn(item)`` in a worker, after :func:`init_worker`."""
    init_worker()
    return fn(item)


def format_error(e: BaseException) -> str:
    tb = "".join(traceback.format_exception(type(e), e, e.__traceback__)[-6:])
    return f"{type(e).__name__}: {e}\n{tb}".strip()


def settle(
    res: TaskResult,
    value: Any,
    error: BaseException | None,
    retries: int,
    on_result: OnResult | None,
    on_attempt_failed: OnResult | None,
) -> bool:
    """Record one attempt; True if the item should be tried again."""
    res.attempts += 1
    if error is None:
        res.ok, res.value, res.error = True, value, None
    else:
        res.ok, res.error = False, format_error(error)
        if res.attempts <= retries:
            if on_attempt_failed:
                on_attempt_failed(res)
            return True
    if on_result:
        on_result(res)
    return False
