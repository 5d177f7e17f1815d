"""The gymnasium env: spaces and layout against the real observables, action scaling, episodes, determinism."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import pianoverse.env
from pianoverse.env import layout
from pianoverse.env.gym_env import PianoEnv
from pianoverse.env.options import EnvOptions

SONG = "robopianist/CMajorChordProgressionTwoHands"


@pytest.fixture(scope="module")
def env():
    e = PianoEnv(task=SONG, render_mode="rgb_array", render_height=48, render_width=64)
    yield e
    e.close()


def test_spaces_are_rp1m(env) -> None:
    assert env.observation_space["agent_pos"].shape == (layout.AGENT_POS.size,) == (76,)
    assert env.observation_space["environment_state"].shape == (layout.ENVIRONMENT_STATE.size,) == (1068,)
    assert layout.OBSERVATION_DIM == 1144
    assert env.action_space.shape == (layout.ACTION_DIM,) == (39,)
    assert env.metadata["render_fps"] == 20
    assert env.task == SONG and env.task_description
    assert env.max_episode_steps == env.piano_task.n_song_steps == 101


def test_layout_slices_are_the_real_observables(env) -> None:
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(3):  # move away from the initial pose so every block is informative
        obs, *_ = env.step(rng.uniform(-1, 1, 39).astype(np.float32))
    task, ph = env.piano_task, env.physics
    agent, state = obs["agent_pos"], obs["environment_state"]
    sites = list(task.right_hand.fingertip_sites) + list(task.left_hand.fingertip_sites)
    f32 = np.float32
    np.testing.assert_array_equal(
        agent[layout.AGENT_POS["fingertip_positions"].slice], ph.bind(sites).xpos.ravel().astype(f32)
    )
    np.testing.assert_array_equal(
        agent[layout.AGENT_POS["rh_joints"].slice], ph.bind(task.right_hand.joints).qpos.astype(f32)
    )
    np.testing.assert_array_equal(
        agent[layout.AGENT_POS["lh_joints"].slice], ph.bind(task.left_hand.joints).qpos.astype(f32)
    )
    goal = state[layout.ENVIRONMENT_STATE["goal"].slice].reshape(layout.GOAL_ROWS, layout.GOAL_ROW_SIZE)
    np.testing.assert_array_equal(goal, task._goal_state.astype(f32))
    t = 3  # after 3 steps row 0 of the goal is the score at step 3
    np.testing.assert_array_equal(np.flatnonzero(goal[0, :88]), sorted(n.key for n in task.notes[t]))
    np.testing.assert_array_equal(
        state[layout.ENVIRONMENT_STATE["piano_state"].slice], task.piano.normalized_state.astype(f32)
    )
    assert state[layout.ENVIRONMENT_STATE["sustain_state"].slice][0] == f32(task.piano.sustain_state[0])
    assert env.observation_space.contains(obs)


def test_action_rescaling(env) -> None:
    env.reset(seed=0)
    spec = env.dm_env.action_spec()
    task, ph = env.piano_task, env.physics
    for a, want in ((-1.0, spec.minimum), (1.0, spec.maximum), (5.0, spec.maximum)):  # 5 is clipped to 1
        env.step(np.full(39, a, dtype=np.float32))
        ctrl = np.concatenate(
            [ph.bind(task.right_hand.actuators).ctrl, ph.bind(task.left_hand.actuators).ctrl]
        )
        np.testing.assert_allclose(ctrl, want[:-1], atol=1e-12)
        assert task.piano.sustain_state[0] == pytest.approx(want[-1])


def test_info_and_truncation() -> None:
    e = PianoEnv(task=SONG, render_mode=None, max_episode_steps=5)
    assert e.max_episode_steps == 5
    e.reset(seed=0)
    for i in range(5):
        _, reward, term, trunc, info = e.step(np.zeros(39, dtype=np.float32))
        assert {"r_ot", "r_press", "r_sustain", "r_collision", "r_energy"} <= info.keys()
        assert info["ot_assignment"].shape == (10,) and info["key_activation"].shape == (88,)
        assert info["goal_keys"].shape == (88,)
        if i < 4:
            assert not (term or trunc) and info["is_success"] is False and "episode_metrics" not in info
    assert trunc and not term
    assert info["episode_metrics"]["n_steps"] == 5
    assert info["is_success"] == (info["episode_metrics"]["f1"] >= e.options.success_f1)
    with pytest.raises(RuntimeError, match="reset"):
        e.step(np.zeros(39, dtype=np.float32))
    e.close()


def test_deterministic_given_seed() -> None:
    actions = np.random.default_rng(7).uniform(-1, 1, size=(25, 39)).astype(np.float32)

    def rollout(e, seed):
        obs, _ = e.reset(seed=seed)
        out = [np.concatenate([obs["agent_pos"], obs["environment_state"]])]
        rewards = []
        for a in actions:
            obs, r, *_ = e.step(a)
            out.append(np.concatenate([obs["agent_pos"], obs["environment_state"]]))
            rewards.append(r)
        return np.array(out), np.array(rewards)

    opts = EnvOptions(randomize_hand_positions=True)  # the seed matters: it places the hands
    a, b = (
        PianoEnv(task=SONG, options=opts, render_mode=None),
        PianoEnv(task=SONG, options=opts, render_mode=None),
    )
    b._dm_env._physics_recompiled_once = False  # b recompiles on its first reset, as mujoco_utils would
    obs_a, rew_a = rollout(a, 3)
    obs_b, rew_b = rollout(b, 3)  # so the compile-once env plays as a freshly compiled one
    np.testing.assert_array_equal(obs_a, obs_b)
    np.testing.assert_array_equal(rew_a, rew_b)
    obs_again, rew_again = rollout(a, 3)  # same env, reset with the same seed
    np.testing.assert_array_equal(obs_a, obs_again)
    np.testing.assert_array_equal(rew_a, rew_again)
    obs_other, _ = rollout(a, 4)
    assert not np.array_equal(obs_a[0], obs_other[0])  # another seed, other hand positions
    a.close()
    b.close()


def test_the_mjcf_is_compiled_at_construction_only(monkeypatch) -> None:
    from dm_control import mjcf

    compiles = []
    compile_model = mjcf.Physics.from_mjcf_model
    monkeypatch.setattr(
        mjcf.Physics, "from_mjcf_model", lambda model: compiles.append(model) or compile_model(model)
    )
    e = PianoEnv(task=SONG, render_mode=None)
    assert compiles, "the env compiles its MJCF when it is built"
    built, physics = len(compiles), e._dm_env._physics
    for seed in (0, 1):
        e.reset(seed=seed)
        e.step(np.zeros(39, dtype=np.float32))
    assert len(compiles) == built and e._dm_env._physics is physics
    e.close()


def test_gym_make_check_env_and_render() -> None:
    e = gym.make(pianoverse.env.ENV_ID, task=SONG, render_height=48, render_width=64)
    from gymnasium.utils.env_checker import check_env

    check_env(e.unwrapped, skip_render_check=True)
    e.reset(seed=0)
    frame = e.render()
    assert frame.shape == (48, 64, 3) and frame.dtype == np.uint8 and frame.std() > 0
    e.close()


def test_midi_path_task(tmp_path) -> None:
    from robopianist import music

    path = tmp_path / "chords.mid"
    music.load("CMajorChordProgressionTwoHands").save(path)
    e = PianoEnv(task=str(path), render_mode=None)
    assert e.piano_task.n_song_steps == 101 and e.task_description == "play chords"
    e.close()


@pytest.mark.parametrize(
    "task,message",
    [
        ("robopianist/NoSuchPiece", "unknown robopianist piece"),
        ("/nonexistent/song.mid", "does not exist"),
        ("", "needs a task"),
    ],
)
def test_bad_tasks_are_clear_errors(task: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        PianoEnv(task=task, render_mode=None)


def test_bad_options_are_clear_errors(tmp_path) -> None:
    with pytest.raises(ValueError, match="unknown env option"):
        PianoEnv(task=SONG, render_mode=None, strech=1.0)
    with pytest.raises(ValueError, match="stretch must be positive"):
        EnvOptions(stretch=0)
    bad = tmp_path / "broken.mid"
    bad.write_bytes(b"not a midi file")
    with pytest.raises(ValueError, match="could not read MIDI file"):
        PianoEnv(task=str(bad), render_mode=None)


def test_other_lookahead_sizes_the_spaces() -> None:
    e = PianoEnv(task=SONG, render_mode=None, n_steps_lookahead=2, reduced_action_space=False)
    assert e.observation_space["environment_state"].shape == (3 * 89 + 88 + 1,)
    assert e.action_space.shape == (45,)  # robopianist's full action space
    obs, _ = e.reset(seed=0)
    assert obs["environment_state"].shape == (356,)
    e.close()
