"""Musical metrics of a rollout: RoboPianist's per-step key P/R/F1, sustain P/R/F1, and note-onset metrics.

Per-step metrics [RP-code robopianist/wrappers/evaluation.py; RP-paper §3]: at every control step, precision,
recall and F1 over the 88 keys (``sklearn`` ``average="binary", zero_division=1``: a silent step with no press
scores 1), then the mean over the steps. Sustain is scored the same way on its own and is not part of ``f1``.
Here they are computed for all steps at once with numpy; ``tests/test_metrics.py`` checks them against
robopianist's ``MidiEvaluationWrapper`` on the same rollout.

Note-onset metrics (pianoverse's addition, in the spirit of transcription metrics): a score note is *hit* when
its key goes down within ``±tolerance`` of the note's onset, matched one-to-one per key.
``onset_median_abs_error_ms`` is the median over the hit notes. The env gives both sides in continuous time:

* score onsets are the notes' own start times (after stretch / trim / buffer, as the env plays them), not the
  goal roll's rising edges -- robopianist leaves a one-step gap before a re-struck key, so its rising edge comes
  one control step late, and two notes of one key in consecutive steps would merge into one;
* key-down times come from the key joints at every physics substep (2 ms at robopianist's 500 Hz), with the
  threshold crossing interpolated linearly between substeps (:func:`key_down_events`), not from the 50 ms
  control grid (where the error could only be 0, 25 or 50 ms).

Without them (raw rolls from old traces) both fall back to the rolls' rising edges at ``t * dt``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

ONSET_TOLERANCE_S = 0.05  # ±50 ms, the usual note-onset window of transcription metrics (mir_eval)


def per_step_prf(y_true: np.ndarray, y_pred: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-row binary precision / recall / F1 of (T, K) boolean arrays, sklearn's ``zero_division=1``."""
    y_true = np.asarray(y_true, dtype=bool)
    y_pred = np.asarray(y_pred, dtype=bool)
    if y_true.shape != y_pred.shape:
        raise ValueError(f"y_true {y_true.shape} and y_pred {y_pred.shape} must have the same shape")
    tp = np.sum(y_true & y_pred, axis=-1).astype(np.float64)
    fp = np.sum(~y_true & y_pred, axis=-1).astype(np.float64)
    fn = np.sum(y_true & ~y_pred, axis=-1).astype(np.float64)
    precision = _safe_div(tp, tp + fp)
    recall = _safe_div(tp, tp + fn)
    f1 = _safe_div(2 * tp, 2 * tp + fp + fn)
    return precision, recall, f1


def _safe_div(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    out = np.ones_like(num)
    np.divide(num, den, out=out, where=den > 0)
    return out


def rising_edges(roll: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(steps, keys) of the False->True transitions of a (T, K) roll; step 0 counts if the key starts down."""
    roll = np.asarray(roll, dtype=bool)
    prev = np.zeros_like(roll)
    prev[1:] = roll[:-1]
    steps, keys = np.nonzero(roll & ~prev)
    return steps, keys


def match_onsets(
    score: tuple[np.ndarray, np.ndarray], played: tuple[np.ndarray, np.ndarray], tolerance: float
) -> np.ndarray:
    """One-to-one matches of (times, keys) onsets within ``tolerance``; returns (n, 2) score/played time pairs.

    Per key both lists are sorted in time, and the two-pointer sweep below is a maximum-cardinality matching
    for a symmetric window in 1-D (an earlier score note never needs a later press than a later note does).
    """
    s_times, s_keys = (np.asarray(a) for a in score)
    p_times, p_keys = (np.asarray(a) for a in played)
    pairs: list[tuple[float, float]] = []
    for key in np.intersect1d(s_keys, p_keys):
        s = np.sort(s_times[s_keys == key])
        p = np.sort(p_times[p_keys == key])
        i = j = 0
        while i < len(s) and j < len(p):
            if abs(s[i] - p[j]) <= tolerance + 1e-9:
                pairs.append((s[i], p[j]))
                i += 1
                j += 1
            elif p[j] < s[i]:
                j += 1
            else:
                i += 1
    return np.asarray(pairs, dtype=np.float64).reshape(-1, 2)


def key_down_events(
    qpos: np.ndarray, level: np.ndarray, dt: float, t0: float = 0.0, start_down: np.ndarray | None = None
) -> np.ndarray:
    """(n, 2) [time, key] of every key going down in a (S, K) key-joint trajectory sampled every ``dt`` s.

    A key is down when its joint reaches ``level`` (robopianist: joint max - 0.5 degrees). Row ``s`` of ``qpos``
    is the state at ``t0 + s * dt``; the state just before row 0 is ``start_down`` (default: all up, so a key
    already down at row 0 goes down at ``t0``). The crossing time is interpolated linearly between samples.
    """
    q = np.asarray(qpos, dtype=np.float64)
    down = q >= level
    prev_down = np.zeros(q.shape[1], bool) if start_down is None else np.asarray(start_down, bool)
    before = np.vstack([prev_down[None], down[:-1]])
    steps, keys = np.nonzero(down & ~before)
    times = np.full(len(steps), t0, dtype=np.float64)
    inner = steps > 0
    s, k = steps[inner], keys[inner]
    q0, q1 = q[s - 1, k], q[s, k]
    lv = np.broadcast_to(level, q.shape[1:])[k]
    frac = np.clip((lv - q0) / np.maximum(q1 - q0, 1e-12), 0.0, 1.0)
    times[inner] = t0 + (s - 1 + frac) * dt
    return np.stack([times, keys.astype(np.float64)], axis=1).reshape(-1, 2)


def onset_metrics(
    goal_keys: np.ndarray,
    activation: np.ndarray,
    dt: float,
    tolerance: float = ONSET_TOLERANCE_S,
    score_onsets: np.ndarray | None = None,
    key_downs: np.ndarray | None = None,
) -> dict[str, float]:
    """Note-level precision / recall / F1 and median |onset error| (ms).

    ``score_onsets`` / ``key_downs``: (n, 2) [time s, key] from the env (see module doc); score notes after the
    last recorded step are left out. Without them, the rising edges of the (T, 88) goal / activation rolls.
    """
    n_steps = len(np.asarray(goal_keys))
    if score_onsets is not None:
        so = np.asarray(score_onsets, dtype=np.float64).reshape(-1, 2)
        so = so[np.floor(so[:, 0] / dt + 1e-9) < n_steps]
        gt, gk = so[:, 0], so[:, 1].astype(int)
    else:
        gs, gk = rising_edges(goal_keys)
        gt = gs * dt
    if key_downs is not None:
        kd = np.asarray(key_downs, dtype=np.float64).reshape(-1, 2)
        pt, pk = kd[:, 0], kd[:, 1].astype(int)
    else:
        ps, pk = rising_edges(activation)
        pt = ps * dt
    pairs = match_onsets((gt, gk), (pt, pk), tolerance)
    n_hit, n_score, n_played = len(pairs), len(gt), len(pt)
    precision = n_hit / n_played if n_played else 1.0
    recall = n_hit / n_score if n_score else 1.0
    f1 = 2 * n_hit / (n_score + n_played) if (n_score + n_played) else 1.0
    err = float(np.median(np.abs(pairs[:, 1] - pairs[:, 0])) * 1000) if n_hit else float("nan")
    return {
        "onset_precision": float(precision),
        "onset_recall": float(recall),
        "onset_f1": float(f1),
        "onset_median_abs_error_ms": err,
        "n_score_notes": float(n_score),
        "n_played_notes": float(n_played),
    }


def episode_metrics(
    goal_keys: np.ndarray,
    activation: np.ndarray,
    goal_sustain: np.ndarray,
    sustain_activation: np.ndarray,
    dt: float,
    onset_tolerance: float = ONSET_TOLERANCE_S,
    score_onsets: np.ndarray | None = None,
    key_downs: np.ndarray | None = None,
) -> dict[str, float]:
    """All metrics of one episode from its per-step rolls (T, 88) and sustain vectors (T,), and the onsets."""
    p, r, f = per_step_prf(goal_keys, activation)
    sp, sr, sf = per_step_prf(np.reshape(goal_sustain, (-1, 1)), np.reshape(sustain_activation, (-1, 1)))
    out = {
        "precision": float(p.mean()) if p.size else float("nan"),
        "recall": float(r.mean()) if r.size else float("nan"),
        "f1": float(f.mean()) if f.size else float("nan"),
        "sustain_precision": float(sp.mean()) if sp.size else float("nan"),
        "sustain_recall": float(sr.mean()) if sr.size else float("nan"),
        "sustain_f1": float(sf.mean()) if sf.size else float("nan"),
        "n_steps": float(len(p)),
    }
    out.update(onset_metrics(goal_keys, activation, dt, onset_tolerance, score_onsets, key_downs))
    return out


@dataclass
class RolloutRecorder:
    """Accumulates what one episode played and what the score asked for, step by step.

    Feed it the env's ``info`` (:meth:`add_info`) or the raw arrays (:meth:`add`); :meth:`compute` returns the
    metrics dict of :func:`episode_metrics`. Used by the env itself (for ``is_success``), eval and specialists.
    ``score_onsets`` (set by the env at reset) and the key-down events of each step's info give the onsets.
    """

    dt: float = 0.05
    onset_tolerance: float = ONSET_TOLERANCE_S
    _goal: list[np.ndarray] = field(default_factory=list)
    _act: list[np.ndarray] = field(default_factory=list)
    _goal_sus: list[float] = field(default_factory=list)
    _act_sus: list[float] = field(default_factory=list)
    score_onsets: np.ndarray | None = None
    _downs: list[np.ndarray] | None = None

    def add(
        self,
        goal_keys,
        activation,
        goal_sustain: float = 0.0,
        sustain_activation: float = 0.0,
        key_downs: np.ndarray | None = None,
    ) -> None:
        if key_downs is not None:
            if self._downs is None:
                self._downs = []
            self._downs.append(np.asarray(key_downs, np.float64).reshape(-1, 2))
        self._goal.append(np.asarray(goal_keys, dtype=bool).reshape(-1))
        self._act.append(np.asarray(activation, dtype=bool).reshape(-1))
        self._goal_sus.append(float(np.asarray(goal_sustain).reshape(-1)[0]))
        self._act_sus.append(float(np.asarray(sustain_activation).reshape(-1)[0]))

    def add_info(self, info: dict) -> None:
        """Record one step from a :class:`pianoverse.env.gym_env.PianoEnv` ``info`` dict."""
        self.add(info["goal_keys"], info["key_activation"], info["goal_sustain"], info["sustain_activation"],
                 info.get("key_downs"))  # fmt: skip

    def reset(self, score_onsets: np.ndarray | None = None) -> None:
        self._goal, self._act, self._goal_sus, self._act_sus = [], [], [], []
        self.score_onsets, self._downs = score_onsets, None

    def key_downs(self) -> np.ndarray | None:
        """(n, 2) [time, key] of the key-down events recorded so far (None when no step carried them)."""
        return None if self._downs is None else np.concatenate(self._downs).reshape(-1, 2)

    def __len__(self) -> int:
        return len(self._goal)

    def arrays(self) -> dict[str, np.ndarray]:
        n = len(self)
        return {
            "goal_keys": np.array(self._goal, dtype=bool).reshape(n, -1),
            "key_activation": np.array(self._act, dtype=bool).reshape(n, -1),
            "goal_sustain": np.array(self._goal_sus, dtype=bool),
            "sustain_activation": np.array(self._act_sus, dtype=bool),
        }

    def compute(self) -> dict[str, float]:
        a = self.arrays()
        return episode_metrics(
            a["goal_keys"],
            a["key_activation"],
            a["goal_sustain"],
            a["sustain_activation"],
            self.dt,
            self.onset_tolerance,
            self.score_onsets,
            self.key_downs(),
        )
