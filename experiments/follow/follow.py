"""Score following and accompaniment benchmark: offline, seeded, synthetic ground truth.

    python experiments/follow/follow.py                 # follower + tempo models + accompanist (oracle, ik) + jumps
    python experiments/follow/follow.py --held-out seg-439fcbb85d7d,seg-24d5fea830a2   # + the IK on held-out segments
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
  MuJoCo env (adds the playing error). The shares within 50 / 100 ms are over every note of the part (a note never
  played is a miss); the median and p90 are of the played notes.
* Every follower row is printed with and without the followers' jump handling (``recover``), in the same run.
* Jumps (``cases.py``): players who restart a phrase or skip ahead; the followers' recovery time and the oracle
  accompanist's share of the part within 100 ms over the whole performance.
* Held out (``--held-out``, ``cases.py``): the IK accompanist on held-out segments against the IK on the same
  part with the score's own timing.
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
        for recover in (False, True):
            errs, kinds, t_total, n_total = [], [], 0.0, 0
            for _, _, solo, _ in solos(pieces):
                follower = make_follower(method, solo, recover=recover)
                for seed in range(seeds):
                    perf = synthesize(solo, seed)
                    t0 = time.perf_counter()
                    est = follower.follow(perf.events)
                    t_total += time.perf_counter() - t0
                    n_total += len(est)
                    errs.append(alignment_errors(est, perf.truth_score_s, perf.perf_time))
                    kinds += perf.kinds
            e, k = np.concatenate(errs), np.array(kinds)
            row = {"method": method if recover else f"{method} (no jump handling)", **error_stats(e)}
            row["notes_only_within_100ms_pct"] = error_stats(e[k == "note"])["within_100ms_pct"]
            row["ms_per_note"] = 1000 * t_total / max(n_total, 1)
            rows.append(row)
    return rows


def bench_tempo_models(pieces, seeds, method: str) -> list[dict]:
    from pianoverse.follow.followers import make_follower
    from pianoverse.follow.synthetic import synthesize
    from pianoverse.follow.tempo import TEMPO_MODELS

    rows = []
    for model, recover in [(m, r) for m in TEMPO_MODELS for r in (False, True)]:
        errs = []
        for _, _, solo, _ in solos(pieces):
            follower = make_follower(method, solo, model, recover)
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
                "tempo_model": model if recover else f"{model} (no jump handling)",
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
    variants = [(p, m, True) for p in players for m in (tempo_models if p == "oracle" else tempo_models[:1])]
    variants += [(p, tempo_models[0], False) for p in players]
    for player, model, recover in variants:
        asyn, metrics, t_total = [], [], 0.0
        for sc, hand, solo, _ in cases:
            for seed in range(seeds):
                perf = synthesize(solo, seed)
                t0 = time.perf_counter()
                with tempfile.TemporaryDirectory() as tmp:
                    run = run_accompany(sc, hand, EventSource(perf.events), Path(tmp), policy=player, method=method,
                                        tempo_model=model, perf_time=perf.perf_time, seed=seed,
                                        lead_steps=lead_steps, recover=recover)  # fmt: skip
                t_total += time.perf_counter() - t0
                asyn.append(run.asynchrony_s)
                metrics.append(run.metrics)
                print(f"  {player} {model} {sc.name} solo={hand} seed={seed}: {run.metrics['within_100ms_pct']:.1f}% "
                      f"of the part within 100 ms, F1 {run.metrics['key_press_f1']:.3f}", file=sys.stderr, flush=True)  # fmt: skip
        st = error_stats(np.concatenate(asyn))
        n_notes = sum(m["n_accompaniment_notes"] for m in metrics)
        a = np.abs(np.concatenate(asyn))
        rows.append({
            "player": player, "tempo_model": model if recover else f"{model} (no jump handling)",
            "median_ms": st["median_ms"], "p90_ms": st["p90_ms"],
            "part_within_50ms_pct": 100 * float(np.sum(a <= 0.05 + 1e-9)) / max(n_notes, 1),
            "part_within_100ms_pct": 100 * float(np.sum(a <= 0.1 + 1e-9)) / max(n_notes, 1),
            "matched_within_100ms_pct": st["within_100ms_pct"], "played_pct": 100 * len(a) / max(n_notes, 1),
            "key_press_f1": float(np.mean([m["key_press_f1"] for m in metrics])), "runs": len(metrics),
            "s_per_run": t_total / max(len(metrics), 1),
        })  # fmt: skip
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
    ap.add_argument(
        "--jumps", action=argparse.BooleanOptionalAction, default=True, help="the restart / skip tables"
    )
    ap.add_argument(
        "--held-out", default="", help="held-out segment ids for the IK accompanist table ('' skips it)"
    )
    ap.add_argument("--held-out-seeds", type=int, default=3)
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
    acc_rows, jump_rows, jump_acc, held_rows = [], [], [], []
    players = [p for p in args.players.split(",") if p]
    if players:
        acc_rows = print_accompanist(pieces, players, args)
    if args.jumps:
        jump_rows, jump_acc = print_jumps(pieces, args)
    if args.held_out:
        held_rows = print_held_out(args)
    load = os.getloadavg()
    print(f"\nload average at the end: {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}")
    if args.out:
        from pianoverse.atomic import atomic_write_json

        atomic_write_json(
            args.out,
            {
                "follower": follow_rows,
                "external": ext_rows,
                "tempo": tempo_rows,
                "accompanist": acc_rows,
                "jumps": jump_rows,
                "jump_accompanist": jump_acc,
                "held_out": held_rows,
            },  # fmt: skip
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
    print(f"\n## Accompanist: robot asynchrony, follower {args.method}, {args.acc_pieces} solo parts\n")
    print(
        table(
            acc_rows,
            [
                ("player", "player", ""),
                ("tempo_model", "tempo model", ""),
                ("median_ms", "median (played)", ".1f"),
                ("p90_ms", "p90 (played)", ".1f"),
                ("part_within_50ms_pct", "% of the part ≤50 ms", ".1f"),
                ("part_within_100ms_pct", "% of the part ≤100 ms", ".1f"),
                ("matched_within_100ms_pct", "% ≤100 ms (played only)", ".1f"),
                ("played_pct", "% notes played", ".1f"),
                ("key_press_f1", "key F1", ".3f"),
                ("runs", "runs", ""),
                ("s_per_run", "s / run", ".1f"),
            ],
        )
    )
    return acc_rows


def print_jumps(pieces: list, args: argparse.Namespace) -> tuple[list[dict], list[dict]]:
    """The restart / skip tables (followers' recovery; the oracle accompanist over the whole performance)."""
    from cases import RECOVERY_GOAL_S, bench_jump_accompanist, bench_jumps, jump_solos

    cases = jump_solos(list(solos(pieces)))
    rows = bench_jumps(cases, args.methods.split(","), args.seeds)
    print(f"\n## A player who restarts or skips: recovery, {len(cases)} solo parts x {args.seeds} seeds\n")
    print(
        table(
            rows,
            [
                ("jump", "jump", ""),
                ("method", "follower", ""),
                ("recovery_median_s", "recovery median (s)", ".2f"),
                ("recovery_p90_s", "p90 (s)", ".2f"),
                ("within_goal_pct", f"% ≤{RECOVERY_GOAL_S:.0f} s", ".1f"),
                ("never_pct", "% never", ".1f"),
                ("within_100ms_pct", "% notes ≤100 ms (whole performance)", ".1f"),
                ("performances", "performances", ""),
            ],
        )
    )
    acc = bench_jump_accompanist(cases[: args.acc_pieces], args.acc_seeds, args.method)
    print(
        f"\n## The oracle accompanist with a player who jumps, {min(len(cases), args.acc_pieces)} solo parts\n"
    )
    print(
        table(
            acc,
            [
                ("jump", "jump", ""),
                ("follower", "follower", ""),
                ("within_100ms_pct", "% of the part ≤100 ms (whole performance)", ".1f"),
                ("key_press_f1", "key F1", ".3f"),
                ("runs", "runs", ""),
            ],
        )
    )
    return rows, acc


def print_held_out(args: argparse.Namespace) -> list[dict]:
    """The IK accompanist on held-out segments against the IK with the score's own timing."""
    from cases import bench_held_out

    segs = [s for s in args.held_out.split(",") if s]
    rows = bench_held_out(segs, args.held_out_seeds, (0, 1, 2, 3, 4), args.method)
    print(f"\n## The IK accompanist on held-out segments (right hand solo, {args.held_out_seeds} performances each) "
          "against the IK on the left hand with the score's own timing (5 start offsets)\n")  # fmt: skip
    print(
        table(
            rows,
            [
                ("segment", "segment", ""),
                ("notes", "left-hand notes", ""),
                ("base_key_press_f1", "key F1, score's timing", ".3f"),
                ("base_f1_range", "(range)", ""),
                ("acc_key_press_f1", "key F1, accompanist", ".3f"),
                ("acc_f1_range", "(range)", ""),
                ("base_within_100ms_pct", "% ≤100 ms, score's timing", ".1f"),
                ("acc_within_100ms_pct", "% ≤100 ms, accompanist", ".1f"),
                ("acc_within_50ms_pct", "% ≤50 ms, accompanist", ".1f"),
            ],
        )
    )
    return rows


if __name__ == "__main__":
    main()
