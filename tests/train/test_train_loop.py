"""Training runs as the console scripts do: losses go down, --dry-run is the command that runs, and two
processes under ``accelerate launch`` read disjoint shards of the windowed loader at the same global batch.

Subprocesses throughout (the real entry points, one torch per process); a tiny FMT on a 120-frame dataset.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

import pianoverse
from pianoverse.policies.checkpoint import LAST_CHECKPOINT
from pianoverse.testing import policy_dataset
from pianoverse.train.recipe import command_line

REPO = Path(pianoverse.__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
TINY_FMT = {"dim": 32, "n_layers": 1, "n_heads": 4, "dropout": 0.0, "optimizer_lr": 0.003}


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("data") / "tiny"
    policy_dataset(root, repo_id="local/tiny", episodes=3, frames=40)
    return root


def _env(tmp: Path, **extra: str) -> dict[str, str]:
    return {
        **os.environ,
        "HF_HUB_OFFLINE": "1",
        "HF_LEROBOT_HOME": str(tmp / "lerobot"),
        "PIANOVERSE_FRAME_CACHE": str(tmp / "frame_cache"),
        "OMP_NUM_THREADS": "1",
        "WANDB_MODE": "disabled",
        **extra,
    }


def _run(cmd: list[str], env: dict[str, str]) -> str:
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return proc.stdout + proc.stderr


def _recipe(path: Path, dataset: Path, out: Path, steps: int, batch: int) -> Path:
    recipe = {
        "preset": str(REPO / "policies" / "presets" / "fmt-cpu-small.json"),
        "data_source": "windowed",
        "train": {
            "dataset": {"repo_id": "local/tiny", "root": str(dataset)},
            "policy": {"device": "cpu", "push_to_hub": False, **TINY_FMT},
            "steps": steps,
            "batch_size": batch,
            "num_workers": 0,
            "log_freq": 1,
            "save_freq": steps,
            "seed": 7,
            "output_dir": str(out),
        },
    }
    path.write_text(yaml.safe_dump(recipe))
    return path


def _trace(root: Path, rank: int) -> tuple[list[dict], float]:
    lines = [json.loads(x) for x in (root / f"rank{rank}.jsonl").read_text().splitlines()]
    return [x for x in lines if "step" in x], lines[-1]["weights_sum"]


def _first_last(losses: list[float], k: int = 8) -> tuple[float, float]:
    return float(np.mean(losses[:k])), float(np.mean(losses[-k:]))


def test_lerobot_train_loss_goes_down(dataset, tmp_path):
    """The console script itself, 40 steps of a tiny fmt: the logged loss falls."""
    flags = [f"--policy.{k}={v}" for k, v in TINY_FMT.items()]
    log = _run(
        [str(BIN / "lerobot-train"), "--policy.type=fmt", "--dataset.repo_id=local/tiny",
         f"--dataset.root={dataset}", "--policy.device=cpu", "--policy.push_to_hub=false", "--steps=40",
         "--batch_size=16", "--num_workers=0", "--log_freq=1", "--seed=7", f"--output_dir={tmp_path / 'run'}",
         *flags],
        _env(tmp_path),
    )  # fmt: skip
    losses = [float(x) for x in re.findall(r"step:\S+ .*? loss:([0-9.]+)", log)]
    assert len(losses) == 40, log[-2000:]
    first, last = _first_last(losses)
    assert last < 0.8 * first, (first, last)


def test_dry_run_is_the_command_that_runs(dataset, tmp_path):
    """A windowed recipe runs pianoverse.train.loop; the printed command, run as is, trains and the loss falls."""
    recipe = _recipe(tmp_path / "r.yaml", dataset, tmp_path / "out", steps=40, batch=16)
    cmd = shlex.split(command_line(recipe))
    assert cmd[:4] == ["python", "-m", "pianoverse.train.loop", "--data_source=windowed"]
    _run([sys.executable, *cmd[1:]], _env(tmp_path, PIANOVERSE_TRAIN_TRACE=str(tmp_path / "trace")))
    steps, _ = _trace(tmp_path / "trace", 0)
    assert [s["step"] for s in steps] == list(range(1, 41))
    assert all(0 <= f < 120 for s in steps for f in s["frames"])
    first, last = _first_last([s["loss"] for s in steps])
    assert last < 0.8 * first, (first, last)
    ckpt = tmp_path / "out" / LAST_CHECKPOINT
    assert json.loads((ckpt / "train_config.json").read_text())["batch_size"] == 16


def test_two_processes_read_disjoint_shards_at_the_same_global_batch(dataset, tmp_path):
    """accelerate launch, 2 CPU processes x batch 4 against 1 process x batch 8 (same seed, same recipe).

    Every step, the two ranks train on disjoint frames whose union is exactly the one-process batch; DDP keeps
    their weights identical; and the loss follows the one-process run. The loss cannot match bit for bit:
    each process draws the flow-matching noise for its own 4 samples (as lerobot-train's ranks do).
    """
    steps = 14  # < one epoch (120 frames / 8), so no batch wraps around
    one = tmp_path / "one"
    _run(
        [
            str(BIN / "pianoverse"),
            "train",
            str(_recipe(tmp_path / "r1.yaml", dataset, one / "out", steps, 8)),
        ],
        _env(tmp_path, PIANOVERSE_TRAIN_TRACE=str(one / "trace")),
    )
    two = tmp_path / "two"
    launch = [str(BIN / "accelerate"), "launch", "--multi_gpu", "--num_processes=2", "--num_machines=1",
              "--mixed_precision=no", "--dynamo_backend=no", "--main_process_port=29533"]  # fmt: skip
    log = _run(
        [
            *launch,
            str(BIN / "pianoverse"),
            "train",
            str(_recipe(tmp_path / "r2.yaml", dataset, two / "out", steps, 4)),
        ],
        _env(tmp_path, PIANOVERSE_TRAIN_TRACE=str(two / "trace")),
    )
    assert "batch 4 x 2 process(es)" in log

    single, _ = _trace(one / "trace", 0)
    (rank0, w0), (rank1, w1) = _trace(two / "trace", 0), _trace(two / "trace", 1)
    assert len(single) == len(rank0) == len(rank1) == steps
    seen: list[int] = []
    for s, a, b in zip(single, rank0, rank1, strict=True):
        assert len(a["frames"]) == len(b["frames"]) == 4
        assert not set(a["frames"]) & set(b["frames"])  # disjoint shards
        assert sorted(a["frames"] + b["frames"]) == sorted(s["frames"])  # = the one-process global batch
        seen += a["frames"] + b["frames"]
    assert len(seen) == len(set(seen)) == 8 * steps  # no frame twice within the epoch
    assert w0 == w1  # gradients were averaged: both ranks hold the same weights

    both = [(a["loss"] + b["loss"]) / 2 for a, b in zip(rank0, rank1, strict=True)]  # the global-batch loss
    alone = [s["loss"] for s in single]
    first2, last2 = _first_last(both, 4)
    first1, last1 = _first_last(alone, 4)
    assert last1 < 0.85 * first1 and last2 < 0.85 * first2  # both learn ...
    assert abs(np.mean(both) - np.mean(alone)) < 0.1 * np.mean(alone)  # ... along the same curve
