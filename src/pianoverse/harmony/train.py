"""Training a chord model on the chorales: minutes on one CPU core.

The loss per step is the cross-entropy of the full-vocabulary chord plus that of the 7-class chord (unlabelled
steps left out) plus :data:`RHYTHM_WEIGHT` x the squared error of the two rhythm numbers (beats the chord
lasts, keystrokes in the bar). The Transformer reads the composer's previous chord while training (teacher
forcing), but :data:`SELF_FEED` of those tokens are replaced by its own choices from a first pass over the same
batch (parallel scheduled sampling) and :data:`TOKEN_NOISE` by "unknown", so it learns to read chords as
imperfect as those it will read when it runs free; it trains on random windows of at most its context. The LSTM trains on
whole pieces. After every epoch the model is decoded free-running on the validation tunes (never the held-out
ones) and the best epoch's weights are kept.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from pianoverse.harmony.corpus import Piece, augment
from pianoverse.harmony.features import UNKNOWN, Steps, steps_for
from pianoverse.harmony.models import ChordModel, ChordModelConfig

RHYTHM_WEIGHT = 0.1
TOKEN_NOISE = 0.1
SELF_FEED = 0.5
LEARNING_RATES = {"lstm": 5e-3, "transformer": 2e-3}  # peak of the one-cycle schedule


@dataclass
class TrainConfig:
    """How a model is trained; recorded in its config.json (``train``)."""

    steps: int = 600
    eval_every: int = 50
    batch_size: int = 32
    lr: float | None = None  # None: the architecture's own (LEARNING_RATES)
    weight_decay: float = 1e-4
    seed: int = 0
    augment: bool = True
    threads: int = 1
    token_noise: float = TOKEN_NOISE
    self_feed: float = SELF_FEED


def piece_steps(pieces: Sequence[Piece], protocol: str) -> list[Steps]:
    return [steps_for(protocol, p.melody, p.chord_full, p.chord_degree) for p in pieces]


def _batch(steps: list[Steps], idx: np.ndarray, rng: np.random.Generator, window: int | None, torch: Any):
    """Padded tensors of the sequences ``idx`` (random windows of at most ``window`` steps if given)."""
    parts = []
    for i in idx:
        s = steps[i]
        lo, hi = 0, len(s.full)
        if window is not None and hi > window:
            lo = int(rng.integers(0, hi - window + 1))
            hi = lo + window
        parts.append((s.features[lo:hi], s.full[lo:hi], s.degree[lo:hi], s.rhythm[lo:hi], s.prev[lo:hi]))
    t = max(len(p[1]) for p in parts)
    b = len(parts)
    x = np.zeros((b, t, parts[0][0].shape[1]), np.float32)
    full = np.full((b, t), -1, np.int64)
    degree = np.full((b, t), -1, np.int64)
    rhythm = np.zeros((b, t, 2), np.float32)
    prev = np.full((b, t), UNKNOWN, np.int64)
    for k, (f, y, d, r, p) in enumerate(parts):
        n = len(y)
        x[k, :n], full[k, :n], degree[k, :n], rhythm[k, :n], prev[k, :n] = f, y, d, r, p
    return [torch.from_numpy(a) for a in (x, full, degree, rhythm, prev)]


def _loss(model: ChordModel, batch: list, rng: np.random.Generator, tc: TrainConfig, torch: Any):
    x, full, degree, rhythm, prev = batch
    if tc.self_feed > 0 and model.config.arch == "transformer":
        with torch.no_grad():  # the model's own choices, as it will read them when it runs free
            own = model(x, prev)[0].argmax(-1)
        shifted = prev.clone()
        shifted[:, 1:] = own[:, :-1]
        swap = torch.from_numpy(rng.random(prev.shape) < tc.self_feed) & (prev != UNKNOWN)
        swap[:, 0] = False
        prev = torch.where(swap, shifted, prev)
    token_noise = tc.token_noise
    if token_noise > 0:
        noise = torch.from_numpy(rng.random(prev.shape) < token_noise)
        prev = torch.where(noise, torch.full_like(prev, UNKNOWN), prev)
    lf, ld, lr, _ = model(x, prev)
    f = torch.nn.functional
    loss = f.cross_entropy(lf.flatten(0, 1), full.flatten(), ignore_index=-1)
    loss = loss + f.cross_entropy(ld.flatten(0, 1), degree.flatten(), ignore_index=-1)
    mask = (full >= 0).unsqueeze(-1).float()
    mse = (((lr - rhythm) ** 2) * mask).sum() / mask.sum().clamp(min=1.0) / 2
    return loss + RHYTHM_WEIGHT * mse


def _batches(n: int, batch_size: int, rng: np.random.Generator):
    """Endless shuffled index batches over ``n`` sequences (a new order every pass)."""
    while True:
        order = rng.permutation(n)
        for k in range(0, n, batch_size):
            yield order[k : k + batch_size]


def train_model(config: ChordModelConfig, train: Sequence[Piece], val: Sequence[Piece],
                tc: TrainConfig | None = None, log: Callable[[str], None] | None = None) -> ChordModel:  # fmt: skip
    """Train a model of ``config`` on ``train`` (augmented if asked) for ``tc.steps`` updates, keeping the
    weights that score best on ``val`` (checked every ``tc.eval_every`` updates)."""
    import torch

    from pianoverse.harmony.evaluate import score_steps
    from pianoverse.harmony.predictor import ChordPredictor

    tc = tc or TrainConfig()
    lr = tc.lr or LEARNING_RATES[config.arch]
    torch.set_num_threads(tc.threads)
    torch.manual_seed(tc.seed)
    rng = np.random.default_rng(tc.seed)
    steps = piece_steps(augment(train) if tc.augment else list(train), config.protocol)
    val_steps = piece_steps(val, config.protocol)
    model = ChordModel(config)
    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=tc.weight_decay)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=tc.steps)
    window = config.context if config.arch == "transformer" else None
    best, best_state, t0, total, since = -1.0, None, time.time(), 0.0, 0
    for step, idx in enumerate(_batches(len(steps), tc.batch_size, rng), start=1):
        model.train()
        loss = _loss(model, _batch(steps, idx, rng, window, torch), rng, tc, torch)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        sched.step()
        total, since = total + float(loss.detach()), since + 1
        if step % tc.eval_every == 0 or step == tc.steps:
            model.eval()
            res = score_steps(ChordPredictor(model), val, val_steps)
            metric = (res["acc7"] + res["acc_full"]) / 2
            if metric > best:
                best, best_state = metric, copy.deepcopy(model.state_dict())
                config.train["best_step"] = step
            if log:
                log(f"step {step}/{tc.steps} loss {total / since:.3f} val acc7 {res['acc7']:.3f} "
                    f"full {res['acc_full']:.3f} ({time.time() - t0:.0f} s)")  # fmt: skip
            total, since = 0.0, 0
        if step >= tc.steps:
            break
    if best_state is not None:
        model.load_state_dict(best_state)
    config.train.update(steps=tc.steps, batch_size=tc.batch_size, lr=lr, seed=tc.seed, augment=tc.augment,
                        train_pieces=len(train), val_pieces=len(val), train_s=round(time.time() - t0, 1),
                        data="Bach chorales (music21 corpus), train tunes of the v1 split")  # fmt: skip
    return model.eval()
