"""The trainer's progress bar (rich): steps/s, the last episode's return and the last evaluation's F1."""

from __future__ import annotations

import time


class ProgressBar:
    """A rich progress bar with steps/s, last episode return and last eval F1 (a no-op when disabled)."""

    def __init__(self, total: int, done: int, enabled: bool, song: str) -> None:
        self.enabled = enabled
        if not enabled:
            return
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        self.p = Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn(
                "{task.fields[sps]:>6.1f} steps/s  return {task.fields[ret]:>8.2f}  F1 {task.fields[f1]}"
            ),
            TimeRemainingColumn(),
            refresh_per_second=2,
        )
        self.task = self.p.add_task(song, total=total, completed=done, sps=0.0, ret=0.0, f1="-")
        self._last = 0.0

    def __enter__(self) -> ProgressBar:
        if self.enabled:
            self.p.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        if self.enabled:
            self.p.__exit__(*exc)

    def log(self, row: dict[str, float]) -> None:
        """One line per evaluation (shown above the bar; the only output when stdout is not a terminal)."""
        if self.enabled:
            self.p.console.print(
                " ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items())
            )

    def update(self, step: int, ret: float, f1: float | None, sps: float) -> None:
        if not self.enabled or time.monotonic() - self._last < 0.5:
            return
        self._last = time.monotonic()
        self.p.update(self.task, completed=step, sps=sps, ret=ret, f1="-" if f1 is None else f"{f1:.3f}")
