"""What ``pianoverse dataset verify`` checks in a dataset's content, beyond its format and integrity.

* **Non-finite values**: a NaN or an infinity in any numeric feature poisons every statistic and every batch.
* **Duplicated episodes**: two episodes of one song with the same observations and actions in every frame
  (copies), or whose ``observation.state`` never differs by more than :data:`NEAR_DUPLICATE_ATOL` at every
  :data:`SIGNATURE_STRIDE`-th frame and the last (near-duplicates). A deterministic policy rolled out from a reset
  that ignores its seed gives such copies; they add frames, not coverage.
* **Normalisers that divide by (nearly) zero**: each pianoverse policy's pre/post-processors (``fmt``, ``fm_unet``,
  ``ddim_unet``, built from ``meta/stats.json`` exactly as training builds them) must map a value one unit beyond
  the data to at most :data:`MAX_NORMALISED`, and every action in [-1, 1] back to a finite one. A dimension that
  never moves (a key no song presses, the sustain pedal the IK never uses) has zero std; LeRobot's bare ``eps``
  (1e-8) would turn the first unseen value into ~1e8. Only what reads ``meta/stats.json`` is judged here: the
  RP1M++ relabel student scales by its own song's training frames, never by the dataset's statistics
  (:func:`pianoverse.data.relabel.input_scale`, tested where it is trained).
"""

from __future__ import annotations

import hashlib
import json
from itertools import combinations
from pathlib import Path
from typing import Any

import numpy as np

from pianoverse.data import features as F
from pianoverse.data.columns import column_array

NEAR_DUPLICATE_ATOL = 1e-3  # m / rad: two rollouts that never part by more are one demonstration
SIGNATURE_STRIDE = 8  # frames: a 550-frame episode is compared at 70 of them
# An input one unit beyond the data may grow this much at most: the policies' floors (1e-2) allow it; a division by
# LeRobot's bare eps does not.
MAX_NORMALISED = 1e3
_HASHED = (F.STATE, F.ENV_STATE, F.ACTION)


class _Episode:
    """What the duplicate check keeps of one episode: a running digest, its length and every
    :data:`SIGNATURE_STRIDE`-th frame's ``observation.state`` and its last (memory stays small for any dataset)."""

    def __init__(self, task: int) -> None:
        self.task, self.n, self.digest = task, 0, hashlib.sha256()
        self.rows: list[np.ndarray] = []
        self.last: np.ndarray | None = None

    def add(self, cols: dict[str, np.ndarray]) -> None:
        order = np.argsort(cols["frame_index"], kind="stable")
        for k in _HASHED:
            self.digest.update(np.ascontiguousarray(cols[k][order]).tobytes())
        frames, state = cols["frame_index"][order], cols[F.STATE][order]
        self.rows.append(state[frames % SIGNATURE_STRIDE == 0])
        self.last = state[-1:]
        self.n += len(order)

    def signature(self) -> np.ndarray:
        """Every :data:`SIGNATURE_STRIDE`-th state and the last one (a short episode has more than its start)."""
        return np.concatenate([*self.rows, *([] if self.last is None else [self.last])]).astype(np.float64)


class ContentChecks:
    """Fed every data table by :func:`pianoverse.data.verify.verify` (in file order, so an episode's frames
    arrive in order); :meth:`problems` gives what it found."""

    def __init__(self, numeric: list[str]) -> None:
        self.numeric = numeric
        self.nonfinite: dict[str, int] = {}
        self.episodes: dict[int, _Episode] = {}

    def add(self, table: Any) -> None:
        for key in self.numeric:
            x = column_array(table, key)
            if np.issubdtype(x.dtype, np.floating):
                bad = int(np.size(x) - np.count_nonzero(np.isfinite(x)))
                if bad:
                    self.nonfinite[key] = self.nonfinite.get(key, 0) + bad
        if not all(k in table.column_names for k in (*_HASHED, "task_index", "frame_index")):
            return
        ep = column_array(table, "episode_index")
        cols = {k: column_array(table, k) for k in (*_HASHED, "task_index", "frame_index")}
        for e in np.unique(ep):
            sel = ep == e
            part = {k: v[sel] for k, v in cols.items()}
            self.episodes.setdefault(int(e), _Episode(int(part["task_index"][0]))).add(part)

    def problems(self) -> list[str]:
        out = [
            f"data/: feature {k!r} has {n} non-finite values (NaN/Inf)"
            for k, n in sorted(self.nonfinite.items())
        ]
        return out + self._duplicates()

    def _duplicates(self) -> list[str]:
        groups: dict[tuple[int, int], list[tuple[int, str, np.ndarray]]] = {}
        for e, ep in sorted(self.episodes.items()):
            groups.setdefault((ep.task, ep.n), []).append((e, ep.digest.hexdigest(), ep.signature()))
        out = []
        for (task, _), eps in groups.items():
            for (a, ha, sa), (b, hb, sb) in combinations(eps, 2):
                gap = float(np.max(np.abs(sa - sb)))
                if ha == hb:
                    out.append(
                        f"data/: episodes {a} and {b} (task {task}) are copies: same observations and actions"
                    )
                elif gap <= NEAR_DUPLICATE_ATOL:
                    out.append(
                        f"data/: episodes {a} and {b} (task {task}) are near-duplicates: observation.state never "
                        f"more than {gap:.2g} apart (tolerance {NEAR_DUPLICATE_ATOL})"
                    )
        return out


# --- normalisers ------------------------------------------------------------------------------------------


def _tensor_stats(stats: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    import torch

    keys = (F.STATE, F.ENV_STATE, F.ACTION)
    return {
        k: {s: torch.as_tensor(np.asarray(v, np.float32)) for s, v in stats[k].items()}
        for k in keys
        if k in stats
    }


def _probe(stats: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """One frame one unit beyond the data in every observation dimension, and the data's action maxima."""
    import torch

    out = {
        k: torch.as_tensor(np.asarray(stats[k]["max"], np.float32) + 1.0)[None]
        for k in (F.STATE, F.ENV_STATE)
    }
    out[F.ACTION] = torch.as_tensor(np.asarray(stats[F.ACTION]["max"], np.float32))[None]
    return out


def policy_normaliser_problems(stats: dict[str, dict[str, Any]]) -> list[str]:
    """Each pianoverse policy type's processors, made from these stats as training makes them, on a probe."""
    import torch
    from lerobot.configs.types import FeatureType, PolicyFeature
    from lerobot.policies.factory import make_pre_post_processors

    from pianoverse.env import layout
    from pianoverse.policies import POLICY_TYPES, register_all

    register_all()
    from lerobot.configs.policies import PreTrainedConfig

    features = {
        "input_features": {
            F.STATE: PolicyFeature(FeatureType.STATE, (layout.AGENT_POS.size,)),
            F.ENV_STATE: PolicyFeature(FeatureType.ENV, (layout.ENVIRONMENT_STATE.size,)),
        },
        "output_features": {F.ACTION: PolicyFeature(FeatureType.ACTION, (layout.ACTION_DIM,))},
    }
    out = []
    for ptype in POLICY_TYPES:
        cfg = PreTrainedConfig.get_choice_class(ptype)(device="cpu", **features)
        pre, post = make_pre_post_processors(cfg, dataset_stats=_tensor_stats(stats))
        normalised = pre(_probe(stats))
        for key in (F.STATE, F.ENV_STATE, F.ACTION):
            worst = float(normalised[key].abs().max())
            if not np.isfinite(worst) or worst > MAX_NORMALISED:
                out.append(
                    f"meta/stats.json: {ptype}'s normaliser maps {key} one unit beyond the data to {worst:.3g}"
                )
        for edge in (-1.0, 1.0):
            back = post(torch.full((1, layout.ACTION_DIM), edge))
            if not torch.isfinite(back).all():
                out.append(
                    f"meta/stats.json: {ptype}'s unnormaliser maps the action {edge} to a non-finite value"
                )
    return out


def normaliser_problems(root: Path) -> list[str]:
    """Every normaliser's verdict on ``root``'s ``meta/stats.json`` (empty: none divides by a vanishing spread)."""
    try:
        stats = json.loads((root / "meta" / "stats.json").read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return []  # the format checks report an unreadable stats.json
    if not all(k in stats for k in (F.STATE, F.ENV_STATE, F.ACTION)):
        return []  # not the RP1M layout the policies read
    return policy_normaliser_problems(stats)
