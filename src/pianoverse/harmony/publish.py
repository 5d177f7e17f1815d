"""Publishing a chord model: push its folder to the Hub with a model card filled from its config.

The card is filled offline from ``policies/HARMONY_MODEL_CARD_TEMPLATE.md`` with the model's own config: its
architecture, protocol, training run and the held-out accuracy table its ``eval`` field holds (written by
``pianoverse harmony train`` and the harmony study). ``ModelCard.validate()`` is never called (it POSTs to
huggingface.co). :mod:`pianoverse.harmony.hub` downloads it back.
"""

from __future__ import annotations

import json
import shutil
import tempfile
from pathlib import Path
from string import Template
from typing import Any

from pianoverse.errors import InputError, WorkFailed

TEMPLATE = "HARMONY_MODEL_CARD_TEMPLATE.md"
ARCH_TEXT = {
    "lstm": "2-layer LSTM (Wang, Zhang & Iida, T-RO 2024) over the melody steps, chord + duration heads",
    "transformer": "decoder-only Transformer over melody + previous-chord tokens, chord + duration heads "
    "(Harmony-GPT + Rhythm-Net in one, Ganapathy & Shaja 2025)",
}


def eval_table(evaluation: dict[str, Any]) -> str:
    """The card's markdown table from a config's ``eval`` field (held-out accuracy beside the baselines)."""
    rows = evaluation.get("rows") or []
    if not rows:
        return (
            "Not evaluated yet: run `pianoverse harmony train`, which scores the model on the held-out tunes."
        )
    head = "| system | 7-class accuracy | full-vocabulary accuracy | steps scored |\n|---|---|---|---|"
    lines = [f"| {r['system']} | {r['acc7']:.3f} | {r['acc_full']:.3f} | {r['n']} |" for r in rows]
    return "\n".join([head, *lines])


def render_card(folder: Path, repo_id: str, license: str = "cc-by-nc-4.0", shipped: bool = False) -> str:
    """The README.md for a model folder: the template filled from its config.json (offline). ``shipped``: the
    card of the model the package ships (used without ``--model``)."""
    from safetensors import safe_open

    from pianoverse.resources import data_path

    template = data_path("policies", TEMPLATE)
    if not template.is_file():
        raise WorkFailed(f"{template}: model card template not found (a broken install?)")
    cfg = json.loads((folder / "config.json").read_text())
    with safe_open(str(folder / "model.safetensors"), framework="pt") as f:
        n_params = 0
        for k in f.keys():  # noqa: SIM118 - safe_open is not a mapping
            shape = f.get_slice(k).get_shape()
            n = 1
            for d in shape:
                n *= d
            n_params += n
    train = cfg.get("train") or {}
    values = {
        "license": license, "repo_id": repo_id, "arch": cfg["arch"], "protocol": cfg["protocol"],
        "architecture": ARCH_TEXT.get(cfg["arch"], cfg["arch"]), "n_params": f"{n_params / 1e3:.0f} k",
        "data": train.get("data", "?"), "augment": "all 12 keys" if train.get("augment") else "none",
        "steps": train.get("steps", "?"), "seed": train.get("seed", "?"),
        "eval_table": eval_table(cfg.get("eval") or {}), "eval_split": (cfg.get("eval") or {}).get("split", "test"),
        "cli_model": "" if shipped else f" --model {repo_id}",
        "load": "default_model_dir()" if shipped else f'"{repo_id}"',
    }  # fmt: skip
    return Template(template.read_text()).substitute(values)


def push_model(folder: str | Path, repo_id: str, revision: str | None = None, tag: str | None = None,
               private: bool = False, commit_message: str | None = None) -> str:  # fmt: skip
    """Check that ``folder`` loads, then upload its files + a filled model card; returns the commit id."""
    from huggingface_hub import HfApi

    from pianoverse.harmony.models import ChordModel

    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"{folder}: not a model folder")
    ChordModel.from_pretrained(folder)  # fails on a config / weights mismatch before anything is uploaded
    api = HfApi()
    with tempfile.TemporaryDirectory() as tmp:
        stage = Path(tmp)
        for name in ("config.json", "model.safetensors"):
            shutil.copy2(folder / name, stage / name)
        (stage / "README.md").write_text(render_card(folder, repo_id))
        api.create_repo(repo_id, private=private, exist_ok=True)
        if revision and revision != "main":
            api.create_branch(repo_id, branch=revision, exist_ok=True)
        info = api.upload_folder(folder_path=stage, repo_id=repo_id, revision=revision,
                                 commit_message=commit_message or f"Upload pianoverse chord model from {folder.name}")  # fmt: skip
    if tag:
        api.create_tag(repo_id, tag=tag, revision=revision or "main", exist_ok=True)
    return info.oid
