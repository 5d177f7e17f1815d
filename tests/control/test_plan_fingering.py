"""The whole-song fingering on a passage where each hand's best spot clashes with the other's.

The notes are the 13 of a catalogue segment (seg-d79f6bb26142, shifted to start at step 0) that the planner failed
on with ``skipping every new note is always feasible``: at the last onset the notes that leave free both hands, each
hand's cheapest spot for the notes it keeps crowds the other, and neither can make room. Both hands then stay where
they were, which the previous stage proved feasible.
"""

from __future__ import annotations

import numpy as np
import pytest

from pianoverse.control import IKController
from pianoverse.control.plan.fingering import plan_fingering
from pianoverse.control.plan.planner import hand_layout
from pianoverse.control.schedule import FINGERS_PER_HAND, Note
from pianoverse.env import make

# (key, start step, end step)
CLASH = (
    (46, 0, 19),
    (49, 0, 13),
    (31, 12, 19),
    (43, 12, 18),
    (41, 25, 32),
    (48, 25, 38),
    (29, 31, 38),
    (45, 31, 38),
    (34, 37, 50),
    (37, 37, 44),
    (41, 37, 50),
    (49, 37, 63),
    (36, 43, 50),
)


@pytest.fixture(scope="module")
def layout():
    env = make("robopianist/CMajorScaleTwoHands", options={})
    yield hand_layout(IKController.from_env(env.unwrapped))
    env.close()


def test_both_hands_stay_when_neither_can_make_room(layout) -> None:
    notes = tuple(Note(*n) for n in CLASH)
    fingering = plan_fingering(notes, layout, (0.0, 0.0))
    assert fingering.n_skipped <= 1
    assert fingering.tx.shape == (len(fingering.onsets), 2)
    # the forearms never touch
    assert np.all(fingering.tx[:, 0] - fingering.tx[:, 1] >= layout.min_gap - 1e-9)
    right = {f for f in fingering.fingers if 0 <= f < FINGERS_PER_HAND}
    left = {f for f in fingering.fingers if f >= FINGERS_PER_HAND}
    assert right and left
