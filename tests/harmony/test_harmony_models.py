"""Chord model files: save / load round trip, refusals, a short training run, and the Hub round trip against the
local Hub server on 127.0.0.1 (push with a filled card at a branch and a tag, download, from_pretrained)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from fixtures.cli import group_app
from fixtures.hub import local_hub, use_endpoint
from typer.testing import CliRunner

from pianoverse.errors import InputError
from pianoverse.harmony.features import GIVEN_MELODY, NEXT_BAR, beat_steps
from pianoverse.harmony.models import ChordModel, ChordModelConfig
from pianoverse.harmony.predictor import ChordPredictor

REPO_ID = "pianoverse-test/chords-tiny"


def tiny(arch: str = "transformer", protocol: str = GIVEN_MELODY, seed: int = 0) -> ChordModel:
    torch.manual_seed(seed)
    cfg = ChordModelConfig(
        arch=arch, protocol=protocol, hidden=16, d_model=16, n_heads=2, n_layers=1, context=16
    )
    cfg.eval = {"split": "test", "rows": [{"system": "this model", "acc7": 0.5, "acc_full": 0.25, "n": 10}]}
    return ChordModel(cfg).eval()


def _outputs(model: ChordModel) -> torch.Tensor:
    from test_harmony_causal import melody

    s = beat_steps(melody(5, bars=4))  # 16 beats: within the tiny context
    with torch.no_grad():
        return model(torch.from_numpy(s.features[None]), torch.from_numpy(s.prev[None]))[0]


@pytest.mark.parametrize("arch", ["lstm", "transformer"])
def test_save_and_load_round_trip(tmp_path, arch):
    model = tiny(arch, NEXT_BAR)
    model.save_pretrained(tmp_path / "m")
    assert sorted(p.name for p in (tmp_path / "m").iterdir()) == ["config.json", "model.safetensors"]
    back = ChordModel.from_pretrained(tmp_path / "m")
    assert (
        back.config.arch == arch
        and back.config.protocol == NEXT_BAR
        and back.config.eval == model.config.eval
    )
    torch.testing.assert_close(_outputs(back), _outputs(model))


def test_bad_model_folders_are_refused(tmp_path):
    model = tiny()
    model.save_pretrained(tmp_path / "m")
    cfg = json.loads((tmp_path / "m" / "config.json").read_text())
    (tmp_path / "m" / "config.json").write_text(json.dumps({**cfg, "d_model": 32}))
    with pytest.raises(InputError, match="does not fit its config"):
        ChordModel.from_pretrained(tmp_path / "m")
    (tmp_path / "m" / "config.json").write_text(json.dumps(cfg))
    (tmp_path / "m" / "model.safetensors").write_bytes(b"not safetensors at all")
    with pytest.raises(InputError, match="does not fit its config"):
        ChordModel.from_pretrained(tmp_path / "m")
    (tmp_path / "m" / "config.json").write_text(json.dumps({"model_type": "fmt"}))
    with pytest.raises(InputError, match="not a pianoverse chord model"):
        ChordModel.from_pretrained(tmp_path / "m")
    with pytest.raises(InputError, match="no model folder"):
        ChordModel.from_pretrained(tmp_path / "missing")


def test_a_short_training_run_learns_and_records_itself(tmp_path):
    from test_harmony_labels import _score

    from pianoverse.harmony.corpus import piece_from_score
    from pianoverse.harmony.train import TrainConfig, train_model

    q = 1.0
    cadence = [[("E5", q), ("F5", q), ("D5", q), ("C5", q)], [("C5", q), ("C5", q), ("B4", q), ("G4", q)],
               [("G4", q), ("A4", q), ("F4", q), ("E4", q)], [("C3", q), ("F3", q), ("G3", q), ("C3", q)]]  # fmt: skip
    piece = piece_from_score(_score(cadence), "test:cadence")
    cfg = ChordModelConfig(arch="lstm", hidden=16, dropout=0.0)
    model = train_model(cfg, [piece], [piece], TrainConfig(steps=150, eval_every=50, batch_size=4, lr=1e-2))
    pred = ChordPredictor(model).predict(piece.melody)
    assert np.array_equal(pred.full, piece.chord_full)  # four beats of one piece: learnt by heart
    assert cfg.train["steps"] == 150 and cfg.train["augment"] is True and "best_step" in cfg.train


@pytest.fixture(scope="module")
def hub(tmp_path_factory):
    with local_hub(tmp_path_factory.mktemp("hub")) as endpoint, use_endpoint(endpoint):
        yield endpoint


def test_hub_round_trip_with_card_branch_and_tag(hub, tmp_path):
    v1, v2 = tiny(seed=0), tiny(seed=1)
    v1.save_pretrained(tmp_path / "v1")
    v2.save_pretrained(tmp_path / "v2")
    app = group_app("harmony")
    res = CliRunner().invoke(
        app, ["harmony", "push", str(tmp_path / "v1"), "--repo-id", REPO_ID, "--tag", "v1.0"]
    )
    assert res.exit_code == 0, res.output
    res = CliRunner().invoke(
        app, ["harmony", "push", str(tmp_path / "v2"), "--repo-id", REPO_ID, "--revision", "dev"]
    )
    assert res.exit_code == 0, res.output
    for revision, local in (("v1.0", v1), ("dev", v2), (None, v1)):
        remote = ChordModel.from_pretrained(REPO_ID, revision=revision)
        torch.testing.assert_close(_outputs(remote), _outputs(local))
    res = CliRunner().invoke(
        app, ["harmony", "download", REPO_ID, "--out", str(tmp_path / "dl"), "--revision", "dev"]
    )
    assert res.exit_code == 0, res.output
    card = (tmp_path / "dl" / "README.md").read_text()
    assert card.startswith("---\nlibrary_name: pianoverse") and "| this model | 0.500 | 0.250 | 10 |" in card
    assert "$" not in card.replace("```bash", "")  # every template field filled
    torch.testing.assert_close(_outputs(ChordModel.from_pretrained(tmp_path / "dl")), _outputs(v2))


def test_a_repo_without_safetensors_is_refused(hub, tmp_path):
    from huggingface_hub import HfApi

    api = HfApi()
    api.create_repo("pianoverse-test/pickled", exist_ok=True)
    (tmp_path / "config.json").write_text("{}")
    api.upload_file(path_or_fileobj=str(tmp_path / "config.json"), path_in_repo="config.json",
                    repo_id="pianoverse-test/pickled")  # fmt: skip
    res = CliRunner().invoke(group_app("harmony"), ["harmony", "download", "pianoverse-test/pickled"])
    assert res.exit_code == 2 and res.output.strip().splitlines()[-1].startswith("error: ")
    assert "no model.safetensors" in res.output


def test_push_refuses_a_folder_that_does_not_load(hub, tmp_path):
    (tmp_path / "empty").mkdir()
    res = CliRunner().invoke(
        group_app("harmony"), ["harmony", "push", str(tmp_path / "empty"), "--repo-id", REPO_ID]
    )
    assert res.exit_code == 2 and "error:" in res.output and Path(tmp_path / "empty").is_dir()
