"""The plan's reference: for every step of the song, what each finger does and where each forearm slide is.

Built once from the whole-song fingering (:mod:`pianoverse.control.plan.fingering`):

* **fingers**: each finger plays its notes in order. It is sent down PRESS_LEAD steps before a note's first goal
  row (the servos lag) and up at the note's end, or MIN_LIFT_STEPS before its next note of the same finger when that
  comes first (a re-struck key, a chord change). Between notes it hovers over its *next* key, from the moment it
  lets go of the last one but at most HOVER_STEPS before its press (earlier, a hover target far from the hand's
  sounding notes would pull the hand off them); otherwise it idles above the keys.
* **slides**: each hand's slide follows a smooth path through the positions the fingering chose at its onsets
  (held from ARRIVE_STEPS before the press until the hand's notes of that onset end or the next onset's hold
  begins; an idle hand, more lightly, where the fingering pushed it aside), free in between so it moves early (:func:`pianoverse.control.plan.slides.smooth_path`); the feed-forward
  commands that make the lagging slide follow it come from the slide's plant model.

The reference holds no geometry: the tracker (:mod:`pianoverse.control.plan.tracker`) turns keys into press and
hover points with the IK's own geometry, and adds the learned corrections.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pianoverse.control.plan.fingering import Fingering
from pianoverse.control.plan.slides import SlideModel, smooth_path
from pianoverse.control.schedule import FINGERS_PER_HAND, MIN_LIFT_STEPS

N_FINGERS = 2 * FINGERS_PER_HAND
# Tuned constants (on the train songs and the development segments).
PRESS_LEAD = 1  # steps a finger is sent down before its note's first goal row
HOVER_STEPS = 4  # steps a finger hovers over its next key before it is sent down (earlier it idles)
ARRIVE_STEPS = 2  # steps before a press from which the hand holds the onset's slide position
PATH_STIFFNESS = 20.0  # the slide path's second-difference weight (per unit weight of a held position)
START_WEIGHT = 100.0  # how hard the path starts where the slide is
IDLE_WEIGHT = (
    0.3  # how hard an idle hand's path holds the position the fingering gave it (aside of the other)
)


@dataclass
class Reference:
    """Per step ``t`` (``T`` = song steps) and finger ``f`` (0-4 right, 5-9 left)."""

    key: np.ndarray  # (T, 10) int: the key finger f presses or hovers over at step t (-1: idle)
    press: np.ndarray  # (T, 10) bool: finger f is sent down at step t
    note: np.ndarray  # (T, 10) int: the index (in the fingering's notes) of that key's note (-1: idle)
    slide: np.ndarray  # (T + 1, 2) each hand's planned slide position when step t's observation is taken
    command: np.ndarray  # (T, 2) the slides' feed-forward commands at step t
    planned: np.ndarray  # (T + 1, 2, 2) the plant model's (position, velocity) under ``command``

    @property
    def n_steps(self) -> int:
        return int(self.key.shape[0])


def finger_timeline(
    fingering: Fingering,
    n_steps: int,
    lead: int = PRESS_LEAD,
    extra_lead: np.ndarray | None = None,
    early_release: np.ndarray | None = None,
) -> tuple[np.ndarray, ...]:
    """(key, press, note) arrays of :class:`Reference` from the fingering (see the module docstring).

    ``extra_lead`` / ``early_release`` (per note, steps): the learned timing corrections (:mod:`~.model`).
    """
    n_notes = len(fingering.notes)
    extra_lead = np.zeros(n_notes, np.int64) if extra_lead is None else extra_lead
    early_release = np.zeros(n_notes, np.int64) if early_release is None else early_release
    key = np.full((n_steps, N_FINGERS), -1, dtype=np.int64)
    note = np.full((n_steps, N_FINGERS), -1, dtype=np.int64)
    press = np.zeros((n_steps, N_FINGERS), dtype=bool)
    for f in range(N_FINGERS):
        mine = sorted((fingering.notes[i].start, i) for i in np.flatnonzero(fingering.fingers == f))
        free_from = 0  # the first step the finger may be down for its next note
        hover_from = 0
        for j, (_, i) in enumerate(mine):
            n = fingering.notes[i]
            release = n.end
            if j + 1 < len(mine):
                release = min(release, mine[j + 1][0] - MIN_LIFT_STEPS)
            release -= int(early_release[i])
            down = max(n.start - lead - int(extra_lead[i]), free_from, 0)
            release = max(min(release, n_steps), down)
            approach = max(hover_from, min(down, n.start - lead - HOVER_STEPS))
            key[approach:release, f] = n.key
            note[approach:release, f] = i
            press[down:release, f] = True
            hover_from = release
            free_from = release + MIN_LIFT_STEPS
    return key, press, note


def slide_targets(fingering: Fingering, note: np.ndarray, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """(T + 1, 2) centre and weight of each hand's slide path: the onsets' positions while they hold."""
    centre = np.zeros((n_steps + 1, 2))
    weight = np.zeros((n_steps + 1, 2))
    onsets = fingering.onsets
    for g, s in enumerate(onsets):
        lo = max(s - PRESS_LEAD - ARRIVE_STEPS, 0)
        nxt = onsets[g + 1] - PRESS_LEAD - ARRIVE_STEPS if g + 1 < len(onsets) else n_steps + 1
        for h in range(2):
            if not fingering.active[g, h]:  # an idle hand waits where the fingering put it (out of the way)
                centre[lo : max(nxt, lo + 1), h] = fingering.tx[g, h]
                weight[lo : max(nxt, lo + 1), h] = IDLE_WEIGHT
                continue
            fingers = slice(h * FINGERS_PER_HAND, (h + 1) * FINGERS_PER_HAND)
            sounding = [
                i
                for i in np.unique(note[min(s, n_steps - 1), fingers])
                if i >= 0 and fingering.notes[i].start <= s
            ]
            held_until = max((_last_row(note[:, fingers], i) for i in sounding), default=s)
            hi = min(held_until + 1, max(nxt, lo + 1))
            centre[lo:hi, h] = fingering.tx[g, h]
            weight[lo:hi, h] = 1.0
    return centre, weight


def _last_row(rows: np.ndarray, value: int) -> int:
    """The last row of ``rows`` (T, k) that holds ``value``."""
    hit = np.flatnonzero((rows == value).any(axis=1))
    return int(hit[-1]) if hit.size else 0


def slide_plan(
    fingering: Fingering, n_steps: int, start: np.ndarray, slides: list[SlideModel], feedforward: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """(T + 1, 2) planned slide paths and (T, 2) their commands (from the uncorrected timeline): the plant's
    feed-forward, or with ``feedforward`` off the path itself (the slide then lags it: the study's ablation)."""
    _, _, note = finger_timeline(fingering, n_steps)
    centre, weight = slide_targets(fingering, note, n_steps)
    path = np.zeros((n_steps + 1, 2))
    command = np.zeros((n_steps, 2))
    for h in range(2):
        c, w = centre[:, h].copy(), weight[:, h].copy()
        free = w == 0
        if free.all():
            c[:] = start[h]
        else:  # an unheld step leans on the next held position (the hand waits there, not where it was)
            idx = np.flatnonzero(~free)
            nxt = idx[np.minimum(np.searchsorted(idx, np.arange(len(c))), len(idx) - 1)]
            c[free] = c[nxt[free]]
            w[free] = 1e-3
        c[0], w[0] = start[h], START_WEIGHT
        path[:, h] = smooth_path(c, w, PATH_STIFFNESS)
        command[:, h] = slides[h].feedforward(path[1:, h], float(start[h])) if feedforward else path[1:, h]
    return path, command


def build_reference(
    fingering: Fingering,
    n_steps: int,
    start: np.ndarray,
    slides: list[SlideModel],
    path: np.ndarray,
    command: np.ndarray,
    extra_lead: np.ndarray | None = None,
    early_release: np.ndarray | None = None,
    command_offset: np.ndarray | None = None,
) -> Reference:
    """The reference of a song of ``n_steps`` steps from its slide plan (:func:`slide_plan`) and corrections.

    ``extra_lead``, ``early_release`` (per note) and ``command_offset`` ((T, 2), added to the slides' feed-forward;
    the planned slide states follow it through the plant, causally) are the learned corrections of
    :class:`~.model.Corrections`.
    """
    key, press, note = finger_timeline(fingering, n_steps, PRESS_LEAD, extra_lead, early_release)
    command = np.array(command, dtype=np.float64)
    if command_offset is not None:
        command = command + command_offset
    planned = np.zeros((n_steps + 1, 2, 2))
    for h in range(2):
        planned[:, h] = slides[h].simulate(command[:, h], float(start[h]))
    return Reference(key=key, press=press, note=note, slide=path, command=command, planned=planned)
