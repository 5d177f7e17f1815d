"""A fake wall clock and a mido-like input port driven by it: the live paths (``--live PORT``) tested without a
keyboard or real time (:class:`pianoverse.accompany.session.PortSource` with ``threaded=False``)."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Any

import mido


class FakeClock:
    """A clock the test advances: ``clock()`` is the time now, ``clock.sleep(s)`` moves it on by ``s``."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now

    def sleep(self, s: float) -> None:
        self.now += s


class ClockedPort:
    """A mido-like port that releases a performance's note-ons as the shared fake clock reaches them."""

    def __init__(self, events: Sequence[Any], clock: FakeClock) -> None:
        self.clock, self.closed = clock, False
        self._msgs = [(e.perf_s, mido.Message("note_on", note=e.pitch, velocity=e.velocity)) for e in events]

    def iter_pending(self) -> Iterator[mido.Message]:
        while self._msgs and self._msgs[0][0] <= self.clock.now:
            yield self._msgs.pop(0)[1]
