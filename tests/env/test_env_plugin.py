"""The LeRobot env plugin: registration (also via lerobot's own plugin discovery), features, create_envs."""

from __future__ import annotations

import numpy as np

from pianoverse.env import layout


def test_registered_through_lerobot_discovery() -> None:
    from lerobot.envs.configs import EnvConfig
    from lerobot.utils.import_utils import register_third_party_plugins

    register_third_party_plugins()  # what lerobot-eval / lerobot-train call: imports installed lerobot_env_* dists
    cls = EnvConfig.get_choice_class("pianoverse")
    assert cls.__name__ == "PianoverseEnvConfig"
    cfg = cls()
    assert cfg.type == "pianoverse" and cfg.fps == 20
    assert cfg.gym_kwargs["max_episode_steps"] == cfg.episode_length == 550


def test_features_match_layout() -> None:
    from lerobot.envs.utils import env_to_policy_features
    from lerobot_env_pianoverse import PianoverseEnvConfig

    feats = env_to_policy_features(PianoverseEnvConfig())
    assert feats["observation.state"].shape == (layout.AGENT_POS.size,)
    assert feats["observation.environment_state"].shape == (layout.ENVIRONMENT_STATE.size,)
    assert feats["action"].shape == (layout.ACTION_DIM,)
    assert feats["observation.environment_state"].type.name == "ENV"


def test_create_envs_multi_song_suite_and_steps() -> None:
    from lerobot.envs.utils import preprocess_observation
    from lerobot_env_pianoverse import PianoverseEnvConfig

    songs = "robopianist/CMajorChordProgressionTwoHands,robopianist/CMajorScaleTwoHands"
    cfg = PianoverseEnvConfig(task=songs, episode_length=4)
    envs = cfg.create_envs(n_envs=1)
    assert list(envs) == ["pianoverse"] and sorted(envs["pianoverse"]) == [0, 1]
    vec = envs["pianoverse"][1]
    assert vec.call("task")[0] == "robopianist/CMajorScaleTwoHands"
    assert vec.call("_max_episode_steps")[0] == 4
    obs, _ = vec.reset(seed=0)
    batch = preprocess_observation(obs)
    assert tuple(batch["observation.state"].shape) == (1, 76)
    assert tuple(batch["observation.environment_state"].shape) == (1, 1068)
    for _ in range(4):
        obs, reward, term, trunc, info = vec.step(np.zeros((1, 39), dtype=np.float32))
    assert trunc[0] and "final_info" in info  # lerobot-eval reads is_success from here
    assert info["final_info"]["is_success"].dtype == bool
    for v in envs["pianoverse"].values():
        v.close()
