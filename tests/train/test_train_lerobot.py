"""``lerobot-train`` end to end on a tiny RP1M-layout dataset: fmt trains, resumes, reloads and acts.

Runs the console script in subprocesses (the plugin dist is found by LeRobot's own plugin scan). The baselines
run the same lerobot-train flags in-process, through ``pianoverse train`` (tests/train/test_train_recipe.py).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from pianoverse.policies.checkpoint import LAST_CHECKPOINT, LAST_TRAINING_STEP
from pianoverse.testing import policy_dataset

LEROBOT_TRAIN = str(Path(sys.executable).parent / "lerobot-train")
SMALL_FMT = ["--policy.dim=32", "--policy.n_layers=1", "--policy.n_heads=4"]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("data") / "tiny"
    policy_dataset(root, repo_id="local/tiny", episodes=3, frames=40)
    return root


def lerobot_train(args: list[str], home: Path) -> subprocess.CompletedProcess:
    env = {
        **os.environ,
        "HF_HUB_OFFLINE": "1",
        "HF_LEROBOT_HOME": str(home / "lerobot"),
        "OMP_NUM_THREADS": "1",
    }
    proc = subprocess.run([LEROBOT_TRAIN, *args], capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return proc


def command(policy_type: str, dataset: Path, out: Path, steps: int) -> list[str]:
    """The documented command shape (plus model-size flags: fmt-base is too slow for a CPU test)."""
    return [
        f"--policy.type={policy_type}",
        "--dataset.repo_id=local/tiny",
        f"--dataset.root={dataset}",
        "--policy.device=cpu",
        "--policy.push_to_hub=false",
        f"--steps={steps}",
        "--batch_size=8",
        "--num_workers=0",
        "--log_freq=1",
        f"--output_dir={out}",
        *SMALL_FMT,
    ]


def test_fmt_trains_resumes_reloads_and_acts(dataset, tmp_path):
    out = tmp_path / "run"
    proc = lerobot_train(command("fmt", dataset, out, steps=3), tmp_path)
    assert "fm_loss" in proc.stdout + proc.stderr
    ckpt = out / LAST_CHECKPOINT
    assert {"config.json", "model.safetensors", "train_config.json", "policy_preprocessor.json"} <= {
        p.name for p in ckpt.iterdir()
    }
    assert json.loads((ckpt / "config.json").read_text())["type"] == "fmt"

    lerobot_train(["--resume=true", f"--config_path={ckpt / 'train_config.json'}", "--steps=5"], tmp_path)
    step = json.loads((out / LAST_TRAINING_STEP).read_text())
    assert step["step"] == 5 and (out / "checkpoints" / "000003").is_dir()

    import lerobot_policy_fmt  # noqa: F401  (registers the type, as LeRobot's plugin scan does)
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.policies.factory import make_pre_post_processors

    from pianoverse.policies.fmt import FMTPolicy

    policy = FMTPolicy.from_pretrained(ckpt)
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(ckpt))
    ds = LeRobotDataset("local/tiny", root=dataset)
    frame = ds[10]
    obs = {k: v for k, v in frame.items() if k.startswith("observation.")}
    policy.reset()
    action = post(policy.select_action(pre(obs)))
    assert action.shape == (1, 39) and torch.isfinite(action).all()
    lo = torch.as_tensor(ds.meta.stats["action"]["min"]).float()
    hi = torch.as_tensor(ds.meta.stats["action"]["max"]).float()
    assert torch.all(action[0] >= lo - 1e-4) and torch.all(action[0] <= hi + 1e-4)
