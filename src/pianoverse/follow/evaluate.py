"""Alignment and asynchrony statistics, and the offline reference alignment of a real performance.

An error is measured in performance seconds: how far (in the performer's time) the reported score position is
from the true one, ``|perf(score_est) - perf(score_true)|`` through the true tempo map, so a number here reads
like ACCompanion's asynchrony (docs/references.md).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pianoverse.follow.followers import Estimate
from pianoverse.follow.io import NoteEvent
from pianoverse.follow.score import Score


def error_stats(errors_s: Sequence[float] | np.ndarray, prefix: str = "") -> dict[str, float]:
    """median / mean / p90 of |error| in ms and the % within 50 and 100 ms (NaN when empty)."""
    e = np.abs(np.asarray(errors_s, dtype=np.float64)) * 1000.0
    if e.size == 0:
        nan = float("nan")
        return {
            f"{prefix}{k}": nan
            for k in ("median_ms", "mean_ms", "p90_ms", "within_50ms_pct", "within_100ms_pct")
        } | {f"{prefix}n": 0}
    return {
        f"{prefix}median_ms": float(np.median(e)),
        f"{prefix}mean_ms": float(np.mean(e)),
        f"{prefix}p90_ms": float(np.percentile(e, 90)),
        f"{prefix}within_50ms_pct": float(np.mean(e <= 50.0) * 100),
        f"{prefix}within_100ms_pct": float(np.mean(e <= 100.0) * 100),
        f"{prefix}n": int(e.size),
    }


def alignment_errors(estimates: Sequence[Estimate], truth_score_s: np.ndarray, perf_time) -> np.ndarray:
    """Per-note error (s, performance time) of ``estimates`` against the true score times."""
    est = np.array([e.score_s for e in estimates])
    return np.asarray(perf_time(est)) - np.asarray(perf_time(np.asarray(truth_score_s)))


def reference_map(score: Score, events: Sequence[NoteEvent]) -> tuple[np.ndarray, np.ndarray]:
    """An offline score -> performance time map of a real performance, from parangonar's note matching.

    ``AutomaticNoteMatcher`` sees the whole performance (not causal): it is the yardstick "where the
    accompaniment belongs" when no ground truth exists. Returns (score times, performance times) of the matched
    onsets, first match per onset, made monotone.
    """
    from pianoverse.follow._partitura import parangonar
    from pianoverse.follow.followers import _score_note_array

    pa = parangonar()
    sna = _score_note_array(score)
    pna = np.array(
        [
            (e.perf_s, max((e.offset_s or e.perf_s + 0.1) - e.perf_s, 0.01), e.pitch, e.velocity, f"p{k}")
            for k, e in enumerate(events)
        ],
        dtype=[
            ("onset_sec", "f4"),
            ("duration_sec", "f4"),
            ("pitch", "i4"),
            ("velocity", "i4"),
            ("id", "U16"),
        ],
    )
    alignment = pa.AutomaticNoteMatcher()(sna, pna)
    s_on = {r["id"]: float(r["onset_beat"]) for r in sna}
    p_on = {r["id"]: float(r["onset_sec"]) for r in pna}
    pairs: dict[float, float] = {}
    for a in alignment:
        if a["label"] == "match":
            s, p = s_on[a["score_id"]], p_on[a["performance_id"]]
            pairs[s] = min(p, pairs.get(s, np.inf))
    if len(pairs) < 2:
        raise ValueError(
            f"{score.name}: the performance matches fewer than two score onsets; is it the right score?"
        )
    s = np.array(sorted(pairs))
    p = np.maximum.accumulate(np.array([pairs[x] for x in s]))
    return s, p


RECOVERY_RUN = 5  # notes in a row within RECOVERY_TOLERANCE_S: the follower has found the player again
RECOVERY_TOLERANCE_S = 0.1


def recovery_s(errors_s: np.ndarray, perf_s: np.ndarray, restart_s: float, run: int = RECOVERY_RUN) -> float:
    """Seconds from ``restart_s`` (the player starts again after a jump) to the first of ``run`` notes in a row
    with ``|error| <= RECOVERY_TOLERANCE_S``; inf if that never happens. Pass the score's notes only: an extra
    note's true position is interpolated, not played."""
    err, t = np.abs(np.asarray(errors_s)), np.asarray(perf_s)
    after = np.flatnonzero(t >= restart_s - 1e-9)
    ok = err[after] <= RECOVERY_TOLERANCE_S
    for i in range(len(after) - run + 1):
        if ok[i : i + run].all():
            return float(t[after[i]] - restart_s)
    return float("inf")
