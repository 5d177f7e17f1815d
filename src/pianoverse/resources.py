"""Files the package ships: policy presets, the model-card template, the recipes and the tiny dataset card.

The repo's top-level ``policies/``, ``recipes/`` and ``dataset_cards/rp1m-plus-plus-tiny`` stay the one source
(what a user edits). ``src/pianoverse/_data`` holds symlinks to them; the wheel build copies the files behind
the links into the package, so an installed pianoverse finds them without a source checkout, and an editable
install reads the repo's own files through the links.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path


def data_path(*parts: str) -> Path:
    """``pianoverse/_data/<parts>`` as a filesystem path (the package is always installed unzipped)."""
    return Path(str(files("pianoverse").joinpath("_data", *parts)))


def presets_dir() -> Path:
    """``policies/presets``: the policy presets that training recipes name."""
    return data_path("policies", "presets")


def model_card_template() -> Path:
    """``policies/MODEL_CARD_TEMPLATE.md``: the card ``pianoverse policy push`` fills in."""
    return data_path("policies", "MODEL_CARD_TEMPLATE.md")


def recipes_dir() -> Path:
    """``recipes/``: the training, specialist, eval, compare and demo recipes."""
    return data_path("recipes")


def demo_recipe() -> Path:
    """``recipes/demo.yaml``: what ``pianoverse demo`` runs by default, from any directory."""
    return recipes_dir() / "demo.yaml"


def dataset_card(name: str = "rp1m-plus-plus-tiny") -> Path:
    """A dataset card shipped with the package (only the tiny one: it builds on a laptop)."""
    return data_path("dataset_cards", name)
