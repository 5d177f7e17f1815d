"""The demo's training stage follows the run's progress channel (train_progress.json), not its log."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import yaml
from rich.console import Console

import pianoverse
from pianoverse.pipelines.demo import follow_training, train_followed
from pianoverse.testing import policy_dataset
from pianoverse.train.progress import Progress

PRESETS = Path(pianoverse.__file__).resolve().parents[2] / "policies" / "presets"


def test_follow_training_sees_each_new_report_and_the_last(tmp_path: Path) -> None:
    """A child that reports like the loop (start, two log steps, end); the follower polls while it runs."""
    out = tmp_path / "run"
    script = textwrap.dedent(
        f"""
        import time
        from pianoverse.train.progress import Progress, write_progress
        for step, loss, done in [(0, None, False), (10, 0.5, False), (20, 0.25, False), (20, 0.25, True)]:
            write_progress({str(out)!r}, Progress(step, 20, loss, done))
            time.sleep(0.4)
        """
    )
    proc = subprocess.Popen([sys.executable, "-c", script])
    seen: list[Progress] = []
    last = follow_training(proc, out, seen.append, poll_s=0.05)
    assert proc.returncode == 0
    assert last == Progress(20, 20, 0.25, True) == seen[-1]
    steps = [p.step for p in seen]
    assert steps == sorted(steps) and {0, 10, 20} <= set(steps)  # every report seen, in order
    assert len(seen) == len(set(seen))  # each once


def test_follow_training_with_nothing_reported(tmp_path: Path) -> None:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    assert follow_training(proc, tmp_path / "none", lambda p: None, poll_s=0.05) is None


def test_the_demo_training_stage_follows_a_real_run(tmp_path: Path, monkeypatch) -> None:
    """``pianoverse train`` in a child (as the demo runs it): LeRobot's log goes to the log file, the stage's
    last progress is the run's end."""
    dataset = tmp_path / "tiny"
    policy_dataset(dataset, repo_id="local/tiny", episodes=2, frames=30)
    recipe = tmp_path / "r.yaml"
    recipe.write_text(yaml.safe_dump({
        "preset": str(PRESETS / "fm_unet-cpu-small.json"),
        "data_source": "windowed",
        "train": {"dataset": {"repo_id": "local/tiny", "root": str(dataset)},
                  "policy": {"device": "cpu", "push_to_hub": False, "down_dims": [16, 32], "time_embed_dim": 16},
                  "batch_size": 8, "num_workers": 0, "log_freq": 2, "seed": 3, "output_dir": "unused"},
    }))  # fmt: skip
    monkeypatch.setenv("PIANOVERSE_FRAME_CACHE", str(tmp_path / "frame_cache"))  # read by the child
    monkeypatch.setenv("HF_LEROBOT_HOME", str(tmp_path / "lerobot"))
    out, log = tmp_path / "fmt", tmp_path / "fmt.train.log"
    overrides = [f"--output_dir={out}", "--steps=4", "--save_freq=4"]
    last = train_followed(recipe, overrides, False, out, log, 4, Console(quiet=True))
    assert last is not None and (last.step, last.total, last.done) == (4, 4, True)
    assert "pianoverse.train.loop: 4 steps" in log.read_text()  # LeRobot's log stays in the log file
