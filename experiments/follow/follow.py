"""Score following and accompaniment benchmark: offline, seeded, synthetic ground truth.

    python experiments/follow/follow.py                 # follower + tempo models + accompanist (oracle, ik)
    python experiments/follow/follow.py --seeds 5 --players oracle --out runs/bench_follow.json

Pieces: robopianist's two-hand catalogue segments (Nocturne, Twinkle, scales, chord progression) plus the first
27.5 s (one RP1M episode) of music21-corpus keyboard scores read through the MusicXML path (Bach WTC I prelude,
Joplin, Mozart K545, C. Schumann, Beach, C. P. E. Bach); ``--segments`` adds catalogue segment ids. Each hand
in turn is the solo. Each synthetic performance (``pianoverse.follow.synthetic``): a smooth random tempo curve
within ±30%, onset jitter σ = 20 ms, chords spread over up to 30 ms, 5% missed, 5% extra, 2% wrong-pitch notes.

* Follower: |alignment error| over every performed note (extra and wrong ones included), in performance ms
  (``pianoverse.follow.evaluate``); the plain note OLTW is the baseline measured in the same run, ACCompanion's
  published figure (60 ms median, 87% within 100 ms, on its own private data) is printed beside it.
* Tempo models: the error of predicting each performed note's onset from the anchors before it (the
  accompanist's job; ACCompanion reports 23 ms RMSE at best, on its data).
* Accompanist: asynchrony of the played accompaniment onsets against where they belong (the true tempo map),
  with the oracle (plays the schedule exactly: following + scheduling error only) and the IK controller in the
  MuJoCo env (adds the playing error).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

MUSIC21_FILES = (
    "bach/bwv846.mxl",
    "joplin/maple_leaf_rag.mxl",
    "mozart/k545/movement1_exposition.mxl",
    "schumann_clara/polonaise_op1n1.mxl",
    "beach/prayer_of_a_tired_child.musicxml",
    "cpebach/h186.mxl",
)
ROBOPIANIST_SEGMENTS = (
    "seg-bc67734a3af5",  # Nocturne
    "seg-c22d71743e2d",
    "seg-e601d6377f0d",
    "seg-66a8e272c393",
    "seg-2958ea084375",
)
WINDOW_S = 27.5
MIN_SOLO_NOTES = 8


def load_pieces(extra: list[str]):
    import music21

    from pianoverse.follow.io import load_score
    from pianoverse.follow.score import Score

    root = Path(music21.__file__).parent / "corpus"
    pieces = [load_score(s) for s in ROBOPIANIST_SEGMENTS + tuple(extra)]
    for rel in MUSIC21_FILES:
        sc = load_score(root / rel)
        keep = [i for i, n in enumerate(sc.notes) if n.onset_s < WINDOW_S]
        pieces.append(Score(f"music21:{rel}", [sc.notes[i] for i in keep], [sc.hands[i] for i in keep]))
    return pieces


def solos(pieces):
    for sc in pieces:
        for hand in ("rh", "lh"):
            solo = sc.part(hand)
            other = sc.part("lh" if hand == "rh" else "rh")
            if len(solo.notes) >= MIN_SOLO_NOTES:
                yield sc, hand, solo, other


def bench_followers(pieces, methods, seeds) -> list[dict]:
    from pianoverse.follow.evaluate import alignment_errors, error_stats
    from pianoverse.follow.followers import make_follower
    from pianoverse.follow.synthetic import synthesize

    rows = []
    for method in methods:
        errs, kinds, t_total, n_total = [], [], 0.0, 0
        for _, _, solo, _ in solos(pieces):
            follower = make_follower(method, solo)
            for seed in range(seeds):
                perf = synthesize(solo, seed)
                t0 = time.perf_counter()
                est = follower.follow(perf.events)
                t_total += time.perf_counter() - t0
                n_total += len(est)
                errs.append(alignment_errors(est, perf.truth_score_s, perf.perf_time))
                kinds += perf.kinds
        e, k = np.concatenate(errs), np.array(kinds)
        row = {"method": method, **error_stats(e)}
        row["notes_only_within_100ms_pct"] = error_stats(e[k == "note"])["within_100ms_pct"]
        row["ms_per_note"] = 1000 * t_total / max(n_total, 1)
        rows.append(row)
    return rows


def bench_tempo_models(pieces, seeds, method: str) -> list[dict]:
    from pianoverse.follow.followers import make_follower
    from pianoverse.follow.synthetic import synthesize
    from pianoverse.follow.tempo import TEMPO_MODELS

    rows = []
    for model in TEMPO_MODELS:
        errs = []
        for _, _, solo, _ in solos(pieces):
            follower = make_follower(method, solo, model)
            for seed in range(seeds):
                perf = synthesize(solo, seed)
                follower.reset()
                seen: set[float] = set()
                for ev, truth, kind in zip(perf.events, perf.truth_score_s, perf.kinds, strict=True):
                    if kind == "note" and truth not in seen and follower.tempo.n_anchors:
                        errs.append(float(follower.tempo.predict(truth)) - ev.perf_s)
                    seen.add(truth)
                    follower.update(ev)
        e = np.asarray(errs)
        rows.append(
            {
                "tempo_model": model,
                "rmse_ms": float(np.sqrt(np.mean(e**2)) * 1000),
                "median_abs_ms": float(np.median(np.abs(e)) * 1000),
                "n": len(e),
            }
        )
    return rows


def bench_accompanist(
    pieces, players, seeds, method, tempo_models, max_pieces: int, lead_steps: int
) -> list[dict]:
    import tempfile

    from pianoverse.accompany.run import run_accompany
    from pianoverse.accompany.session import EventSource
    from pianoverse.follow.evaluate import error_stats
    from pianoverse.follow.synthetic import synthesize

    rows = []
    cases = [c for c in solos(pieces) if len(c[3].notes) >= MIN_SOLO_NOTES][:max_pieces]
    for player in players:
        for model in tempo_models if player == "oracle" else tempo_models[:1]:
            asyn, f1, matched, total, t_total = [], [], 0, 0, 0.0
            for sc, hand, solo, _ in cases:
                for seed in range(seeds):
                    perf = synthesize(solo, seed)
                    t0 = time.perf_counter()
                    with tempfile.TemporaryDirectory() as tmp:
                        run = run_accompany(
                            sc,
                            hand,
                            EventSource(perf.events),
                            Path(tmp),
                            policy=player,
                            method=method,
                            tempo_model=model,
                            perf_time=perf.perf_time,
                            seed=seed,
                            lead_steps=lead_steps,
                        )
                    t_total += time.perf_counter() - t0
                    asyn.append(run.asynchrony_s)
                    f1.append(run.metrics["key_press_f1"])
                    matched += run.metrics["n_matched"]
                    total += run.metrics["n_accompaniment_notes"]
                    print(
                        f"  {player} {model} {sc.name} solo={hand} seed={seed}: "
                        f"median {run.metrics['asynchrony_median_ms']:.1f} ms, F1 {run.metrics['key_press_f1']:.3f}",
                        file=sys.stderr,
                        flush=True,
                    )
            st = error_stats(np.concatenate(asyn))
            rows.append(
                {
                    "player": player,
                    "tempo_model": model,
                    **st,
                    "matched_pct": 100 * matched / max(total, 1),
                    "key_press_f1": float(np.mean(f1)),
                    "runs": len(f1),
                    "s_per_run": t_total / max(len(f1), 1),
                }
            )
    return rows


def load_external():
    """parangonar's bundled aligned performance (Mozart K.265 Var. 1 match file): score, events, true map."""
    from pianoverse.follow._partitura import parangonar, partitura
    from pianoverse.follow.io import NoteEvent
    from pianoverse.follow.score import Score
    from pianoverse.music.notes import LEFT, RIGHT, Note

    pt, pa = partitura(), parangonar()
    perf, alignment, score = pt.load_match(pa.EXAMPLE, create_score=True)
    sna, pna = score.note_array(include_staff=True), perf.note_array()
    spq = 0.5  # score seconds per quarter: 120 qpm (the file's performance takes 23 s for 47 quarters)
    notes = [
        Note(
            int(n["pitch"]),
            float(n["onset_quarter"]) * spq,
            float(n["onset_quarter"] + n["duration_quarter"]) * spq,
        )
        for n in sna
    ]
    hands = [RIGHT if int(n["staff"]) == 1 else LEFT for n in sna]
    sc = Score("parangonar:mozart_k265_var1.match", notes, hands)
    s_on = {n["id"]: float(n["onset_quarter"]) * spq for n in sna}
    p_row = {n["id"]: n for n in pna}
    pairs = [
        (s_on[a["score_id"]], float(p_row[a["performance_id"]]["onset_sec"]), a["performance_id"])
        for a in alignment
        if a["label"] == "match"
    ]
    by_onset: dict[float, list[float]] = {}
    for s_, p_, _ in pairs:
        by_onset.setdefault(s_, []).append(p_)
    ms = np.array(sorted(by_onset))
    mp = np.maximum.accumulate(np.array([min(by_onset[x]) for x in ms]))
    truth_of = {pid: s_ for s_, _, pid in pairs}
    order = np.argsort(pna["onset_sec"], kind="stable")
    events = [
        NoteEvent(
            float(pna[i]["onset_sec"]),
            int(pna[i]["pitch"]),
            int(pna[i]["velocity"]),
            float(pna[i]["onset_sec"] + pna[i]["duration_sec"]),
        )
        for i in order
    ]
    truth = np.array(
        [truth_of.get(pna[i]["id"], float(np.interp(pna[i]["onset_sec"], mp, ms))) for i in order]
    )
    return sc, events, truth, ms, mp


def bench_external(methods) -> list[dict]:
    from pianoverse.accompany.run import linear_map
    from pianoverse.follow.evaluate import alignment_errors, error_stats
    from pianoverse.follow.followers import make_follower

    sc, events, truth, ms, mp = load_external()
    times = sc.onset_times
    truth = times[np.searchsorted(times, truth + 1e-9, side="right") - 1]  # the onset group a note belongs to
    perf_time = linear_map(ms, mp)
    rows = []
    for method in methods:
        est = make_follower(method, sc).follow(events)
        rows.append({"method": method, **error_stats(alignment_errors(est, truth, perf_time))})
    return rows


def table(rows: list[dict], cols: list[tuple[str, str, str]]) -> str:
    head = "| " + " | ".join(c[1] for c in cols) + " |"
    sep = "|" + "|".join("---" for _ in cols) + "|"
    body = [
        "| "
        + " | ".join(format(r[c[0]], c[2]) if isinstance(r[c[0]], float) else str(r[c[0]]) for c in cols)
        + " |"
        for r in rows
    ]
    return "\n".join([head, sep, *body])


# The alignment-error columns both the follower table and the external check print.
ERROR_COLUMNS = [
    ("method", "method", ""),
    ("median_ms", "median", ".1f"),
    ("p90_ms", "p90", ".1f"),
    ("mean_ms", "mean", ".1f"),
    ("within_50ms_pct", "% ≤50 ms", ".1f"),
    ("within_100ms_pct", "% ≤100 ms", ".1f"),
]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=3, help="synthetic performances per solo part")
    ap.add_argument("--methods", default="oltw,toltw,hmm")
    ap.add_argument("--method", default="hmm", help="the follower the accompanist uses")
    ap.add_argument(
        "--players", default="oracle,ik", help="accompanist players (oracle, ik, or eval policies)"
    )
    ap.add_argument(
        "--tempo-models", default="moving-average,reactive,linear", help="first one is used for env players"
    )
    ap.add_argument("--acc-pieces", type=int, default=6, help="solo parts the accompanist plays with")
    ap.add_argument("--acc-seeds", type=int, default=1)
    ap.add_argument("--lead-steps", type=int, default=0)
    ap.add_argument("--segments", default="", help="extra catalogue segment ids, comma-separated")
    ap.add_argument("--out", type=Path, default=None, help="also write the rows as JSON here")
    args = ap.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    pieces = load_pieces([s for s in args.segments.split(",") if s])
    n_solos = sum(1 for _ in solos(pieces))
    load = os.getloadavg()
    print(
        f"{len(pieces)} pieces, {n_solos} solo parts, {args.seeds} seeds; load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}"
    )

    follow_rows = print_followers(pieces, args.methods.split(","), args.seeds)
    ext_rows = print_external(args.methods.split(","))
    tempo_rows = print_tempo_models(pieces, args.seeds, args.method)
    acc_rows = []
    players = [p for p in args.players.split(",") if p]
    if players:
        acc_rows = print_accompanist(pieces, players, args)
    load = os.getloadavg()
    print(f"\nload average at the end: {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}")
    if args.out:
        from pianoverse.atomic import atomic_write_json

        atomic_write_json(
            args.out,
            {"follower": follow_rows, "external": ext_rows, "tempo": tempo_rows, "accompanist": acc_rows},
        )


def print_followers(pieces: list, methods: list[str], seeds: int) -> list[dict]:
    """The follower table (each method, plus ACCompanion's published figure beside it); returns its rows."""
    follow_rows = bench_followers(pieces, methods, seeds)
    follow_rows.append(
        {
            "method": "ACCompanion OLTW (published, own data)",
            "median_ms": 60.0,
            "p90_ms": float("nan"),
            "mean_ms": float("nan"),
            "within_50ms_pct": float("nan"),
            "within_100ms_pct": 87.0,
            "notes_only_within_100ms_pct": float("nan"),
            "n": "-",
            "ms_per_note": float("nan"),
        }
    )
    print("\n## Follower: |alignment error| (performance ms), every performed note\n")
    print(
        table(
            follow_rows,
            [
                *ERROR_COLUMNS,
                ("notes_only_within_100ms_pct", "% ≤100 ms (score notes only)", ".1f"),
                ("n", "notes", ""),
                ("ms_per_note", "ms / note", ".2f"),
            ],
        )
    )
    return follow_rows


def print_external(methods: list[str]) -> list[dict]:
    """The external check on parangonar's bundled aligned performance; returns its rows."""
    ext_rows = bench_external(methods)
    print("\n## External check: parangonar's bundled aligned performance (Mozart K.265 Var. 1), both hands\n")
    print(
        table(
            ext_rows,
            [
                *ERROR_COLUMNS,
                ("n", "notes", ""),
            ],
        )
    )
    return ext_rows


def print_tempo_models(pieces: list, seeds: int, method: str) -> list[dict]:
    """The tempo-model table (next-onset prediction error); returns its rows."""
    tempo_rows = bench_tempo_models(pieces, seeds, method)
    print(f"\n## Tempo models: next-onset prediction error (ms), follower {method}\n")
    print(
        table(
            tempo_rows,
            [
                ("tempo_model", "model", ""),
                ("rmse_ms", "RMSE", ".1f"),
                ("median_abs_ms", "median |err|", ".1f"),
                ("n", "onsets", ""),
            ],
        )
    )
    return tempo_rows


def print_accompanist(pieces: list, players: list[str], args: argparse.Namespace) -> list[dict]:
    """The accompanist table (robot asynchrony per player and tempo model); returns its rows."""
    acc_rows = bench_accompanist(
        pieces,
        players,
        args.acc_seeds,
        args.method,
        args.tempo_models.split(","),
        args.acc_pieces,
        args.lead_steps,
    )
    print(f"\n## Accompanist: robot asynchrony (ms), follower {args.method}, {args.acc_pieces} solo parts\n")
    print(
        table(
            acc_rows,
            [
                ("player", "player", ""),
                ("tempo_model", "tempo model", ""),
                ("median_ms", "median", ".1f"),
                ("mean_ms", "mean", ".1f"),
                ("p90_ms", "p90", ".1f"),
                ("within_50ms_pct", "% ≤50 ms", ".1f"),
                ("within_100ms_pct", "% ≤100 ms", ".1f"),
                ("matched_pct", "% notes matched", ".1f"),
                ("key_press_f1", "key F1", ".3f"),
                ("runs", "runs", ""),
                ("s_per_run", "s / run", ".1f"),
            ],
        )
    )
    return acc_rows


if __name__ == "__main__":
    main()
