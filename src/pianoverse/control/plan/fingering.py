"""Fingering over the whole song: which finger of which hand plays each note, by dynamic programming over onsets.

The reactive IK assigns each onset greedily from where the fingers are (:mod:`pianoverse.control.schedule`) and
skips a note its hand cannot reach then. A specialist knows the whole song, so here fingering is a shortest path
(Parncutt et al. 1997; Nakamura et al. 2020): one stage per onset, and a stage's state is the finger of every note
*present* at that onset (sounding at it). A note present at two onsets is present at every onset between them, so consecutive states must agree on their shared notes and the chain is
first order: a Viterbi pass, with the best ``BEAM`` states kept per stage (a beam keeps it to seconds per song).

The costs are geometric, in metres of hand travel, like the OT solver's:

* **pose**: a hand's fingertip pressing a key sits at a fixed offset from its forearm slide (one for a white key,
  one for a black key, solved once by the IK); a note played by finger ``f`` wants the slide at ``key_y - rest_f``. The hand takes the slide position that best fits all its
  present notes; each finger's deviation costs OFFSET_COST per metre, beyond FINGER_TOL also STRETCH_COST, and
  beyond FINGER_LIMIT the pose is infeasible (the span limit);
* **movement**: MOVE_COST per metre of slide travel, and FAST_COST per metre beyond what MAX_SPEED covers in the
  time since the hand was last pinned by a key (the hand must arrive before its notes);
* **order**: a hand's present notes keep its finger order (no finger crosses a neighbour that holds a key), the
  two hands never cross, and their forearms never touch (the thumbs of the ready pose keep HAND_GAP apart; an
  idle hand is pushed aside, at its travel cost; where neither hand can make room, both stay where they were, a
  last resort so that skipping the onset's new notes is always feasible);
* **re-use**: a finger may take a new note before it has been up MIN_LIFT_STEPS since its last one, even while
  that one sounds: the last one is then let go of early, CUT_COST per step cut (a chord change with no rest
  between: cutting a step of the old chord beats skipping the new one);
* **small preferences**: a thumb on a black key (THUMB_BLACK_COST), a finger re-used on another key within
  QUICK_STEPS of its release (QUICK_COST);
* **skip**: a note no fingering can play is left out (SKIP_COST each), only when no state plays all of them.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from pianoverse.control.schedule import FINGERS_PER_HAND, MIN_LIFT_STEPS, Note

# Tuned constants (on the train songs and the development segments, never on the songs results are reported on).
FINGER_TOL = np.array(
    [0.012, 0.006, 0.006, 0.006, 0.006]
)  # m, thumb .. little: deviation with no stretch cost
# m, thumb .. little: the farthest a fingertip reaches from its rest offset (towards its lower-index side, towards
# its higher-index side). About half the 22 mm between neighbouring fingertips where a neighbour is in the way
# (further, it would cross it), more on a hand's outer sides and between the thumb and the index (45 mm apart).
FINGER_LIMIT = np.array([[0.040, 0.025], [0.020, 0.010], [0.010, 0.010], [0.010, 0.010], [0.010, 0.025]])
OFFSET_COST = 0.5  # per metre of a finger's deviation from its rest offset
STRETCH_COST = 4.0  # per metre beyond FINGER_TOL
MOVE_COST = 1.0  # per metre of slide travel
MAX_SPEED = 0.5  # m/s the slide travels without a penalty
FAST_COST = 20.0  # per metre beyond what MAX_SPEED covers in the time available
# m between the two thumbs in the ready pose: closer, the forearms touch (measured on the env's scene).
HAND_GAP = 0.07
THUMB_BLACK_COST = 0.05
QUICK_STEPS = 2  # a finger re-used on another key this soon after its release...
QUICK_COST = 0.02  # ...costs this much
CUT_COST = 0.03  # per step a note is let go of early for its finger's next note
SKIP_COST = 1.0  # per note left out
BEAM = 16  # states kept per onset
CONTROL_DT = 0.05  # s per control step (the env's 20 Hz)


@dataclass(frozen=True)
class HandLayout:
    """Where the keys and the fingers are, across the keyboard (world y, m)."""

    key_y: np.ndarray  # (88,) the keys' centres
    black: np.ndarray  # (88,) bool
    rest: np.ndarray  # (2, 5, 2) each fingertip's y at forearm slide 0 pressing a (white, black) key
    tx_range: np.ndarray  # (2, 2) each hand's slide range
    min_gap: float  # the least right slide minus left slide: closer, the forearms touch (see HAND_GAP)

    def order_sign(self, hand: int) -> int:
        """+1 when the hand's finger index grows with y (right hand), -1 when it falls (left hand)."""
        return 1 if self.rest[hand, -1, 0] > self.rest[hand, 0, 0] else -1


@dataclass(frozen=True)
class Fingering:
    """The plan's fingering: ``fingers[i]`` plays ``notes[i]`` (0-4 right, 5-9 left, -1 skipped)."""

    notes: tuple[Note, ...]
    fingers: np.ndarray  # (n,) int
    onsets: np.ndarray  # (g,) the onset steps
    tx: np.ndarray  # (g, 2) each hand's slide position at each onset
    active: np.ndarray  # (g, 2) bool: the hand holds a present note at the onset

    @property
    def n_skipped(self) -> int:
        return int(np.sum(self.fingers < 0))


@dataclass
class _State:
    cost: float
    assign: dict[int, int]  # present note -> finger (-1 skipped)
    tx: tuple[float, float]
    released: tuple[int, int]  # each hand's last release step (-10**6 before its first note)
    last_key: tuple[int, ...]  # per finger: its last key (-1 none) and when it let go
    last_end: tuple[int, ...]
    parent: _State | None
    new: dict[int, int]


def _candidates(m: int, n_skip: int) -> list[tuple[int, ...]]:
    """Finger tuples for ``m`` new notes sorted by y (-1 skipped): the left hand takes the lowest notes, each hand
    in its finger order (right: thumb lowest; left: thumb highest)."""
    out = []
    for kept in itertools.combinations(range(m), m - n_skip):
        k = len(kept)
        for j in range(k + 1):  # the lowest j kept notes go to the left hand
            if j > FINGERS_PER_HAND or k - j > FINGERS_PER_HAND:
                continue
            for left in itertools.combinations(range(FINGERS_PER_HAND), j):
                for right in itertools.combinations(range(FINGERS_PER_HAND), k - j):
                    fingers = [FINGERS_PER_HAND + f for f in sorted(left, reverse=True)] + list(right)
                    cand = [-1] * m
                    for i, f in zip(kept, fingers, strict=True):
                        cand[i] = f
                    out.append(tuple(cand))
    return out


class _PoseCache:
    """One hand's stretch cost over its slide positions for a set of (key, finger) pairs, memoised.

    The cost is convex and piecewise linear in the slide position, so it is kept as its breakpoints: (xs, cost),
    xs sorted, spanning exactly the positions from which every finger reaches its key (None: there are none).
    """

    def __init__(self, layout: HandLayout) -> None:
        self.layout = layout
        self._memo: dict[tuple, tuple[np.ndarray, np.ndarray] | None] = {}

    def __call__(self, hand: int, pairs: tuple[tuple[int, int], ...]) -> tuple[np.ndarray, np.ndarray] | None:
        key = (hand, pairs)
        if key not in self._memo:
            self._memo[key] = self._solve(hand, pairs)
        return self._memo[key]

    def _solve(self, hand: int, pairs: tuple[tuple[int, int], ...]) -> tuple[np.ndarray, np.ndarray] | None:
        lay = self.layout
        f = np.array([p[1] % FINGERS_PER_HAND for p in pairs])
        keys = [p[0] for p in pairs]
        m = lay.key_y[keys] - lay.rest[hand, f, lay.black[keys].astype(int)]
        # the deviation m - x, in the hand's finger-index direction, within (-limit_low, limit_high)
        low, high = FINGER_LIMIT[f, 0], FINGER_LIMIT[f, 1]
        if lay.order_sign(hand) < 0:
            low, high = high, low
        lo = max(float(np.max(m - high)), float(lay.tx_range[hand, 0]))
        hi = min(float(np.min(m + low)), float(lay.tx_range[hand, 1]))
        if lo > hi + 1e-9:
            return None
        tol = FINGER_TOL[f]
        xs = np.unique(np.clip(np.concatenate([m, m - tol, m + tol, [lo, hi]]), lo, hi))
        return xs, _stretch_cost(xs, m, tol)


def _stretch_cost(x: np.ndarray, m: np.ndarray, tol: np.ndarray) -> np.ndarray:
    dev = np.abs(np.asarray(x)[:, None] - m[None, :])
    return OFFSET_COST * dev.sum(axis=1) + STRETCH_COST * np.maximum(dev - tol, 0.0).sum(axis=1)


def _best_position(
    pose: tuple[np.ndarray, np.ndarray], prev: float, window: float, lo: float = -np.inf, hi: float = np.inf
) -> tuple[float, float] | None:
    """(slide position, pose + movement cost) of least cost within [lo, hi], from ``prev`` with ``window`` s."""
    xs, cost = pose
    lo, hi = max(lo, float(xs[0])), min(hi, float(xs[-1]))
    if lo > hi + 1e-12:
        return None
    reach = MAX_SPEED * window
    pts = np.clip(np.concatenate([xs, [prev, prev - reach, prev + reach, lo, hi]]), lo, hi)
    move = np.abs(pts - prev)
    total = np.interp(pts, xs, cost) + MOVE_COST * move + FAST_COST * np.maximum(move - reach, 0.0)
    i = int(np.argmin(total))
    return float(pts[i]), float(total[i])


class _Planner:
    """One Viterbi pass over the onsets of ``notes`` (see the module docstring)."""

    def __init__(self, notes: tuple[Note, ...], layout: HandLayout, start_tx: tuple[float, float]) -> None:
        self.notes = notes
        self.lay = layout
        self.pose = _PoseCache(layout)
        self.start_tx = start_tx
        self.onsets = sorted({n.start for n in notes})
        self._cands: dict[tuple[int, int], list[tuple[int, ...]]] = {}

    def present(self, s: int) -> list[int]:
        return [i for i, n in enumerate(self.notes) if n.start <= s < n.end]

    def run(self) -> Fingering:
        never = -(10**6)
        states = [_State(0.0, {}, self.start_tx, (never, never), (-1,) * 10, (never,) * 10, None, {})]
        for s in self.onsets:
            present = self.present(s)
            new = sorted(
                (i for i in present if self.notes[i].start == s),
                key=lambda i: self.lay.key_y[self.notes[i].key],
            )
            states = self._stage(states, s, present, new)
        return self._backtrack(states[0])

    def _stage(self, states: list[_State], s: int, present: list[int], new: list[int]) -> list[_State]:
        for n_skip in range(len(new) + 1):
            best = self._best(states, s, present, new, n_skip)
            if best:
                return best
        # Last resort: each hand's best spot clashes with its neighbour's, so both stay where they were (see _stay).
        # Only here, so that every song planned without it keeps its plan.
        best = self._best(states, s, present, new, len(new), stay=True)
        if best:
            return best
        raise AssertionError("skipping every new note is always feasible")

    def _best(
        self,
        states: list[_State],
        s: int,
        present: list[int],
        new: list[int],
        n_skip: int,
        stay: bool = False,
    ) -> list[_State]:
        """The BEAM cheapest states that leave ``n_skip`` of the new notes out."""
        key = (len(new), n_skip)
        if key not in self._cands:
            self._cands[key] = _candidates(len(new), n_skip)
        best: dict[tuple, _State] = {}
        for st in states:
            for cand in self._cands[key]:
                nxt = self._step(st, s, present, new, cand, n_skip, stay)
                if nxt is None:
                    continue
                sig = tuple(sorted(nxt.assign.items()))
                if sig not in best or nxt.cost < best[sig].cost:
                    best[sig] = nxt
        return sorted(best.values(), key=lambda x: x.cost)[:BEAM]

    def _step(
        self,
        st: _State,
        s: int,
        present: list[int],
        new: list[int],
        cand: tuple[int, ...],
        n_skip: int,
        stay: bool = False,
    ):
        """The state after ``st`` with the new notes on ``cand``'s fingers, or None when infeasible."""
        assign = {i: st.assign[i] for i in present if i in st.assign}
        holder = {f: i for i, f in assign.items() if f >= 0}
        cost = st.cost + SKIP_COST * n_skip
        for i, f in zip(new, cand, strict=True):
            if f in holder:  # the finger lets go of its sounding note early
                j = holder.pop(f)
                del assign[j]
                cost += CUT_COST * (self.notes[j].end + MIN_LIFT_STEPS - s)
            assign[i] = f
        released = list(st.released)
        for i, f in st.assign.items():  # notes that have left: their hand was pinned until they ended
            if i not in assign and f >= 0:
                h = f // FINGERS_PER_HAND
                released[h] = max(released[h], min(self.notes[i].end, s))
        poses: list = [None, None]
        ys: list[list[float]] = [[], []]
        for h in range(2):
            pairs = tuple(
                sorted(
                    (self.notes[i].key, f) for i, f in assign.items() if f // FINGERS_PER_HAND == h and f >= 0
                )
            )
            if not pairs:
                continue
            if not self._ordered(h, pairs):
                return None
            poses[h] = self.pose(h, pairs)
            if poses[h] is None:
                return None
            ys[h] = [float(self.lay.key_y[k]) for k, _ in pairs]
        if ys[0] and ys[1] and min(ys[0]) <= max(ys[1]):
            return None  # the hands would cross
        placed = self._place(st, s, released, poses, stay)
        if placed is None:
            return None
        tx, c = placed
        cost += c
        last_key, last_end = list(st.last_key), list(st.last_end)
        for i, f in zip(new, cand, strict=True):
            if f < 0:
                continue
            n = self.notes[i]
            if f % FINGERS_PER_HAND == 0 and self.lay.black[n.key]:
                cost += THUMB_BLACK_COST
            if last_key[f] >= 0 and last_key[f] != n.key and s - last_end[f] <= QUICK_STEPS:
                cost += QUICK_COST
            cost += CUT_COST * max(last_end[f] + MIN_LIFT_STEPS - s, 0)
            last_key[f], last_end[f] = n.key, n.end
        return _State(
            cost,
            assign,
            tx,
            (released[0], released[1]),
            tuple(last_key),
            tuple(last_end),
            st,
            dict(zip(new, cand, strict=True)),
        )

    def _place(
        self, st: _State, s: int, released: list[int], poses: list, stay: bool = False
    ) -> tuple[tuple[float, float], float] | None:
        """Both hands' slide positions and their cost; the thumbs keep HAND_GAP apart (an idle hand moves aside).
        ``stay``: when neither hand can make room for the other, both may stay where they were."""
        gap = self.lay.min_gap  # least tx_right - tx_left
        windows = [max(s - released[h], 1) * CONTROL_DT for h in range(2)]
        best = [None if p is None else _best_position(p, st.tx[h], windows[h]) for h, p in enumerate(poses)]
        if any(p is not None and b is None for p, b in zip(poses, best, strict=True)):
            return None
        tx = [st.tx[h] if b is None else b[0] for h, b in enumerate(best)]
        cost = sum(b[1] for b in best if b is not None)
        if tx[0] - tx[1] >= gap - 1e-12:
            return (tx[0], tx[1]), cost
        options = []  # (hand moved, its new position, the added cost)
        for h in range(2):  # move the right hand up, or the left hand down, to the gap
            bound = tx[1] + gap if h == 0 else tx[0] - gap
            if poses[h] is None:
                options.append((h, bound, MOVE_COST * (abs(bound - st.tx[h]) - abs(tx[h] - st.tx[h]))))
                continue
            lo, hi = (bound, np.inf) if h == 0 else (-np.inf, bound)
            moved = _best_position(poses[h], st.tx[h], windows[h], lo, hi)
            if moved is not None:
                options.append((h, moved[0], moved[1] - best[h][1]))
        if options:
            h, x, extra = min(options, key=lambda o: o[2])
            tx[h] = x
            return (tx[0], tx[1]), cost + extra
        return self._stay(st, poses) if stay else None

    def _stay(self, st: _State, poses: list) -> tuple[tuple[float, float], float] | None:
        """Both hands where they were: the previous stage's positions keep the gap and fit every pose that keeps
        some of its notes (fewer notes reach further), so skipping every new note is feasible."""
        if st.tx[0] - st.tx[1] < self.lay.min_gap - 1e-12:
            return None
        cost = 0.0
        for h, pose in enumerate(poses):
            if pose is None:
                continue
            xs, c = pose
            if not xs[0] - 1e-12 <= st.tx[h] <= xs[-1] + 1e-12:
                return None
            cost += float(np.interp(st.tx[h], xs, c))
        return (st.tx[0], st.tx[1]), cost

    def _ordered(self, hand: int, pairs: tuple[tuple[int, int], ...]) -> bool:
        """Whether the hand's fingers follow its keys' order (pairs sorted by key)."""
        sign = self.lay.order_sign(hand)
        fingers = [f for _, f in pairs]
        return all(sign * (b - a) > 0 for a, b in zip(fingers, fingers[1:], strict=False))

    def _backtrack(self, last: _State) -> Fingering:
        fingers = np.full(len(self.notes), -1, dtype=np.int64)
        chain = []
        st: _State | None = last
        while st is not None and st.parent is not None:
            chain.append(st)
            for i, f in st.new.items():
                fingers[i] = f
            st = st.parent
        chain.reverse()
        tx = np.array([c.tx for c in chain]).reshape(-1, 2)
        active = np.array(
            [
                [any(f // FINGERS_PER_HAND == h and f >= 0 for f in c.assign.values()) for h in range(2)]
                for c in chain
            ]
        ).reshape(-1, 2)
        return Fingering(self.notes, fingers, np.array(self.onsets, dtype=np.int64), tx, active)


def plan_fingering(notes: tuple[Note, ...], layout: HandLayout, start_tx: tuple[float, float]) -> Fingering:
    """The least-cost fingering of ``notes`` (time ordered) for hands that start at slide positions ``start_tx``."""
    if not notes:
        empty = np.zeros((0, 2))
        return Fingering(
            notes, np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), empty, empty.astype(bool)
        )
    return _Planner(notes, layout, start_tx).run()
