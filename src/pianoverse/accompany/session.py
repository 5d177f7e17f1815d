"""The accompanist: the one place where a follower, the piano env and a policy meet.

One control step ``k`` (``dt`` = 50 ms) of :func:`accompany`:

1. the solo notes heard before ``(k + 1) dt`` go to the follower (causal: nothing later is ever read);
2. the schedule starts the accompaniment notes that are due and writes the goal rows ``k + 1 ..`` (the look-ahead
   the policy will see next) into the live goal;
3. the player plays step ``k``: the policy acts on its observation and the env steps (or the oracle presses the
   goal row).

A file performance and a live MIDI port go through the same loop: both are an :class:`EventSource`; the live
one is polled against the wall clock and the loop is paced to real time.

The figures a session is scored by are :mod:`pianoverse.accompany.metrics`'.
"""

from __future__ import annotations

import math
import queue
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pianoverse.accompany.metrics import onsets_of
from pianoverse.accompany.players import LiveGoal
from pianoverse.accompany.schedule import AccompanimentSchedule
from pianoverse.follow.followers import Estimate, Follower
from pianoverse.follow.io import NoteEvent, port_events
from pianoverse.follow.score import Score

DT = 0.05  # robopianist's control step
LOOKAHEAD = 10  # goal rows after the current one (the env's n_steps_lookahead)
TAIL_S = 1.0  # steps after the last accompaniment note ends


class EventSource:
    """Solo note-ons by performance time; :meth:`poll` returns those before ``t`` not yet returned."""

    def __init__(self, events: Sequence[NoteEvent]) -> None:
        self._events = sorted(events, key=lambda e: e.perf_s)
        self._i = 0

    @property
    def exhausted(self) -> bool:
        return self._i >= len(self._events)

    @property
    def last_s(self) -> float:
        return self._events[-1].perf_s if self._events else 0.0

    def poll(self, t: float) -> list[NoteEvent]:
        out = []
        while self._i < len(self._events) and self._events[self._i].perf_s < t:
            out.append(self._events[self._i])
            self._i += 1
        return out


class PortSource(EventSource):
    """A live mido input port; times are seconds since :meth:`start` on ``clock``.

    ``threaded`` (the live default) reads the port on a thread every millisecond (:func:`port_events`), so a
    note is timed when it arrives, not when the 50 ms loop polls; unthreaded, :meth:`poll` reads the pending
    messages itself (deterministic: what the tests drive with a fake clock).
    """

    def __init__(
        self,
        port: Any,
        clock: Callable[[], float] = time.monotonic,
        idle_stop_s: float = 5.0,
        threaded: bool = True,
    ) -> None:
        super().__init__([])
        self.port, self.clock, self.idle_stop_s, self.threaded = port, clock, idle_stop_s, threaded
        self._q: queue.Queue[NoteEvent | None] = queue.Queue()
        self._done = False
        self._t0 = clock()
        self.received: list[NoteEvent] = []

    def start(self) -> None:
        self._t0 = self.clock()
        if not self.threaded:
            return

        def pump() -> None:
            for ev in port_events(self.port, clock=self.clock, idle_stop_s=self.idle_stop_s):
                self._q.put(ev)
            self._q.put(None)

        threading.Thread(target=pump, daemon=True).start()

    @property
    def exhausted(self) -> bool:
        return self._done

    @property
    def last_s(self) -> float:
        return self.received[-1].perf_s if self.received else 0.0

    def poll(self, t: float) -> list[NoteEvent]:
        out: list[NoteEvent] = []
        if not self.threaded:
            for msg in self.port.iter_pending():
                if msg.type == "note_on" and msg.velocity > 0:
                    out.append(NoteEvent(self.clock() - self._t0, int(msg.note), int(msg.velocity)))
            self._done = bool(getattr(self.port, "closed", False))
            self.received += out
            return out
        while True:
            try:
                ev = self._q.get_nowait()
            except queue.Empty:
                return out
            if ev is None:
                self._done = True
                return out
            self.received.append(ev)
            out.append(ev)


@dataclass
class SessionResult:
    """What happened: the follower's estimates, the goal rows as played, the robot's keys and note-ons."""

    estimates: list[Estimate]
    goal: np.ndarray  # (T, 88) the row each step was played against
    activation: np.ndarray  # (T, 88) the robot's keys after each step
    messages: list  # robopianist NoteOn / NoteOff with times (s)
    dt: float
    solo_events: list[NoteEvent] = field(default_factory=list)

    @property
    def robot_onsets(self) -> tuple[np.ndarray, np.ndarray]:
        return onsets_of(self.messages)


def n_steps_for(
    solo: Score, part: Score, last_event_s: float, dt: float = DT, max_slowdown: float = 2.0
) -> int:
    """Episode length: the performance, then the accompaniment left after the solo's last onset (at worst slow)."""
    left = max(0.0, part.end_s - (solo.onset_times[-1] if solo.notes else 0.0))
    return int(math.ceil((last_event_s + left * max_slowdown + TAIL_S) / dt))


def accompany(
    follower: Follower,
    part: Score,
    source: EventSource,
    player: Any,
    n_steps: int,
    *,
    dt: float = DT,
    lookahead: int = LOOKAHEAD,
    lead_steps: int = 0,
    seed: int = 0,
    realtime: bool = False,
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
    on_step: Callable[[int], None] | None = None,
    extend: Callable[[AccompanimentSchedule, Follower, float], None] | None = None,
) -> SessionResult:
    """Run the loop of the module doc for ``n_steps`` (or until the music is over); see :class:`SessionResult`.

    ``extend(schedule, follower, t)`` is called before the first step and after the follower has heard the notes
    before each step's end ``t``: it may add notes to the schedule (a duet's harmony, planned bar by bar)."""
    follower.reset()
    schedule = AccompanimentSchedule(
        part, follower.tempo, dt, lead_steps, solo_onsets=follower.times, heard=follower.heard
    )
    if extend is not None:
        extend(schedule, follower, 0.0)
    goal = LiveGoal(n_steps)
    player.begin(goal, seed)
    estimates: list[Estimate] = []
    heard: list[NoteEvent] = []
    played: list[np.ndarray] = []
    t0 = clock()
    for k in range(n_steps):
        if realtime:
            wait = t0 + (k + 1) * dt - clock()
            if wait > 0:
                sleep(wait)
        for ev in source.poll((k + 1) * dt):
            heard.append(ev)
            estimates.append(follower.update(ev))
        if extend is not None:
            extend(schedule, follower, (k + 1) * dt)
        schedule.advance(k + 1)
        goal.write(k + 1, schedule.rows(k + 1, lookahead + 1))
        played.append(player.step(k))
        if on_step is not None:
            on_step(k)
        if source.exhausted and schedule.finished and k > schedule.last_end + TAIL_S / dt:
            break
    rows = goal.rows[: len(played)].copy()
    result = SessionResult(estimates, rows, np.array(played, dtype=bool), player.played_messages(), dt, heard)
    player.close()
    return result
