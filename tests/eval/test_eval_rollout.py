"""End to end: baselines through the real MuJoCo piano env, the CLI, parallel workers, and bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from pianoverse.cli.eval import register
from pianoverse.eval.evaluate import evaluate, resolve_songs

PIECE = "robopianist/TwinkleTwinkleRousseau"
PIECE2 = "robopianist/CMajorScaleTwoHands"
STEPS = 25


def _app() -> typer.Typer:
    app = typer.Typer()
    register(app)

    @app.callback()
    def _main() -> None:  # a group, so `eval` is a sub-command as in the real CLI
        pass

    return app


def test_cli_eval_zero_policy(tmp_path):
    out = tmp_path / "ev"
    res = CliRunner().invoke(
        _app(), ["eval", "--policy", "zero", "--songs", PIECE, "--out", str(out), "--max-steps", str(STEPS)]
    )
    assert res.exit_code == 0, res.output
    info = json.loads((out / "eval_info.json").read_text())
    task = info["per_task"][0]
    assert task["task_id"] == PIECE and task["task_group"] == "songs"
    assert task["metrics"]["n_steps"] == [STEPS]
    # the zero policy presses nothing: precision is 1 by convention, recall < 1 as the piece has notes
    assert task["metrics"]["precision"] == [1.0]
    assert 0.0 <= task["metrics"]["recall"][0] < 1.0
    assert task["metrics"]["successes"] == [False]
    roll = np.load(out / task["metrics"]["rollout_paths"][0])
    assert roll["played_keys"].shape == (STEPS, 88) and not roll["played_keys"].any()
    assert roll["target_keys"].any()
    # F1 in eval_info equals the metric recomputed from the saved rollout
    from pianoverse.metrics import episode_metrics

    m = episode_metrics(
        roll["target_keys"], roll["played_keys"], roll["target_sustain"], roll["played_sustain"], 0.05
    )
    assert task["metrics"]["f1"][0] == pytest.approx(m["f1"])
    assert (out / "report.md").is_file() and (out / "plots" / "f1_per_song.png").stat().st_size > 5000
    assert "│ all" in res.output and "eval_info.json" in res.output


def test_random_policy_two_songs_two_workers_reproducible(tmp_path):
    songs = [("songs", PIECE), ("songs", PIECE2)]
    a = evaluate("random", songs, tmp_path / "a", episodes=2, workers=2, max_steps=10, report=False)
    assert [t["task_id"] for t in a["per_task"]] == [PIECE, PIECE2]
    assert a["overall"]["n_episodes"] == 4 and a["pianoverse"]["failed"] == []
    b = evaluate("random", songs[:1], tmp_path / "b", episodes=2, workers=1, max_steps=10, report=False)
    # same seeds, same actions: in-process and worker-process runs agree exactly
    assert b["per_task"][0]["metrics"]["sum_rewards"] == a["per_task"][0]["metrics"]["sum_rewards"]
    # episodes use different seeds, so the random actions differ
    r0, r1 = (np.load(tmp_path / "a" / p)["rewards"] for p in a["per_task"][0]["metrics"]["rollout_paths"])
    assert not np.array_equal(r0, r1)


def test_bad_input_is_a_clear_error(tmp_path):
    runner = CliRunner()
    res = runner.invoke(
        _app(), ["eval", "--policy", str(tmp_path / "nope"), "--songs", PIECE, "--out", str(tmp_path)]
    )
    assert res.exit_code == 2 and "no such directory" in res.output
    (tmp_path / "ckpt").mkdir()
    (tmp_path / "ckpt" / "config.json").write_text("{oops")
    res = runner.invoke(
        _app(), ["eval", "--policy", str(tmp_path / "ckpt"), "--songs", PIECE, "--out", str(tmp_path)]
    )
    assert res.exit_code == 2 and "config.json: not valid JSON" in res.output
    res = runner.invoke(_app(), ["eval", "--policy", "zero", "--songs", "robopianist/NoSuchPiece", "--out",
                                 str(tmp_path / "x"), "--max-steps", "5"])  # fmt: skip
    assert res.exit_code == 2 and "NoSuchPiece" in res.output
    res = runner.invoke(_app(), ["eval", "--policy", "zero", "--out", str(tmp_path)])
    assert res.exit_code == 2 and "--songs" in res.output
    with pytest.raises(ValueError, match="empty"):
        resolve_songs(" , ")


def test_video_and_audio_of_the_first_song(tmp_path):
    import av

    songs = [("songs", PIECE), ("songs", PIECE2)]
    small = {"render_height": 48, "render_width": 64}  # offscreen rendering is the slow part on CPU
    info = evaluate("random", songs, tmp_path, max_steps=3, video=1, audio=1, env_options=small, report=True)
    first, second = (t["metrics"] for t in info["per_task"])
    assert second["video_paths"] == [] and second["audio_paths"] == []  # media only for the first song
    (mp4,), (wav,) = first["video_paths"], first["audio_paths"]
    with av.open(mp4) as c:
        kinds = sorted(s.type for s in c.streams)
        n_frames = sum(1 for _ in c.decode(video=0))
    assert kinds == ["audio", "video"] and n_frames == 4  # reset frame + one per step
    assert Path(wav).stat().st_size > 44 and Path(wav).with_suffix(".mid").is_file()
    assert info["overall"]["video_paths"] == [mp4]
    assert "## Media" in (tmp_path / "report.md").read_text()
