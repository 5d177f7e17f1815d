"""The README's three researcher commands, run as typed (a shell, the console scripts) against the local Hub
server holding a tiny dataset and a tiny policy under the README's repo ids: load the dataset, download the
policy, evaluate it. The policy's card carries the eval table of the same eval run before the push, and the
researcher's eval reproduces its F1."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from fixtures.hub import client_env, local_hub, use_endpoint

README = Path(__file__).resolve().parents[2] / "README.md"
CARD = Path(__file__).resolve().parents[2] / "dataset_cards" / "rp1m-plus-plus-tiny"
DATASET_REPO = "pianoverse/rp1m-plus-plus-100"
POLICY_REPO = "pianoverse/fmt-cpu-small-100"
SONG, MAX_STEPS = "robopianist/TwinkleTwinkleRousseau", 40
# The README's block between <!-- researcher:start --> and <!-- researcher:end --> is these lines.
RESEARCHER_COMMANDS = f"""\
python -c "from datasets import load_dataset; print(load_dataset('{DATASET_REPO}', split='train'))"
pianoverse policy download {POLICY_REPO}
pianoverse eval --policy {POLICY_REPO} --songs {SONG} --max-steps {MAX_STEPS} --out eval/
"""


def test_readme_block_is_these_commands() -> None:
    text = README.read_text()
    if "<!-- researcher:start -->" not in text:
        pytest.skip("README has no researcher block yet (the lead adds it with these commands)")
    block = text.split("<!-- researcher:start -->")[1].split("<!-- researcher:end -->")[0]
    lines = [ln for ln in block.splitlines() if ln and not ln.startswith("```")]
    assert lines == RESEARCHER_COMMANDS.splitlines()


def _publish(tmp_path: Path, endpoint: str) -> dict:
    """The tiny dataset and an untrained tiny FMT with its eval table, pushed under the README's repo ids."""
    from pianoverse.data.hub import push
    from pianoverse.eval.evaluate import evaluate
    from pianoverse.policies.hub import push_policy
    from pianoverse.testing import synthetic_dataset, untrained_fmt

    songs = ["robopianist/CMajorScaleOneHand", SONG]
    dataset = synthetic_dataset(tmp_path / "ds", CARD, songs, episodes=2, frames=30)
    policy = untrained_fmt(tmp_path / "fmt", dim=32, n_layers=1, n_heads=4, num_inference_steps=1)
    info = evaluate(str(policy), [("songs", SONG)], tmp_path / "card_eval", max_steps=MAX_STEPS, report=False)
    with use_endpoint(endpoint):
        push(dataset, DATASET_REPO)
        push_policy(policy, POLICY_REPO, evals=[tmp_path / "card_eval"])
    return info


@pytest.fixture(scope="module")
def published(tmp_path_factory: pytest.TempPathFactory):
    """The local Hub with the tiny dataset and policy; the card's eval run; where the test may write."""
    tmp = tmp_path_factory.mktemp("researcher")
    with local_hub(tmp / "hub") as endpoint:
        yield endpoint, _publish(tmp, endpoint), tmp


def test_researcher_commands_against_the_local_hub(published, tmp_path: Path) -> None:
    from huggingface_hub import ModelCard

    endpoint, card_info, published_dir = published
    env = client_env(endpoint)
    env.update(
        HF_HOME=str(tmp_path / "hf_home"), PATH=f"{Path(sys.executable).parent}{os.pathsep}{env['PATH']}"
    )
    outputs = []
    for line in RESEARCHER_COMMANDS.splitlines():
        res = subprocess.run(
            line, shell=True, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=240
        )
        assert res.returncode == 0, f"{line}\n{res.stdout[-2000:]}\n{res.stderr[-3000:]}"
        outputs.append(res.stdout)
    frames = json.loads((published_dir / "ds" / "meta" / "info.json").read_text())["total_frames"]
    assert f"num_rows: {frames}" in outputs[0]
    downloaded = Path(outputs[1].strip().splitlines()[-1])
    assert (downloaded / "model.safetensors").is_file() and str(downloaded).startswith(str(tmp_path))
    card = ModelCard.load(downloaded / "README.md")
    f1 = {r.metric_type: r.metric_value for r in card.data.eval_results if r.dataset_name == SONG}["f1"]
    assert f"pianoverse eval --policy {POLICY_REPO} --songs {SONG} --episodes 1 --seed 0" in card.text
    got = json.loads((tmp_path / "eval" / "eval_info.json").read_text())["overall"]["piano"]["f1"]["mean"]
    assert got == pytest.approx(card_info["overall"]["piano"]["f1"]["mean"], abs=1e-9)
    assert got == pytest.approx(f1, abs=1e-4)  # the card's figure, rounded to 4 places, is reproduced
