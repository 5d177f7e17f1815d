"""Hub round trip against the local Hub server on 127.0.0.1: ``pianoverse policy push`` (branch, tag, model
card), ``pianoverse policy download``, ``from_pretrained(repo, revision=...)``; pickle-only repos are refused."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from fixtures.cli import group_app
from fixtures.hub import local_hub, use_endpoint
from lerobot.configs.types import FeatureType, PolicyFeature
from typer.testing import CliRunner

from pianoverse.env import layout
from pianoverse.policies.checkpoint import PolicyLoadError
from pianoverse.policies.fmt import FMTConfig, FMTPolicy, make_fmt_pre_post_processors

REPO_ID = "pianoverse-test/fmt-tiny"


def save_policy(folder: Path, seed: int) -> FMTPolicy:
    """A small FMT policy folder as lerobot-train writes it: config, weights, both processors."""
    torch.manual_seed(seed)
    cfg = FMTConfig(
        device="cpu",
        dim=32,
        n_layers=1,
        n_heads=4,
        input_features={
            layout.AGENT_POS.lerobot_key: PolicyFeature(FeatureType.STATE, (layout.AGENT_POS.size,)),
            layout.ENVIRONMENT_STATE.lerobot_key: PolicyFeature(
                FeatureType.ENV, (layout.ENVIRONMENT_STATE.size,)
            ),
        },
        output_features={"action": PolicyFeature(FeatureType.ACTION, (layout.ACTION_DIM,))},
    )
    policy = FMTPolicy(cfg).eval()
    stats = {
        layout.AGENT_POS.lerobot_key: {
            "mean": torch.zeros(layout.AGENT_POS.size),
            "std": torch.ones(layout.AGENT_POS.size),
        },
        "action": {"min": -2 * torch.ones(layout.ACTION_DIM), "max": 2 * torch.ones(layout.ACTION_DIM)},
    }
    pre, post = make_fmt_pre_post_processors(cfg, stats)
    policy.save_pretrained(folder)
    pre.save_pretrained(folder)
    post.save_pretrained(folder)
    return policy


@pytest.fixture(scope="module")
def hub(tmp_path_factory):
    with local_hub(tmp_path_factory.mktemp("hub")) as endpoint, use_endpoint(endpoint):
        yield endpoint


def test_push_download_and_load_at_revisions(hub, tmp_path):
    v1 = save_policy(tmp_path / "v1", seed=0)
    res = CliRunner().invoke(
        group_app("policy"), ["policy", "push", str(tmp_path / "v1"), "--repo-id", REPO_ID, "--tag", "v1.0"]
    )
    assert res.exit_code == 0, res.output
    v2 = save_policy(tmp_path / "v2", seed=1)
    res = CliRunner().invoke(
        group_app("policy"),
        ["policy", "push", str(tmp_path / "v2"), "--repo-id", REPO_ID, "--revision", "dev"],
    )
    assert res.exit_code == 0, res.output

    obs = {
        layout.AGENT_POS.lerobot_key: torch.randn(2, 2, layout.AGENT_POS.size),
        layout.ENVIRONMENT_STATE.lerobot_key: torch.rand(2, 2, layout.ENVIRONMENT_STATE.size),
    }
    noise = torch.randn(2, 4, layout.ACTION_DIM)
    for revision, local in (("v1.0", v1), ("dev", v2), (None, v1)):
        remote = FMTPolicy.from_pretrained(REPO_ID, revision=revision)
        torch.testing.assert_close(
            remote.predict_action_chunk(obs, noise=noise), local.predict_action_chunk(obs, noise=noise)
        )

    out = tmp_path / "downloaded"
    res = CliRunner().invoke(
        group_app("policy"), ["policy", "download", REPO_ID, "--revision", "dev", "--out", str(out)]
    )
    assert res.exit_code == 0, res.output
    names = {p.name for p in out.iterdir()}
    assert {
        "config.json",
        "model.safetensors",
        "policy_preprocessor.json",
        "policy_postprocessor.json",
        "README.md",
    } <= names
    card = (out / "README.md").read_text()
    assert (
        card.startswith("---\nlibrary_name: lerobot")
        and "- fmt" in card
        and REPO_ID in card
        and "$" not in card
    )
    from lerobot.policies.factory import make_pre_post_processors

    loaded = FMTPolicy.from_pretrained(out)
    _, post = make_pre_post_processors(loaded.config, pretrained_path=str(out))
    ones = torch.ones(1, layout.ACTION_DIM)
    assert torch.allclose(post(ones), 2 * ones)  # the normalisation stats came along


def test_pickle_only_repo_and_mismatched_folder_are_refused(hub, tmp_path):
    from huggingface_hub import HfApi

    save_policy(tmp_path / "p", seed=0)
    pickled = tmp_path / "pickled"
    pickled.mkdir()
    (pickled / "config.json").write_text((tmp_path / "p" / "config.json").read_text())
    torch.save({"w": torch.zeros(2)}, pickled / "pytorch_model.bin")
    api = HfApi()
    api.create_repo("pianoverse-test/pickled", exist_ok=True)
    api.upload_folder(folder_path=pickled, repo_id="pianoverse-test/pickled")
    res = CliRunner().invoke(
        group_app("policy"), ["policy", "download", "pianoverse-test/pickled", "--out", str(tmp_path / "d")]
    )
    assert res.exit_code == 2 and "safetensors only" in res.output
    with pytest.raises(PolicyLoadError, match="safetensors only"):
        FMTPolicy.from_pretrained("pianoverse-test/pickled")

    # a folder whose config does not match its weights is refused before anything is uploaded
    cfg = (tmp_path / "p" / "config.json").read_text().replace('"dim": 32', '"dim": 64')
    (tmp_path / "p" / "config.json").write_text(cfg)
    res = CliRunner().invoke(
        group_app("policy"), ["policy", "push", str(tmp_path / "p"), "--repo-id", "pianoverse-test/bad"]
    )
    assert res.exit_code == 2 and "model.safetensors" in res.output and "wrong shapes" in res.output
    assert not api.repo_exists("pianoverse-test/bad")


def test_presets_are_listed():
    res = CliRunner().invoke(group_app("policy"), ["policy", "presets"])
    assert res.exit_code == 0, res.output
    lines = {line.split()[0]: line.split()[1] for line in res.output.splitlines()}
    assert lines["fmt-base"] == "fmt" and lines["fm_unet"] == "fm_unet" and lines["ddim"] == "ddim_unet"


def test_lerobot_push_to_hub_round_trip(hub, tmp_path):
    """LeRobot's own PreTrainedPolicy.push_to_hub (HubMixin) works for fmt too (config + weights, no card)."""
    policy = save_policy(tmp_path / "p", seed=3)
    policy.push_to_hub("pianoverse-test/direct")
    remote = FMTPolicy.from_pretrained("pianoverse-test/direct")
    obs = {
        layout.AGENT_POS.lerobot_key: torch.randn(1, 2, layout.AGENT_POS.size),
        layout.ENVIRONMENT_STATE.lerobot_key: torch.rand(1, 2, layout.ENVIRONMENT_STATE.size),
    }
    noise = torch.randn(1, 4, layout.ACTION_DIM)
    torch.testing.assert_close(
        remote.predict_action_chunk(obs, noise=noise), policy.predict_action_chunk(obs, noise=noise)
    )
