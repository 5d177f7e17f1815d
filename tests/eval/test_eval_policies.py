"""Real policies through `pianoverse eval`: an FMT checkpoint, a DroQ specialist dir, and `lerobot-eval` itself.

The FMT here is untrained (random weights, unit normalisation stats): the point is the checkpoint -> processors ->
select_action -> env path, not the score. The specialist is trained for a few steps on the real piano env.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from pianoverse.eval.evaluate import evaluate
from pianoverse.eval.policy import (
    LeRobotPolicyAdapter,
    PolicySpec,
    SpecialistAdapter,
    detect_kind,
    load_policy,
)
from pianoverse.testing import untrained_fmt

PIECE = "robopianist/CMajorScaleTwoHands"


def make_fmt_checkpoint(path: Path) -> Path:
    """A small untrained FMT saved like lerobot-train saves one: config + safetensors + processor pipelines."""
    return untrained_fmt(path, dim=32, n_layers=1, n_heads=4, num_inference_steps=2)


@pytest.fixture(scope="module")
def fmt_dir(tmp_path_factory) -> Path:
    return make_fmt_checkpoint(tmp_path_factory.mktemp("fmt") / "pretrained_model")


def test_fmt_checkpoint_eval(fmt_dir, tmp_path):
    assert detect_kind(fmt_dir) == "lerobot"
    adapter = load_policy(PolicySpec(str(fmt_dir)))
    assert isinstance(adapter, LeRobotPolicyAdapter)
    a = evaluate(str(fmt_dir), [("songs", PIECE)], tmp_path / "a", episodes=1, max_steps=6, report=False)
    b = evaluate(str(fmt_dir), [("songs", PIECE)], tmp_path / "b", episodes=1, max_steps=6, report=False)
    ma, mb = a["per_task"][0]["metrics"], b["per_task"][0]["metrics"]
    assert ma["n_steps"] == [6] and 0.0 <= ma["f1"][0] <= 1.0
    assert ma["sum_rewards"] == mb["sum_rewards"]  # torch is reseeded per episode: reruns agree
    assert a["pianoverse"]["policy"] == str(fmt_dir)


def test_specialist_dir_eval(tmp_path):
    from pianoverse.rl.droq import DroQConfig
    from pianoverse.rl.specialist import SpecialistConfig, train

    droq = DroQConfig(hidden_dims=(16, 16), batch_size=8, warmup_steps=4, replay_size=100)
    cfg = SpecialistConfig(song=PIECE, steps=8, eval_interval=8, droq=droq, env={"max_episode_steps": 8})
    train(cfg, tmp_path / "spec", progress=False)
    assert detect_kind(tmp_path / "spec") == "specialist"
    assert isinstance(load_policy(PolicySpec(str(tmp_path / "spec"))), SpecialistAdapter)
    info = evaluate(str(tmp_path / "spec"), [("songs", PIECE)], tmp_path / "ev", report=False)
    m = info["per_task"][0]["metrics"]
    assert m["n_steps"] == [8]  # the specialist's own env options (max_episode_steps 8) were replayed
    assert info["pianoverse"]["env_options"] == {"max_episode_steps": 8}
    # deterministic: the specialist's mean action, so its recorded key presses match a manual replay
    import gymnasium as gym

    from pianoverse.rl.specialist import load_specialist

    sp = load_specialist(tmp_path / "spec")
    env = gym.make("pianoverse/Piano-v0", task=PIECE, options={"max_episode_steps": 8})
    obs, _ = env.reset(seed=0)
    total = 0.0
    for _ in range(8):
        obs, r, *_ = env.step(sp.act(obs, deterministic=True))
        total += r
    env.close()
    assert m["sum_rewards"][0] == pytest.approx(total)
    roll = np.load(tmp_path / "ev" / m["rollout_paths"][0])
    assert roll["played_keys"].shape == (8, 88)


def test_lerobot_eval_with_pianoverse_env(fmt_dir, tmp_path, monkeypatch):
    """`lerobot-eval --policy.path=<fmt> --env.type=pianoverse` on a 3-step episode writes LeRobot's eval_info.

    Runs the console script's own ``main()`` in this process (same code path, no second torch/lerobot import).
    """
    from lerobot.scripts import lerobot_eval

    out = tmp_path / "le"
    argv = ["lerobot-eval", f"--policy.path={fmt_dir}", "--policy.device=cpu", "--env.type=pianoverse",
            f"--env.task={PIECE}", "--env.episode_length=3", "--env.render_height=64", "--env.render_width=96",
            "--eval.n_episodes=1", "--eval.batch_size=1", "--eval.use_async_envs=false", f"--output_dir={out}"]  # fmt: skip
    monkeypatch.setattr(sys, "argv", argv)
    lerobot_eval.main()
    info = json.loads((out / "eval_info.json").read_text())
    assert set(info) == {"per_task", "per_group", "overall"}
    assert info["overall"]["n_episodes"] == 1 and "pianoverse" in info["per_group"]
    assert len(info["per_task"][0]["metrics"]["sum_rewards"]) == 1
    assert Path(info["overall"]["video_paths"][0]).stat().st_size > 0
