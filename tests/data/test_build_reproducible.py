"""Two clean builds of one card, in two processes with different ``PYTHONHASHSEED``, are the same bytes.

A versioned dataset is stored content-addressed on the Hub and told apart by its checksums, so every file a
build publishes (``data/``, ``meta/`` with ``stats.json`` and the checksums, the card ``README.md``) must come
out identical; hash-seeded ``set`` order (LeRobot's ``aggregate_stats`` keys) once made ``stats.json`` differ.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import yaml

from pianoverse.data.verify import sha256_file

REPO = Path(__file__).resolve().parents[2]
SPEC = {
    "name": "reproducible",
    "version": "0.1.0",
    "repo_id": "local/reproducible",
    "env": {"max_episode_steps": 20, "randomize_hand_positions": True},
    "songs": {"ids": ["robopianist/CMajorChordProgressionTwoHands"]},
    "specialists": {"ik": {}},
    "rollouts": {"per_song": 2, "action_noise": 0.05},
    "relabel": {
        "enabled": True,
        "student": {"hidden_dims": [16], "train_steps": 10, "batch_size": 16},
        "rounds": 2,
        "episodes_per_round": 1,
        "stop_return_fraction": None,
    },
}
BUILD = "import sys; from pianoverse.data.build import build; build(sys.argv[1], sys.argv[2], progress=False)"


def _published(root: Path) -> dict[str, str]:
    """sha256 of every file a build publishes: data/, meta/ and the card."""
    files = [p for d in ("data", "meta") for p in (root / d).rglob("*") if p.is_file()] + [root / "README.md"]
    return {str(p.relative_to(root)): sha256_file(p) for p in sorted(files)}


def test_two_builds_are_the_same_bytes(tmp_path: Path) -> None:
    card = tmp_path / "card"
    card.mkdir()
    (card / "README.md").write_bytes(
        (REPO / "dataset_cards" / "rp1m-plus-plus-tiny" / "README.md").read_bytes()
    )
    (card / "build.yaml").write_text(yaml.safe_dump(SPEC))
    outs = []
    for hash_seed in ("1", "2"):
        out = tmp_path / f"out-{hash_seed}"
        env = {**os.environ, "PYTHONHASHSEED": hash_seed, "PYTHONPATH": str(REPO / "src")}
        subprocess.run([sys.executable, "-c", BUILD, str(card), str(out)], check=True, env=env, timeout=600)
        outs.append(_published(out))
    assert "meta/stats.json" in outs[0] and "meta/pianoverse_checksums.json" in outs[0]
    differ = sorted(k for k in outs[0].keys() | outs[1].keys() if outs[0].get(k) != outs[1].get(k))
    assert differ == []
