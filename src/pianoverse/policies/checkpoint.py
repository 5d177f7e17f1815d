"""Safetensors-only, strict checkpoint loading for pianoverse policies.

LeRobot's ``PreTrainedPolicy.from_pretrained`` loads with ``strict=False`` and only logs missing keys, so a
config that does not match its weights silently yields a half-random policy. :class:`CheckedLoadingMixin`
checks the weights file itself and fails with an error that names the file.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from pianoverse.errors import InputError

if TYPE_CHECKING:
    from torch import nn

WEIGHTS_FILE = "model.safetensors"
PICKLE_SUFFIXES = (".bin", ".pt", ".pth", ".pkl", ".ckpt")
# LeRobot's checkpoint layout under a run's output_dir (lerobot.utils.constants: CHECKPOINTS_DIR,
# LAST_CHECKPOINT_LINK, PRETRAINED_MODEL_DIR, TRAINING_STATE_DIR, TRAINING_STEP), spelled here without importing
# lerobot (and torch with it); tests/policies/test_checkpoint_paths.py checks them against LeRobot's.
LAST = Path("checkpoints") / "last"
LAST_CHECKPOINT = LAST / "pretrained_model"  # the policy folder that from_pretrained, eval and --resume read
LAST_TRAINING_STEP = LAST / "training_state" / "training_step.json"


class PolicyLoadError(InputError):
    """A pretrained policy folder or repo cannot be loaded (wrong format, or weights not matching the config)."""


def reject_pickles(folder: Path) -> None:
    """Fail clearly when a local policy folder has pickle weights and no ``model.safetensors``."""
    if (folder / WEIGHTS_FILE).is_file():
        return
    pickles = sorted(p.name for p in folder.iterdir() if p.suffix in PICKLE_SUFFIXES)
    if pickles:
        raise PolicyLoadError(
            f"{folder}: found pickle weights {pickles} but no {WEIGHTS_FILE}; pianoverse loads safetensors only "
            "(pickles can run code on load). Convert with safetensors.torch.save_model."
        )
    raise PolicyLoadError(f"{folder}: no {WEIGHTS_FILE} in this policy folder")


def check_weights(model: nn.Module, model_file: str | Path) -> None:
    """Compare the tensor names and shapes in ``model_file`` with ``model``; raise naming the file on mismatch."""
    from safetensors import SafetensorError, safe_open

    path = Path(model_file)
    if path.suffix in PICKLE_SUFFIXES:
        raise PolicyLoadError(f"{path}: pickle weights are not accepted; pianoverse loads safetensors only")
    try:
        with safe_open(str(path), framework="pt") as f:
            saved = {k: tuple(f.get_slice(k).get_shape()) for k in f.keys()}  # noqa: SIM118 (safe_open API)
    except (SafetensorError, OSError) as e:
        raise PolicyLoadError(f"{path}: not a readable safetensors file ({e})") from e
    expected = {k: tuple(v.shape) for k, v in model.state_dict().items()}
    missing = sorted(set(expected) - set(saved))
    unexpected = sorted(set(saved) - set(expected))
    wrong = sorted(k for k in set(expected) & set(saved) if expected[k] != saved[k])
    if missing or unexpected or wrong:
        lines = [f"{path}: weights do not match the policy config (config.json beside it)"]
        if wrong:
            lines.append(
                "  wrong shapes: "
                + ", ".join(f"{k} file {saved[k]} != config {expected[k]}" for k in wrong[:5])
            )
        if missing:
            lines.append(f"  missing keys ({len(missing)}): {missing[:5]}")
        if unexpected:
            lines.append(f"  unexpected keys ({len(unexpected)}): {unexpected[:5]}")
        raise PolicyLoadError("\n".join(lines))


class CheckedLoadingMixin:
    """Put before ``PreTrainedPolicy`` in the bases: strict, safetensors-only ``from_pretrained``."""

    @classmethod
    def from_pretrained(cls, pretrained_name_or_path, **kwargs):
        path = Path(str(pretrained_name_or_path))
        if path.is_dir():
            if not (path / "config.json").is_file():
                raise PolicyLoadError(f"{path}: no config.json in this policy folder")
            reject_pickles(path)
        try:
            return super().from_pretrained(pretrained_name_or_path, **kwargs)
        except FileNotFoundError as e:
            if path.is_dir():
                raise
            raise PolicyLoadError(
                f"{pretrained_name_or_path}: no {WEIGHTS_FILE} in this Hub repo (revision {kwargs.get('revision')}); "
                "pianoverse loads safetensors only"
            ) from e

    @classmethod
    def _load_as_safetensor(cls, model, model_file: str, map_location: str, strict: bool):
        check_weights(model, model_file)
        return super()._load_as_safetensor(model, model_file, map_location, True)
