"""Can two hands play this? A per-onset split of the sounding keys into a left and a right group.

At every onset the keys that sound then (struck now or still held) are sorted by pitch and cut at
one point: below it the left hand, from it up the right hand. A cut is *valid* when each hand holds
at most :data:`MAX_KEYS_PER_HAND` keys spanning at most :data:`MAX_SPAN_SEMITONES` (14 semitones, a
major ninth, about what an adult hand reaches; the Shadow hand is roughly human-sized, but its reach
on robopianist's keyboard has not been measured here). A held key stays in the hand that
struck it. The cut is chosen per onset, not per voice: a dynamic programme over the onsets picks
the sequence of valid, held-key-consistent cuts that moves the hands least (each hand sits at the
mean pitch of its keys and stays where it was while idle; both start at C3 / C5, so a lone melody
in the treble goes to the right hand). A passage is unplayable at the first onset where no such
cut exists; the reason is recorded:

* ``too_many_keys``: more than 2 × 5 keys sound at once;
* ``span``: no cut keeps both hands within reach;
* ``held_keys``: cuts exist, but each would move a held key to the other hand.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from pianoverse.music.notes import LEFT, RIGHT, Note

MAX_KEYS_PER_HAND = 5
MAX_SPAN_SEMITONES = 14  # a major ninth
HOME_LEFT, HOME_RIGHT = 48, 72  # C3, C5: where the hands start

REASONS = ("too_many_keys", "span", "held_keys")


@dataclass(frozen=True)
class HandCheck:
    """Result of :func:`check_hands`. ``hands`` (per note, in input order) only when ``ok``."""

    ok: bool
    hands: list[str] | None = None
    fail_time: float | None = None  # the first onset no valid cut reaches
    reason: str | None = None

    @property
    def n_hands(self) -> int:
        return len(set(self.hands)) if self.hands else 0


def check_hands(
    notes: Sequence[Note],
    max_keys: int = MAX_KEYS_PER_HAND,
    max_span: int = MAX_SPAN_SEMITONES,
) -> HandCheck:
    """Assign every note to a hand, or say where and why two hands cannot play ``notes``.

    ``notes`` must follow the note rules (one sounding note per pitch); any order.
    """
    if not notes:
        return HandCheck(ok=True, hands=[])
    order = sorted(range(len(notes)), key=lambda i: (notes[i].onset_s, notes[i].pitch))
    onsets: list[float] = []
    groups: list[list[int]] = []  # indices of the notes struck at each onset
    for i in order:
        t = notes[i].onset_s
        if not onsets or t != onsets[-1]:
            onsets.append(t)
            groups.append([])
        groups[-1].append(i)

    sounding: list[int] = []  # note indices sounding at the previous onset
    prev: dict[int, tuple[float, float, float]] = {}  # cut → (cost, left pos, right pos) on its best path
    prev_sorted: list[int] = []
    back: list[dict[int, int]] = []  # per onset: cut → best previous cut
    sorted_sets: list[list[int]] = []
    for oi, t in enumerate(onsets):
        held = [j for j in sounding if notes[j].offset_s > t]
        cur = sorted(held + groups[oi], key=lambda j: notes[j].pitch)
        pitches = [notes[j].pitch for j in cur]
        n = len(cur)
        held_set = set(held)
        valid = []
        for k in range(n + 1):
            lo, hi = pitches[:k], pitches[k:]
            if len(lo) > max_keys or len(hi) > max_keys:
                continue
            if lo and lo[-1] - lo[0] > max_span or hi and hi[-1] - hi[0] > max_span:
                continue
            valid.append(k)
        if not valid:
            reason = "too_many_keys" if n > 2 * max_keys else "span"
            return HandCheck(ok=False, fail_time=t, reason=reason)
        # A cut is consistent with a previous one when it puts as many held keys on the left
        # (held keys keep their pitch order, so the same ones).
        held_left_now = _prefix_counts(cur, held_set)
        held_left_prev = _prefix_counts(prev_sorted, held_set) if oi else [0]
        start = {0: (0.0, float(HOME_LEFT), float(HOME_RIGHT))} if oi == 0 else prev
        cur_states: dict[int, tuple[float, float, float]] = {}
        bp: dict[int, int] = {}
        for k in valid:
            cl, cr = _mean(pitches[:k]), _mean(pitches[k:])
            best, arg = None, -1
            for kp, (c, pl, pr) in start.items():
                if oi and held_left_prev[kp] != held_left_now[k]:
                    continue
                move = (abs(cl - pl) if cl is not None else 0.0) + (abs(cr - pr) if cr is not None else 0.0)
                cand = (c + move, cl if cl is not None else pl, cr if cr is not None else pr)
                if best is None or cand[0] < best[0]:
                    best, arg = cand, kp
            if best is not None:
                cur_states[k], bp[k] = best, arg
        if not cur_states:
            return HandCheck(ok=False, fail_time=t, reason="held_keys")
        back.append(bp)
        sorted_sets.append(cur)
        prev, prev_sorted, sounding = cur_states, cur, cur

    # Backtrack the cheapest path, then read each note's hand at its own onset.
    k = min(prev, key=lambda kk: (prev[kk][0], kk))
    hands: list[str | None] = [None] * len(notes)
    for oi in range(len(onsets) - 1, -1, -1):
        struck = set(groups[oi])
        for rank, j in enumerate(sorted_sets[oi]):
            if j in struck:
                hands[j] = LEFT if rank < k else RIGHT
        k = back[oi][k]
    return HandCheck(ok=True, hands=hands)  # type: ignore[arg-type]


def _prefix_counts(items: list[int], marked: set[int]) -> list[int]:
    out = [0]
    for j in items:
        out.append(out[-1] + (j in marked))
    return out


def _mean(p: list[int]) -> float | None:
    return sum(p) / len(p) if p else None
