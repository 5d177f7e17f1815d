"""Reward terms of PianoverseTask on constructed states, checked against hand-computed values."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from mujoco_utils import collision_utils

from pianoverse.env.gym_env import PianoEnv

LN01 = math.log(0.1)


def _gauss(x: float, bound: float, margin: float) -> float:
    """dm_control tolerance(x, bounds=(0, bound), margin, 'gaussian') for x >= 0, value_at_margin 0.1."""
    return 1.0 if x <= bound else math.exp(LN01 * ((x - bound) / margin) ** 2)


@pytest.fixture(scope="module")
def env():
    e = PianoEnv(task="robopianist/CMajorChordProgressionTwoHands", render_mode=None)
    yield e
    e.close()


def _construct(env, pressed: list[int], goal_keys: list[int], goal_sustain: float, seed: int = 0):
    """Reset, press ``pressed`` keys fully, set the goal row, give the hands velocities and off-target controls."""
    env.reset(seed=0)
    task, ph = env.piano_task, env.physics
    rng = np.random.default_rng(seed)
    joints = ph.bind(task.piano.joints)
    qpos = np.zeros(88)
    qpos[pressed] = task.piano._qpos_range[pressed, 1]
    joints.qpos = qpos
    ph.data.qvel[: ph.model.nv] += rng.normal(0, 0.5, ph.model.nv) * (ph.model.dof_jntid >= 0)
    ph.data.ctrl[:] = rng.uniform(ph.model.actuator_ctrlrange[:, 0], ph.model.actuator_ctrlrange[:, 1])
    ph.forward()
    task.piano._sustain_state[0] = 0.0
    task.piano._update_key_state(ph)
    goal = np.zeros(89)
    goal[goal_keys] = 1.0
    goal[-1] = goal_sustain
    task._goal_current = goal
    return task, ph


def test_press_sustain_energy_collision_and_total(env) -> None:
    task, ph = _construct(env, pressed=[39, 50], goal_keys=[39, 43], goal_sustain=1.0)
    reward = task.get_reward(ph)
    terms = task.reward_terms
    # key press: keys 39 (down) and 43 (up) wanted; key 50 down is a false positive, so the 0.5 bonus is lost.
    want_press = 0.5 * np.mean([_gauss(0.0, 0.05, 0.5), _gauss(1.0, 0.05, 0.5)]) + 0.5 * 0.0
    assert terms["press"] == pytest.approx(want_press, rel=1e-12)
    assert terms["sustain"] == pytest.approx(_gauss(1.0, 0.05, 0.5), rel=1e-12)  # wanted, not pressed
    want_energy = -float(np.sum(np.abs(ph.data.actuator_force) * np.abs(ph.data.actuator_velocity)))
    assert want_energy < 0
    assert terms["energy"] == pytest.approx(want_energy, rel=1e-9)
    # 5e-3 * r_energy is exactly robopianist's default energy reward (coefficient applied once).
    task._energy_penalty_coef = 5e-3
    try:
        assert 5e-3 * terms["energy"] == pytest.approx(task._compute_energy_reward(ph), rel=1e-12)
    finally:
        task._energy_penalty_coef = 1.0
    assert terms["collision"] == 1.0
    total = (
        terms["ot"] + terms["press"] + terms["sustain"] + 0.5 * terms["collision"] + 5e-3 * terms["energy"]
    )
    assert reward == pytest.approx(total, rel=1e-12)


def test_ot_and_collision_weights_scale_their_terms() -> None:
    """ot_weight and collision_weight scale r_OT and r_collision in the reward; the terms are still reported."""
    e = PianoEnv(
        task="robopianist/CMajorChordProgressionTwoHands",
        render_mode=None,
        ot_weight=0.0,
        collision_weight=0.0,
    )
    try:
        task, ph = _construct(e, pressed=[39], goal_keys=[39, 43], goal_sustain=0.0)
        reward = task.get_reward(ph)
        terms = task.reward_terms
        assert terms["ot"] > 0 and terms["collision"] == 1.0  # computed and reported, weighted 0 in the total
        assert terms["press"] == pytest.approx(task._compute_key_press_reward(ph), rel=1e-12)
        assert reward == pytest.approx(terms["press"] + terms["sustain"] + 5e-3 * terms["energy"], rel=1e-12)
    finally:
        e.close()


def test_ot_term_against_brute_force(env) -> None:
    task, ph = _construct(env, pressed=[], goal_keys=[20, 44, 67], goal_sustain=0.0)
    task.get_reward(ph)
    sites = list(task.right_hand.fingertip_sites) + list(task.left_hand.fingertip_sites)
    tips = np.array(ph.bind(sites).xpos)
    targets = []
    for k in (20, 44, 67):  # robopianist's key target point, through dm_control bindings
        geom = ph.bind(task.piano.keys[k].geom[0])
        p = np.array(geom.xpos)
        p[2] += 0.5 * geom.size[2]
        p[0] += 0.35 * geom.size[0]
        targets.append(p)
    cost = np.linalg.norm(tips[:, None] - np.array(targets)[None], axis=-1)
    best = min(itertools.permutations(range(10), 3), key=lambda fs: sum(cost[f, j] for j, f in enumerate(fs)))
    want = np.mean([_gauss(cost[f, j], 0.01, 0.1) for j, f in enumerate(best)])
    assert task.reward_terms["ot"] == pytest.approx(want, rel=1e-12)
    arr = task.ot_assignment.as_array()
    assert sorted(arr[arr >= 0].tolist()) == [20, 44, 67]
    assert [int(arr[f]) for f in best] == [20, 44, 67]
    # No key to press: r_OT = 1 and every finger idle.
    task._goal_current = np.zeros(89)
    task.get_reward(ph)
    assert task.reward_terms["ot"] == 1.0 and (task.ot_assignment.as_array() == -1).all()


def test_forearm_collision_matches_robopianist(env) -> None:
    task, ph = _construct(env, pressed=[], goal_keys=[], goal_sustain=0.0)
    rh = ph.bind(task.right_hand.mjcf_model.find("joint", "forearm_tx"))
    lh = ph.bind(task.left_hand.mjcf_model.find("joint", "forearm_tx"))
    seen = set()
    for v in (0.0, -0.05, -0.1, -0.15):
        rh.qpos, lh.qpos = v, -v  # slide the hands into each other
        ph.forward()
        theirs = collision_utils.has_collision(ph, task._rh_root_geoms, task._lh_root_geoms)
        assert task.forearm_collision(ph) == theirs
        task.get_reward(ph)
        assert task.reward_terms["collision"] == (0.0 if theirs else 1.0)
        seen.add(theirs)
    assert seen == {True, False}
