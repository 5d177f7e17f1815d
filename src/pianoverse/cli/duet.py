"""``pianoverse duet``: a person plays a melody, the robot invents the harmony bar by bar and plays it in time."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pianoverse.cli.common import USAGE, fail, reported
from pianoverse.cli.follow import DeviceOption, MaxSecondsOption, PlayLiveOption, SeedOption

Opt = typer.Option


def duet_command(
    melody: Annotated[
        Path, Opt("--melody", help="The melody's score: a .mid / .midi or .musicxml / .mxl file.")
    ],
    out: Annotated[
        Path, Opt("--out", help="Output dir: metrics.json, duet.mid, chords.json, alignment.json.")
    ],
    performance: Annotated[
        Path | None, Opt("--performance", help="The person's performance of the melody, a MIDI file.")
    ] = None,
    model: Annotated[
        str | None,
        Opt("--model", help="A chord model folder, a Hub repo id, or 'rule'; default: the shipped one."),
    ] = None,
    style: Annotated[str, Opt("--style", help="block (chords) or broken (Alberti figures).")] = "block",
    policy: Annotated[
        str, Opt("--policy", help="Who plays: ik (default), oracle, or any `pianoverse eval` --policy.")
    ] = "ik",
    method: Annotated[str, Opt("--method", help="Follower: oltw, toltw or hmm.")] = "hmm",
    tempo_model: Annotated[
        str, Opt("--tempo-model", help="reactive, moving-average or linear.")
    ] = "moving-average",
    audio: Annotated[bool, Opt("--audio/--no-audio", help="Also write duet.wav (person + robot).")] = False,
    seed: SeedOption = 0,
    device: DeviceOption = "cpu",
    live: PlayLiveOption = None,
    max_seconds: MaxSecondsOption = 120.0,
    revision: Annotated[str | None, Opt("--revision", help="Hub revision of --model.")] = None,
) -> None:
    """The follower tracks the melody, the chord model predicts each bar causally, the robot plays the chords."""
    from pianoverse.accompany.duet import run_duet
    from pianoverse.accompany.session import DT, EventSource, PortSource
    from pianoverse.cli.follow import _check_common, _open_port
    from pianoverse.errors import InputError
    from pianoverse.follow.io import load_performance
    from pianoverse.harmony.melody import load_melody
    from pianoverse.harmony.systems import load_system
    from pianoverse.harmony.voicing import STYLES

    if style not in STYLES:
        fail(f"--style {style!r}: choose one of {', '.join(STYLES)}", USAGE)
    _check_common(method, tempo_model, performance, live)
    with reported(ValueError, FileNotFoundError, code=USAGE):  # and InputError: exit 2
        mel = load_melody(melody)
        if mel.n_bars == 0:
            raise InputError(f"{melody}: no bars to harmonise")
        system, about = load_system(model, revision)
        typer.echo(f"chords from {about}", err=True)
        kw = {
            "system": system,
            "style": style,
            "policy": policy,
            "method": method,
            "tempo_model": tempo_model,
        }
        kw |= {"seed": seed, "audio": audio, "device": device}
        if live is not None:
            with _open_port(live) as port:
                source = PortSource(port)
                source.start()
                run = run_duet(mel, source, out, realtime=True, n_steps=int(max_seconds / DT), **kw)
        else:
            run = run_duet(mel, EventSource(load_performance(performance)), out, **kw)
    m = run.metrics
    typer.echo(
        f"{m['bars']} bars, {m['n_chords']} chords ({m['n_chords_sounded']} sounded, {m['late_pct']:.1f}% late or "
        f"never): temporal gap median {m['tg_median_ms']:.1f} ms, p90 {m['tg_p90_ms']:.1f}; robot ({m['policy']}) "
        f"key-press F1 {m['key_press_f1']:.3f} on its {m['n_accompaniment_notes']} notes"
    )
    typer.echo(
        f"wrote {Path(out) / 'metrics.json'}, {Path(out) / 'duet.mid'} and {Path(out) / 'chords.json'}"
    )


def register(app: typer.Typer) -> None:
    app.command("duet")(duet_command)
