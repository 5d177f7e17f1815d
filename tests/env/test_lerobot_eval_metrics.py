"""What ``lerobot-eval --env.type=pianoverse`` reports, as the README's LeRobot section says: LeRobot 0.6's eval keeps
the reward and the env's ``is_success`` only (no F1, precision or recall), and ``pc_success`` is the share of episodes
whose key-press F1 reaches ``--env.success_f1``. Run in-process, as the console script runs it."""

from __future__ import annotations

import json
import sys

# lerobot 0.6.1 lerobot/scripts/lerobot_eval.py eval_policy_all(): the whole of "overall"
LEROBOT_OVERALL_KEYS = {"avg_sum_reward", "avg_max_reward", "pc_success", "n_episodes", "eval_s", "eval_ep_s",
                        "video_paths", "predicted_video_paths"}  # fmt: skip


def test_lerobot_eval_reports_success_at_the_env_threshold(tmp_path, monkeypatch, one_thread):
    from lerobot.scripts import lerobot_eval
    from lerobot.utils.import_utils import register_third_party_plugins

    from pianoverse.testing import untrained_fmt

    policy = untrained_fmt(tmp_path / "fmt", dim=32, n_layers=1, n_heads=4, num_inference_steps=1)
    out = tmp_path / "eval"
    argv = ["lerobot-eval", f"--policy.path={policy}", "--policy.device=cpu", "--env.type=pianoverse",
            "--env.task=robopianist/CMajorScaleOneHand", "--env.episode_length=10", "--env.success_f1=0.0",
            "--env.render_height=24", "--env.render_width=32", "--eval.n_episodes=1", "--eval.batch_size=1",
            "--eval.use_async_envs=false", f"--output_dir={out}"]  # fmt: skip
    monkeypatch.setattr(sys, "argv", argv)
    register_third_party_plugins()  # what the console script's main() does before eval_main()
    lerobot_eval.eval_main()
    info = json.loads((out / "eval_info.json").read_text())
    assert (
        set(info["overall"]) == LEROBOT_OVERALL_KEYS
    )  # no f1 / precision / recall: pianoverse eval has them
    assert set(info["per_task"][0]["metrics"]) == {"sum_rewards", "max_rewards", "successes", "video_paths",
                                                   "predicted_video_paths"}  # fmt: skip
    # success_f1 0: every episode's F1 reaches it, so pc_success is 100 (at the default 0.75 an untrained
    # policy's F1 does not)
    assert info["overall"]["pc_success"] == 100.0 and info["overall"]["n_episodes"] == 1
