"""The training loop's progress channel: train_progress.json and the in-process callback, for both loops."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

import pianoverse
from pianoverse.atomic import atomic_file
from pianoverse.policies.checkpoint import LAST_CHECKPOINT, LAST_TRAINING_STEP
from pianoverse.testing import policy_dataset
from pianoverse.train.progress import (
    PROGRESS_FILE,
    Progress,
    Reporter,
    never_checkpointed,
    read_progress,
    write_progress,
)

PRESETS = Path(pianoverse.__file__).resolve().parents[2] / "policies" / "presets"


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("data") / "tiny"
    policy_dataset(root, repo_id="local/tiny", episodes=2, frames=30)
    return root


def _recipe(tmp_path: Path, dataset: Path, out: Path, source: str, steps: int) -> Path:
    recipe = {
        "preset": str(PRESETS / "fm_unet-cpu-small.json"),
        "data_source": source,
        "train": {
            "dataset": {"repo_id": "local/tiny", "root": str(dataset)},
            "policy": {"device": "cpu", "push_to_hub": False, "down_dims": [16, 32], "time_embed_dim": 16},
            "steps": steps,
            "batch_size": 8,
            "num_workers": 0,
            "log_freq": 2,
            "save_freq": steps,
            "seed": 3,
            "output_dir": str(out),
        },
    }
    path = tmp_path / f"{source}.yaml"
    path.write_text(yaml.safe_dump(recipe))
    return path


def test_progress_file_round_trip_and_lerobot_fallback(tmp_path: Path) -> None:
    assert read_progress(tmp_path / "run") is None
    path = write_progress(tmp_path / "run", Progress(50, 1000, 0.25))
    assert path.name == PROGRESS_FILE and json.loads(path.read_text()) == {
        "step": 50, "total": 1000, "loss": 0.25, "done": False
    }  # fmt: skip
    assert read_progress(tmp_path / "run") == Progress(50, 1000, 0.25, False)
    lerobot_run = tmp_path / "lerobot"  # lerobot-train writes no progress file, only its checkpoints
    (lerobot_run / LAST_TRAINING_STEP).parent.mkdir(parents=True)
    (lerobot_run / LAST_TRAINING_STEP).write_text(json.dumps({"step": 500}))
    assert read_progress(lerobot_run) == Progress(500, 0)


def test_only_the_main_process_reports(tmp_path: Path) -> None:
    seen: list[Progress] = []
    Reporter(tmp_path / "rank1", 10, main=False, on_progress=seen.append)(5, 0.1)
    assert seen == [] and not (tmp_path / "rank1").exists()
    Reporter(tmp_path / "rank0", 10, main=True, on_progress=seen.append)(10, 0.1, done=True)
    assert seen == [Progress(10, 10, 0.1, True)] == [read_progress(tmp_path / "rank0")]


def test_a_run_stopped_before_its_first_checkpoint_may_start_again(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert not never_checkpointed(out)  # no folder
    out.mkdir()
    assert not never_checkpointed(out)  # an empty folder is the user's: left alone
    write_progress(out, Progress(50, 1000))
    killed = atomic_file(out / PROGRESS_FILE)  # and a rewrite killed mid-way
    killed.__enter__()
    assert never_checkpointed(out)
    (out / "checkpoints").mkdir()
    assert not never_checkpointed(out)


def test_windowed_loop_reports_every_log_freq_steps(dataset: Path, tmp_path: Path, monkeypatch) -> None:
    """In-process: the callback and the file see the start, every log_freq steps (with the loss) and the end."""
    import pianoverse.data.loader as loader
    from pianoverse.train.recipe import run

    monkeypatch.setattr(loader, "DEFAULT_CACHE_DIR", tmp_path / "frame_cache")
    monkeypatch.setenv("HF_LEROBOT_HOME", str(tmp_path / "lerobot"))
    out = tmp_path / "run"
    seen: list[Progress] = []
    run(_recipe(tmp_path, dataset, out, "windowed", steps=4), on_progress=seen.append)
    assert [(p.step, p.total, p.done) for p in seen] == [
        (0, 4, False),
        (2, 4, False),
        (4, 4, False),
        (4, 4, True),
    ]
    assert seen[0].loss is None and all(isinstance(p.loss, float) and p.loss > 0 for p in seen[1:])
    assert read_progress(out) == seen[-1]
    assert (out / LAST_CHECKPOINT / "model.safetensors").is_file()


def test_lerobot_source_reports_its_checkpoint_step_once(dataset: Path, tmp_path: Path, monkeypatch) -> None:
    """lerobot-train runs as is: the callback gets the last checkpoint's step after the run. The folder of a
    run stopped before its first checkpoint (only a progress file) is started again, not refused."""
    from pianoverse.train.recipe import run

    monkeypatch.setenv("HF_LEROBOT_HOME", str(tmp_path / "lerobot"))
    out = tmp_path / "run"
    write_progress(out, Progress(1, 2))
    seen: list[Progress] = []
    run(_recipe(tmp_path, dataset, out, "lerobot", steps=2), on_progress=seen.append)
    assert seen == [Progress(2, 0)]
    assert not (out / PROGRESS_FILE).exists()  # the stale one went with the folder it was alone in
