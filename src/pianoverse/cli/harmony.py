"""``pianoverse harmonize`` (chords for a melody, voiced for one hand) and ``pianoverse harmony ...`` (the chorale
data, training a chord model, pushing it to and downloading it from the Hub)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pianoverse.cli.common import reported

Opt = typer.Option
harmony_app = typer.Typer(help="Chord models for harmonize: data, training, Hub.", no_args_is_help=True)


def harmonize_command(
    melody: Annotated[
        Path, Opt("--melody", help="The melody: a .mid / .midi or .musicxml / .xml / .mxl file.")
    ],
    out: Annotated[Path, Opt("--out", help="Output dir: chords.json and harmony.mid.")],
    model: Annotated[
        str | None,
        Opt("--model", help="A model folder, a Hub repo id, or 'rule'; default: the shipped model."),
    ] = None,
    style: Annotated[str, Opt("--style", help="block (chords) or broken (Alberti figures).")] = "block",
    key: Annotated[
        str | None, Opt("--key", help="The key, e.g. 'G major' or 'f# minor' (default: estimated).")
    ] = None,
    revision: Annotated[str | None, Opt("--revision", help="Hub revision of --model.")] = None,
) -> None:
    """Harmonise a melody: a chord per beat from the chord model, voiced for one hand below the melody."""
    from pianoverse.errors import InputError
    from pianoverse.harmony.harmonize import harmonize, write_outputs
    from pianoverse.harmony.melody import load_melody
    from pianoverse.harmony.systems import load_system, parse_key
    from pianoverse.harmony.voicing import STYLES

    with reported():
        if style not in STYLES:
            raise InputError(f"--style {style!r}: choose one of {', '.join(STYLES)}")
        mel = load_melody(melody, key=parse_key(key) if key else None)
        system, about = load_system(model, revision)
        typer.echo(f"chords from {about}", err=True)
        h = harmonize(mel, system, style)
        js, mid = write_outputs(h, out, source=str(melody))
    keys = sum(len(e.notes) for e in h.events)
    typer.echo(f"{mel.n_bars} bars in {_key(mel)}: {len(h.events)} chords, {keys} harmony notes")
    typer.echo(f"wrote {js} and {mid}")


def _key(mel) -> str:
    from pianoverse.harmony.labels import key_name

    return key_name(mel.tonic, mel.mode)


@harmony_app.command("data")
def data_command(
    rebuild: Annotated[
        bool, Opt("--rebuild", help="Parse the chorales again instead of reading the cache.")
    ] = False,
) -> None:
    """Build (once) and summarise the chorale melody + chord pairs and their split."""
    import json

    from pianoverse.harmony.corpus import cache_path, load_chorales, summary

    with reported():
        pieces = load_chorales(rebuild=rebuild)
    typer.echo(json.dumps(summary(pieces), indent=2))
    typer.echo(f"cache: {cache_path()}")


@harmony_app.command("train")
def train_command(
    out: Annotated[Path, Opt("--out", help="Model folder to write (config.json, model.safetensors).")],
    arch: Annotated[str, Opt("--arch", help="lstm or transformer.")] = "lstm",
    protocol: Annotated[str, Opt("--protocol", help="given-melody or next-bar.")] = "given-melody",
    steps: Annotated[int, Opt("--steps", help="Training updates (32 pieces each).")] = 600,
    seed: Annotated[int, Opt("--seed", help="Random seed.")] = 0,
    augment: Annotated[
        bool, Opt("--augment/--no-augment", help="Transpose the training tunes to 12 keys.")
    ] = True,
) -> None:
    """Train a chord model on the chorales' training tunes and score it on the held-out ones."""
    from pianoverse.errors import InputError
    from pianoverse.harmony import corpus as hc
    from pianoverse.harmony.baselines import MostFrequent, TriadRule
    from pianoverse.harmony.evaluate import score
    from pianoverse.harmony.models import ChordModelConfig
    from pianoverse.harmony.predictor import ChordPredictor
    from pianoverse.harmony.train import TrainConfig, train_model

    with reported():
        if steps < 1:
            raise InputError(f"--steps {steps}: must be at least 1")
        cfg = ChordModelConfig(arch=arch, protocol=protocol)
        pieces = hc.load_chorales()
        train, val, test = (hc.by_split(pieces, s) for s in (hc.TRAIN, hc.VAL, hc.TEST))
        model = train_model(cfg, train, val, TrainConfig(steps=steps, seed=seed, augment=augment),
                            log=lambda m: typer.echo(m, err=True))  # fmt: skip
        rows = [{"system": f"this model ({arch}, seed {seed})", **score(ChordPredictor(model), test)}]
        for b in (MostFrequent(protocol).fit(train), TriadRule(protocol)):
            rows.append({"system": b.name, **score(b, test)})
        cfg.eval = {"split": "test", "self": rows[0], "rows": rows}
        model.save_pretrained(out)
    for r in rows:
        typer.echo(
            f"{r['system']}: 7-class {r['acc7']:.3f}, full {r['acc_full']:.3f} ({r['n']} held-out steps)"
        )
    typer.echo(f"wrote {out}")


@harmony_app.command("push")
def push_command(
    folder: Annotated[Path, typer.Argument(help="A model folder (config.json + model.safetensors).")],
    repo_id: Annotated[str, Opt("--repo-id", help="Hub repo, org/name.")],
    revision: Annotated[str | None, Opt("--revision", help="Branch to push to (created if missing).")] = None,
    tag: Annotated[str | None, Opt("--tag", help="Tag the pushed commit.")] = None,
    private: Annotated[bool, Opt("--private", help="Create the repo private.")] = False,
) -> None:
    """Push a chord model with a filled model card."""
    from pianoverse.harmony.publish import push_model

    with reported():
        oid = push_model(folder, repo_id, revision=revision, tag=tag, private=private)
    typer.echo(f"pushed {folder} to {repo_id}@{revision or 'main'} ({oid})")


@harmony_app.command("download")
def download_command(
    repo_id: Annotated[str, typer.Argument(help="Hub repo, org/name.")],
    out: Annotated[
        Path | None, Opt("--out", help="Folder to download into (default: the Hub cache).")
    ] = None,
    revision: Annotated[str | None, Opt("--revision", help="Branch, tag or commit.")] = None,
) -> None:
    """Download a chord model (safetensors only) and check that it loads."""
    from pianoverse.harmony.hub import download_model
    from pianoverse.harmony.models import ChordModel

    with reported():
        folder = download_model(repo_id, revision=revision, out=out)
        ChordModel.from_pretrained(folder)
    typer.echo(f"downloaded {repo_id}@{revision or 'main'} to {folder}")


def register(app: typer.Typer) -> None:
    app.command("harmonize")(harmonize_command)
    app.add_typer(harmony_app, name="harmony")
