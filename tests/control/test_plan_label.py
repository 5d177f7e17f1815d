"""The plan expert labels states off its reference: it finds the song step from the observation alone, and from a
hand started away from the plan its slide command pulls the hand back onto the planned path."""

from __future__ import annotations

import numpy as np
import pytest

from pianoverse.control.plan.config import PlanConfig
from pianoverse.control.plan.store import compute
from pianoverse.control.plan.tracker import plan_controller
from pianoverse.env import layout, make

SONG = "robopianist/TwinkleTwinkleRousseau"
TIPS = layout.AGENT_POS["fingertip_positions"].slice
SETTLE = 15  # control steps (0.75 s)


@pytest.fixture(scope="module")
def saved():
    return compute(SONG, None, PlanConfig(iterations=0), {})


def test_a_state_is_located_in_the_song_from_its_goal_lookahead(saved) -> None:
    env = make(SONG, options={})
    try:
        obs, _ = env.reset(seed=0)
        zero = np.zeros(layout.ACTION_DIM, dtype=np.float32)
        for _ in range(37):
            obs, *_ = env.step(zero)
        fresh = plan_controller(saved.plan, env.unwrapped)
        action = fresh.act(obs)  # a state the plan never visited (the zero policy's), out of its episode
        assert fresh.step == 37
        assert action.shape == (layout.ACTION_DIM,) and np.all(np.abs(action) <= 1.0)
        obs, *_ = env.step(action)
        fresh.act(obs)
        assert fresh.step == 38  # and the next observation continues it
    finally:
        env.close()


@pytest.mark.parametrize("offset", [-0.03, 0.03])
def test_a_hand_started_off_the_plan_is_brought_back_onto_it(saved, offset: float) -> None:
    tips = {}
    for shift in (0.0, offset):
        env = make(SONG, options={"hand_offset": shift})
        try:
            obs, _ = env.reset(seed=0)
            ctrl = plan_controller(saved.plan, env.unwrapped)
            start = obs["agent_pos"][TIPS].reshape(-1, 3)[:, 1].copy()
            for _ in range(SETTLE):
                obs, *_ = env.step(ctrl.act(obs))
            tips[shift] = (start, obs["agent_pos"][TIPS].reshape(-1, 3)[:, 1])
        finally:
            env.close()
    before = np.abs(tips[offset][0] - tips[0.0][0]).mean()
    after = np.abs(tips[offset][1] - tips[0.0][1]).mean()
    assert before == pytest.approx(abs(offset), abs=1e-3)
    assert after < 0.3 * before, (
        f"fingertips {after * 1000:.1f} mm off the nominal episode's after {SETTLE} steps"
    )
