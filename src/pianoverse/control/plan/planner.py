"""Compute a song's plan from its env: the score, the hands' geometry, the whole-song fingering and the slides.

Everything the plan needs is read from the built env (``pianoverse.env.make``): the song's note trajectory from
its task, the hands' kinematics and the key geometry from the IK's models of the same scene
(:class:`pianoverse.control.IKController`), the slides' plants from the hand models, and the slides' start from
the episode's first observation (the env is deterministic for a seed, so this is where every nominal episode
starts).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pianoverse.control.ik import ALONG_KEY_COST, HAND_BLOCKS, IDLE_COST, TIP_COST, IKController
from pianoverse.control.plan.fingering import HAND_GAP, HandLayout, plan_fingering
from pianoverse.control.plan.model import Corrections, SongPlan
from pianoverse.control.plan.reference import slide_plan
from pianoverse.control.plan.score import SongScore
from pianoverse.control.plan.slides import SlideModel
from pianoverse.control.schedule import FINGERS_PER_HAND
from pianoverse.env import layout

CALIBRATION_ITERATIONS = 80  # QP steps of each finger's press-pose solve (from the ready pose)


def hand_layout(ik: IKController) -> HandLayout:
    """The fingering's view of the hands: where each fingertip presses a key relative to its slide, and the ranges.

    For each finger and key colour the IK solves the hand pressing the key of that colour nearest the finger's ready
    position with the slides free (the other fingers idle); the key's y less the solved slide position is the
    finger's offset. A thumb pressing sits further out than in the ready pose: it swings as it goes down.
    """
    rest = np.zeros((2, FINGERS_PER_HAND, 2))
    ranges, thumbs = [], []
    for h, hand in enumerate(ik.hands):
        tx = hand.hand.slide_qpos[0]
        ready = hand.fingertips(hand.ready)
        thumbs.append(ready[0, 1] - hand.ready[tx])
        for f in range(FINGERS_PER_HAND):
            for black in (0, 1):
                keys = np.flatnonzero(ik.keys.is_black == bool(black))
                k = int(keys[np.argmin(np.abs(ik.press_points[keys, 1] - ready[f, 1]))])
                targets = np.tile([0.0, 0.0, ik.idle_z], (FINGERS_PER_HAND, 1))
                costs = np.tile([0.0, 0.0, IDLE_COST], (FINGERS_PER_HAND, 1))
                targets[f] = ik.key_points(f == 0, True)[k]
                costs[f] = (ALONG_KEY_COST * TIP_COST, TIP_COST, TIP_COST)
                hand.warm = None
                q = hand.solve(hand.ready.copy(), targets, costs, iterations=CALIBRATION_ITERATIONS)
                rest[h, f, black] = ik.press_points[k, 1] - q[tx]
        hand.warm = None
        joint = int(np.flatnonzero(hand.hand.model.jnt_qposadr == tx)[0])
        ranges.append(hand.hand.model.jnt_range[joint])
    return HandLayout(
        key_y=ik.press_points[:, 1].copy(),
        black=ik.keys.is_black.copy(),
        rest=rest,
        tx_range=np.array(ranges),
        min_gap=float(HAND_GAP - thumbs[0] + thumbs[1]),
    )


def slide_params(ik: IKController) -> np.ndarray:
    """(2, 2, 3): mass, gain, damping of each hand's (tx, ty) slide, from the hand models in the ready pose."""
    import mujoco

    out = np.zeros((2, 2, 3))
    for h, hand in enumerate(ik.hands):
        model = hand.hand.model
        data = mujoco.MjData(model)
        data.qpos[:] = hand.ready
        mujoco.mj_forward(model, data)
        mass = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, data, mass)
        for s, qadr in enumerate(hand.hand.slide_qpos):
            joint = int(np.flatnonzero(model.jnt_qposadr == qadr)[0])
            dof = int(model.jnt_dofadr[joint])
            act = [
                i
                for i in range(model.nu)
                if model.actuator_trntype[i] == mujoco.mjtTrn.mjTRN_JOINT
                and model.actuator_trnid[i, 0] == joint
            ]
            out[h, s] = (mass[dof, dof], model.actuator_gainprm[act[0], 0], model.dof_damping[dof])
    return out


def start_slides(env: Any, ik: IKController, seed: int = 0) -> np.ndarray:
    """(2,) each hand's tx slide at the first observation of the episode with ``seed``."""
    obs, _ = env.reset(seed=seed)
    agent = np.asarray(obs[layout.AGENT_POS.key], dtype=np.float64)
    out = []
    for hand, block in zip(ik.hands, HAND_BLOCKS, strict=True):
        q = hand.hand.joints_from_obs(agent[layout.AGENT_POS[block].slice])
        out.append(q[hand.hand.slide_qpos[0]])
    return np.array(out)


def plan_song(env: Any, song: str, ik: IKController | None = None, feedforward: bool = True) -> SongPlan:
    """The plan of the song ``env`` plays (no corrections yet: the learning loop adds them); ``feedforward``: see
    :func:`~.reference.slide_plan`."""
    base = getattr(env, "unwrapped", env)
    ik = ik or IKController.from_env(base)
    score = SongScore.from_task(base.piano_task)
    start = start_slides(env, ik)
    fingering = plan_fingering(score.notes, hand_layout(ik), (float(start[0]), float(start[1])))
    params = slide_params(ik)
    dt = float(base.options.control_timestep)
    models = [SlideModel.from_physics(*params[h, 0], dt) for h in range(2)]
    path, command = slide_plan(fingering, score.n_steps, start, models, feedforward)
    return SongPlan(
        song=song,
        env_options=base.options.to_dict(),
        score=score,
        fingering=fingering,
        start=start,
        slide_params=params,
        path=path,
        command=command,
        corrections=Corrections.zeros(len(score.notes), score.n_steps),
    )
