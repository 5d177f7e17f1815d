"""Per-episode feature statistics: lerobot's ``RunningQuantileStats`` on one batch, without its Python loop.

``LeRobotDataset.save_episode`` spends most of its time in the per-dimension histogram loop of
``compute_stats.RunningQuantileStats``. :func:`episode_stats` gives the same statistics from a vectorised
twin of that code (same bin edges, same interpolation, bit-identical on float32 data; tested against
lerobot's).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

# RunningQuantileStats constants [lerobot/datasets/compute_stats.py:27-40]
NUM_QUANTILE_BINS = 5000
EDGE_PADDING = 1e-10
DEFAULT_QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)


class _SortedRows:
    """Per-dimension sorted values answering "how many are < x[d]" for every dimension d at once."""

    def __init__(self, batch: np.ndarray):
        self.rows = np.sort(batch.T, axis=1)  # (D, n), each row sorted

    def column(self, m: int) -> np.ndarray:
        return self.rows[:, m]

    def count_less(self, x: np.ndarray) -> np.ndarray:
        return (self.rows < x.astype(self.rows.dtype)[:, None]).sum(axis=1)


class _Edges:
    """Bin edges ``np.linspace(min - 1e-10, max + 1e-10, NB + 1)`` per dimension, evaluated on demand.

    Reproduces numpy's linspace arithmetic element by element (``j * step + start``, or
    ``j / div * delta + start`` when the step is 0, last edge = stop), so edges are bit-identical.
    """

    def __init__(self, mn: np.ndarray, mx: np.ndarray):
        self.start = mn - EDGE_PADDING
        self.stop = mx + EDGE_PADDING
        self.dtype = np.result_type(self.start, self.stop, float(NUM_QUANTILE_BINS + 1))
        self.start = self.start.astype(self.dtype)
        self.stop = self.stop.astype(self.dtype)
        self.delta = self.stop - self.start
        self.step = self.delta / NUM_QUANTILE_BINS
        self.zero = self.step == 0

    def __call__(self, j: np.ndarray) -> np.ndarray:
        jf = j.astype(self.dtype)
        y = np.where(self.zero, (jf / NUM_QUANTILE_BINS) * self.delta, jf * self.step) + self.start
        return np.where(j == NUM_QUANTILE_BINS, self.stop, y).astype(self.dtype)

    def first_greater(self, v: np.ndarray) -> np.ndarray:
        """``np.searchsorted(edges, v, side="right")`` per row: arithmetic guess, then exact correction."""
        with np.errstate(divide="ignore", invalid="ignore"):
            guess = np.floor((v.astype(np.float64) - self.start) / self.step) + 1
        guess = np.where(self.zero | ~np.isfinite(guess), NUM_QUANTILE_BINS + 1, guess)
        j = np.clip(guess, 0, NUM_QUANTILE_BINS + 1).astype(np.int64)
        while True:  # edges[j-1] must be <= v
            bad = (j > 0) & (self(np.maximum(j - 1, 0)) > v)
            if not bad.any():
                break
            j -= bad
        while True:  # edges[j] must be > v
            bad = (j <= NUM_QUANTILE_BINS) & (self(np.minimum(j, NUM_QUANTILE_BINS)) <= v)
            if not bad.any():
                return j
            j += bad


def _single_batch_stats(batch: np.ndarray, quantiles: Sequence[float]) -> dict[str, np.ndarray]:
    """``RunningQuantileStats().update(batch); get_statistics()`` for one (n, D) batch, n >= 2."""
    batch = batch.astype(np.result_type(batch.dtype, np.float32), copy=False)
    n = batch.shape[0]
    mean = np.mean(batch, axis=0)
    mean_sq = np.mean(batch**2, axis=0)
    mn = np.min(batch, axis=0)
    mx = np.max(batch, axis=0)
    std = np.sqrt(np.maximum(0, mean_sq - mean**2))
    stats = {"min": mn.copy(), "max": mx.copy(), "mean": mean.copy(), "std": std, "count": np.array([n])}

    edges = _Edges(mn, mx)
    sorted_rows = _SortedRows(batch)
    last = NUM_QUANTILE_BINS - 1
    for q in quantiles:
        target = q * n
        m = max(int(np.ceil(target)) - 1, 0)
        v = sorted_rows.column(m)
        # idx = first bin whose cumulative count reaches target (np.searchsorted(cumsum, target))
        idx = np.minimum(edges.first_greater(v), NUM_QUANTILE_BINS) - 1
        idx = np.clip(idx, 0, last)
        e_lo = edges(idx)
        e_hi = edges(idx + 1)
        count_before = sorted_rows.count_less(e_lo).astype(np.float64)
        count_upto = np.where(idx < last, sorted_rows.count_less(e_hi), n).astype(np.float64)
        count_in_bin = count_upto - count_before
        with np.errstate(divide="ignore", invalid="ignore"):
            fraction = (target - count_before) / count_in_bin
        value = e_lo + fraction * (e_hi - e_lo)
        value = np.where(count_in_bin == 0, e_lo.astype(np.float64), value)
        value = np.where(idx == 0, e_lo.astype(np.float64), value)
        stats[f"q{int(q * 100):02d}"] = np.asarray(value, np.float64)
    return stats


def episode_stats(episode: Mapping[str, np.ndarray], features: Mapping[str, dict]) -> dict[str, dict]:
    """``lerobot.datasets.compute_stats.compute_episode_stats`` for numeric features, vectorised.

    Reuses lerobot's reshaping helpers; only the histogram/quantile loop is replaced.
    """
    from lerobot.datasets import compute_stats as cs

    out: dict[str, dict] = {}
    for key, data in episode.items():
        if features[key]["dtype"] in {"string", "language", "image", "video"}:
            if features[key]["dtype"] in {"image", "video"}:
                raise ValueError(
                    f"feature {key!r}: image/video features are not supported by the batched writer"
                )
            continue
        keepdims = data.ndim == 1
        reshaped, sample_count = cs._prepare_array_for_stats(data, 0)
        if reshaped.shape[0] < 2:
            out[key] = cs.get_feature_stats(
                data, axis=0, keepdims=keepdims, quantile_list=list(DEFAULT_QUANTILES)
            )
            continue
        stats = _single_batch_stats(reshaped, DEFAULT_QUANTILES)
        stats["count"] = np.array([sample_count])
        out[key] = cs._reshape_stats_by_axis(stats, 0, keepdims, data.shape)
    return out
