"""One episode of the plan expert, recorded step by step: what the learning loop measures its errors on.

:func:`rollout` plays the song once with a :class:`~.tracker.PlanController` and keeps, per step, what the keys
did against the goal, where the fingertips and slides went, and which fingers were sent down; :func:`misses`
sorts the goal key-steps that were not played the way ``experiments/ik_misses`` sorts the IK's (no finger / not
sent down / pressed short), so the two experts' losses read side by side.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from pianoverse.control.ik import HAND_BLOCKS
from pianoverse.env import layout
from pianoverse.metrics import RolloutRecorder

MISS_KINDS = ("hit", "no finger", "not sent down", "pressed short")


@dataclass
class Outcome:
    """Per step ``t`` of one episode: the state after the step's action (what the step is scored on)."""

    goal: np.ndarray  # (T, 88) bool, the goal row step t is scored against
    down: np.ndarray  # (T, 88) bool, the keys down after step t
    travel: np.ndarray  # (T, 88) the keys' travel after step t, 0..1 (1 = fully pressed)
    tips: np.ndarray  # (T, 10, 3) the fingertips after step t
    sent: np.ndarray  # (T, 10) bool: the finger was sent down at step t
    slide: np.ndarray  # (T + 1, 2) each hand's tx slide at observation t
    metrics: dict[str, float]

    @property
    def n_steps(self) -> int:
        return int(self.goal.shape[0])

    @property
    def f1(self) -> float:
        return float(self.metrics["f1"])


def _slides(obs: dict[str, np.ndarray], ctrl) -> list[float]:
    agent = np.asarray(obs[layout.AGENT_POS.key], dtype=np.float64)
    out = []
    for hand, block in zip(ctrl.ik.hands, HAND_BLOCKS, strict=True):
        q = agent[layout.AGENT_POS[block].slice]
        out.append(float(q[list(hand.hand.obs_to_qpos).index(hand.hand.slide_qpos[0])]))
    return out


def rollout(env: Any, ctrl, seed: int = 0) -> Outcome:
    """Play one episode of ``env`` with the tracker ``ctrl`` and record it."""
    base = getattr(env, "unwrapped", env)
    obs, _ = env.reset(seed=seed)
    ctrl.reset(seed)
    recorder = RolloutRecorder(dt=float(base.options.control_timestep))
    recorder.reset(base.piano_task.score_onsets())
    goal, down, travel, tips, sent, slide = [], [], [], [], [], [_slides(obs, ctrl)]
    state = layout.ENVIRONMENT_STATE["piano_state"].slice
    done = False
    while not done:
        action = ctrl.act(obs)
        sent.append(ctrl.pressing)
        obs, _, term, trunc, info = env.step(action)
        recorder.add_info(info)
        goal.append(np.asarray(info["goal_keys"], dtype=bool))
        down.append(np.asarray(info["key_activation"], dtype=bool))
        travel.append(np.asarray(obs[layout.ENVIRONMENT_STATE.key][state], dtype=np.float64))
        tips.append(
            np.asarray(obs[layout.AGENT_POS.key][layout.AGENT_POS["fingertip_positions"].slice]).reshape(
                -1, 3
            )
        )
        slide.append(_slides(obs, ctrl))
        done = bool(term or trunc)
    return Outcome(
        goal=np.array(goal),
        down=np.array(down),
        travel=np.array(travel),
        tips=np.array(tips, dtype=np.float64),
        sent=np.array(sent),
        slide=np.array(slide),
        metrics=recorder.compute(),
    )


def misses(outcome: Outcome, plan) -> dict[str, int]:
    """How many goal key-steps of the episode fall in each of :data:`MISS_KINDS` (``plan``: its SongPlan).

    A goal key-step at step ``t`` has a finger when the reference puts a finger on that key at ``t``; it is sent
    down when that finger was sent down at ``t`` (or at ``t - 1``: the servos lag a step).
    """
    counts = dict.fromkeys(MISS_KINDS, 0)
    ref = plan.reference
    for t in range(outcome.n_steps):
        for k in np.flatnonzero(outcome.goal[t]):
            if outcome.down[t, k]:
                counts["hit"] += 1
                continue
            fingers = np.flatnonzero(ref.key[t] == k) if t < ref.n_steps else []
            if len(fingers) == 0:
                counts["no finger"] += 1
            elif not (outcome.sent[t, fingers].any() or (t > 0 and outcome.sent[t - 1, fingers].any())):
                counts["not sent down"] += 1
            else:
                counts["pressed short"] += 1
    return counts
