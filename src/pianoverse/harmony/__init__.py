"""Harmony for a melody: chorale data, chord models, voicing for one hand, and ``pianoverse harmonize``.

* :mod:`~pianoverse.harmony.corpus`: melody + chord pairs from the music21 Bach chorales, split by tune, cached.
* :mod:`~pianoverse.harmony.labels`: the full chord vocabulary and Wang et al.'s 7 triad classes.
* :mod:`~pianoverse.harmony.melody`: a melody's notes, beats, key and tempo, from MIDI / MusicXML.
* :mod:`~pianoverse.harmony.features`: what a model sees at each step, under the two causal protocols.
* :mod:`~pianoverse.harmony.models`, :mod:`~pianoverse.harmony.train`, :mod:`~pianoverse.harmony.hub`,
  :mod:`~pianoverse.harmony.publish`: the LSTM and the Transformer, their training, their files and the Hub.
* :mod:`~pianoverse.harmony.baselines`, :mod:`~pianoverse.harmony.evaluate`: the two baselines and the scoring.
* :mod:`~pianoverse.harmony.predictor`: causal decoding, whole pieces or bar by bar (the duet's entry point).
* :mod:`~pianoverse.harmony.voicing`, :mod:`~pianoverse.harmony.harmonize`: chords to notes one hand plays, and
  the files ``pianoverse harmonize`` writes.

Names are imported lazily (torch and music21 are slow to import).
"""

from __future__ import annotations

import importlib
from typing import Any

_NAMES = {
    "ChordModel": "models", "ChordModelConfig": "models", "ChordPredictor": "predictor", "BarStream": "predictor",
    "BeatChord": "predictor", "Prediction": "predictor", "Melody": "melody", "load_melody": "melody",
    "load_chorales": "corpus", "Piece": "corpus", "MostFrequent": "baselines", "TriadRule": "baselines",
    "Voicing": "voicing", "voice": "voicing", "choose_voicing": "voicing", "harmonize": "harmonize",
    "write_outputs": "harmonize", "load_system": "systems", "default_model_dir": "systems",
}  # fmt: skip

__all__ = sorted(_NAMES)


def __getattr__(name: str) -> Any:
    if name in _NAMES:
        return getattr(importlib.import_module(f"pianoverse.harmony.{_NAMES[name]}"), name)
    raise AttributeError(f"module 'pianoverse.harmony' has no attribute {name!r}")
