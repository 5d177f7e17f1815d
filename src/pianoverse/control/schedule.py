"""Which finger plays which note, planned over the goal look-ahead (the OT assignment, made look-ahead aware).

The env's OT reward (:mod:`pianoverse.fingering.ot`) re-assigns keys to fingertips from scratch every step; a
controller doing the same swaps fingers between steps and never arrives (the feasibility probe's "assignment
churn"). Here the unit is a *note* (a run of consecutive goal rows with the key on; robopianist leaves a one-step
gap before a re-struck key), and assignments persist:

* a finger holding a note keeps it until the note ends;
* a note starting within the look-ahead is assigned as soon as it is seen, so its finger moves there before the
  onset; simultaneous onsets are assigned jointly with the same minimum-distance OT solver as the reward
  (``fingering.ot.assign``), from where each free finger will be (its last planned key, or where it is now);
* a finger is free for a new note only if its previous note ends at least ``MIN_LIFT_STEPS`` before the onset,
  so a re-struck key is always released first;
* a hand keeps within its span and reach (:data:`SPAN`, :data:`REACH`) and its fingers keep their order.

Steps are absolute (``t`` counts the controller's calls since reset); the schedule is rebuilt from the look-ahead
every step, keeping only what the new look-ahead confirms.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pianoverse.fingering import ot

FAR = 1e3  # m: where an unavailable finger "is" for the OT solver (never chosen while another finger is free)
N_FINGERS = ot.N_FINGERS
FINGERS_PER_HAND = 5

# Tuned constants of the plan (on the train songs and held-out segments). Costs are in metres of fingertip travel,
# the unit of the OT solver's distance, so a penalty says how far a finger may go to avoid it.
MIN_LIFT_STEPS = 1  # steps a finger is up between two of its notes (a re-struck key is released first)
CROSSING_COST = 2.0  # a finger crossing a neighbour of its hand that sounds at the onset
SIDE_COST = 1.0  # a key beyond the other hand's nearest fingertip: the hands must not cross over
THUMB_BLACK_COST = 0.05  # a thumb on a black key (it reaches a black key's short top badly)
SPAN = 0.18  # a hand's widest stretch across the keys (7.7 white keys; the fingertips span ~0.136 m at rest)
SPAN_COST = 1.0  # a key beyond SPAN from a note the hand holds
# A hand never takes a new note outside the widest window of this width that holds its sounding notes and most of
# its new ones (6 white keys, below SPAN); such a note is skipped. Reaching for it pulls every finger of the hand
# off its own key, so playing the reachable part of a too-wide chord scores more than trying all of it.
REACH = 0.14


@dataclass(frozen=True)
class Note:
    """A key held from step ``start`` to ``end`` (exclusive); ``end`` is None while it outlasts the look-ahead."""

    key: int
    start: int
    end: int | None

    @property
    def ident(self) -> tuple[int, int]:
        return (self.key, self.start)


def notes_in_lookahead(keys: np.ndarray, t: int, known: dict[tuple[int, int], Note]) -> list[Note]:
    """Notes of the (rows, 88) boolean look-ahead at step ``t``; a note already on at row 0 keeps its known start."""
    rows = keys.shape[0]
    active_now = {n.key: n for n in known.values() if n.start <= t and (n.end is None or n.end > t)}
    notes = []
    padded = np.zeros((rows + 2, keys.shape[1]), dtype=bool)
    padded[1:-1] = keys
    diff = np.diff(padded.astype(np.int8), axis=0)  # +1 at run starts, -1 one past run ends
    for k in np.flatnonzero(keys.any(axis=0)):
        starts = np.flatnonzero(diff[:, k] == 1)
        ends = np.flatnonzero(diff[:, k] == -1)
        for s, e in zip(starts, ends, strict=True):
            start = t + int(s)
            if s == 0 and k in active_now:
                start = active_now[k].start
            end = None if e == rows else t + int(e)
            notes.append(Note(int(k), start, end))
    return sorted(notes, key=lambda n: (n.start, n.key))


@dataclass
class Schedule:
    """The per-finger plan: for each of the 10 fingers, its notes in time order. Its settings are the module's
    constants; ``black`` is the keyboard's (88,) black-key mask."""

    black: np.ndarray
    plans: list[list[Note]] = field(default_factory=lambda: [[] for _ in range(N_FINGERS)])
    known: dict[tuple[int, int], Note] = field(default_factory=dict)
    skipped: set[tuple[int, int]] = field(default_factory=set)  # notes left unplayed (beyond ``REACH``)

    def reset(self) -> None:
        self.plans = [[] for _ in range(N_FINGERS)]
        self.known = {}
        self.skipped = set()

    def update(self, keys: np.ndarray, t: int, tips: np.ndarray, key_points: np.ndarray) -> None:
        """Re-plan at step ``t`` from the look-ahead ``keys`` (rows, 88), fingertips (10, 3), key points (88, 3)."""
        notes = notes_in_lookahead(keys, t, self.known)
        by_id = {n.ident: n for n in notes}
        self.known = by_id
        assigned: set[tuple[int, int]] = set()
        for f in range(N_FINGERS):  # keep what the look-ahead still shows, with its refreshed end
            kept = [by_id[n.ident] for n in self.plans[f] if n.ident in by_id]
            self.plans[f] = kept
            assigned.update(n.ident for n in kept)
        self.skipped &= set(by_id)
        pending = [n for n in notes if n.ident not in assigned and n.ident not in self.skipped]
        for start in sorted({n.start for n in pending}):
            group = [n for n in pending if n.start == start]
            self._assign_group(group, tips, key_points)

    def _assign_group(self, group: list[Note], tips: np.ndarray, key_points: np.ndarray) -> None:
        start = group[0].start
        where = np.array(tips, dtype=np.float64, copy=True)
        busy = np.zeros(N_FINGERS, dtype=bool)
        for f in range(N_FINGERS):
            plan = self.plans[f]
            if not plan:
                continue
            last = plan[-1]
            if last.end is None or last.end + MIN_LIFT_STEPS > start:  # not up again in time for this onset
                busy[f] = True
            else:
                where[f] = key_points[last.key]
        if busy.all():
            return
        keys = np.array([n.key for n in group])
        dist = np.linalg.norm(where[:, None, :] - key_points[keys][None, :, :], axis=-1)
        cost = (
            dist
            + self._crossing_penalty(group, start, key_points)
            + self._side_penalty(keys, tips, key_points)
            + self._span_penalty(group, start, key_points)
        )
        cost[[0, FINGERS_PER_HAND]] += THUMB_BLACK_COST * self.black[keys]
        cost[busy] = FAR
        result = ot.assign_cost(cost, np.arange(len(group)), dist)
        chosen = [
            (int(f), group[int(i)]) for f, i in zip(result.fingers, result.keys, strict=True) if not busy[f]
        ]
        for f, note in self._within_reach(chosen, start, key_points):
            self.plans[f].append(note)

    def _sounds_at(self, n: Note, start: int) -> bool:
        """Whether a planned note is held at the onset ``start`` (or let go of within MIN_LIFT_STEPS of it)."""
        return n.start <= start + 1 and (n.end is None or n.end + MIN_LIFT_STEPS > start)

    def _sounding(self, hand: int, start: int) -> list[Note]:
        """The notes the fingers of ``hand`` hold at the onset ``start`` (see :meth:`_sounds_at`)."""
        return [
            n
            for g in range(hand * FINGERS_PER_HAND, (hand + 1) * FINGERS_PER_HAND)
            for n in self.plans[g]
            if self._sounds_at(n, start)
        ]

    def _within_reach(
        self, chosen: list[tuple[int, Note]], start: int, key_points: np.ndarray
    ) -> list[tuple[int, Note]]:
        """The assignments of ``chosen`` that fit each hand's reach; the others are skipped (see :data:`REACH`).

        Per hand, the window of width REACH (starting at one of the keys) that holds all its sounding notes
        and the most new ones wins; a hand whose sounding notes already span more than REACH keeps them all
        and only its new notes are fitted.
        """
        kept = []
        for hand in range(2):
            mine = [(f, n) for f, n in chosen if f // FINGERS_PER_HAND == hand]
            if not mine:
                continue
            held = np.array([key_points[n.key, 1] for n in self._sounding(hand, start)])
            new = np.array([key_points[n.key, 1] for _, n in mine])
            if held.size and np.ptp(held) > REACH:
                held = held[:0]
            # A window at the lowest sounding note always holds them all (their spread is within reach), and with
            # none sounding any new note starts one: some window below is always valid.
            best, best_count = np.zeros(len(mine), dtype=bool), -1
            for low in np.sort(np.concatenate([held, new])):
                high = low + REACH
                if held.size and (held.min() < low - 1e-9 or held.max() > high + 1e-9):
                    continue
                inside = (new >= low - 1e-9) & (new <= high + 1e-9)
                if inside.sum() > best_count:
                    best, best_count = inside, int(inside.sum())
            for (f, n), ok in zip(mine, best, strict=True):
                if ok:
                    kept.append((f, n))
                else:
                    self.skipped.add(n.ident)
        return kept

    def _side_penalty(self, keys: np.ndarray, tips: np.ndarray, key_points: np.ndarray) -> np.ndarray:
        """(10, k) SIDE_COST for a key beyond the other hand: the two hands must not cross over."""
        y = key_points[keys, 1]
        right_lowest = tips[:FINGERS_PER_HAND, 1].min()
        left_highest = tips[FINGERS_PER_HAND:, 1].max()
        penalty = np.zeros((N_FINGERS, len(keys)))
        penalty[:FINGERS_PER_HAND] = SIDE_COST * (y < left_highest)
        penalty[FINGERS_PER_HAND:] = SIDE_COST * (y > right_lowest)
        return penalty

    def _span_penalty(self, group: list[Note], start: int, key_points: np.ndarray) -> np.ndarray:
        """(10, k) SPAN_COST for a key more than SPAN across from a note its hand holds at the onset, or from
        the group's other keys on the far side of the group's widest gap (a chord wider than a hand is split
        between the hands there)."""
        penalty = np.zeros((N_FINGERS, len(group)))
        ys = np.array([key_points[n.key, 1] for n in group])
        for hand in range(2):
            fingers = slice(hand * FINGERS_PER_HAND, (hand + 1) * FINGERS_PER_HAND)
            for n in self._sounding(hand, start):
                penalty[fingers] += SPAN_COST * (np.abs(ys - key_points[n.key, 1]) > SPAN)
        if len(ys) > 1 and np.ptp(ys) > SPAN:
            order = np.sort(ys)
            cut = order[np.argmax(np.diff(order))]  # the highest key below the widest gap
            penalty[:FINGERS_PER_HAND] += SPAN_COST * (ys <= cut)  # right hand: the upper part
            penalty[FINGERS_PER_HAND:] += SPAN_COST * (ys > cut)
        return penalty

    def _crossing_penalty(self, group: list[Note], start: int, key_points: np.ndarray) -> np.ndarray:
        """(10, k) CROSSING_COST for each finger of a hand that would cross one of its sounding neighbours.

        A hand's fingers are ordered across the keyboard (right hand: thumb lowest; left hand: thumb highest);
        sending a finger past a neighbour that holds a key at the same time twists the hand out of reach.
        """
        penalty = np.zeros((N_FINGERS, len(group)))
        ys = np.array([key_points[n.key, 1] for n in group])
        for f in range(N_FINGERS):
            hand, sign = f // FINGERS_PER_HAND, (1.0 if f < FINGERS_PER_HAND else -1.0)
            for g in range(hand * FINGERS_PER_HAND, (hand + 1) * FINGERS_PER_HAND):
                if g == f:
                    continue
                for n in self.plans[g]:
                    if not self._sounds_at(n, start):
                        continue
                    y = key_points[n.key, 1]
                    # right hand: finger g above f (g > f) must play a higher key (larger y) than f
                    wrong = sign * (g - f) * (y - ys) < 0
                    penalty[f, wrong] += CROSSING_COST
        return penalty

    def end_of(self, f: int, i: int) -> int | None:
        """When finger ``f`` lets go of its ``i``-th planned note: the note's end, or MIN_LIFT_STEPS before the
        finger's next planned note if that comes first (a goal revealed live can lengthen a note after it)."""
        plan = self.plans[f]
        end = plan[i].end
        if i + 1 < len(plan):
            cut = plan[i + 1].start - MIN_LIFT_STEPS
            end = cut if end is None else min(end, cut)
        return end

    def current(self, f: int, t: int) -> Note | None:
        """The first note of finger ``f`` that it has not let go of by step ``t``."""
        for i, n in enumerate(self.plans[f]):
            end = self.end_of(f, i)
            if end is None or end > t:
                return n
        return None

    def release_of(self, f: int, note: Note) -> int | None:
        """When finger ``f`` lets go of ``note`` (see :meth:`end_of`)."""
        for i, n in enumerate(self.plans[f]):
            if n.ident == note.ident:
                return self.end_of(f, i)
        return note.end

    def previous_end(self, f: int, note: Note) -> int | None:
        """When finger ``f`` lets go of the note it plays just before ``note`` (None if none is planned)."""
        prev = None
        for i, n in enumerate(self.plans[f]):
            if n is note or n.ident == note.ident:
                return prev
            prev = self.end_of(f, i)
        return prev

    def drop_finished(self, t: int) -> None:
        for f in range(N_FINGERS):
            self.plans[f] = [n for n in self.plans[f] if n.end is None or n.end > t]
