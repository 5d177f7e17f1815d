"""Which chord system a user gets: ``--model`` names a folder, a Hub repo or ``rule``; without it, the model
shipped in the package.

The package ships one small trained model (:data:`SHIPPED`, a few hundred kB: ``config.json`` with its held-out
scores, ``model.safetensors``, its card), made by the harmony study (``experiments/harmony/run.sh``), so a new
user's ``pianoverse harmonize`` plays learned chords without training or downloading anything. Where an install
lacks it, the triad rule answers instead and the command says so.
"""

from __future__ import annotations

from pathlib import Path

from pianoverse.errors import InputError
from pianoverse.harmony.baselines import TriadRule
from pianoverse.harmony.features import GIVEN_MELODY
from pianoverse.harmony.predictor import ChordSystem

PRETRAINED_DIR = Path(__file__).with_name("pretrained")
SHIPPED = "chorale-lstm"
RULE = "rule"


def default_model_dir() -> Path | None:
    """The shipped model's folder, or None where this install has none."""
    folder = PRETRAINED_DIR / SHIPPED
    return folder if (folder / "model.safetensors").is_file() and (folder / "config.json").is_file() else None


def load_system(spec: str | None = None, revision: str | None = None) -> tuple[ChordSystem, str]:
    """The chord system ``spec`` names and a sentence saying what it is (see the module doc)."""
    from pianoverse.harmony.models import ChordModel
    from pianoverse.harmony.predictor import ChordPredictor

    if spec == RULE:
        return TriadRule(
            GIVEN_MELODY
        ), "the triad rule (the diatonic triad covering most of each beat's melody)"
    if spec is None:
        folder = default_model_dir()
        if folder is None:
            return TriadRule(GIVEN_MELODY), ("no shipped chord model in this install: using the triad rule "
                                             "(train one with `pianoverse harmony train`, pass it with --model)")  # fmt: skip
        model = ChordModel.from_pretrained(folder)
        return ChordPredictor(model, name=f"{SHIPPED} (shipped)"), (
            f"the shipped model {SHIPPED} ({model.config.arch}, {model.config.protocol}, trained on the Bach "
            "chorales); --model picks another")  # fmt: skip
    if not spec.strip():
        raise InputError("--model is empty: give a model folder, a Hub repo id or 'rule'")
    model = ChordModel.from_pretrained(spec, revision=revision)
    return ChordPredictor(model, name=spec), f"{spec} ({model.config.arch}, {model.config.protocol})"


def parse_key(text: str) -> tuple[int, str]:
    """``G major`` / ``g minor`` / ``Bb`` / ``f#`` -> (tonic pitch class, mode); lower case alone means minor."""
    from music21 import key as m21key

    parts = text.strip().split()
    if not parts or len(parts) > 2 or (len(parts) == 2 and parts[1].lower() not in ("major", "minor")):
        raise InputError(f"--key {text!r}: write a tonic and a mode, e.g. 'G major' or 'f# minor'")
    tonic = parts[0].replace("b", "-") if len(parts[0]) > 1 else parts[0]
    mode = parts[1].lower() if len(parts) == 2 else ("minor" if parts[0][0].islower() else "major")
    try:
        k = m21key.Key(tonic, mode)
    except Exception:  # noqa: BLE001 - music21 raises several types for a bad name
        raise InputError(f"--key {text!r}: {parts[0]!r} is not a note name") from None
    return int(k.tonic.pitchClass), mode
