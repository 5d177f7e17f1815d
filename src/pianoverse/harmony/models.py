"""The two chord models, their configuration, and their files (``config.json`` + ``model.safetensors``).

* ``lstm``: Wang, Zhang & Iida's predictor (T-RO 2024): a 2-layer LSTM of 80 hidden units over the melody
  steps, with heads for the chord and its duration / keystroke count. As in their design it reads the melody
  only (the chords it chose are a function of that melody).
* ``transformer``: a small decoder-only Transformer (causal self-attention) over one token per step, the sum of
  the step's melody features and the previous step's chord token, with a chord head and a duration head: the
  seed's Harmony-GPT and Rhythm-Net in one network (Ganapathy & Shaja 2025, arXiv 2509.24463). It attends over
  at most :attr:`ChordModelConfig.context` steps, so a long melody costs the same per step as a short one.

Both work in the key: the features count pitch classes from the tonic, the body never sees the tonic one-hot,
its previous-chord token is moved to the key (root counted from the tonic), and its full-vocabulary logits, over
chords counted from the tonic, are turned back to absolute roots. So a model answers a transposed melody with the
transposed chords, but for what the melody's register (its mean pitch, one feature) changes.

Both output, per step: logits over the full vocabulary (:data:`pianoverse.harmony.labels.N_FULL`), logits over
the 7 triad classes, and two numbers (beats the chord lasts, keystrokes in its bar). ``from_pretrained`` reads a
folder or a Hub repo (:mod:`pianoverse.harmony.hub`); weights are safetensors only.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import torch
from torch import nn

from pianoverse.errors import InputError
from pianoverse.harmony.features import FEATURE_VERSION, N_CHORD_TOKENS, N_FEATURES, PROTOCOLS, TONIC_DIMS
from pianoverse.harmony.labels import N_DEGREES, N_FULL, N_QUALITIES

CONFIG_FILE = "config.json"
WEIGHTS_FILE = "model.safetensors"
ARCHS = ("lstm", "transformer")
MODEL_TYPE = "pianoverse-chord-model"


@dataclass
class ChordModelConfig:
    """Every hyper-parameter of a chord model; ``train`` and ``eval`` record how it was made and scored."""

    arch: str = "transformer"
    protocol: str = "given-melody"
    n_features: int = N_FEATURES
    feature_version: str = FEATURE_VERSION
    hidden: int = 80  # LSTM units (Wang et al.: 80)
    lstm_layers: int = 2  # (Wang et al.: 2)
    d_model: int = 64
    n_heads: int = 4
    n_layers: int = 2
    ff_mult: int = 4
    context: int = 64  # steps the Transformer attends over (16 bars of 4/4 for given-melody)
    dropout: float = 0.3
    train: dict[str, Any] = field(default_factory=dict)
    eval: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.arch not in ARCHS:
            raise InputError(f"arch {self.arch!r}: choose one of {', '.join(ARCHS)}")
        if self.protocol not in PROTOCOLS:
            raise InputError(f"protocol {self.protocol!r}: choose one of {', '.join(PROTOCOLS)}")

    def to_dict(self) -> dict[str, Any]:
        return {"model_type": MODEL_TYPE, **asdict(self)}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ChordModelConfig:
        known = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in data.items() if k in known})


class ChordModel(nn.Module):
    """The network of either architecture: ``forward(features, prev) -> (full, degree, rhythm)``."""

    def __init__(self, config: ChordModelConfig) -> None:
        super().__init__()
        self.config = config
        c = config
        if c.arch == "lstm":
            self.lstm = nn.LSTM(c.n_features, c.hidden, num_layers=c.lstm_layers, batch_first=True,
                                dropout=c.dropout if c.lstm_layers > 1 else 0.0)  # fmt: skip
            width = c.hidden
        else:
            self.inp = nn.Linear(c.n_features, c.d_model)
            self.chord_emb = nn.Embedding(N_CHORD_TOKENS, c.d_model)
            self.pos_emb = nn.Embedding(c.context, c.d_model)
            layer = nn.TransformerEncoderLayer(c.d_model, c.n_heads, c.ff_mult * c.d_model, c.dropout,
                                               batch_first=True, norm_first=True)  # fmt: skip
            self.blocks = nn.TransformerEncoder(layer, c.n_layers, enable_nested_tensor=False)
            self.norm = nn.LayerNorm(c.d_model)
            width = c.d_model
        self.full_head = nn.Linear(width, N_FULL)
        self.degree_head = nn.Linear(width, N_DEGREES)
        self.rhythm_head = nn.Linear(width, 2)

    def body(self, features: torch.Tensor, prev: torch.Tensor, state: Any = None) -> tuple[torch.Tensor, Any]:
        """(B, T, width) hidden states; the LSTM also returns its state (None for the Transformer)."""
        if self.config.arch == "lstm":
            return self.lstm(features, state)
        t = features.shape[1]
        if t > self.config.context:
            raise ValueError(f"{t} steps: over the model's context of {self.config.context}")
        pos = torch.arange(t, device=features.device)
        h = self.inp(features) + self.chord_emb(prev) + self.pos_emb(pos)[None]
        mask = nn.Transformer.generate_square_subsequent_mask(t, device=features.device)
        return self.norm(self.blocks(h, mask=mask, is_causal=True)), None

    def forward(self, features: torch.Tensor, prev: torch.Tensor | None, state: Any = None):
        """(full logits over absolute chords, 7-class logits, rhythm, LSTM state) per step."""
        tonic = features[..., TONIC_DIMS].argmax(-1)  # (B, T)
        x = features.clone()
        x[..., TONIC_DIMS] = 0.0
        if prev is not None:
            chord = prev < N_FULL
            rel = ((prev // N_QUALITIES - tonic) % 12) * N_QUALITIES + prev % N_QUALITIES
            prev = torch.where(chord, rel, prev)
        h, state = self.body(x, prev, state)
        cls = torch.arange(N_FULL, device=features.device)
        idx = (
            (cls // N_QUALITIES - tonic[..., None]) % 12
        ) * N_QUALITIES + cls % N_QUALITIES  # (B, T, N_FULL)
        full = torch.gather(self.full_head(h), -1, idx)
        return full, self.degree_head(h), self.rhythm_head(h), state

    # ----------------------------------------------------------------------- files

    def save_pretrained(self, folder: str | Path) -> Path:
        """Write ``config.json`` and ``model.safetensors`` into ``folder`` (atomically, file by file)."""
        from safetensors.torch import save

        from pianoverse.atomic import atomic_write_bytes, atomic_write_json

        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        atomic_write_json(folder / CONFIG_FILE, self.config.to_dict())
        state = {k: v.detach().contiguous().cpu() for k, v in self.state_dict().items()}
        atomic_write_bytes(folder / WEIGHTS_FILE, save(state, metadata={"model_type": MODEL_TYPE}))
        return folder

    @classmethod
    def from_pretrained(cls, folder_or_repo: str | Path, revision: str | None = None) -> ChordModel:
        """A model from a folder holding ``config.json`` + ``model.safetensors``, or from a Hub repo id."""
        from safetensors.torch import load_file

        from pianoverse.harmony.hub import resolve_model_dir

        folder = resolve_model_dir(folder_or_repo, revision)
        try:
            data = json.loads((folder / CONFIG_FILE).read_text())
        except (OSError, ValueError) as e:
            raise InputError(f"{folder_or_repo}: cannot read {CONFIG_FILE} ({e})") from None
        if data.get("model_type") != MODEL_TYPE:
            raise InputError(
                f"{folder_or_repo}: not a pianoverse chord model (model_type {data.get('model_type')!r})"
            )
        config = ChordModelConfig.from_dict(data)
        if config.feature_version != FEATURE_VERSION:
            raise InputError(f"{folder_or_repo}: made for features v{config.feature_version}, this pianoverse "
                             f"computes v{FEATURE_VERSION}")  # fmt: skip
        model = cls(config)
        try:
            model.load_state_dict(load_file(str(folder / WEIGHTS_FILE)), strict=True)
        except Exception as e:  # noqa: BLE001 - safetensors raises its own error type for a corrupt file
            raise InputError(
                f"{folder_or_repo}: {WEIGHTS_FILE} does not fit its config ({str(e)[:300]})"
            ) from None
        return model.eval()
