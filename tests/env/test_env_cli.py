"""``pianoverse env``: rollout (metrics, video, MIDI, WAV, muxed MP4), layout, info, clear errors."""

from __future__ import annotations

import json
import wave

import typer
from typer.testing import CliRunner

from pianoverse.cli.env import register

SONG = "robopianist/CMajorChordProgressionTwoHands"


def _app() -> typer.Typer:
    """A fresh app with only the env group (the lead wires it into ``pianoverse`` via cli/__init__._GROUPS)."""
    app = typer.Typer()
    register(app)
    return app


def test_rollout_writes_metrics_and_media(tmp_path) -> None:
    out = tmp_path / "run"
    args = ["env", "rollout", "--song", SONG, "--policy", "random", "--out", str(out), "--steps", "3"]
    result = CliRunner().invoke(_app(), args + ["--video", "--audio", "--seed", "1"])
    assert result.exit_code == 0, result.output
    report = json.loads((out / "metrics.json").read_text())
    assert report["steps"] == 3 and report["metrics"]["n_steps"] == 3
    assert set(report["reward_terms_sum"]) == {"r_ot", "r_press", "r_sustain", "r_collision", "r_energy"}
    assert "f1" in result.output
    for name in ("rollout.mp4", "played.mid", "played.wav", "rollout_audio.mp4"):
        assert (out / name).stat().st_size > 0, name
    with wave.open(str(out / "played.wav")) as wf:
        assert wf.getnframes() >= 3 * 0.05 * wf.getframerate()


def test_layout_and_info() -> None:
    runner = CliRunner()
    result = runner.invoke(_app(), ["env", "layout"])
    assert result.exit_code == 0 and "1144" in result.output and "fingertip_positions" in result.output
    result = runner.invoke(_app(), ["env", "info", "--song", SONG])
    assert result.exit_code == 0 and "101" in result.output


def test_bad_song_and_policy_are_clear_errors(tmp_path) -> None:
    runner = CliRunner()
    result = runner.invoke(_app(), ["env", "info", "--song", "missing.mid"])
    assert result.exit_code == 2 and "does not exist" in result.output
    result = runner.invoke(
        _app(), ["env", "rollout", "--song", SONG, "--policy", "clever", "--out", str(tmp_path)]
    )
    assert result.exit_code == 2 and "random" in result.output
