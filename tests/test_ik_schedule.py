"""The IK's note -> finger planner on constructed look-aheads (no env): a hand's span, legato hand-overs
(a busy finger taking the next note and letting go of its own first), and the low hover over white keys."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import pianoverse.env  # noqa: F401  (registers pianoverse/Piano-v0)
from pianoverse.control.schedule import Note, Schedule

ROWS, N_KEYS = 11, 88
# A keyboard for the planner: one key every 12.5 mm along y (only distances matter to it).
KEY_POINTS = np.stack([np.zeros(N_KEYS), np.arange(N_KEYS) * 0.0125, np.zeros(N_KEYS)], axis=1)


def _tips(right: list[int], left: list[int]) -> np.ndarray:
    """(10, 3) fingertips over the given keys: right hand thumb .. little, then left hand thumb .. little."""
    return KEY_POINTS[[*right, *left]].copy()


def test_span_penalises_a_key_beyond_the_stretch_of_a_note_the_hand_holds() -> None:
    sched = Schedule(span=0.18)
    sched.plans[9] = [Note(20, 0, None)]  # the left little finger holds key 20
    penalty = sched._span_penalty([Note(44, 5, 10)], 5, KEY_POINTS)  # 0.3 m away
    assert (penalty[5:, 0] == sched.span_cost).all() and (penalty[:5, 0] == 0).all()
    assert not Schedule(span=0.0)._span_penalty([Note(44, 5, 10)], 5, KEY_POINTS).any()


def test_a_chord_wider_than_a_hand_is_split_at_its_widest_gap() -> None:
    sched = Schedule(span=0.18)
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
    """Left hand holds key 20; a new group asks it for keys 22 (0.025 m away) and 40 (0.25 m away) while the right
    hand is busy: with ``reach`` the far key is skipped (not planned, not retried next step), without it both
    are planned."""
    keys = np.zeros((ROWS, N_KEYS), dtype=bool)
    keys[:, 20] = True
    keys[3:, [22, 40]] = True
    busy_right = [Note(k, 0, None) for k in (60, 62, 64, 65, 67)]

    def plan(reach: float) -> Schedule:
        sched = Schedule(reach=reach, side_cost=0.0)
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

    planned = {n.key for f in range(5, 10) for n in plan(0.14).plans[f]}
    assert planned == {20, 22}
    assert {n.key for f in range(5, 10) for n in plan(0.0).plans[f]} == {20, 22, 40}


def _legato(t: int) -> np.ndarray:
    """Key 50 sounds until step 13, key 52 from step 12 (one step of overlap); keys 60..68 are held throughout."""
    keys = np.zeros((ROWS, N_KEYS), dtype=bool)
    steps = t + np.arange(ROWS)
    keys[:, 50] = steps < 13
    keys[:, 52] = steps >= 12
    keys[:, 60:69] = True
    return keys


def test_a_busy_finger_hands_over_its_note_to_take_the_next_one() -> None:
    tips = _tips([50, 60, 61, 62, 63], [64, 65, 66, 67, 68])
    taken = Schedule(steal=3)
    taken.update(_legato(5), 5, tips, KEY_POINTS)
    f = next(f for f in range(10) if any(n.key == 50 for n in taken.plans[f]))
    assert [n.key for n in taken.plans[f]] == [50, 52]
    first = taken.plans[f][0]
    assert first.end == 13 and taken.release_of(f, first) == 12 - taken.gap  # let go one step before 52
    assert taken.current(f, 10) is first and taken.current(f, 11).key == 52  # up at step 11
    # without hand-overs every finger is busy at step 12: key 52 waits
    waits = Schedule(steal=0)
    waits.update(_legato(5), 5, tips, KEY_POINTS)
    assert not any(n.key == 52 for plan in waits.plans for n in plan)


@pytest.fixture(scope="module")
def env():
    e = gym.make("pianoverse/Piano-v0", task="robopianist/CMajorScaleTwoHands").unwrapped
    yield e
    e.close()


def test_white_hover_is_low_only_in_front_of_the_black_keys(env) -> None:
    from pianoverse.control import IKController

    base = IKController.from_env(env, {"white_hover_height": None})  # every hover point over the black keys
    low = IKController.from_env(env, {"white_press_x": 0.035, "white_hover_height": 0.006})
    keys = low.keys
    white_top = float(np.max(keys.top[~keys.is_black]))
    np.testing.assert_allclose(low._hover_points[~keys.is_black, 2], white_top + 0.006)
    np.testing.assert_allclose(low._hover_points[keys.is_black, 2], base._hover_points[keys.is_black, 2])
    assert (
        low._hover_points[~keys.is_black, 0] > (keys.centre + keys.half_size)[keys.is_black, 0].max()
    ).all()
    behind = IKController.from_env(env, {"white_press_x": 0.0, "white_hover_height": 0.006})
    np.testing.assert_allclose(behind._hover_points[:, 2], base._hover_points[:, 2])  # over the black keys
