"""``pianoverse train RECIPE.yaml``: recipes -> lerobot-train flags; the U-Net baselines train in-process with the
same command shape as fmt; resume; clear errors for bad recipes; the shipped recipes resolve."""

from __future__ import annotations

import json
import shlex
from pathlib import Path

import pytest
import yaml
from fixtures.cli import group_app
from typer.testing import CliRunner

import pianoverse
from pianoverse.policies.checkpoint import LAST_CHECKPOINT, LAST_TRAINING_STEP
from pianoverse.testing import policy_dataset
from pianoverse.train.recipe import RecipeError, build_args, load_recipe

REPO = Path(pianoverse.__file__).resolve().parents[2]
PRESETS = REPO / "policies" / "presets"


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("data") / "tiny"
    policy_dataset(root, repo_id="local/tiny", episodes=2, frames=30)
    return root


def write_recipe(path: Path, preset: str, dataset: Path, out: Path, **extra) -> Path:
    recipe = {
        "preset": str(PRESETS / f"{preset}.json"),
        "train": {
            "dataset": {"repo_id": "local/tiny", "root": str(dataset)},
            "policy": {"device": "cpu", "push_to_hub": False}
            | ({} if preset.startswith("fmt") else {"down_dims": [16, 32], "time_embed_dim": 16}),
            "steps": 2,
            "batch_size": 8,
            "num_workers": 0,
            "log_freq": 1,
            "output_dir": str(out),
        },
        **extra,
    }
    path.write_text(yaml.safe_dump(recipe))
    return path


@pytest.mark.parametrize(
    ("preset", "policy_type"), [("fm_unet-cpu-small", "fm_unet"), ("ddim-cpu-small", "ddim_unet")]
)
def test_baselines_train_and_resume_from_a_recipe(dataset, tmp_path, monkeypatch, preset, policy_type):
    monkeypatch.setenv("HF_LEROBOT_HOME", str(tmp_path / "lerobot"))
    out = tmp_path / "run"
    recipe = write_recipe(tmp_path / "r.yaml", preset, dataset, out)
    dry = CliRunner().invoke(group_app("train"), ["train", str(recipe), "--dry-run"])
    assert dry.exit_code == 0, dry.output
    flags = shlex.split(dry.output)
    assert (
        flags[0] == "lerobot-train"
        and f"--policy.type={policy_type}" in flags
        and "--policy.down_dims=[16,32]" in flags
    )
    # same command shape as fmt: only the policy flags differ
    fmt_flags = build_args(
        load_recipe(write_recipe(tmp_path / "f.yaml", "fmt-cpu-small", dataset, tmp_path / "f"))
    )
    assert {f.split("=")[0] for f in flags[1:] if not f.startswith("--policy.")} == {
        f.split("=")[0] for f in fmt_flags if not f.startswith("--policy.")
    }

    result = CliRunner().invoke(group_app("train"), ["train", str(recipe)])
    assert result.exit_code == 0, result.output
    ckpt = out / LAST_CHECKPOINT
    assert json.loads((ckpt / "config.json").read_text())["type"] == policy_type

    if policy_type != "fm_unet":
        return  # resume is the same code path for every type; once is enough here (and fmt in test_train_lerobot)
    again = CliRunner().invoke(group_app("train"), ["train", str(recipe)])
    assert again.exit_code == 2 and "pass --resume" in again.output
    resumed = CliRunner().invoke(group_app("train"), ["train", str(recipe), "--resume", "--steps=3"])
    assert resumed.exit_code == 0, resumed.output
    assert json.loads((out / LAST_TRAINING_STEP).read_text())["step"] == 3


def test_windowed_data_source_trains(dataset, tmp_path, monkeypatch):
    """data_source: windowed feeds lerobot-train batches gathered by pianoverse.data.loader.WindowedFrames."""
    import pianoverse.data.loader as loader

    monkeypatch.setattr(loader, "DEFAULT_CACHE_DIR", tmp_path / "frame_cache")
    monkeypatch.setenv("HF_LEROBOT_HOME", str(tmp_path / "lerobot"))
    out = tmp_path / "run"
    recipe = write_recipe(tmp_path / "r.yaml", "fm_unet-cpu-small", dataset, out, data_source="windowed")
    result = CliRunner().invoke(group_app("train"), ["train", str(recipe)])
    assert result.exit_code == 0, result.output
    assert (out / LAST_CHECKPOINT / "model.safetensors").is_file()
    assert any((tmp_path / "frame_cache").iterdir())  # the windows really came from WindowedFrames


def test_epochs_become_steps(dataset, tmp_path):
    recipe = write_recipe(tmp_path / "r.yaml", "fmt-cpu-small", dataset, tmp_path / "o", epochs=2)
    data = yaml.safe_load(recipe.read_text())
    del data["train"]["steps"]
    recipe.write_text(yaml.safe_dump(data))
    args = build_args(load_recipe(recipe))
    assert "--steps=15" in args  # ceil(2 epochs * 60 frames / batch 8)
    # With dataset.episodes, epochs count the frames of those episodes only (compare's cells train on subsets).
    data["train"]["dataset"]["episodes"] = [0]
    recipe.write_text(yaml.safe_dump(data))
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata

    n0 = int(LeRobotDatasetMetadata("local/tiny", root=dataset).episodes[0]["length"])
    assert n0 < 60 and f"--steps={-(-2 * n0 // 8)}" in build_args(load_recipe(recipe))


def test_bad_recipes_are_clear(tmp_path, dataset):
    with pytest.raises(RecipeError, match="not found"):
        load_recipe(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("train: {output_dir: x}\nlearning_rate: 3\n")
    with pytest.raises(RecipeError, match=r"bad.yaml: unknown keys \['learning_rate'\]"):
        load_recipe(bad)
    bad.write_text("preset: nope.json\ntrain: {output_dir: x}\n")
    with pytest.raises(RecipeError, match="preset 'nope.json' not found"):
        load_recipe(bad)
    with pytest.raises(RecipeError, match="must look like --key=value"):
        build_args(
            load_recipe(write_recipe(tmp_path / "r.yaml", "fmt-cpu-small", dataset, tmp_path / "o")),
            ["steps"],
        )
    result = CliRunner().invoke(group_app("train"), ["train", str(bad)])
    assert result.exit_code == 2 and "error:" in result.output and "Traceback" not in result.output


@pytest.mark.parametrize(
    "name",
    ["train_fmt", "train_fmt_cpu", "train_fm_unet", "train_fm_unet_cpu", "train_ddim", "train_ddim_cpu"],
)
def test_shipped_recipes_resolve(name, tmp_path):
    recipe = load_recipe(REPO / "recipes" / f"{name}.yaml")
    args = build_args(recipe, [f"--output_dir={tmp_path / 'out'}", "--steps=1"])
    assert any(a.startswith("--policy.type=") for a in args)
    if name == "train_fmt":  # the paper configuration [OmniPianist, anchors.md §3]
        for flag in (
            "--batch_size=10000",
            "--policy.dim=768",
            "--policy.n_layers=12",
            "--policy.n_heads=12",
            "--policy.dtype=bfloat16",
            "--policy.optimizer_lr=0.0001",
            "--policy.optimizer_weight_decay=0.001",
        ):
            assert flag in args, flag
        assert recipe.epochs == 2000
    if name == "train_fmt_cpu":  # the CPU budget's measured choice (the recipe's comment)
        assert "--policy.optimizer_lr=0.001" in args and "--policy.dropout=0.0" in args
        assert "--policy.prediction=sample" in args
        assert "--policy.num_inference_steps=1" in args


def test_windowed_data_source_trains_on_an_episode_subset(dataset, tmp_path, monkeypatch):
    """dataset.episodes with data_source windowed: lerobot-train's sampler only reaches the chosen episodes."""
    from types import SimpleNamespace

    from lerobot.datasets import EpisodeAwareSampler

    import pianoverse.data.loader as loader
    from pianoverse.policies.fmt import FMTConfig
    from pianoverse.train.sources import windowed_datasets

    monkeypatch.setattr(loader, "DEFAULT_CACHE_DIR", tmp_path / "frame_cache")
    cfg = SimpleNamespace(
        dataset=SimpleNamespace(
            repo_id="local/tiny", root=str(dataset), revision=None, episodes=[1], eval_split=None
        ),
        policy=FMTConfig(device="cpu"),
    )
    train_set, _ = windowed_datasets(cfg)
    assert len(train_set) == 30 and train_set.episodes == [1]
    sampler = EpisodeAwareSampler(
        train_set.meta.episodes["dataset_from_index"],
        train_set.meta.episodes["dataset_to_index"],
        episode_indices_to_use=train_set.episodes,
        shuffle=True,
        absolute_to_relative_idx=train_set.absolute_to_relative_idx,
    )
    items = list(sampler)
    assert sorted(items) == list(range(30))
    batch = train_set.__getitems__(items[:8])
    assert set(batch["episode_index"].tolist()) == {1}


def test_output_dir_override_is_where_the_run_writes_and_resumes(tmp_path):
    """``--output_dir=X`` moves the run: ``--resume`` reads X's last checkpoint, not the recipe's output_dir."""
    from pianoverse.train.recipe import output_dir

    recipe = load_recipe(
        write_recipe(tmp_path / "r.yaml", "fmt-cpu-small", tmp_path / "data", tmp_path / "run")
    )
    moved = tmp_path / "elsewhere"
    assert output_dir(recipe) == tmp_path / "run"
    assert output_dir(recipe, [f"--output_dir={moved}"]) == moved
    with pytest.raises(RecipeError, match="elsewhere"):
        build_args(recipe, [f"--output_dir={moved}"], resume=True)
    ckpt = moved / LAST_CHECKPOINT
    ckpt.mkdir(parents=True)
    (ckpt / "train_config.json").write_text("{}")
    assert f"--config_path={ckpt / 'train_config.json'}" in build_args(
        recipe, [f"--output_dir={moved}"], resume=True
    )
