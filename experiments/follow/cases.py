"""The follow study's harder cases: a player who restarts a phrase or skips ahead, and the accompanist on held-out
segments against the same controller with the score's own timing (imported by ``follow.py``).

* Jumps (``pianoverse.follow.synthetic``, ``SyntheticConfig.jump``): the player breaks off at an onset in the
  middle of the piece, pauses 0.4 s past the next onset, and goes on 2-5 s of score earlier (``restart``) or
  later (``skip``). Recovery: seconds from the restart to the first of five score notes in a row within 100 ms
  (``pianoverse.follow.evaluate.recovery_s``); a follower that never gets there counts as not recovered.
  Each follower with and without its jump handling (``recover``), in the same run.
* Held-out accompanist: the IK accompanying synthetic performances of held-out (``ood``) segments' right hands,
  against the IK playing the left hand with the score's own timing (``pianoverse.accompany.baseline``, the
  mean over start offsets one step apart: the IK's playing changes with where its hands are when the notes come).
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

JUMP_KINDS = ("restart", "skip")
HELD_OUT = (
    "seg-439fcbb85d7d",
    "seg-24d5fea830a2",
    "seg-f6db3a516e41",
    "seg-ed8318c98aa6",
    "seg-95df080f9ae6",
)
RECOVERY_GOAL_S = 2.0


def jump_solos(solos: list) -> list:
    """The solo parts long enough to break off in the middle and go on for a while."""
    from pianoverse.follow.synthetic import MIN_NOTES_AFTER_JUMP

    return [c for c in solos if len(c[2].onsets) >= 2 * MIN_NOTES_AFTER_JUMP]


def _recovery(perf, est) -> tuple[float, np.ndarray]:
    from pianoverse.follow.evaluate import recovery_s

    err = perf.errors(np.array([e.score_s for e in est]))
    notes = np.array(perf.kinds) == "note"
    t = np.array([e.perf_s for e in perf.events])
    return recovery_s(err[notes], t[notes], perf.restart_s), err


def bench_jumps(solos: list, methods: list[str], seeds: int) -> list[dict]:
    """Per jump kind, method and ``recover``: recovery times and the alignment error over whole performances."""
    from pianoverse.follow.evaluate import error_stats
    from pianoverse.follow.followers import make_follower
    from pianoverse.follow.synthetic import SyntheticConfig, synthesize

    rows = []
    for kind in JUMP_KINDS:
        perfs = [(solo, synthesize(solo, seed, SyntheticConfig(jump=kind))) for _, _, solo, _ in solos
                 for seed in range(seeds)]  # fmt: skip
        for method in methods:
            for recover in (False, True):
                rec, errs = [], []
                for solo, perf in perfs:
                    r, e = _recovery(perf, make_follower(method, solo, recover=recover).follow(perf.events))
                    rec.append(r)
                    errs.append(e)
                rec_a = np.sort(np.array(rec))
                p90 = rec_a[
                    int(np.ceil(0.9 * len(rec_a))) - 1
                ]  # nearest rank: inf when a tenth never recover
                rows.append({
                    **error_stats(np.concatenate(errs)),
                    "jump": kind, "method": method if recover else f"{method} (no jump handling)",
                    "recovery_median_s": float(np.median(rec_a)), "recovery_p90_s": float(p90),
                    "within_goal_pct": float(100 * np.mean(rec_a <= RECOVERY_GOAL_S)),
                    "never_pct": float(100 * np.mean(~np.isfinite(rec_a))), "performances": len(rec_a),
                })  # fmt: skip
    return rows


def bench_jump_accompanist(solos: list, seeds: int, method: str) -> list[dict]:
    """The oracle accompanist over whole performances with and without jumps: its share of notes within 100 ms
    of where they belong (pass by pass), with the follower's jump handling on and off."""
    from pianoverse.accompany.metrics import Targets
    from pianoverse.accompany.run import run_accompany
    from pianoverse.accompany.session import EventSource
    from pianoverse.follow.synthetic import SyntheticConfig, synthesize

    rows = []
    for kind in ("none", *JUMP_KINDS):
        for recover in (False, True):
            within, f1 = [], []
            for sc, hand, solo, part in solos:
                if not part.notes:
                    continue
                for seed in range(seeds):
                    perf = synthesize(solo, seed, SyntheticConfig(jump=kind))
                    targets = Targets.of(*perf.targets(part))
                    with tempfile.TemporaryDirectory() as tmp:
                        m = run_accompany(sc, hand, EventSource(perf.events), Path(tmp), policy="oracle",
                                          method=method, targets=targets, recover=recover, seed=seed).metrics  # fmt: skip
                    within.append(m["within_100ms_pct"])
                    f1.append(m["key_press_f1"])
            rows.append({"jump": kind, "follower": method if recover else f"{method} (no jump handling)",
                         "within_100ms_pct": float(np.mean(within)), "key_press_f1": float(np.mean(f1)),
                         "runs": len(f1)})  # fmt: skip
    return rows


def _accompany_runs(sc, seeds: int, method: str) -> list[dict]:
    from pianoverse.accompany.run import run_accompany
    from pianoverse.accompany.session import EventSource
    from pianoverse.follow.synthetic import synthesize

    out = []
    for seed in range(seeds):
        perf = synthesize(sc.part("rh"), seed)
        with tempfile.TemporaryDirectory() as tmp:
            out.append(run_accompany(sc, "rh", EventSource(perf.events), Path(tmp), policy="ik", method=method,
                                     perf_time=perf.perf_time, seed=seed).metrics)  # fmt: skip
    return out


def bench_held_out(segments: list[str], seeds: int, offsets: tuple[int, ...], method: str) -> list[dict]:
    """Per held-out segment (right hand solo): the IK accompanying synthetic performances against the IK on the
    left hand with the score's own timing; the last row is the mean."""
    from pianoverse.accompany.baseline import score_timed
    from pianoverse.follow.io import load_score

    rows = []
    for seg in segments:
        sc = load_score(seg)
        part = sc.part("lh")
        t0 = time.perf_counter()
        base = score_timed(part, "ik", offsets)
        acc = _accompany_runs(sc, seeds, method)
        row = {"segment": seg, "notes": len(part.notes)}
        for key in ("key_press_f1", "within_50ms_pct", "within_100ms_pct"):
            row[f"base_{key}"] = base[key]
            row[f"acc_{key}"] = float(np.mean([m[key] for m in acc]))
        row["base_f1_range"] = f"{base['key_press_f1_min']:.2f}-{base['key_press_f1_max']:.2f}"
        row["acc_f1_range"] = (
            f"{min(m['key_press_f1'] for m in acc):.2f}-{max(m['key_press_f1'] for m in acc):.2f}"
        )
        rows.append(row)
        print(f"  held-out {seg}: score-timed F1 {base['key_press_f1']:.3f}, accompanist {row['acc_key_press_f1']:.3f} "
              f"({time.perf_counter() - t0:.0f} s)", file=sys.stderr, flush=True)  # fmt: skip
    mean = {
        "segment": "mean",
        "notes": int(sum(r["notes"] for r in rows)),
        "base_f1_range": "",
        "acc_f1_range": "",
    }
    for key in rows[0]:
        if key.startswith(("base_", "acc_")) and not key.endswith("range"):
            mean[key] = float(np.mean([r[key] for r in rows]))
    return [*rows, mean]
