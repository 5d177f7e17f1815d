"""``pianoverse follow`` (score following) and ``pianoverse accompany`` (the robot plays the other part)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, NoReturn

import typer

from pianoverse.cli.common import USAGE, fail, reported

Opt = typer.Option
# Options the robot-playing commands (accompany, duet) share.
SeedOption = Annotated[int, Opt("--seed", help="Episode seed.")]
DeviceOption = Annotated[str, Opt("--device", help="torch device for LeRobot policies.")]
PlayLiveOption = Annotated[
    str | None, Opt("--live", help="Play with a person on a mido input port instead of --performance.")
]
MaxSecondsOption = Annotated[float, Opt("--max-seconds", help="Live mode: stop after this long.")]
SCORE_HELP = "A catalogue segment id, a .mid file, or a .musicxml / .mxl file."
METHOD_HELP = "Follower: oltw (parangonar OLTW), toltw (tempo-aware OLTW) or hmm (robust HMM)."
TEMPO_HELP = "Tempo model: reactive, moving-average or linear."


def _fail(msg: str) -> NoReturn:
    fail(msg, USAGE)


def _open_port(name: str):
    import mido

    try:
        return mido.open_input(name)
    except Exception as err:  # backend missing (rtmidi), unknown port, ...
        try:
            names = mido.get_input_names()
        except Exception:  # no backend at all
            names = []
        _fail(f"MIDI input port {name!r}: {err}; available: {names or 'none'}")


def _check_common(method: str, tempo_model: str, performance: Path | None, live: str | None) -> None:
    """The flags ``follow`` and ``accompany`` share: a known method and tempo model, one event source."""
    from pianoverse.follow.followers import METHODS
    from pianoverse.follow.tempo import TEMPO_MODELS

    if method not in METHODS:
        _fail(f"--method {method!r}: choose one of {', '.join(METHODS)}")
    if tempo_model not in TEMPO_MODELS:
        _fail(f"--tempo-model {tempo_model!r}: choose one of {', '.join(TEMPO_MODELS)}")
    if (performance is None) == (live is None):
        _fail("give exactly one of --performance PERF.mid and --live PORT")


def follow_command(
    score: Annotated[str, Opt("--score", help=SCORE_HELP)],
    out: Annotated[Path, Opt("--out", help="Output dir: alignment.json.")],
    performance: Annotated[Path | None, Opt("--performance", help="The performance, a MIDI file.")] = None,
    method: Annotated[str, Opt("--method", help=METHOD_HELP)] = "hmm",
    tempo_model: Annotated[str, Opt("--tempo-model", help=TEMPO_HELP)] = "moving-average",
    part: Annotated[str, Opt("--part", help="Follow the whole score (all) or one hand (rh / lh).")] = "all",
    live: Annotated[
        str | None,
        Opt("--live", help="Follow a live mido input port instead of --performance (stops after 5 s idle)."),
    ] = None,
) -> None:
    """Follow a performance through a score: one causal estimate (score position, tempo) per performed note."""
    from pianoverse.accompany.run import run_follow
    from pianoverse.follow.io import load_performance, load_score, port_events

    _check_common(method, tempo_model, performance, live)
    with reported(ValueError, code=USAGE):  # and FollowInputError: exit 2
        sc = load_score(score)
        if part != "all":
            sc = sc.part(part)
        if live is not None:
            with _open_port(live) as port:
                events = list(port_events(port, idle_stop_s=5.0))
            if not events:
                _fail(f"MIDI input port {live!r}: no note was played")
        else:
            events = load_performance(performance)
        summary = run_follow(sc, events, out, method, tempo_model)
    typer.echo(
        f"{summary['notes']} notes, {summary['matched_pct']:.1f}% in the located onset; ended at score "
        f"{summary['final_score_s']:.2f} s, tempo {summary['final_tempo']:.3f} x score "
        f"(range {summary['tempo_min']:.3f}-{summary['tempo_max']:.3f})"
    )
    typer.echo(f"wrote {Path(out) / 'alignment.json'}")


def accompany_command(
    score: Annotated[str, Opt("--score", help=SCORE_HELP)],
    solo: Annotated[
        str, Opt("--solo", help="The part the person plays: rh or lh; the robot plays the other.")
    ],
    out: Annotated[Path, Opt("--out", help="Output dir: metrics.json, accompaniment.mid, alignment.json.")],
    performance: Annotated[
        Path | None, Opt("--performance", help="The solo performance, a MIDI file.")
    ] = None,
    policy: Annotated[
        str, Opt("--policy", help="Who plays: ik (default), oracle, or any `pianoverse eval` --policy.")
    ] = "ik",
    method: Annotated[str, Opt("--method", help=METHOD_HELP)] = "hmm",
    tempo_model: Annotated[str, Opt("--tempo-model", help=TEMPO_HELP)] = "moving-average",
    lead_steps: Annotated[
        int, Opt("--lead-steps", help="Schedule the robot this many 50 ms steps early.")
    ] = 0,
    audio: Annotated[bool, Opt("--audio/--no-audio", help="Also write duet.wav (solo + robot).")] = False,
    seed: SeedOption = 0,
    device: DeviceOption = "cpu",
    live: PlayLiveOption = None,
    max_seconds: MaxSecondsOption = 120.0,
) -> None:
    """The robot hands play the other part in the MuJoCo env, in time with a performance of the solo."""
    from pianoverse.accompany.run import run_accompany
    from pianoverse.accompany.session import DT, EventSource, PortSource
    from pianoverse.follow.io import load_performance, load_score

    if solo not in ("rh", "lh"):
        _fail(f"--solo {solo!r}: choose rh or lh")
    _check_common(method, tempo_model, performance, live)
    with reported(ValueError, FileNotFoundError, code=USAGE):  # and FollowInputError: exit 2
        sc = load_score(score)
        kw = {"policy": policy, "method": method, "tempo_model": tempo_model, "lead_steps": lead_steps}
        kw |= {"seed": seed, "audio": audio, "device": device}
        if live is not None:
            with _open_port(live) as port:
                source = PortSource(port)
                source.start()
                run = run_accompany(sc, solo, source, out, realtime=True, n_steps=int(max_seconds / DT), **kw)
        else:
            events = load_performance(performance)
            run = run_accompany(sc, solo, EventSource(events), out, **kw)
    m = run.metrics
    typer.echo(
        f"robot ({m['policy']}): {m['within_50ms_pct']:.1f}% of its {m['n_accompaniment_notes']} notes within 50 ms, "
        f"{m['within_100ms_pct']:.1f}% within 100 ms ({m['n_unplayed']} never played); played notes' asynchrony "
        f"median {m['asynchrony_median_ms']:.1f} ms, p90 {m['asynchrony_p90_ms']:.1f}; key-press F1 {m['key_press_f1']:.3f}"
    )
    typer.echo(f"wrote {Path(out) / 'metrics.json'} and {Path(out) / 'accompaniment.mid'}")


def register(app: typer.Typer) -> None:
    app.command("follow")(follow_command)
    app.command("accompany")(accompany_command)
