"""The duet study: the robot invents the harmony of a melody a person plays and plays it in the env, in time.

    python experiments/duet/duet.py                       # 6 held-out chorales + 2 MIDI melodies, 2 seeds
    python experiments/duet/duet.py --chorales 2 --midi 0 --seeds 1 --out runs/duet.json

Melodies: the first held-out chorales of the harmony split (``pianoverse.harmony.corpus``, read from their
MusicXML files as a user would pass them: the top line of all parts) and "arbitrary" MIDI melodies, the right
hands of held-out catalogue segments written as one-track MIDI files. Each is performed synthetically
(``pianoverse.follow.synthetic``: a smooth random tempo curve within ±30%, onset jitter σ = 20 ms, 5% missed,
5% extra and 2% wrong notes), with known timing. The chords come from the shipped chord model, bar by bar as the
player reaches the bar before.

Rows: the oracle (plays the schedule exactly: following and scheduling only), the IK live in the duet, and the
IK playing the same voicings at the score's own timing (no follower: the controller's own limit). Each with the
robot's voicing (``pianoverse.accompany.duet``: C3 and up, a block chord lifted three steps before the next) and
with ``pianoverse harmonize``'s default voicing (down to C2, lifted one step before).

* temporal gap: a chord's onset (the median onset of its notes that sounded, once at least half did) minus the
  performance time of the melody beat it starts on; median and p90 of |gap| over the chords that sounded;
* late: the share of chords sounding more than 100 ms after their beat, a chord that never sounds counting as
  late;
* key F1: robopianist's per-step key-press F1 of the robot against its own voiced notes where they belong;
  ``% ≤100 ms``: the share of its notes whose onset sounded within 100 ms (an unplayed note is a miss);
* plan: chord prediction plus voicing per bar (ms, one core).

A probe first (``--restrike``): the IK at the score's own timing on one C major triad struck eight times, lifted
1, 2 or 3 control steps before each re-strike, and on C-F-G-C: how many of its onsets sound (a key held through
a one-step gap never sounds again), which is why the robot's voicing lifts three steps early.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

WANG_TG_GOAL_MS = 60.0  # Wang, Zhang & Iida (T-RO 2024): |temporal gap| < 60 ms
KEY_F1_GOAL = 0.8  # the goal for the robot on its own voicings
MIDI_SEGMENTS = ("seg-f6db3a516e41", "seg-a8604b07ee21")  # held-out (ood) catalogue segments
ROBOT = {}  # HarmonyPlanner's defaults
DEFAULT = {"floor": 36, "release_s": 0.05}  # pianoverse harmonize's voicing (voicing.LOWEST_PITCH, RELEASE_S)


def melodies(n_chorales: int, n_midi: int, tmp: Path) -> list:
    import music21

    from pianoverse.harmony import corpus as hc
    from pianoverse.harmony.melody import load_melody
    from pianoverse.music import load_segment
    from pianoverse.music.notes import RIGHT, to_mido

    root = Path(music21.__file__).parent / "corpus"
    test = sorted(hc.by_split(hc.load_chorales(progress=False), hc.TEST), key=lambda p: p.source_id)
    out = [load_melody(root / p.source_id.split(":", 1)[1]) for p in test[:n_chorales]]
    for seg_id in MIDI_SEGMENTS[:n_midi]:
        seg = load_segment(seg_id)
        notes = [n for n, h in zip(seg.notes, seg.hands, strict=True) if h == RIGHT]
        path = tmp / f"{seg_id}.mid"
        to_mido(notes, title=seg_id).save(path)
        out.append(load_melody(path))
    return out


def duet_rows(mels: list, system, seeds: int) -> dict[tuple[str, str], list[dict]]:
    """Live duets: (player, voicing) -> one metrics dict per run."""
    from pianoverse.accompany.duet import melody_score, run_duet
    from pianoverse.accompany.session import EventSource
    from pianoverse.follow.synthetic import synthesize

    runs: dict[tuple[str, str], list[dict]] = {}
    for mel in mels:
        for seed in range(seeds):
            perf = synthesize(melody_score(mel), seed)
            for player, voicing in (("oracle", "robot"), ("ik", "robot"), ("ik", "default")):
                if voicing == "default" and seed > 0:
                    continue  # one performance is enough to show the default voicing's loss
                with tempfile.TemporaryDirectory() as tmp:
                    m = run_duet(mel, EventSource(perf.events), Path(tmp), system=system, policy=player,
                                 perf_time=perf.perf_time, seed=seed,
                                 voicing=ROBOT if voicing == "robot" else DEFAULT).metrics  # fmt: skip
                runs.setdefault((player, voicing), []).append(m)
                print(f"  {mel.title} seed={seed} {player} {voicing}: TG {m['tg_median_ms']:.0f} ms, late "
                      f"{m['late_pct']:.0f}%, F1 {m['key_press_f1']:.3f}", file=sys.stderr, flush=True)  # fmt: skip
    return runs


def score_timed_rows(mels: list, system, offsets: tuple[int, ...]) -> dict[tuple[str, str], list[dict]]:
    """The IK on the same voicings at the score's own timing, a few start offsets one step apart."""
    from pianoverse.accompany.baseline import LEAD_IN_S, play_score_timed
    from pianoverse.accompany.duet import HarmonyPlanner, chord_metrics
    from pianoverse.accompany.metrics import accompaniment_metrics
    from pianoverse.accompany.session import DT
    from pianoverse.follow.score import Score
    from pianoverse.music.notes import LEFT

    runs: dict[tuple[str, str], list[dict]] = {}
    for mel in mels:
        for voicing, opts in (("robot", ROBOT), ("default", DEFAULT)):
            planner = HarmonyPlanner(mel, system, **opts)
            notes = planner.plan_until(mel.n_bars, 0.0)
            for k in offsets:
                lead = LEAD_IN_S + k * DT
                targets, act, onsets = play_score_timed(
                    Score("harmony", notes, [LEFT] * len(notes)), "ik", lead
                )
                m = accompaniment_metrics(targets, act, onsets, DT)
                m |= chord_metrics(planner.chords, onsets, lambda s, lead=lead: np.asarray(s) + lead)
                runs.setdefault(("ik, score's timing", voicing), []).append(m)
    return runs


def restrike_probe() -> None:
    """The IK on repeated and changing triads with 1-3 steps of release (see the module doc)."""
    from pianoverse.accompany.baseline import score_timed
    from pianoverse.follow.score import Score
    from pianoverse.music.notes import LEFT, Note

    c, f, g = (48, 52, 55), (48, 53, 57), (47, 50, 55)
    print(
        "| chords (a beat of 0.5 s each) | lifted before the next | key F1 | % onsets ≤100 ms | never sounded |"
    )
    print("|---|---|---|---|---|")
    for name, chords in (("C x 8", [c] * 8), ("C F G C x 2", [c, f, g, c] * 2)):
        for steps in (1, 2, 3):
            notes = [
                Note(p, 0.5 * i, 0.5 * (i + 1) - 0.05 * steps) for i, ch in enumerate(chords) for p in ch
            ]
            m = score_timed(Score("probe", notes, [LEFT] * len(notes)), "ik", offsets=(0, 1))
            print(f"| {name} | {steps} step{'s' if steps > 1 else ''} | {m['key_press_f1']:.3f} | "
                  f"{m['within_100ms_pct']:.1f} | {m['n_unplayed']:.1f} of {len(notes)} |")  # fmt: skip
    print()


def summary(runs: list[dict]) -> dict:
    def mean(key: str) -> float:
        return float(np.nanmean([r[key] for r in runs]))

    ms = [r["plan_ms_per_bar_median"] for r in runs if "plan_ms_per_bar_median" in r]
    return {
        "tg_median_ms": mean("tg_median_ms"),
        "tg_p90_ms": mean("tg_p90_ms"),
        "late_pct": mean("late_pct"),
        "key_press_f1": mean("key_press_f1"),
        "within_100ms_pct": mean("within_100ms_pct"),
        "chords": int(sum(r["n_chords"] for r in runs)),
        "runs": len(runs),
        "plan_ms": float(np.median(ms)) if ms else float("nan"),
        "plan_ms_max": float(max(r["plan_ms_per_bar_max"] for r in runs if "plan_ms_per_bar_max" in r))
        if ms
        else float("nan"),
    }


def print_table(rows: list[tuple[str, str, dict]]) -> None:
    print("| player | voicing | TG median (ms) | TG p90 (ms) | late or never (%) | key F1 | % notes ≤100 ms "
          "| chords | runs | plan ms / bar (median, max) |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|---|")
    for player, voicing, s in rows:
        plan = f"{s['plan_ms']:.1f}, {s['plan_ms_max']:.1f}" if np.isfinite(s["plan_ms"]) else "-"
        print(f"| {player} | {voicing} | {s['tg_median_ms']:.1f} | {s['tg_p90_ms']:.1f} | {s['late_pct']:.1f} | "
              f"{s['key_press_f1']:.3f} | {s['within_100ms_pct']:.1f} | {s['chords']} | {s['runs']} | {plan} |")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--chorales", type=int, default=6, help="held-out chorales")
    ap.add_argument("--midi", type=int, default=2, help="MIDI melodies (right hands of held-out segments)")
    ap.add_argument("--seeds", type=int, default=2, help="synthetic performances per melody")
    ap.add_argument("--offsets", default="0,2", help="start offsets (steps) of the score-timed IK")
    ap.add_argument("--out", type=Path, default=None, help="also write the rows as JSON here")
    ap.add_argument(
        "--restrike", action=argparse.BooleanOptionalAction, default=True, help="the re-strike probe"
    )
    args = ap.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from pianoverse.harmony.systems import load_system

    system, about = load_system(None)
    t0 = time.perf_counter()
    if args.restrike:
        restrike_probe()
    if not args.chorales + args.midi:
        return
    with tempfile.TemporaryDirectory() as tmp:
        mels = melodies(args.chorales, args.midi, Path(tmp))
    load = os.getloadavg()
    print(f"{len(mels)} melodies ({', '.join(m.title for m in mels)}), {args.seeds} seeds; chords from {about}; "
          f"load average {load[0]:.1f}\n")  # fmt: skip
    runs = duet_rows(mels, system, args.seeds)
    runs |= score_timed_rows(mels, system, tuple(int(x) for x in args.offsets.split(",")))
    rows = [(p, v, summary(r)) for (p, v), r in runs.items()]
    print_table(rows)
    ik = next(s for p, v, s in rows if p == "ik" and v == "robot")
    print(f"\nGoals: TG median ≤ {WANG_TG_GOAL_MS:.0f} ms (Wang et al.) with key F1 ≥ {KEY_F1_GOAL}: the IK live "
          f"{ik['tg_median_ms']:.1f} ms at key F1 {ik['key_press_f1']:.3f}: "
          f"{'met' if ik['tg_median_ms'] <= WANG_TG_GOAL_MS and ik['key_press_f1'] >= KEY_F1_GOAL else 'not met'}.")  # fmt: skip
    print(f"\nTotal time {time.perf_counter() - t0:.0f} s; load average at the end {os.getloadavg()[0]:.1f}.")
    if args.out:
        from pianoverse.atomic import atomic_write_json

        atomic_write_json(args.out, {f"{p} / {v}": r for (p, v), r in runs.items()})


if __name__ == "__main__":
    main()
