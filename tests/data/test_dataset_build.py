"""``pianoverse dataset build`` end to end on a test-sized card: specialists trained by the build, expert
rollouts, DAgger relabelling, merge, verify; then a second build of the same data that is killed (injected
failure) and resumed, and must give byte-identical data files.

The test card is the tiny card cut down further (two pieces, 30-step episodes, 40-step specialists).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import typer
import yaml
from typer.testing import CliRunner

from pianoverse.data import episodes
from pianoverse.data import features as F
from pianoverse.data.build import FAIL_AFTER_ENV, BuildError, InjectedFailure, build
from pianoverse.data.verify import verify

REPO = Path(__file__).resolve().parents[2]
SONGS = [
    "robopianist/CMajorChordProgressionTwoHands"
]  # several songs: see the resume test and test_dataset_verify
EPISODE_STEPS = 30
RECIPE = {
    "env_id": "pianoverse/Piano-v0",
    "env": {"stretch": 1.0, "max_episode_steps": EPISODE_STEPS},
    "steps": 40,
    "seed": 0,
    "eval_interval": 40,
    "eval_episodes": 1,
    "checkpoint_interval": 40,
    "torch_threads": 1,
    "droq": {"hidden_dims": [32, 32], "batch_size": 16, "replay_size": 1000, "warmup_steps": 20},
}


def _spec(specialists: dict, songs: list[str] = SONGS) -> dict:
    return {
        "name": "test-tiny",
        "version": "0.1.0",
        "repo_id": "local/test-tiny",
        "env": {"max_episode_steps": EPISODE_STEPS},
        "songs": {"ids": songs},
        "specialists": specialists,
        "rollouts": {"per_song": 2, "action_noise": 0.05, "seed": 3},
        "relabel": {
            "enabled": True,
            "student": {"hidden_dims": [32], "train_steps": 20, "batch_size": 32, "lr": 0.001},
            "rounds": 2,
            "episodes_per_round": 1,
            "stop_return_fraction": None,  # run both rounds, so the student is trained once
        },
    }


def _card(path: Path, spec: dict) -> Path:
    path.mkdir(parents=True)
    shutil.copy(REPO / "dataset_cards" / "rp1m-plus-plus-tiny" / "README.md", path / "README.md")
    (path / "recipe.yaml").write_text(yaml.safe_dump(RECIPE))
    (path / "build.yaml").write_text(yaml.safe_dump(spec))
    return path


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("build")
    card = _card(root / "card", _spec({"train": {"recipe": "recipe.yaml", "steps": 40}}))
    res = build(card, root / "out", progress=False)
    assert not res.already_built
    return res.out


def _data_hashes(root: Path) -> dict[str, str]:
    from pianoverse.data.verify import sha256_file

    return {str(p.relative_to(root)): sha256_file(p) for p in sorted((root / "data").rglob("*.parquet"))}


def test_build_end_to_end(built: Path) -> None:
    assert verify(built) == []
    info = json.loads((built / "meta" / "info.json").read_text())
    n_expert, n_relabel = 2 * len(SONGS), 2 * len(SONGS)
    assert info["total_episodes"] == n_expert + n_relabel
    assert info["total_frames"] == (n_expert + n_relabel) * EPISODE_STEPS
    side = pq.read_table(built / F.EPISODES_TABLE).to_pylist()
    assert [r["label_source"] for r in side] == ["expert", "expert", "relabel", "relabel"]
    assert [r["relabel_round"] for r in side] == [-1, -1, 0, 1]
    assert all(np.isfinite(r["f1"]) and r["length"] == EPISODE_STEPS for r in side)
    assert len({r["rollout_seed"] for r in side}) == len(side)
    assert side[0]["specialist_id"] == "train:recipe.yaml@40/seed0"

    rep = json.loads((built / "build_report.json").read_text())
    assert rep["episodes"] == {"total": 4, "expert": 2, "relabel": 2}
    assert rep["songs"]["n_built"] == 1 and rep["songs"]["skipped"] == []
    assert rep["expert_f1"]["per_rollout"]["n"] == 2.0
    assert set(rep["coverage"]["per_song"]) == set(SONGS)
    assert rep["coverage"]["mean"]["union_frames"] == 4 * EPISODE_STEPS
    rounds = rep["relabel"][SONGS[0]]["rounds"]
    assert [r["round"] for r in rounds] == [0, 1] and np.isfinite(rounds[1]["train_loss"])
    assert "State coverage" in (built / "build_report.md").read_text()
    readme = (built / "README.md").read_text()
    assert readme.startswith("---\n") and "## This build (generated)" in readme

    # the frames: relabelled actions are expert labels in [-1, 1]; OT assignment is a key or -1
    table = pq.read_table(next((built / "data").rglob("*.parquet")))
    ot = np.stack(table[F.OT_ASSIGNMENT].to_numpy(zero_copy_only=False))
    assert ot.min() >= -1 and ot.max() < 88
    done = table[F.DONE].to_numpy()
    assert done.sum() == info["total_episodes"]
    act = np.stack(table[F.ACTION].to_numpy(zero_copy_only=False))
    assert np.abs(act).max() <= 1.0
    _check_actions(built, table)


def _check_actions(built: Path, table) -> None:
    """``action`` is the specialist's mean action at the stored state in every episode (expert and relabelled);
    ``executed_action`` is what ran: noisy samples for expert rollouts, the student's actions for relabelled ones."""
    from pianoverse.data.episodes import song_dirname
    from pianoverse.rl.specialist import load_specialist

    expert = load_specialist(built.parent / "out.work" / "specialists" / song_dirname(SONGS[0]))
    cols = {k: np.stack(table[k].to_numpy(zero_copy_only=False)) for k in (F.STATE, F.ENV_STATE, F.ACTION,
            F.EXECUTED_ACTION, "episode_index")}  # fmt: skip
    mean = np.stack([expert.act({"agent_pos": s, "environment_state": e}, deterministic=True)
                     for s, e in zip(cols[F.STATE], cols[F.ENV_STATE], strict=True)])  # fmt: skip
    np.testing.assert_allclose(cols[F.ACTION], mean, atol=1e-5)  # the expert's mean on the visited states
    sources = {
        r["episode_index"]: r["label_source"] for r in pq.read_table(built / F.EPISODES_TABLE).to_pylist()
    }
    for ep in np.unique(cols["episode_index"]):
        rows = cols["episode_index"] == ep
        gap = np.abs(cols[F.EXECUTED_ACTION][rows] - cols[F.ACTION][rows]).mean()
        # expert: sampled action + 0.05 noise vs its mean; relabel: an untrained/partly trained student vs expert
        assert gap > 0.02, (ep, sources[int(ep)], gap)


def test_lerobot_reads_the_build(built: Path) -> None:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset(
        "local/test-tiny",
        root=built,
        delta_timestamps={F.ACTION: [k / 20 for k in range(4)]},
        video_backend="pyav",
    )
    assert ds.num_episodes == 4 and ds.meta.tasks.index.tolist() == SONGS
    item = ds[EPISODE_STEPS - 1]
    assert item["action_is_pad"].tolist() == [False, True, True, True] and item["task"] == SONGS[0]


def test_rebuild_is_idempotent_and_work_dirs_are_guarded(built: Path, tmp_path: Path) -> None:
    card = built.parent / "card"
    again = build(card, built, progress=False)
    assert again.already_built and again.out == built
    other = _card(tmp_path / "other", {**_spec({"dir": "x"}), "version": "0.2.0"})
    with pytest.raises(BuildError, match="belongs to another spec"):
        build(other, tmp_path / "o", work_dir=built.parent / "out.work", progress=False)


def test_killed_build_resumes_to_identical_data(built: Path, tmp_path: Path, monkeypatch) -> None:
    """Same specialist (now from a dir) and seeds: a build killed after 3 new episodes (in relabel round 1,
    after the student's training), then rerun, must produce the same data files as the uninterrupted build --
    nothing lost, nothing duplicated. A second song without a specialist is skipped with its reason."""
    from pianoverse.cli.dataset import register

    specialists = built.parent / "out.work" / "specialists"
    card = _card(
        tmp_path / "card", _spec({"dir": str(specialists)}, SONGS + ["robopianist/DMajorScaleOneHand"])
    )
    out = tmp_path / "out"
    app = typer.Typer()
    register(app)
    runner = CliRunner()

    monkeypatch.setenv(FAIL_AFTER_ENV, "3")
    res = runner.invoke(app, ["dataset", "build", str(card), "--out", str(out), "--quiet"])
    assert isinstance(res.exception, InjectedFailure), res.output
    assert not out.exists()
    shards = sorted((tmp_path / "out.work" / "songs").rglob("ep-*.npz"))
    assert len(shards) == 3
    mtimes = {p: p.stat().st_mtime_ns for p in shards}

    monkeypatch.delenv(FAIL_AFTER_ENV)
    res = runner.invoke(app, ["dataset", "build", str(card), "--out", str(out), "--quiet"])
    assert res.exit_code == 0, res.output
    assert "1 skipped" in res.output
    assert all(p.stat().st_mtime_ns == t for p, t in mtimes.items())  # kept, not redone
    assert verify(out) == []
    assert _data_hashes(out) == _data_hashes(built)
    for name in ("meta/stats.json", "meta/tasks.parquet"):
        assert (out / name).read_bytes() == (built / name).read_bytes()
    a = pq.read_table(out / F.EPISODES_TABLE).drop(["specialist_id"]).to_pylist()
    b = pq.read_table(built / F.EPISODES_TABLE).drop(["specialist_id"]).to_pylist()
    assert a == b
    rep = json.loads((out / "build_report.json").read_text())
    (skipped,) = rep["songs"]["skipped"]
    assert skipped["song_id"] == "robopianist/DMajorScaleOneHand" and "no specialist" in skipped["reason"]
    assert episodes.new_shard_count() == 4 - 3  # the rerun wrote only the missing episode


def test_an_expert_from_the_best_evaluation(built: Path, tmp_path: Path) -> None:
    """specialists.checkpoint: best loads the run's best/ (and names it in the id); without best/ it says so."""
    from pianoverse.data.episodes import song_dirname
    from pianoverse.data.experts import get_expert
    from pianoverse.data.spec import load_card
    from pianoverse.rl.specialist import best_evaluation

    specialists = built.parent / "out.work" / "specialists"
    assert best_evaluation(specialists / song_dirname(SONGS[0]) / "best")["step"] == RECIPE["steps"]
    card = load_card(_card(tmp_path / "card", _spec({"dir": str(specialists), "checkpoint": "best"})))
    expert = get_expert(card, SONGS[0], tmp_path / "work")
    assert expert.specialist_id == f"dir:specialists/{song_dirname(SONGS[0])}/best"
    copy = tmp_path / "nobest"
    shutil.copytree(specialists / song_dirname(SONGS[0]), copy / song_dirname(SONGS[0]))
    shutil.rmtree(copy / song_dirname(SONGS[0]) / "best")
    card = load_card(_card(tmp_path / "card2", _spec({"dir": str(copy), "checkpoint": "best"})))
    with pytest.raises(FileNotFoundError, match="holds no model"):
        get_expert(card, SONGS[0], tmp_path / "work")


def test_a_failed_song_is_retried_by_a_rerun(built: Path, tmp_path: Path) -> None:
    """A song that fails (here: its specialist is missing) is published as failed, not final: a rerun of the
    build retries it instead of answering "already built", and once it succeeds the dataset is rebuilt in place."""
    from pianoverse.data.episodes import song_dirname

    specialists = tmp_path / "specialists"
    trained = built.parent / "out.work" / "specialists" / song_dirname(SONGS[0])
    shutil.copytree(trained, specialists / song_dirname(SONGS[0]))
    extra = "robopianist/CMajorScaleOneHand"
    card = _card(tmp_path / "card", _spec({"dir": str(specialists)}, SONGS + [extra]))
    out = tmp_path / "out"
    first = build(card, out, progress=False)
    (failed,) = first.report["songs"]["skipped"]
    assert failed["song_id"] == extra and failed["failed"] and "no specialist" in failed["reason"]
    again = build(card, out, progress=False)
    assert not again.already_built and again.report["songs"]["n_built"] == 1  # retried (and failed again)
    shutil.copytree(trained, specialists / song_dirname(extra))  # the missing specialist is supplied
    fixed = build(card, out, progress=False)
    assert fixed.report["songs"]["n_built"] == 2 and fixed.report["songs"]["skipped"] == []
    assert verify(out) == [] and not list(tmp_path.glob(".out.*"))  # no temp or old copy left beside it
    assert build(card, out, progress=False).already_built  # nothing failed any more: a rerun is a no-op


def test_specialists_from_the_hub(built: Path, tmp_path: Path) -> None:
    """specialists.hub: one folder per song in a model repo, fetched into the work dir and loaded."""
    from fixtures.hub import local_hub, use_endpoint
    from huggingface_hub import HfApi

    from pianoverse.data.episodes import song_dirname
    from pianoverse.data.experts import get_expert
    from pianoverse.data.spec import load_card

    trained = built.parent / "out.work" / "specialists"
    card = _card(tmp_path / "card", _spec({"hub": "org/specialists", "revision": "v1"}))
    obs = {"agent_pos": np.zeros(76, np.float32), "environment_state": np.zeros(1068, np.float32)}
    with local_hub(tmp_path / "hub") as endpoint, use_endpoint(endpoint):
        api = HfApi()
        api.create_repo("org/specialists")
        api.upload_folder(
            folder_path=trained,
            repo_id="org/specialists",
            allow_patterns=["*/config.json", "*/model.safetensors"],
        )
        api.create_tag("org/specialists", tag="v1")
        expert = get_expert(load_card(card), SONGS[0], tmp_path / "work")
    assert expert.specialist_id == f"hub:org/specialists@v1/{song_dirname(SONGS[0])}"
    local = get_expert(load_card(built.parent / "card"), SONGS[0], built.parent / "out.work")
    assert np.array_equal(expert.label(obs), local.label(obs))  # the same network came back
    assert expert.env_kwargs == local.env_kwargs
    with pytest.raises(FileNotFoundError, match="no specialist"):
        with local_hub(tmp_path / "hub2") as endpoint, use_endpoint(endpoint):
            api = HfApi()
            api.create_repo("org/specialists")
            api.create_tag("org/specialists", tag="v1")  # a repo without this song's folder
            get_expert(load_card(card), SONGS[0], tmp_path / "work2")
