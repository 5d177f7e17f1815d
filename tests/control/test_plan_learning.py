"""Learning the plan's corrections on the simulator: the task-space error falls from one iteration to the next, and
the whole computation is deterministic for a song and its options."""

from __future__ import annotations

import numpy as np
import pytest

from pianoverse.control.plan.config import PlanConfig
from pianoverse.control.plan.model import CORRECTION_FIELDS
from pianoverse.control.plan.store import compute

SONG = "robopianist/TwinkleTwinkleRousseau"
SHORT = {"max_episode_steps": 80}  # the first 4 s of the song


@pytest.fixture(scope="module")
def learned():
    return compute(SONG, None, PlanConfig(iterations=2), SHORT)


def test_the_learned_commands_reduce_the_tracking_error_iteration_by_iteration(learned) -> None:
    deficit = [h.errors["key_deficit"] for h in learned.history]
    assert len(deficit) == 3
    assert deficit[1] < deficit[0] and deficit[2] < deficit[1], deficit
    assert learned.history[1].errors["lateral_m"] < learned.history[0].errors["lateral_m"]
    assert learned.history[1].f1 > learned.history[0].f1
    assert learned.best == int(np.argmax([h.f1 for h in learned.history]))


def test_the_plan_is_deterministic(learned) -> None:
    again = compute(SONG, None, PlanConfig(iterations=2), SHORT)
    assert [h.f1 for h in again.history] == [h.f1 for h in learned.history]
    assert np.array_equal(again.plan.fingering.fingers, learned.plan.fingering.fingers)
    for name in CORRECTION_FIELDS:
        assert np.array_equal(getattr(again.plan.corrections, name), getattr(learned.plan.corrections, name))
