"""The IK's note -> finger planner on constructed look-aheads (no env): a hand's span and reach, a finger
lifting before its next note, and the low hover over white keys."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import pianoverse.env  # noqa: F401  (registers pianoverse/Piano-v0)
from pianoverse.control import schedule
from pianoverse.control.schedule import Note, Schedule

ROWS, N_KEYS = 11, 88
# A keyboard for the planner: one key every 12.5 mm along y (only distances matter to it), all white.
KEY_POINTS = np.stack([np.zeros(N_KEYS), np.arange(N_KEYS) * 0.0125, np.zeros(N_KEYS)], axis=1)
WHITE = np.zeros(N_KEYS, dtype=bool)


def _tips(right: list[int], left: list[int]) -> np.ndarray:
    """(10, 3) fingertips over the given keys: right hand thumb .. little, then left hand thumb .. little."""
    return KEY_POINTS[[*right, *left]].copy()


def test_span_penalises_a_key_beyond_the_stretch_of_a_note_the_hand_holds() -> None:
    sched = Schedule(WHITE)
    sched.plans[9] = [Note(20, 0, None)]  # the left little finger holds key 20
    penalty = sched._span_penalty([Note(44, 5, 10)], 5, KEY_POINTS)  # 0.3 m away
    assert (penalty[5:, 0] == schedule.SPAN_COST).all() and (penalty[:5, 0] == 0).all()
    assert not sched._span_penalty([Note(30, 5, 10)], 5, KEY_POINTS).any()  # 0.125 m: within the span


def test_a_chord_wider_than_a_hand_is_split_at_its_widest_gap() -> None:
    sched = Schedule(WHITE)
    group = [Note(20, 5, 10), Note(24, 5, 10), Note(60, 5, 10)]
    penalty = sched._span_penalty(group, 5, KEY_POINTS)
    assert (penalty[:5, :2] > 0).all() and (penalty[:5, 2] == 0).all()  # right hand: only the top key
    assert (penalty[5:, 2] > 0).all() and (penalty[5:, :2] == 0).all()  # left hand: the two low keys
    # planned from scratch with every finger near the low keys, the top key still goes to the right hand
    keys = np.zeros((ROWS, N_KEYS), dtype=bool)
    keys[:, [20, 24, 60]] = True
    sched.update(keys, 0, _tips([25, 26, 27, 28, 29], [22, 21, 20, 19, 18]), KEY_POINTS)
    owner = {n.key: f for f in range(10) for n in sched.plans[f]}
    assert owner[60] < 5 and owner[20] >= 5 and owner[24] >= 5


def test_a_note_beyond_a_hands_reach_is_skipped_and_stays_skipped() -> None:
    """Left hand holds key 20; a new group asks it for keys 22 (0.025 m away) and 40 (0.25 m away, beyond
    ``REACH``) while the right hand is busy: the far key is skipped (not planned, not retried next step)."""
    keys = np.zeros((ROWS, N_KEYS), dtype=bool)
    keys[:, 20] = True
    keys[3:, [22, 40]] = True
    busy_right = [Note(k, 0, None) for k in (60, 62, 64, 65, 67)]

    def plan() -> Schedule:
        sched = Schedule(WHITE)
        for f, n in enumerate(busy_right):
            sched.plans[f] = [n]
        sched.plans[9] = [Note(20, 0, None)]
        sched.known = {n.ident: n for f in range(10) for n in sched.plans[f]}
        right_keys = np.zeros((ROWS, N_KEYS), dtype=bool)
        right_keys[:, [n.key for n in busy_right]] = True
        tips = _tips([60, 62, 64, 65, 67], [24, 23, 22, 21, 20])
        sched.update(keys | right_keys, 0, tips, KEY_POINTS)
        sched.update((keys | right_keys)[[*range(1, ROWS), ROWS - 1]], 1, tips, KEY_POINTS)
        return sched

    sched = plan()
    assert {n.key for f in range(5, 10) for n in sched.plans[f]} == {20, 22}
    assert {key for key, _ in sched.skipped} == {40}


def test_a_finger_is_free_for_a_new_note_only_once_it_is_up_again() -> None:
    """Key 50 sounds until step 13 and key 52 starts at step 12: the finger on 50 is not up MIN_LIFT_STEPS before
    52, so another finger takes it; with every other finger busy, 52 waits."""
    keys = np.zeros((ROWS, N_KEYS), dtype=bool)
    steps = 5 + np.arange(ROWS)
    keys[:, 50] = steps < 13
    keys[:, 52] = steps >= 12
    free = Schedule(WHITE)
    free.update(keys, 5, _tips([50, 60, 61, 62, 63], [64, 65, 66, 67, 68]), KEY_POINTS)
    owner = {n.key: f for f in range(10) for n in free.plans[f]}
    assert owner[50] != owner[52] and free.release_of(owner[50], free.plans[owner[50]][0]) == 13
    keys[:, 60:69] = True  # the nine other fingers hold keys throughout
    busy = Schedule(WHITE)
    busy.update(keys, 5, _tips([50, 60, 61, 62, 63], [64, 65, 66, 67, 68]), KEY_POINTS)
    assert not any(n.key == 52 for plan in busy.plans for n in plan)


@pytest.fixture(scope="module")
def env():
    e = gym.make("pianoverse/Piano-v0", task="robopianist/CMajorScaleTwoHands").unwrapped
    yield e
    e.close()


def test_white_hover_is_low_only_in_front_of_the_black_keys(env) -> None:
    """Over a white key's press point (in front of the black keys) a finger hovers WHITE_HOVER_HEIGHT above the
    white tops; over a black key, HOVER_HEIGHT above the black tops, which it must clear behind their fronts."""
    from pianoverse.control import IKController, ik

    ctrl = IKController.from_env(env)
    keys = ctrl.keys
    white_top, black_top = float(np.max(keys.top[~keys.is_black])), float(np.max(keys.top))
    np.testing.assert_allclose(ctrl._hover_points[~keys.is_black, 2], white_top + ik.WHITE_HOVER_HEIGHT)
    np.testing.assert_allclose(ctrl._hover_points[keys.is_black, 2], black_top + ik.HOVER_HEIGHT)
    black_fronts = (keys.centre + keys.half_size)[keys.is_black, 0].max()
    assert (ctrl._hover_points[~keys.is_black, 0] > black_fronts).all()
    assert white_top + ik.WHITE_HOVER_HEIGHT < black_top + ik.HOVER_HEIGHT
